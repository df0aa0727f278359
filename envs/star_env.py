"""What the point and the Ant in the star maze share: the step, the reward and the metrics.

A subclass sets ``self.star`` (a ``Star``), keeps the agent's xy in ``q[:2]`` and defines ``_obs``
and ``reset``; both check MuJoCo's ``jacobian`` option with ``check_jacobian``. ``pipeline_init``
is brax's MJX init without ``mjx.forward`` (``envs.mjx_init``). The reward is r_goal(xy); metrics
(per-env scalars) are goal, x, y and hall, merged into the metrics already in the state so brax
wrappers keep theirs. The step never terminates (done = 0): episodes end by time limit, unless a
subclass sets done (the Ant, when its torso leaves the healthy height range).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import PipelineEnv, State

import envs as _envs
from envs.mjx_init import KinematicInit

JACOBIANS = ("dense", "sparse")   # MuJoCo's option: how the mass matrix is factored


def check_jacobian(name: str, jacobian) -> None:
    _envs.check(name, "jacobian", jacobian in JACOBIANS, " or ".join(map(repr, JACOBIANS)))


class StarPipelineEnv(KinematicInit, PipelineEnv):

    def _metrics(self, xy):
        f = jnp.float32
        return {"goal": self.star.goal_index(xy).astype(f), "x": xy[0], "y": xy[1],
                "hall": self.star.hall_index(xy).astype(f)}

    def step(self, state: State, action: jax.Array) -> State:
        ps = self.pipeline_step(state.pipeline_state, jnp.clip(action, -1.0, 1.0))
        xy = ps.q[:2]
        return state.replace(pipeline_state=ps, obs=self._obs(ps), reward=self.star.r_goal(xy),
                             done=jnp.zeros((), jnp.float32),
                             metrics=dict(state.metrics, **self._metrics(xy)))
