"""smm_jax/optim.py: after_all makes every optimizer write follow every read (no copies)."""
import jax
import jax.numpy as jnp

from smm_jax import default_config
from smm_jax.sac import Batch, make_sac


def _weight_copies_per_update(sac, st, b) -> list:
    """Weight-matrix copies (>= 2-D f32) in the body of a compiled scan of SAC updates."""
    import re

    def run(st, keys):
        return jax.lax.scan(lambda s, k: (sac.update(s, b, k)[0], None), st, keys)[0]
    txt = jax.jit(run).lower(st, jax.random.split(jax.random.key(1), 3)).compile().as_text()
    bodies = []
    for name in re.findall(r"while\(.*?body=%?([\w.\-]+)", txt):
        start = txt.index(f"\n%{name} (") + 1
        bodies.append(txt[start:txt.index("\n}\n", start)])
    update_body = max(bodies, key=len)      # the others are the RNG's small loops
    return re.findall(r"= f32\[(\d+(?:,\d+)+)\]\S* copy\(", update_body)


def test_updates_write_parameters_in_place_without_copies(monkeypatch):
    """optim.after_all joins the gradients so that every optimizer write follows every read of
    the old parameters: a compiled scan of SAC updates then copies no weight matrix per update,
    while without the join XLA copies the Q and policy weights before each in-place step. The
    join keeps finite gradients as they are and spreads a non-finite one to every leaf."""
    import smm_jax.optim
    from smm_jax.optim import after_all

    cfg = default_config("point_star")
    b = Batch(jnp.ones((8, 4)), jnp.zeros((8, 3)).at[:, 0].set(1.0), jnp.zeros((8, 2)), jnp.ones(8),
              jnp.ones((8, 4)), jnp.zeros(8))
    sac = make_sac(cfg.sac, 4, 2, 3)
    st = sac.init(jax.random.key(0))
    assert _weight_copies_per_update(sac, st, b) == []
    monkeypatch.setattr(smm_jax.optim, "after_all", lambda g: g)
    assert len(_weight_copies_per_update(make_sac(cfg.sac, 4, 2, 3), st, b)) >= 4

    g = {"a": jnp.arange(3.0), "b": -jnp.ones((2, 2))}
    out = after_all(g)
    assert all(bool(jnp.array_equal(out[k], g[k])) for k in g)
    bad = after_all({"a": jnp.array([jnp.inf, 1.0]), "b": jnp.ones(2)})
    assert bool(jnp.all(jnp.isnan(bad["b"])))
