"""State density models q(s|z): ``histogram`` (counts on a grid) and ``vae``.

Both give ``log_prob(state, s, z)``; the histogram learns by ``observe`` (every collected state),
the VAE by ``update`` (a gradient step on a replay batch).
"""
from smm_jax.density import histogram, vae  # noqa: F401
