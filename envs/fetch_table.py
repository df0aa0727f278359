"""A Fetch-like table-top manipulation env in MJX (paper section 4 Question 3, Fig. 2c; App. D.2).

Scene (generated MJCF, ``FetchTable(...).xml``): a floor, a table (a box, top at z = 0.4, top
0.5 x 0.7 m), a 5 cm cube block (mass 0.1 kg, free joint) resting on the table, and a gripper.

Gripper: a 3-D end effector on three slide joints x/y/z (no mocap, no arm) carrying **two
fingers** (thin boxes on slide joints along y). Why fingers rather than a "sticky" gripper: a sticky
grasp needs an attach/detach switch (a weld equality toggled at run time with a relative pose set at
grasp time), which is awkward and fragile in MJX; two fingers pinching by friction are plain rigid
body physics, can push (the closed or open fingers are paddles) and pick (squeeze, then lift), and
cost only two extra contact pairs. The end effector is position-controlled like Fetch's mocap: each
of x/y/z has an *integrated-velocity* actuator (MuJoCo ``dyntype="integrator"``: the actuator's
activation is the position target, moved by ctrl = action * ``speed`` m/s and clipped to the
workspace, and a PD servo with gains ``kp`` / ``kv`` tracks it), so zero action holds the position,
the target lives in the physics state (``data.act``; auto-reset restores it with the rest), and the
workspace limits need no joint-limit constraints. Gravity is compensated on the gripper bodies
(``gravcomp``), so it does not sag. The grip action sets both fingers' position target: -1 open
(each finger 4 cm from the centre, opening 8 cm), +1 closed (target 0: the fingers squeeze a block
with kp_finger * 2.5 cm = 2.5 N each, enough to lift 0.1 kg with friction 1). The lowest gripper
target puts the fingertips 5 mm above the table, so the fingers never touch it.

Contacts (explicit ``<pair>``s, everything else excluded): finger-block (x2), block-table,
block-floor; pyramidal friction cones, condim 3. Solver: Newton, ``iterations`` (default 2) and
``ls_iterations`` (default 4); integrator implicitfast (stiff servos); timestep 0.01 s x
``n_frames`` 4 = 0.04 s per env step (as Fetch). Measured numbers are in tests/test_fetch_table.py and the
experiment's report.

Observation (13): gripper xyz (the point between the fingertips), block xyz, gripper opening (inner
distance between the fingers), gripper xyz velocity, block xyz velocity. Action in [-1, 1]^4:
(dx, dy, dz, grip). done is always 0 (episodes end by time limit through brax's EpisodeWrapper).

Reward, ``task="explore"`` (training; App. D.2): log p*(s) = r_goal + r_robot + r_action with
r_goal = 1(block above the table surface: centre higher than the top and within its x/y extent),
r_robot = -||s_obj - s_robot||^2, r_action = -||a||^2 (a clipped to [-1, 1]). num_goals = 0 and
metrics["goal"] = -1. ``task="goal"`` (test-time fine-tuning): the sparse reward
1(||s_obj - g|| < goal_eps) with g = (gx, gy, resting block height) from option ``goal``;
num_goals = 1 and metrics["goal"] = 0 while inside, else -1. ``with_goal(g)`` returns a copy of the
env with another goal, which may be a traced array (so fine-tuning can vmap over goals).

Metrics (scalars): goal, block_x, block_y, block_z, gripper_x, gripper_y, gripper_z, block_on_table.
density_axes = the block xyz (3, 4, 5); density_bounds = the table top in x and y, and z from 5 cm
below the top (off-table states clip into that bin) to 25 cm above it.
"""
from __future__ import annotations

import copy

import jax
import jax.numpy as jnp
import mujoco
from brax.envs.base import PipelineEnv, State
from brax.io import mjcf

import envs as _envs
from envs.mjx_init import KinematicInit

NAME = "fetch_table"
TASKS = ("explore", "goal")

TABLE_Z = 0.4                  # height of the table top
TABLE_HALF = (0.25, 0.35)      # half extent of the table top in x, y
BLOCK_HALF = 0.025             # half edge of the cube
BLOCK_REST_Z = TABLE_Z + BLOCK_HALF
FINGER_MAX = 0.04              # each finger's travel from the centre line (opening = 2 * this)
FINGER_HALF = (0.01, 0.01, 0.02)    # finger box half sizes (x, y thickness, z)
WORKSPACE = ((-0.35, 0.35), (-0.45, 0.45), (0.0, 0.3))   # gripper target range, relative to its home
# gripper home: x = y = 0 at the height where the fingers straddle a resting block's centre
GRIPPER_HOME_Z = BLOCK_REST_Z
GOAL_INSET = 0.03              # sample_goal: goals this far inside the table's edge
MIN_GOAL_DIST = 0.1            # sample_goal: goals at least this far from the block's start


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _is_int(v, lo) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= lo


