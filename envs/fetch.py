"""The real Fetch robot in MJX: gym's FetchPickAndPlace model, as the released SMM code's ManipulationEnv.

Model: gym's, edited for MJX by ``envs.fetch_model.fetch_spec`` (collisions only between the fingers,
the block, the table and the floor; see that module).

Episode start (as gym's ``_env_setup`` + the release's ``reset``): computed once with MuJoCo (C) at
construction: the base at slide0/1 = 0.405 / 0.48, the mocap weld reset, the mocap moved to gym's
gripper target (grip site at (1.342, 0.749, 0.535), gripper pointing down, quaternion (1, 0, 1, 0)) and
10 env steps of settling; then the block at the table centre (1.3, 0.73) (``init_object_pos="center"``,
the release's default; ``"uniform"`` samples it on the table with a 0.1 m margin; ``"off_table"`` puts it
at the release's (1.05, 0.39), over the table's corner, where it falls off), and one step with the
gripper opening (action (0, 0, 0, 1)). ``reset`` puts that state into MJX (kinematics only).

Step (gym's ``_set_action`` and ``n_substeps=20``): action in [-1, 1]^4 = (dx, dy, dz, grip). The
mocap is put at the gripper link's position + 0.05 * action[:3] (m) with the fixed rotation, each
finger's position target at its current opening + action[3] (clipped to 0..0.2: +1 opens, -1 closes,
0 holds), then ``n_frames`` = 20 physics steps of ``timestep`` = 0.002 s (the model's): 0.04 s per env
step (``timestep=0.004, n_frames=10`` keeps the 0.04 s with half the physics steps).

Observation (25, the release's ``_get_obs``): grip xyz (site robot0:grip), block xyz, block - grip,
the two finger joints, block Euler angles (gym's ``mat2euler``), block linear velocity minus the
grip's, block angular velocity, grip linear velocity (velocities times dt = 0.04), finger joint
velocities (times dt).

Reward, ``task="explore"``: ``reward="released"`` (default), the release's shaped terms:
-20 * 1(block off the table) + 0.1 * 1(||block - grip|| < 0.1) - 0.1 * ||a||^2 (its goal-indicator term
is 0 with the uniform goal prior); ``reward="paper"``: App. D.2's log p*(s) = 1(block on the table)
- ||block - grip||^2 - ||a||^2. "Off the table": block z < 0.42 or x outside [1.0, 1.6] or y outside
[0.34, 1.12] (the release's numbers). ``terminate_upon_failure`` (default True, the release's training
default): done = 1 when the block is off the table. num_goals = 0, metrics["goal"] = -1.
``task="goal"``: the release's test reward, the same terms plus 1(||block - g|| < distance_threshold)
(0.1), no termination by default (the release's test config); ``goal`` defaults to the release's test
goal (1.1287, 0.4677, 0.42); ``sample_goal(key)`` draws one uniformly on the table with a 0.1 m margin
(the release's ``goal_prior="uniform"``); ``with_goal(g)`` returns a copy with another goal (may be
traced). num_goals = 1, metrics["goal"] = 0 while inside the threshold, else -1.

density_axes = the block xyz (3, 4, 5); density_bounds = the release's table xy range, z from 5 cm
below the table top to 25 cm above it: the grid of the visit counts, heatmaps and count baseline
(the release's count bins the block xyz). q(s|z) and d(z|s) see the whole observation (DEFAULTS).
"""
from __future__ import annotations

import copy

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from brax.base import Motion, Transform
from brax.envs.base import PipelineEnv, State
from brax.io import mjcf
from brax.mjx import base as brax_mjx
from brax.mjx.pipeline import _reformat_contact
from mujoco import mjx

import envs as _envs
from envs.fetch_model import COMPILER_OPTIONS  # noqa: F401  (envs.fetch.COMPILER_OPTIONS, as before)
from envs.fetch_model import cpu_compiler_options, cpu_flag_for_plain_jit, fetch_spec, mat2euler

NAME = "fetch"
TASKS = ("explore", "goal")
REWARDS = ("released", "paper")
INIT_OBJECT_POS = ("center", "uniform", "off_table")

# the release's table (rlkit/envs/manipulation_env.py)
TABLE_HEIGHT = 0.42
TABLE_XY_RANGE = ((1.0, 1.6), (0.34, 1.12))
TABLE_XY_MARGIN = 0.1
TABLE_CENTER = (0.5 * (TABLE_XY_RANGE[0][0] + TABLE_XY_RANGE[0][1]),
                0.5 * (TABLE_XY_RANGE[1][0] + TABLE_XY_RANGE[1][1]))
TEST_GOAL = (1.12871704, 0.46767739, 0.42)
# the release's SHAPED_REWARDS weights and gripper-object threshold
W_OFF_TABLE, W_GOAL, W_GRIPPER, W_ACTION = 20.0, 1.0, 0.1, 0.1
OBJECT_GRIPPER_THRESHOLD = 0.1

