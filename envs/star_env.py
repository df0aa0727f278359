"""What the point and the Ant in the star maze share: the step, the reward and the metrics.

A subclass sets ``self.star`` (a ``Star``), keeps the agent's xy in ``q[:2]`` and defines ``_obs``
and ``reset``; both check MuJoCo's ``jacobian`` option with ``check_jacobian``. ``pipeline_init``
is brax's MJX init without the dynamics and collision passes (below). The reward is r_goal(xy); metrics (per-env scalars) are goal, x, y and hall, merged
into the metrics already in the state so brax wrappers keep theirs. Episodes never terminate
(done = 0); they end by time limit.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.base import Motion, Transform
from brax.envs.base import PipelineEnv, State
from brax.mjx import base as brax_mjx
from brax.mjx.pipeline import _reformat_contact
from mujoco import mjx

import envs as _envs

JACOBIANS = ("dense", "sparse")   # MuJoCo's option: how the mass matrix is factored


def check_jacobian(name: str, jacobian) -> None:
    _envs.check(name, "jacobian", jacobian in JACOBIANS, " or ".join(map(repr, JACOBIANS)))


class StarPipelineEnv(PipelineEnv):

    def pipeline_init(self, q, qd, act=None, ctrl=None):
        """The physics state at q, qd, as ``brax.mjx.pipeline.init`` makes it, but with positions
        and velocities only (``mjx.kinematics``, ``com_pos``, ``com_vel``) instead of all of
        ``mjx.forward``: the next ``mjx.step`` runs ``forward`` from qpos and qvel anyway, so the
        contacts, constraint forces and accelerations of a reset state are never read. The state
        after a step is bitwise the same (``tests/test_envs.py``), and compiling a vmapped reset
        takes a fraction of the time (it is most of ``train.init``'s compile)."""
        if act is not None or ctrl is not None:
            raise ValueError("StarPipelineEnv.pipeline_init takes no act or ctrl")
        data = mjx.make_data(self.sys).replace(qpos=q, qvel=qd)
        data = mjx.com_vel(self.sys, mjx.com_pos(self.sys, mjx.kinematics(self.sys, data)))
        x = Transform(pos=data.xpos[1:], rot=data.xquat[1:])   # from here on as brax's init
        cvel = Motion(vel=data.cvel[1:, 3:], ang=data.cvel[1:, :3])
        offset = Transform.create(pos=data.xpos[1:, :] - data.subtree_com[self.sys.body_rootid[1:]])
        fields = dict(data.__dict__, contact=_reformat_contact(self.sys, data.contact))
        return brax_mjx.State(q=data.qpos, qd=data.qvel, x=x, xd=offset.vmap().do(cvel), **fields)

    def _metrics(self, xy):
        f = jnp.float32
        return {"goal": self.star.goal_index(xy).astype(f), "x": xy[0], "y": xy[1],
                "hall": self.star.hall_index(xy).astype(f)}

    def step(self, state: State, action: jax.Array) -> State:
        ps = self.pipeline_step(state.pipeline_state, jnp.clip(action, -1.0, 1.0))
        xy = ps.q[:2]
        return state.replace(pipeline_state=ps, obs=self._obs(ps), reward=self.star.r_goal(xy),
                             done=jnp.zeros((), jnp.float32), metrics=dict(state.metrics, **self._metrics(xy)))
