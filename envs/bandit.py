"""The two-armed bandit of App. C.1.

Each step the agent pulls arm 1 if its one action a > 0, else arm 0; the state is the arm last
pulled (one-hot; all zeros before the first pull), so actions and states coincide. The target is
p*(arm) = probs[arm], given as the env reward r_env = log p*(arm) (p*(s) ∝ exp(r_env)). A single
deterministic policy can only put all mass on one arm; a mixture (or a stochastic policy) matches p*.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import Env, State

import envs as _envs


class Bandit(Env):
    num_goals = 0
    # The trainer's defaults on this env (dotted config keys; smm_jax.configure applies them):
    # two skills (one per arm), one bin per state, small nets.
    DEFAULTS = {"smm.num_skills": 2, "smm.reward_scale": 1.0, "density.bin_width": 1.0,
                "train.total_env_steps": 10_000, "sac.hidden": (64, 64), "smm.disc_hidden": (64, 64)}

    def __init__(self, probs: tuple[float, float] = (0.75, 0.25), episode_length: int = 10):
        probs = tuple(float(p) for p in probs) if isinstance(probs, (tuple, list)) else None
        _envs.check("bandit", "probs", probs is not None and len(probs) == 2 and min(probs) > 0
                    and abs(sum(probs) - 1.0) < 1e-6, "two positive numbers that sum to 1")
        _envs.check("bandit", "episode_length", isinstance(episode_length, int) and episode_length >= 1,
                    "an integer >= 1")
        self.probs = probs
        self.default_episode_length = episode_length
        self.density_axes = (0, 1)
        self.density_bounds = ((0.0, 2.0), (0.0, 2.0))
        self._log_p = jnp.log(jnp.asarray(np.array(probs), jnp.float32))

    def reset(self, rng: jax.Array) -> State:
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=-jnp.ones((), jnp.int32), obs=jnp.zeros(2, jnp.float32), reward=zero,
                     done=zero, metrics={"goal": -jnp.ones((), jnp.float32),
                                         "arm": -jnp.ones((), jnp.float32)},
                     info={})

    def step(self, state: State, action: jax.Array) -> State:
        arm = (action[0] > 0).astype(jnp.int32)
        metrics = dict(state.metrics, arm=arm.astype(jnp.float32))
        return state.replace(pipeline_state=arm, obs=jax.nn.one_hot(arm, 2, dtype=jnp.float32),
                             reward=self._log_p[arm], done=jnp.zeros((), jnp.float32), metrics=metrics)

    @property
    def observation_size(self) -> int:
        return 2

    @property
    def action_size(self) -> int:
        return 1

    @property
    def backend(self) -> str:
        return "jax"
