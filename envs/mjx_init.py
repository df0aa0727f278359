"""brax's MJX physics init without ``mjx.forward``, for the MuJoCo envs (star maze, Fetch table).

``brax.mjx.pipeline.init`` runs all of ``mjx.forward`` (kinematics, dynamics, collision, the
constraint solver) on the reset state. The next ``mjx.step`` runs ``forward`` again from qpos,
qvel, act and ctrl, so the reset state's contacts, constraint forces and accelerations are never
read. This init computes positions and velocities only (``mjx.kinematics``, ``com_pos``,
``com_vel``: what brax's State and the envs' observations read) and leaves the rest at
``make_data``'s zeros. The state after a step is bitwise the same as from brax's init
(``tests/test_envs.py::test_reset_without_forward_steps_as_brax_init``); compiling a vmapped
reset, most of ``train.init``'s compile, takes a fraction of the time.
"""
from __future__ import annotations

from brax.base import Motion, Transform
from brax.mjx import base as brax_mjx
from brax.mjx.pipeline import _reformat_contact
from mujoco import mjx


def kinematic_init(sys, q, qd, act=None, ctrl=None) -> brax_mjx.State:
    data = mjx.make_data(sys).replace(qpos=q, qvel=qd)
    if act is not None:
        data = data.replace(act=act)
    if ctrl is not None:
        data = data.replace(ctrl=ctrl)
    data = mjx.com_vel(sys, mjx.com_pos(sys, mjx.kinematics(sys, data)))
    x = Transform(pos=data.xpos[1:], rot=data.xquat[1:])   # from here on as brax's init
    cvel = Motion(vel=data.cvel[1:, 3:], ang=data.cvel[1:, :3])
    offset = Transform.create(pos=data.xpos[1:, :] - data.subtree_com[sys.body_rootid[1:]])
    fields = dict(data.__dict__, contact=_reformat_contact(sys, data.contact))
    return brax_mjx.State(q=data.qpos, qd=data.qvel, x=x, xd=offset.vmap().do(cvel), **fields)


class KinematicInit:
    """Mixin for a brax ``PipelineEnv`` on the mjx backend: ``pipeline_init`` by ``kinematic_init``."""

    def pipeline_init(self, q, qd, act=None, ctrl=None):
        return kinematic_init(self.sys, q, qd, act, ctrl)