def fetch_xml(timestep: float, iterations: int, ls_iterations: int, kp: float, kv: float,
              kp_finger: float, block_mass: float, friction: float, grip_friction: float) -> str:
    """MJCF of the table, block and two-finger gripper."""
    (wx0, wx1), (wy0, wy1), (wz0, wz1) = WORKSPACE
    fx, fy, fz = FINGER_HALF
    tx, ty = TABLE_HALF
    return f"""<mujoco model="{NAME}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{timestep}" iterations="{iterations}" ls_iterations="{ls_iterations}"
          integrator="implicitfast" cone="pyramidal"/>
  <default>
    <geom contype="0" conaffinity="0" condim="3"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1" rgba="0.8 0.8 0.8 1"/>
    <geom name="table" type="box" pos="0 0 {TABLE_Z / 2}" size="{tx} {ty} {TABLE_Z / 2}" rgba="0.6 0.45 0.3 1"/>
    <body name="block" pos="0 0 {BLOCK_REST_Z}">
      <freejoint name="block"/>
      <geom name="block" type="box" size="{BLOCK_HALF} {BLOCK_HALF} {BLOCK_HALF}" mass="{block_mass}" rgba="0.2 0.4 0.9 1"/>
    </body>
    <body name="gripper" pos="0 0 {GRIPPER_HOME_Z}" gravcomp="1">
      <joint name="gx" type="slide" axis="1 0 0" damping="1" armature="0.01"/>
      <joint name="gy" type="slide" axis="0 1 0" damping="1" armature="0.01"/>
      <joint name="gz" type="slide" axis="0 0 1" damping="1" armature="0.01"/>
      <geom name="palm" type="box" pos="0 0 {fz + 0.01}" size="{fx} {FINGER_MAX + fy} 0.01" mass="0.3" rgba="0.3 0.3 0.3 1"/>
      <body name="finger_l" pos="0 {fy} 0" gravcomp="1">
        <joint name="finger_l" type="slide" axis="0 1 0" range="0 {FINGER_MAX}" damping="10" armature="0.01"/>
        <geom name="finger_l" type="box" size="{fx} {fy} {fz}" mass="0.05" rgba="0.1 0.1 0.1 1"/>
      </body>
      <body name="finger_r" pos="0 {-fy} 0" gravcomp="1">
        <joint name="finger_r" type="slide" axis="0 -1 0" range="0 {FINGER_MAX}" damping="10" armature="0.01"/>
        <geom name="finger_r" type="box" size="{fx} {fy} {fz}" mass="0.05" rgba="0.1 0.1 0.1 1"/>
      </body>
    </body>
  </worldbody>
  <contact>
    <pair geom1="finger_l" geom2="block" friction="{grip_friction} {grip_friction} 0.005 0.0001 0.0001"/>
    <pair geom1="finger_r" geom2="block" friction="{grip_friction} {grip_friction} 0.005 0.0001 0.0001"/>
    <pair geom1="block" geom2="table" friction="{friction} {friction} 0.005 0.0001 0.0001"/>
    <pair geom1="block" geom2="floor" friction="{friction} {friction} 0.005 0.0001 0.0001"/>
  </contact>
  <actuator>
    <general name="gx" joint="gx" dyntype="integrator" gainprm="{kp}" biastype="affine" biasprm="0 {-kp} {-kv}"
             ctrlrange="-5 5" actlimited="true" actrange="{wx0} {wx1}"/>
    <general name="gy" joint="gy" dyntype="integrator" gainprm="{kp}" biastype="affine" biasprm="0 {-kp} {-kv}"
             ctrlrange="-5 5" actlimited="true" actrange="{wy0} {wy1}"/>
    <general name="gz" joint="gz" dyntype="integrator" gainprm="{kp}" biastype="affine" biasprm="0 {-kp} {-kv}"
             ctrlrange="-5 5" actlimited="true" actrange="{wz0} {wz1}"/>
    <position name="finger_l" joint="finger_l" kp="{kp_finger}" ctrlrange="0 {FINGER_MAX}"/>
    <position name="finger_r" joint="finger_r" kp="{kp_finger}" ctrlrange="0 {FINGER_MAX}"/>
  </actuator>
</mujoco>"""


