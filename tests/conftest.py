import os

# Tests run on the CPU, single-threaded per op, so numbers are reproducible.
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402
import pytest  # noqa: E402

# One short point_star training per method, shared by the learning and adaptation tests:
# the default config (8 envs, 2 updates per step) with small nets, 20k env steps, 3 seeds vmapped.
POINT_STAR_SHORT = {"train.total_env_steps": 20_000, "sac.hidden": (64, 64), "smm.disc_hidden": (64, 64)}


@pytest.fixture(scope="session")
def point_star_runs():
    import envs
    from smm_jax import default_config, make_train, override

    env = envs.make("point_star")
    keys = jax.random.split(jax.random.key(0), 3)
    out = {}
    for method in ("smm", "sac"):
        cfg = override(default_config("point_star", method), POINT_STAR_SHORT)
        out[method] = jax.jit(jax.vmap(make_train(cfg, env)))(keys)
    return out
