"""The point mass in the star maze as an MJX brax env: ``point_star`` with ``dynamics="mjx"``.

The released Box2D point (``envs.box2d_point``) is point_star's default; this one reproduces the
tables made with the MJX point (docs/results.md says where they are). It is slower than the released
point (whose top speed MJX cannot hold at its walls, see below) and uses the "inscribed" star layout.

Physics (generated MJCF, ``PointStarMJX(...).xml``): a sphere of radius 0.1 and mass 1 on x/y slide
joints, joint damping 10 (so dv/dt = -10 v, as the reference's Box2D linearDamping 10), and a motor of
gear ``force`` on each axis, actions in [-1, 1]; no gravity, no floor. Env step dt = 0.01 s.

Speed: the reference point (Box2D, mass 3e-4) would reach 286.5 m/s under its damping (Box2D caps
it at 200 m/s), which MJX cannot hold with walls (no continuous collision detection). We choose a **slower
top speed** and also substep: terminal
speed = force / damping = 20 m/s per axis with the default force 200 (28 m/s diagonally), i.e. at
most 0.28 m per env step and 0.07 m per physics substep (n_frames=4, timestep 0.0025), far below
wall thickness (0.5) + radius (0.1); the constructor refuses settings whose per-substep move exceeds
that. A constant full push along a hall's axis reaches that hall's goal (11.5 m out at hall_length
10) at step ~64 of 100, so the task is solvable in one episode, while uniform random actions (a
random walk of ~0.1 m per step) leave ~93% of agents in the central region after 100 steps.
Walls: soft contacts stopping a 28 m/s impact let the point's centre cross a wall face slightly
under constant pushes (worst at hall-end corners; tests/test_point_star.py's WALL_TOL bounds it),
several times farther at n_frames=2, and not at all under random actions.
Contacts: only agent-vs-wall pairs exist (walls are world geoms: contype 0 / conaffinity 1, the agent
contype 1 / conaffinity 0), frictionless (condim 1), solref timeconst = 2 * timestep; Newton solver
with 1 iteration and 4 line-search iterations (more iterations do not reduce penetration).
``jacobian="sparse"`` (MuJoCo's option; our default) factors the 2x2 mass matrix without a dense
Cholesky, which gives more raw env steps/s on a GPU (benchmarks/RESULTS.md). The same trajectories as "dense"
in free space; at walls the contact
solve's float path differs (~1e-3 at impact) and walls hold as well (tests/test_point_star.py). A result
table names its commit, whose default applies; ``--set env.jacobian=dense`` selects "dense".

Observation: xy (+ xy velocity if obs_velocity). Reward: star.r_goal(xy). done is always 0 (episodes
end by time limit through brax's EpisodeWrapper). Metrics: goal, x, y, hall (scalars).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
from brax.envs.base import State
from brax.io import mjcf

import envs as _envs
from envs.star import Star
from envs.star_env import StarPipelineEnv, check_jacobian

NAME = "point_star"


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _is_int(v, lo) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= lo


def star_xml(star: Star, radius: float, mass: float, damping: float, force: float, timestep: float,
             iterations: int, ls_iterations: int, jacobian: str = "sparse") -> str:
    """MJCF of the point in ``star``'s walls."""
    walls = "\n".join(
        f'    <geom name="wall{k}" type="box" pos="{c[0]:.6f} {c[1]:.6f} 0" size="{h[0]:.6f} {h[1]:.6f} 0.5" '
        f'euler="0 0 {a:.8f}" contype="0" conaffinity="1" condim="1" solref="{2 * timestep} 1" solimp="0.95 '
        '0.99 0.001" rgba="0.3 0.3 0.3 1"/>'
        for k, (c, h, a) in enumerate(star.walls()))
    return f"""<mujoco model="{NAME}">
  <compiler angle="radian"/>
  <option timestep="{timestep}" gravity="0 0 0" iterations="{iterations}" ls_iterations="{ls_iterations}" jacobian="{jacobian}"/>
  <worldbody>
{walls}
    <body name="agent" pos="0 0 0">
      <joint name="x" type="slide" axis="1 0 0" damping="{damping}" limited="false"/>
      <joint name="y" type="slide" axis="0 1 0" damping="{damping}" limited="false"/>
      <geom name="agent" type="sphere" size="{radius}" mass="{mass}" contype="1" conaffinity="0" condim="1"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="x" gear="{force}" ctrllimited="true" ctrlrange="-1 1"/>
    <motor joint="y" gear="{force}" ctrllimited="true" ctrlrange="-1 1"/>
  </actuator>
</mujoco>"""


