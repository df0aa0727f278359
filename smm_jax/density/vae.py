"""A VAE as the density q(s|z), as in the released code (used for Fetch).

As released by default: encoder and decoder have ``vae_layers`` = 2 hidden layers of 150, the code
128 dims, the loss the mean squared error (over batch and dims) plus beta = 0.5 times the KL, Adam's
step 1e-2; the one-hot z is appended to the state and reconstructed with it (``vae_z =
"reconstruct"``), and SMM's log q(s|z) is minus the squared
reconstruction error of a sampled code (``vae_sample``). Options: ``vae_z = "condition"`` feeds z to
the encoder and the decoder instead and scores only the state; ``vae_sample = false`` scores the
mean code. The pseudocount bonus's before / after scores always use the mean code, deterministic
(the release decodes mu + sigma there: docs/protocol.md). States are scaled to [-1, 1] by the
grid's extent first when the grid is on q's own axes; otherwise (e.g. the whole observation, as
the release) they go in as they are.
"""
from __future__ import annotations

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct

from smm_jax import optim
from smm_jax.density.histogram import Grid


def _mlp(x, hidden: int, layers: int, out: int):
    for _ in range(layers):
        x = nn.relu(nn.Dense(hidden)(x))
    return nn.Dense(out)(x)


class VAE(nn.Module):
    hidden: int
    code: int
    out: int
    layers: int = 2
    condition: bool = False        # z into encoder and decoder (else z is part of x)

    @nn.compact
    def __call__(self, x, z, eps):
        """Reconstruction of x from the code mu + exp(logvar / 2) * eps; also (mu, logvar)."""
        h = jnp.concatenate([x, z], -1) if self.condition else x
        mu, logvar = jnp.split(_mlp(h, self.hidden, self.layers, 2 * self.code), 2, -1)
        logvar = jnp.clip(logvar, -10.0, 10.0)
        c = mu + jnp.exp(0.5 * logvar) * eps
        c = jnp.concatenate([c, z], -1) if self.condition else c
        return _mlp(c, self.hidden, self.layers, self.out), mu, logvar


@struct.dataclass
class VAEState:
    params: dict
    opt: optax.OptState


def _scale(axes, grid: Grid | None, s):
    x = s[..., jnp.asarray(axes)]
    if grid is None:
        return x
    lo = jnp.asarray(grid.low)
    span = jnp.asarray(grid.shape) * grid.bin_width
    return 2.0 * (x - lo) / span - 1.0


def make(axes, grid: Grid | None, num_skills: int, hidden: int, code: int, beta, learning_rate,
         layers: int = 2, z_mode: str = "reconstruct"):
    """(init, update, log_prob, noise) of a VAE over observation ``axes`` (scaled by ``grid``).
    ``update(state, s, z, eps)`` and ``log_prob(state, s, z, eps=None)`` take the code's noise
    ``eps`` (batch, code) or a key to draw it from; ``log_prob`` without one scores the mean code.
    ``noise(key, shape)`` draws standard normal noise for ``shape`` batches' codes at once."""
    condition = z_mode == "condition"
    width = len(axes) + (0 if condition else num_skills)
    net = VAE(hidden, code, width, layers, condition)
    opt = optax.adam(learning_rate)

    def inputs(s, z):
        x, z1 = _scale(axes, grid, s), jax.nn.one_hot(z, num_skills)
        return (x if condition else jnp.concatenate([x, z1], -1)), z1

    def init(key) -> VAEState:
        params = net.init(key, jnp.zeros((1, width)), jnp.zeros((1, num_skills)), jnp.zeros((1, code)))
        return VAEState(params, opt.init(params))

    @jax.named_scope("smm.q_noise")
    def noise(key, shape):
        return jax.random.normal(key, tuple(shape) + (code,))

    def eps_of(eps, x):
        """``eps`` itself, or noise drawn from it when it is a key."""
        is_key = jax.dtypes.issubdtype(eps.dtype, jax.dtypes.prng_key)
        return noise(eps, x.shape[:-1]) if is_key else eps

    def loss(params, x, z1, eps):
        recon, mu, logvar = net.apply(params, x, z1, eps)
        mse = jnp.mean((recon - x) ** 2)               # over the batch and the dims, as released
        kl = -0.5 * jnp.sum(1 + logvar - mu ** 2 - jnp.exp(logvar), -1)
        return mse + beta * jnp.mean(kl), mse

    @jax.named_scope("smm.q_fit")
    def update(st: VAEState, s, z, eps):
        x, z1 = inputs(s, z)
        params, o, l, mse = optim.step(loss, opt, st.params, st.opt, x, z1, eps_of(eps, x))
        return VAEState(params, o), {"vae_loss": l, "vae_mse": mse}

    @jax.named_scope("smm.log_q")
    def log_prob(st: VAEState, s, z, eps=None):
        x, z1 = inputs(s, z)
        eps = jnp.zeros(x.shape[:-1] + (code,)) if eps is None else eps_of(eps, x)
        recon, _, _ = net.apply(st.params, x, z1, eps)
        return -jnp.sum((recon - x) ** 2, -1)

    return init, update, log_prob, noise