POS_STEP = 0.05                       # m of mocap travel per unit action per step
N_SUBSTEPS = 20
GRIPPER_ROT = (1.0, 0.0, 1.0, 0.0)    # fixed end-effector rotation (unnormalised, as gym)
INITIAL_QPOS = {"robot0:slide0": 0.405, "robot0:slide1": 0.48, "robot0:slide2": 0.0,
                "object0:joint": [1.25, 0.53, 0.4, 1.0, 0.0, 0.0, 0.0]}
GRIPPER_EXTRA_HEIGHT = 0.2
FINGERS = ("robot0:r_gripper_finger_joint", "robot0:l_gripper_finger_joint")   # gym's order
def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _is_int(v, lo) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= lo


class Fetch(PipelineEnv):
    """gym's Fetch arm, block and table in MJX, with the released SMM rewards; see the module docstring."""

    # q(s|z) (the VAE) and d(z|s) on the whole observation, as released; the visit-count grid and the
    # count baseline on the block xyz (density_axes); 8 envs x 50-step episodes per epoch
    DEFAULTS = {"density.kind": "vae", "density.bin_width": 0.05, "smm.reward_scale": 1.0,
                "density.axes": tuple(range(25)), "smm.disc_axes": tuple(range(25)),
                "train.num_envs": 8, "train.steps_per_epoch": 400, "train.total_env_steps": 100_000}
    # videos: a fixed camera on the table, the whole arm and the block in view
    VIDEO_CAMERA = {"lookat": (1.3, 0.75, 0.55), "distance": 1.9, "azimuth": 135.0, "elevation": -22.0}

    def __init__(self, task: str = "explore", reward: str = "released", goal=TEST_GOAL,
                 distance_threshold: float = 0.1, terminate_upon_failure: bool | None = None,
                 init_object_pos: str = "center", episode_length: int = 50, n_frames: int = N_SUBSTEPS,
                 iterations: int = 10, ls_iterations: int = 10, tolerance: float = 1e-8,
                 max_contact_points: int | None = 4, timestep: float = 0.002):
        c = _envs.check
        c(NAME, "task", task in TASKS, "one of " + ", ".join(TASKS))
        c(NAME, "reward", reward in REWARDS, "one of " + ", ".join(REWARDS))
        c(NAME, "goal", isinstance(goal, (list, tuple)) and len(goal) in (2, 3) and all(map(_is_num, goal)),
          f"a list of 2 numbers (x, y; z is the table height {TABLE_HEIGHT}) or 3 (x, y, z)")
        c(NAME, "distance_threshold", _is_num(distance_threshold) and distance_threshold > 0,
          "a positive number")
        c(NAME, "terminate_upon_failure",
          terminate_upon_failure is None or isinstance(terminate_upon_failure, bool),
          "true, false or null (null: true when task is explore, false when goal, as the release)")
        c(NAME, "init_object_pos", init_object_pos in INIT_OBJECT_POS, "one of " + ", ".join(INIT_OBJECT_POS))
        c(NAME, "episode_length", _is_int(episode_length, 1), "an integer >= 1")
        c(NAME, "n_frames", _is_int(n_frames, 1), "an integer >= 1")
        c(NAME, "iterations", _is_int(iterations, 1), "an integer >= 1")
        c(NAME, "ls_iterations", _is_int(ls_iterations, 1), "an integer >= 1")
        c(NAME, "tolerance", _is_num(tolerance) and tolerance > 0, "a positive number")
        c(NAME, "max_contact_points", max_contact_points is None or _is_int(max_contact_points, 1),
          "null (every contact) or an integer >= 1")
        c(NAME, "timestep", _is_num(timestep) and timestep > 0, "a positive number (s)")
        cpu_flag_for_plain_jit()      # before the first jax op below starts the backends
        self.spec = fetch_spec(iterations, ls_iterations, tolerance, max_contact_points, timestep)
        mj = self.spec.compile()
        self._ids(mj)
        self._start = self._start_state(mj, n_frames)
        super().__init__(sys=mjcf.load_model(mj), backend="mjx", n_frames=n_frames)
        self.task = task
        self.reward_kind = reward
        self.num_goals = 1 if task == "goal" else 0
        self.goal = jnp.asarray(tuple(goal) + ((TABLE_HEIGHT,) if len(goal) == 2 else ()), jnp.float32)
        self.distance_threshold = float(distance_threshold)
        self.terminate = (task == "explore") if terminate_upon_failure is None else terminate_upon_failure
        self.init_object_pos = init_object_pos
        self.default_episode_length = episode_length
        self.density_axes = (3, 4, 5)
        self.density_bounds = (TABLE_XY_RANGE[0], TABLE_XY_RANGE[1],
                               (TABLE_HEIGHT - 0.05, TABLE_HEIGHT + 0.25))
        self.compiler_options = cpu_compiler_options()   # None where XLA has no such option

    # ---- model indices and the start state (MuJoCo C, once) ----------------------------------------

    def _ids(self, mj):
        self._grip_site = mj.site("robot0:grip").id
        self._obj_site = mj.site("object0").id
        self._grip_body = mj.body("robot0:gripper_link").id
        self._finger_q = np.array([mj.jnt_qposadr[mj.joint(n).id] for n in FINGERS])
        self._finger_v = np.array([mj.jnt_dofadr[mj.joint(n).id] for n in FINGERS])
        self._act_q = np.array(mj.jnt_qposadr[mj.actuator_trnid[:, 0]])   # the finger servos' joints
        self._obj_q = int(mj.jnt_qposadr[mj.joint("object0:joint").id])
        self._mj = mj

    def _mj_step(self, mj, d, action, n_frames):
        """One env step in MuJoCo C, as gym's _set_action + n_substeps."""
        a = np.clip(action, -1.0, 1.0)
        d.ctrl[:] = np.clip(d.qpos[self._act_q] + a[3], *mj.actuator_ctrlrange[0])
        d.mocap_pos[0] = d.xpos[self._grip_body] + POS_STEP * a[:3]
        d.mocap_quat[0] = d.xquat[self._grip_body] + np.array(GRIPPER_ROT)
        mujoco.mj_step(mj, d, nstep=n_frames)

    def _start_state(self, mj, n_frames):
        d = mujoco.MjData(mj)
        for name, value in INITIAL_QPOS.items():
            adr = mj.jnt_qposadr[mj.joint(name).id]
            d.qpos[adr:adr + np.size(value)] = value
        mj.eq_data[0, :7] = [0, 0, 0, 0, 0, 0, 1]     # gym's reset_mocap_welds
        mujoco.mj_forward(mj, d)
        d.mocap_pos[0] = np.array([-0.498, 0.005,
                                   -0.431 + GRIPPER_EXTRA_HEIGHT]) + d.site_xpos[self._grip_site]
        d.mocap_quat[0] = GRIPPER_ROT
        for _ in range(10):
            mujoco.mj_step(mj, d, nstep=n_frames)
        d.qpos[self._obj_q:self._obj_q + 2] = TABLE_CENTER
        mujoco.mj_forward(mj, d)
        self._mj_step(mj, d, np.array([0.0, 0.0, 0.0, 1.0]), n_frames)   # the release's reset: open
        mujoco.mj_forward(mj, d)
        return {k: jnp.asarray(getattr(d, k), jnp.float32)
                for k in ("qpos", "qvel", "act", "ctrl", "mocap_pos", "mocap_quat")}

    # ---- pieces ------------------------------------------------------------------------------------

    def sample_goal(self, rng: jax.Array) -> jax.Array:
        """A goal uniform on the table with the release's 0.1 m margin, z = the table height."""
        lo = jnp.array([TABLE_XY_RANGE[0][0], TABLE_XY_RANGE[1][0]]) + TABLE_XY_MARGIN
        hi = jnp.array([TABLE_XY_RANGE[0][1], TABLE_XY_RANGE[1][1]]) - TABLE_XY_MARGIN
        xy = jax.random.uniform(rng, (2,), minval=lo, maxval=hi)
        return jnp.concatenate([xy, jnp.array([TABLE_HEIGHT])])

    def with_goal(self, goal) -> "Fetch":
        """A copy with goal ``goal`` ((3,) array, may be traced); the compiled physics is shared."""
        env = copy.copy(self)
        env.goal = jnp.asarray(goal, jnp.float32)
        return env

    @staticmethod
    def off_table(block):
        (x0, x1), (y0, y1) = TABLE_XY_RANGE
        return ((block[..., 2] < TABLE_HEIGHT) | (block[..., 0] < x0) | (block[..., 0] > x1)
                | (block[..., 1] < y0) | (block[..., 1] > y1)).astype(jnp.float32)

    def in_goal(self, block):
        return jnp.sum((block - self.goal) ** 2, -1) < self.distance_threshold ** 2

    def reward_terms(self, obs, action):
        """The reward's terms, weighted, as a dict (``reward`` is their sum)."""
        grip, block = obs[..., 0:3], obs[..., 3:6]
        a = jnp.clip(action, -1.0, 1.0)
        off = self.off_table(block)
        dist2 = jnp.sum((block - grip) ** 2, -1)
        if self.reward_kind == "paper":
            terms = {"r_goal": 1.0 - off, "r_robot": -dist2, "r_action": -jnp.sum(a ** 2, -1)}
        else:
            terms = {"object_off_table": -W_OFF_TABLE * off,
                     "object_gripper_indicator": W_GRIPPER * (dist2 < OBJECT_GRIPPER_THRESHOLD ** 2),
                     "action_penalty": -W_ACTION * jnp.sum(a ** 2, -1)}
        if self.task == "goal":
            terms["object_goal_indicator"] = W_GOAL * self.in_goal(block).astype(jnp.float32)
        return terms

    def _site_vel(self, ps, site):
        """World-frame linear velocity of a site (MuJoCo's mj_objectVelocity, translation)."""
        body = self._mj.site_bodyid[site]
        root = self._mj.body_rootid[body]
        cvel = ps.cvel[body]
        return cvel[3:] + jnp.cross(cvel[:3], ps.site_xpos[site] - ps.subtree_com[root])

    def _obs(self, ps):
        dt = self.dt
        grip = ps.site_xpos[self._grip_site]
        obj = ps.site_xpos[self._obj_site]
        grip_velp = self._site_vel(ps, self._grip_site) * dt
        obj_velp = self._site_vel(ps, self._obj_site) * dt - grip_velp
        obj_velr = ps.cvel[self._mj.site_bodyid[self._obj_site], :3] * dt
        return jnp.concatenate([grip, obj, obj - grip, ps.qpos[self._finger_q],
                                mat2euler(ps.site_xmat[self._obj_site].reshape(3, 3)),
                                obj_velp, obj_velr, grip_velp, ps.qvel[self._finger_v] * dt])

    def _metrics(self, obs):
        g, b = obs[0:3], obs[3:6]
        goal = (jnp.where(self.in_goal(b), 0.0, -1.0) if self.task == "goal" else -1.0) * jnp.ones(())
        return {"goal": goal.astype(jnp.float32), "block_x": b[0], "block_y": b[1], "block_z": b[2],
                "gripper_x": g[0], "gripper_y": g[1], "gripper_z": g[2],
                "block_on_table": 1.0 - self.off_table(b)}

    def _init(self, s) -> brax_mjx.State:
        """The MJX state for MuJoCo state ``s``, kinematics only (as envs/mjx_init.py, with the mocap)."""
        data = mjx.make_data(self.sys).replace(**s)
        data = mjx.com_vel(self.sys, mjx.com_pos(self.sys, mjx.kinematics(self.sys, data)))
        x = Transform(pos=data.xpos[1:], rot=data.xquat[1:])
        cvel = Motion(vel=data.cvel[1:, 3:], ang=data.cvel[1:, :3])
        offset = Transform.create(pos=data.xpos[1:, :] - data.subtree_com[self.sys.body_rootid[1:]])
        fields = dict(data.__dict__, contact=_reformat_contact(self.sys, data.contact))
        return brax_mjx.State(q=data.qpos, qd=data.qvel, x=x, xd=offset.vmap().do(cvel), **fields)

    # ---- brax API ----------------------------------------------------------------------------------

    def reset(self, rng: jax.Array) -> State:
        s = dict(self._start)
        if self.init_object_pos == "uniform":
            xy = self.sample_goal(rng)[:2]
            s["qpos"] = s["qpos"].at[self._obj_q:self._obj_q + 2].set(xy)
        elif self.init_object_pos == "off_table":      # the release's: at the table's corner, falls off
            xy = jnp.array([TABLE_XY_RANGE[0][0], TABLE_XY_RANGE[1][0]]) + 0.05
            s["qpos"] = s["qpos"].at[self._obj_q:self._obj_q + 2].set(xy)
        ps = self._init(s)
        obs = self._obs(ps)
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=ps, obs=obs, reward=zero, done=zero, metrics=self._metrics(obs), info={})

    def step(self, state: State, action: jax.Array) -> State:
        a = jnp.clip(action, -1.0, 1.0)
        ps = state.pipeline_state
        lo, hi = self._mj.actuator_ctrlrange[0]
        ctrl = jnp.clip(ps.qpos[self._act_q] + a[3], lo, hi)
        mocap_pos = ps.xpos[self._grip_body] + POS_STEP * a[:3]
        mocap_quat = ps.xquat[self._grip_body] + jnp.array(GRIPPER_ROT)
        mocap_quat = mocap_quat / jnp.linalg.norm(mocap_quat)
        ps = ps.replace(mocap_pos=mocap_pos[None], mocap_quat=mocap_quat[None])
        ps = self.pipeline_step(ps, ctrl)
        obs = self._obs(ps)
        reward = sum(self.reward_terms(obs, a).values())
        off = self.off_table(obs[3:6])
        done = off if self.terminate else jnp.zeros((), jnp.float32)
        return state.replace(pipeline_state=ps, obs=obs, reward=reward, done=done,
                             metrics=dict(state.metrics, **self._metrics(obs)))

    @property
    def observation_size(self) -> int:
        return 25

    @property
    def action_size(self) -> int:
        return 4