class PointStarMJX(StarPipelineEnv):
    """Point mass in the star maze, MJX physics; see the module docstring."""

    radius = 0.1

    def __init__(self, num_halls: int = 3, hall_length: float = 10.0, goal_probs=None,
                 episode_length: int = 100, obs_velocity: bool = False, force: float = 200.0,
                 damping: float = 10.0, mass: float = 1.0, n_frames: int = 4, dt: float = 0.01,
                 iterations: int = 1, ls_iterations: int = 4, reset_noise: float = 0.05,
                 jacobian: str = "sparse"):
        c = _envs.check
        c(NAME, "num_halls", _is_int(num_halls, 3), "an integer >= 3")
        c(NAME, "hall_length", _is_num(hall_length) and hall_length > 0, "a positive number")
        c(NAME, "episode_length", _is_int(episode_length, 1), "an integer >= 1")
        c(NAME, "obs_velocity", isinstance(obs_velocity, bool), "True or False")
        for f, v in (("force", force), ("damping", damping), ("mass", mass), ("dt", dt)):
            c(NAME, f, _is_num(v) and v > 0, "a positive number")
        c(NAME, "n_frames", _is_int(n_frames, 1), "an integer >= 1")
        c(NAME, "iterations", _is_int(iterations, 1), "an integer >= 1")
        c(NAME, "ls_iterations", _is_int(ls_iterations, 1), "an integer >= 1")
        check_jacobian(NAME, jacobian)
        c(NAME, "reset_noise", _is_num(reset_noise) and 0 <= reset_noise <= 0.5, "a number in [0, 0.5]")
        self.star = Star(num_halls=num_halls, hall_length=float(hall_length), goal_probs=goal_probs,
                         name=NAME)
        # Largest move per physics substep must stay below wall thickness + radius (no CCD in MJX).
        step_max = (force / damping) * (2 ** 0.5) * dt / n_frames
        c(NAME, "force", step_max < self.star.wall_thickness + self.radius,
          f"such that force/damping*sqrt(2)*dt/n_frames < {self.star.wall_thickness + self.radius} "
          f"(wall thickness + radius; got {step_max:.3g}): raise n_frames or lower force")
        self.xml = star_xml(self.star, self.radius, mass, damping, force, dt / n_frames, iterations,
                            ls_iterations,
                            jacobian)
        sys = mjcf.loads(self.xml)
        sys = sys.tree_replace({"opt.solver": mujoco.mjtSolver.mjSOL_NEWTON})
        super().__init__(sys=sys, backend="mjx", n_frames=n_frames)
        vars(self).update(self.star.env_attributes(episode_length))
        self.obs_velocity = obs_velocity
        self.top_speed = force / damping
        self._reset_noise = reset_noise

    def _obs(self, ps):
        if self.obs_velocity:
            return jnp.concatenate([ps.q[:2], ps.qd[:2]])
        return ps.q[:2]

    def reset(self, rng: jax.Array) -> State:
        q = jax.random.uniform(rng, (2,), minval=-self._reset_noise, maxval=self._reset_noise)
        ps = self.pipeline_init(q, jnp.zeros(2))
        xy = ps.q[:2]
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=ps, obs=self._obs(ps), reward=zero, done=zero,
                     metrics=self._metrics(xy), info={})

    @property
    def observation_size(self) -> int:
        return 4 if self.obs_velocity else 2
