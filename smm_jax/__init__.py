"""smm-jax: State Marginal Matching with mixtures of policies, as one jit-compiled JAX program.

    import jax, envs
    from smm_jax import default_config, override, make_train
    cfg = override(default_config("two_state"), {"train.total_env_steps": 20_000})
    state, metrics = jax.jit(make_train(cfg, envs.make("two_state")))(jax.random.key(0))
"""
import envs  # noqa: F401  (first, so mujoco.mjx's "Failed to import warp" notice stays quiet)
from smm_jax.config import ConfigError, Config, stack, to_dict, validate  # noqa: F401
from smm_jax.configure import configure, default_config, from_dict, override  # noqa: F401
from smm_jax.train import TrainState, make_env, make_train, vmap_epoch  # noqa: F401

__version__ = "0.1.0"