class FetchTable(KinematicInit, PipelineEnv):
    """Two-finger gripper, block and table; see the module docstring."""

    # The trainer's defaults on this env (dotted config keys; smm_jax.configure applies them):
    # App. D.2: VAE density on the block xyz; reward scale 1 (not given in the paper; at 10 the
    # action penalty -||a||^2 would dominate every other term); 8 envs x 50-step episodes per epoch.
    DEFAULTS = {"density.kind": "vae", "density.bin_width": 0.05, "smm.reward_scale": 1.0,
                "train.num_envs": 8, "train.steps_per_epoch": 400, "train.total_env_steps": 100_000}

    def __init__(self, task: str = "explore", goal=(0.15, 0.2), goal_eps: float = 0.05,
                 episode_length: int = 50, speed: float = 0.5, block_noise: float = 0.0,
                 gripper_start=(0.0, 0.0, 0.1), n_frames: int = 4, dt: float = 0.04,
                 iterations: int = 4, ls_iterations: int = 4, kp: float = 400.0, kv: float = 25.0,
                 kp_finger: float = 30.0, block_mass: float = 0.1, friction: float = 0.5,
                 grip_friction: float = 2.0):
        c = _envs.check
        c(NAME, "task", task in TASKS, "one of " + ", ".join(TASKS))
        c(NAME, "goal", isinstance(goal, (list, tuple)) and len(goal) in (2, 3) and all(map(_is_num, goal)),
          "a list of 2 numbers (x, y on the table; z is the resting block height) or 3 (x, y, z)")
        c(NAME, "goal_eps", _is_num(goal_eps) and goal_eps > 0, "a positive number")
        c(NAME, "episode_length", _is_int(episode_length, 1), "an integer >= 1")
        for f, v in (("speed", speed), ("dt", dt), ("kp", kp), ("kp_finger", kp_finger),
                     ("block_mass", block_mass), ("friction", friction), ("grip_friction", grip_friction)):
            c(NAME, f, _is_num(v) and v > 0, "a positive number")
        c(NAME, "kv", _is_num(kv) and kv >= 0, "a number >= 0")
        c(NAME, "speed", speed <= 5.0, "at most 5 (m/s, the actuators' ctrlrange)")
        c(NAME, "block_noise", _is_num(block_noise) and 0 <= block_noise <= 0.2, "a number in [0, 0.2] (m)")
        c(NAME, "gripper_start", isinstance(gripper_start, (list, tuple)) and len(gripper_start) == 3
          and all(map(_is_num, gripper_start))
          and all(lo <= v <= hi for v, (lo, hi) in zip(gripper_start, WORKSPACE)),
          f"3 numbers (x, y, z above the home height) inside the workspace {WORKSPACE}")
        c(NAME, "n_frames", _is_int(n_frames, 1), "an integer >= 1")
        c(NAME, "iterations", _is_int(iterations, 1), "an integer >= 1")
        c(NAME, "ls_iterations", _is_int(ls_iterations, 1), "an integer >= 1")
        self.xml = fetch_xml(dt / n_frames, iterations, ls_iterations, kp, kv, kp_finger, block_mass,
                             friction,
                             grip_friction)
        sys = mjcf.loads(self.xml)
        sys = sys.tree_replace({"opt.solver": mujoco.mjtSolver.mjSOL_NEWTON})
        super().__init__(sys=sys, backend="mjx", n_frames=n_frames)
        self.task = task
        self.num_goals = 1 if task == "goal" else 0
        self.goal = jnp.asarray(tuple(goal) + ((BLOCK_REST_Z,) if len(goal) == 2 else ()), jnp.float32)
        self.goal_eps = float(goal_eps)
        self.default_episode_length = episode_length
        self.speed = float(speed)
        self.density_axes = (3, 4, 5)
        self.density_bounds = ((-TABLE_HALF[0], TABLE_HALF[0]), (-TABLE_HALF[1], TABLE_HALF[1]),
                               (TABLE_Z - 0.05, TABLE_Z + 0.25))
        self._block_noise = float(block_noise)
        self._gripper_start = jnp.asarray(gripper_start, jnp.float32)

    def sample_goal(self, rng: jax.Array) -> jax.Array:
        """A test goal uniform on the table top (inset by the block's half size and 0.5 cm) at least
        MIN_GOAL_DIST from the block's start in the centre, at the resting block height."""
        half = jnp.array(TABLE_HALF) - GOAL_INSET
        xy = jax.random.uniform(rng, (16, 2), minval=-half, maxval=half)   # the first far enough
        far = jnp.linalg.norm(xy, axis=-1) >= MIN_GOAL_DIST                 # (all 16 near: p < 1e-15)
        return jnp.concatenate([xy[jnp.argmax(far)], jnp.array([BLOCK_REST_Z])])

    def with_goal(self, goal) -> "FetchTable":
        """A copy with goal position ``goal`` ((3,) array, may be traced); the compiled physics is shared."""
        env = copy.copy(self)
        env.goal = jnp.asarray(goal, jnp.float32)
        return env

    # ---- state pieces ----------------------------------------------------------------------------
    # qpos: block free joint (7: xyz, quat), gripper x/y/z (3), fingers l/r (2); qvel: 6 + 3 + 2.

    @staticmethod
    def gripper_xyz(ps):
        return ps.q[7:10] + jnp.array([0.0, 0.0, GRIPPER_HOME_Z])

    @staticmethod
    def block_xyz(ps):
        return ps.q[0:3]

    @staticmethod
    def opening(ps):
        return ps.q[10] + ps.q[11]

    def _obs(self, ps):
        return jnp.concatenate([self.gripper_xyz(ps), self.block_xyz(ps), self.opening(ps)[None],
                                ps.qd[6:9], ps.qd[0:3]])

    @staticmethod
    def on_table(block):
        return ((block[2] > TABLE_Z) & (jnp.abs(block[0]) <= TABLE_HALF[0])
                & (jnp.abs(block[1]) <= TABLE_HALF[1])).astype(jnp.float32)

    def reward_terms(self, obs, action):
        """(r_goal, r_robot, r_action) of App. D.2 from an observation and the action taken."""
        grip, block = obs[..., 0:3], obs[..., 3:6]
        a = jnp.clip(action, -1.0, 1.0)
        r_goal = self.on_table(jnp.moveaxis(block, -1, 0))
        r_robot = -jnp.sum((block - grip) ** 2, -1)
        r_action = -jnp.sum(a ** 2, -1)
        return r_goal, r_robot, r_action

    def in_goal(self, block):
        return jnp.sum((block - self.goal) ** 2) < self.goal_eps ** 2

    def _reward_and_goal(self, obs, action):
        block = obs[3:6]
        if self.task == "goal":
            inside = self.in_goal(block)
            return inside.astype(jnp.float32), jnp.where(inside, 0.0, -1.0).astype(jnp.float32)
        r_goal, r_robot, r_action = self.reward_terms(obs, action)
        return r_goal + r_robot + r_action, -jnp.ones((), jnp.float32)

    def _metrics(self, obs, goal):
        g, b = obs[0:3], obs[3:6]
        return {"goal": goal, "block_x": b[0], "block_y": b[1], "block_z": b[2], "gripper_x": g[0],
                "gripper_y": g[1], "gripper_z": g[2], "block_on_table": self.on_table(b)}

    # ---- brax API --------------------------------------------------------------------------------

    def reset(self, rng: jax.Array) -> State:
        q = jnp.asarray(self.sys.qpos0, jnp.float32)
        noise = jax.random.uniform(rng, (2,), minval=-self._block_noise, maxval=self._block_noise)
        q = q.at[0:2].add(noise)
        q = q.at[7:10].set(self._gripper_start)
        q = q.at[10:12].set(FINGER_MAX)               # fingers open
        act = self._gripper_start                     # position targets = the start position
        ctrl = jnp.array([0.0, 0.0, 0.0, FINGER_MAX, FINGER_MAX])
        ps = self.pipeline_init(q, jnp.zeros(self.sys.nv), act=act, ctrl=ctrl)
        obs = self._obs(ps)
        zero = jnp.zeros((), jnp.float32)
        _, goal = self._reward_and_goal(obs, jnp.zeros(4))
        return State(pipeline_state=ps, obs=obs, reward=zero, done=zero, metrics=self._metrics(obs, goal),
                     info={})

    def step(self, state: State, action: jax.Array) -> State:
        a = jnp.clip(action, -1.0, 1.0)
        finger = FINGER_MAX * (1.0 - a[3]) / 2.0      # grip -1: open, +1: closed
        ctrl = jnp.concatenate([a[:3] * self.speed, jnp.stack([finger, finger])])
        ps = self.pipeline_step(state.pipeline_state, ctrl)
        obs = self._obs(ps)
        reward, goal = self._reward_and_goal(obs, a)
        return state.replace(pipeline_state=ps, obs=obs, reward=reward, done=jnp.zeros((), jnp.float32),
                             metrics=dict(state.metrics, **self._metrics(obs, goal)))

    @property
    def observation_size(self) -> int:
        return 13

    @property
    def action_size(self) -> int:
        return 4
