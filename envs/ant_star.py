"""The MuJoCo Ant (brax's ant.xml) inside the star maze's walls, as an MJX brax env.

The maze is the point maze scaled for the Ant (whose legs span ~1.8 m): halls 3.0 wide, central
radius 4.0, goal radius 1.0, walls 1.0 thick and 2.0 high; the default hall_length is 5.0 (goal i at
4 + 5 - 1 = 8 m from the start; a forward-running Ant covers that within a 500-step = 25 s episode,
random actions do not). Physics is brax's mjx ant: timestep 0.01, n_frames 5 (env dt 0.05), Newton
solver with 1 iteration / 4 line-search iterations, Euler damping off. Contacts: feet and torso
against floor and walls only (the leg capsules pass through walls, as they pass through the floor in
brax's ant); walls are frictionless (condim 1, priority 1) to keep the constraint count small.
``jacobian`` is MuJoCo's option ("dense" by default, as brax's ant; "sparse" for an A/B: 8 envs x
50 random steps on the CPU agree with "dense" to 2e-8 m after one step and 5e-6 m after ten, then
part as contact dynamics amplify float differences; on one H200 it is 0.89-0.93x dense's raw env
steps/s at N = 16..8192, benchmarks/README.md, so dense stays the default).

Observation: brax ant's observation with the torso position kept, so obs[:2] is torso xy:
concat(qpos (15), qvel (14)). Reward: star.r_goal(torso xy). done is always 0 (no healthy-z
termination; episodes end by time limit through brax's EpisodeWrapper; 500 steps by default, 750 for
the long-horizon check). Metrics: goal, x, y, hall (scalars).
"""
from __future__ import annotations

import math
import re

import jax
import jax.numpy as jnp
import mujoco
from brax.envs.base import State
from brax.io import mjcf
from etils import epath

import envs as _envs
from envs.star import Star
from envs.star_env import StarPipelineEnv, check_jacobian

NAME = "ant_star"
_WALL_HALF_HEIGHT = 1.0


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _is_int(v, lo) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= lo


def ant_star_xml(star: Star, jacobian: str = "dense") -> str:
    """brax's ant.xml with the star's walls added, the torso made collidable and MuJoCo's
    ``jacobian`` option set."""
    xml = (epath.resource_path("brax") / "envs/assets/ant.xml").read_text()
    xml = xml.replace("<option ", f'<option jacobian="{jacobian}" ', 1)
    walls = "\n".join(
        f'    <geom name="wall{k}" type="box" pos="{c[0]:.6f} {c[1]:.6f} {_WALL_HALF_HEIGHT}" '
        f'size="{h[0]:.6f} {h[1]:.6f} {_WALL_HALF_HEIGHT}" euler="0 0 {math.degrees(a):.6f}" contype="0" conaffinity="1" '
        f'condim="1" priority="1" rgba="0.3 0.3 0.3 1"/>'
        for k, (c, h, a) in enumerate(star.walls()))
    xml = re.sub(r'(<body name="torso" pos="0 0 0.75">)', walls.replace("\\", "\\\\") + r"\n    \1", xml, count=1)
    xml = xml.replace('<geom name="torso_geom" pos="0 0 0" size="0.25" type="sphere"/>',
                      '<geom name="torso_geom" contype="1" pos="0 0 0" size="0.25" type="sphere"/>')
    xml = xml.replace('size="40 40 40" type="plane"', 'size="60 60 40" type="plane"')
    return xml


class AntStar(StarPipelineEnv):
    """Ant in the star maze; see the module docstring."""

    def __init__(self, num_halls: int = 3, hall_length: float = 5.0, goal_probs=None,
                 episode_length: int = 500, hall_width: float = 3.0, centre_radius: float = 4.0,
                 goal_radius: float = 1.0, n_frames: int = 5, reset_noise: float = 0.1,
                 jacobian: str = "dense"):
        c = _envs.check
        c(NAME, "num_halls", _is_int(num_halls, 3), "an integer >= 3")
        c(NAME, "hall_length", _is_num(hall_length) and hall_length > 0, "a positive number")
        c(NAME, "episode_length", _is_int(episode_length, 1), "an integer >= 1")
        c(NAME, "n_frames", _is_int(n_frames, 1), "an integer >= 1")
        c(NAME, "reset_noise", _is_num(reset_noise) and 0 <= reset_noise <= 0.5, "a number in [0, 0.5]")
        check_jacobian(NAME, jacobian)
        for f, v in (("hall_width", hall_width), ("centre_radius", centre_radius), ("goal_radius", goal_radius)):
            c(NAME, f, _is_num(v) and v > 0, "a positive number")
        self.star = Star(num_halls=num_halls, hall_length=float(hall_length), hall_width=float(hall_width),
                         centre_radius=float(centre_radius), end_cap=1.0, goal_radius=float(goal_radius),
                         goal_probs=goal_probs, wall_thickness=1.0, name=NAME)
        self.xml = ant_star_xml(self.star, jacobian)
        sys = mjcf.loads(self.xml)
        sys = sys.tree_replace({
            "opt.solver": mujoco.mjtSolver.mjSOL_NEWTON,
            "opt.disableflags": mujoco.mjtDisableBit.mjDSBL_EULERDAMP,
            "opt.iterations": 1,
            "opt.ls_iterations": 4,
        })
        super().__init__(sys=sys, backend="mjx", n_frames=n_frames)
        self.num_goals = num_halls
        self.default_episode_length = episode_length
        self.density_axes = (0, 1)
        xmin, xmax, ymin, ymax = self.star.bounds
        self.density_bounds = ((xmin, xmax), (ymin, ymax))
        self._reset_noise = reset_noise

    def _obs(self, ps):
        return jnp.concatenate([ps.q, ps.qd])

    def reset(self, rng: jax.Array) -> State:
        rng1, rng2 = jax.random.split(rng)
        n = self._reset_noise
        q = self.sys.init_q + jax.random.uniform(rng1, (self.sys.q_size(),), minval=-n, maxval=n)
        qd = n * jax.random.normal(rng2, (self.sys.qd_size(),))
        ps = self.pipeline_init(q, qd)
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=ps, obs=self._obs(ps), reward=zero, done=zero,
                     metrics=self._metrics(ps.q[:2]), info={})

    @property
    def observation_size(self) -> int:
        return self.sys.q_size() + self.sys.qd_size()
