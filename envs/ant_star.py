"""The MuJoCo Ant (brax's ant.xml) inside the star maze's walls, as an MJX brax env.

The maze is the point maze scaled for the Ant (whose legs span ~1.8 m): halls 3.0 wide, central
radius 4.0, goal radius 1.0, walls 1.0 thick and 2.0 high; the default hall_length is 5.0 (goal i at
4 + 5 - 1 = 8 m from the start; a forward-running Ant covers that within a 500-step = 25 s episode,
random actions do not). Physics is brax's mjx ant (timestep 0.01, n_frames 5, so env dt 0.05; Euler
damping off) except for the constraint solver's iteration counts. Contacts: feet and torso against
floor and walls only (the leg capsules pass through walls, as they pass through the floor in brax's
ant); walls are frictionless (condim 1, priority 1) to keep the constraint count small.

Termination (``terminate``, on by default), as gym's Ant, which the paper used: an episode ends
(done = 1, a real termination, not a time-limit truncation: the trainer cuts the bootstrap there
and resets the env) when the torso's z (qpos[2]) leaves ``healthy_z_range`` ([0.2, 1.0], gym's) or
the state is not finite. The Ant's motors (gear 150) are strong enough that uniform random actions
throw the torso above 1 m in most episodes; this is the model, not the solver: MuJoCo's fully
converged solver, and gym's own Ant, do the same. Terminating there, as gym does, is what keeps a
random Ant near the start instead of bouncing on into a goal.
``terminate=False``: done always 0, episodes end by time limit only (the A/B against termination).

Constraint solver: Newton (``solver``; "cg" for an A/B) with ``iterations`` = 4 and
``ls_iterations`` = 4. brax's ant uses 1 iteration, which leaves the contact impulses unconverged
on a sizeable share of contact-rich steps: the torso's velocity after such a step is visibly off
the converged solve's, and random Ants bounce more and wander farther (without termination, into
goals) than with the converged solver. With the warm start, 4 iterations reach the converged
(100 iterations, 50 line-search iterations) solve on essentially every state of a random rollout,
and random-action statistics match it; 2 and 3 iterations are not there on all states yet, and
more line-search iterations change nothing. 4 is the cheapest setting that is converged in this
sense. benchmarks/ant_random.py measures all of this for any setting.

``jacobian`` is MuJoCo's option ("dense" by default, as brax's ant; "sparse" for an A/B: the same
trajectories up to float rounding for a few steps, then they part as contact dynamics amplify the
differences; slower than dense on a GPU, benchmarks/README.md, so dense is the default).

Observation: brax ant's observation with the torso position kept, so obs[:2] is torso xy:
concat(qpos (15), qvel (14)). Reward: star.r_goal(torso xy). Episodes also end by time limit through
brax's EpisodeWrapper (500 steps by default, 750 for the long-horizon check). Metrics: goal, x, y,
hall (scalars).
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
SOLVERS = {"newton": mujoco.mjtSolver.mjSOL_NEWTON, "cg": mujoco.mjtSolver.mjSOL_CG}
ITERATIONS, LS_ITERATIONS = 4, 4      # the constraint solver's defaults (see the module docstring)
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
        f'size="{h[0]:.6f} {h[1]:.6f} {_WALL_HALF_HEIGHT}" euler="0 0 {math.degrees(a):.6f}" contype="0" '
        'conaffinity="1" '
        f'condim="1" priority="1" rgba="0.3 0.3 0.3 1"/>'
        for k, (c, h, a) in enumerate(star.walls()))
    xml = re.sub(r'(<body name="torso" pos="0 0 0.75">)', walls.replace("\\", "\\\\") + r"\n    \1", xml,
                 count=1)
    xml = xml.replace('<geom name="torso_geom" pos="0 0 0" size="0.25" type="sphere"/>',
                      '<geom name="torso_geom" contype="1" pos="0 0 0" size="0.25" type="sphere"/>')
    xml = xml.replace('size="40 40 40" type="plane"', 'size="60 60 40" type="plane"')
    return xml


class AntStar(StarPipelineEnv):
    """Ant in the star maze; see the module docstring."""

    # The trainer's defaults on this env (dotted config keys; smm_jax.configure applies them):
    # App. D's reward scale for the Ant, 5000-step epochs (10 episodes of 500 steps), 500k env steps.
    DEFAULTS = {"smm.reward_scale": 25.0, "train.steps_per_epoch": 5000, "train.total_env_steps": 500_000}
    # videos: a camera tracking the torso from high above, near enough to see the legs move, far
    # enough to see the walls around it (which hall it is in)
    VIDEO_CAMERA = {"trackbodyid": 1, "distance": 12.0, "elevation": -70.0, "azimuth": 90.0}

    def __init__(self, num_halls: int = 3, hall_length: float = 5.0, goal_probs=None,
                 episode_length: int = 500, hall_width: float = 3.0, centre_radius: float = 4.0,
                 goal_radius: float = 1.0, n_frames: int = 5, reset_noise: float = 0.1,
                 jacobian: str = "dense", terminate: bool = True, healthy_z_range=(0.2, 1.0),
                 solver: str = "newton", iterations: int = ITERATIONS, ls_iterations: int = LS_ITERATIONS):
        c = _envs.check
        c(NAME, "num_halls", _is_int(num_halls, 3), "an integer >= 3")
        c(NAME, "hall_length", _is_num(hall_length) and hall_length > 0, "a positive number")
        c(NAME, "episode_length", _is_int(episode_length, 1), "an integer >= 1")
        c(NAME, "n_frames", _is_int(n_frames, 1), "an integer >= 1")
        c(NAME, "reset_noise", _is_num(reset_noise) and 0 <= reset_noise <= 0.5, "a number in [0, 0.5]")
        check_jacobian(NAME, jacobian)
        for f, v in (("hall_width", hall_width), ("centre_radius", centre_radius),
                     ("goal_radius", goal_radius)):
            c(NAME, f, _is_num(v) and v > 0, "a positive number")
        c(NAME, "terminate", isinstance(terminate, bool), "true or false")
        hz = healthy_z_range
        c(NAME, "healthy_z_range", isinstance(hz, (tuple, list)) and len(hz) == 2 and all(map(_is_num, hz))
          and 0 <= hz[0] < hz[1], "two numbers (low, high) with 0 <= low < high")
        c(NAME, "solver", solver in SOLVERS, " or ".join(map(repr, SOLVERS)))
        c(NAME, "iterations", _is_int(iterations, 1), "an integer >= 1")
        c(NAME, "ls_iterations", _is_int(ls_iterations, 1), "an integer >= 1")
        self.star = Star(num_halls=num_halls, hall_length=float(hall_length), hall_width=float(hall_width),
                         centre_radius=float(centre_radius), end_cap=1.0, goal_radius=float(goal_radius),
                         goal_probs=goal_probs, wall_thickness=1.0, name=NAME)
        self.xml = ant_star_xml(self.star, jacobian)
        sys = mjcf.loads(self.xml)
        sys = sys.tree_replace({
            "opt.solver": SOLVERS[solver],
            "opt.disableflags": mujoco.mjtDisableBit.mjDSBL_EULERDAMP,
            "opt.iterations": iterations,
            "opt.ls_iterations": ls_iterations,
        })
        super().__init__(sys=sys, backend="mjx", n_frames=n_frames)
        vars(self).update(self.star.env_attributes(episode_length))
        self._reset_noise = reset_noise
        self._terminate = terminate
        self.healthy_z_range = (float(hz[0]), float(hz[1]))

    def _obs(self, ps):
        return jnp.concatenate([ps.q, ps.qd])

    def unhealthy(self, ps) -> jax.Array:
        """1.0 where the torso's z (qpos[2]) is outside healthy_z_range or the state is not finite
        (gym's Ant's termination), else 0.0."""
        lo, hi = self.healthy_z_range
        z = ps.q[2]
        finite = jnp.all(jnp.isfinite(ps.q)) & jnp.all(jnp.isfinite(ps.qd))
        return jnp.where(finite & (z >= lo) & (z <= hi), 0.0, 1.0).astype(jnp.float32)

    def step(self, state: State, action: jax.Array) -> State:
        state = super().step(state, action)
        if not self._terminate:
            return state
        return state.replace(done=self.unhealthy(state.pipeline_state))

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
