"""The paper's 2-D point mass in the star maze (App. D.1), as a brax env.

Two physics, one option:

* ``dynamics="box2d"`` (default): the authors' released StarEnv (``rlkit/envs/star_env.py``): a
  Box2D circle of mass ~3.1e-4 with linear damping 10, pushed by a force of ``action`` newtons, in
  the released maze layout (``Star(layout="released")``), reset at the origin. Box2D's step is
  reproduced in pure JAX (``envs.box2d_point``), with swept collision so that the walls hold at the
  point's top speed of 2 m per step. Uniform random actions reach a hall-10 goal in about a quarter
  of 100-step episodes, as in the released env.
* ``dynamics="mjx"``: a MuJoCo (MJX) point, slowed down to 20 m/s so that discrete contacts hold
  the walls (``envs.point_mjx``); it reproduces the tables made with it.

Options that only one physics has (``n_frames``, ``iterations``, ``ls_iterations``, ``jacobian`` for
MJX; ``restitution``, ``friction`` for Box2D) are refused for the other; ``None`` means that
physics' default. ``force`` scales the action (1 N per unit for Box2D, as released; 200 for MJX).

Observation: xy (+ xy velocity if obs_velocity). Reward: star.r_goal(xy). done is always 0 (episodes
end by time limit, 100 steps as in the paper, through brax's EpisodeWrapper or the trainer).
Metrics: goal, x, y, hall (scalars).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State
from flax import struct

import envs as _envs
from envs import box2d_point
from envs.star import Star

NAME = "point_star"
DYNAMICS = ("box2d", "mjx")
_MJX_ONLY = ("n_frames", "iterations", "ls_iterations", "jacobian")
_BOX2D_ONLY = ("restitution", "friction")


@struct.dataclass
class PointState:
    """The pipeline state of the Box2D point: centre xy and velocity."""
    x: jax.Array
    v: jax.Array


def _num(v, lo=0.0, hi=float("inf")) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and lo <= v <= hi


class PointStar(Env):
    """Point mass in the star maze; see the module docstring."""

    # The trainer's defaults on this env (dotted config keys; smm_jax.configure applies them):
    # the paper's App. D reward scale, 8 envs, and a 20k-step budget that runs in minutes on a CPU.
    DEFAULTS = {"smm.reward_scale": 10.0, "train.num_envs": 8, "train.total_env_steps": 20_000}
    radius = box2d_point.RADIUS
    # What None stands for, per physics (``smm-jax envs`` prints these).
    OPTION_NOTES = {
        "reset_noise": "box2d 0 (reset at the origin), mjx 0.05",
        "force": "box2d 1 N per unit action, mjx 200",
        "damping": "10", "mass": f"box2d {box2d_point.MASS:.3g}, mjx 1", "dt": "0.01",
        "restitution": f"box2d only: {box2d_point.RESTITUTION}",
        "friction": f"box2d only: {box2d_point.FRICTION:.3g}",
        "n_frames": "mjx only: 4", "iterations": "mjx only: 1", "ls_iterations": "mjx only: 4",
        "jacobian": "mjx only: 'sparse'"}

    def __init__(self, num_halls: int = 3, hall_length: float = 10.0, goal_probs=None,
                 episode_length: int = 100, obs_velocity: bool = False, dynamics: str = "box2d",
                 reset_noise: float | None = None, force: float | None = None, damping: float | None = None,
                 mass: float | None = None, dt: float | None = None, restitution: float | None = None,
                 friction: float | None = None, n_frames: int | None = None, iterations: int | None = None,
                 ls_iterations: int | None = None, jacobian: str | None = None):
        c = _envs.check
        c(NAME, "dynamics", dynamics in DYNAMICS, " or ".join(map(repr, DYNAMICS)))
        given = {k: v for k, v in dict(reset_noise=reset_noise, force=force, damping=damping, mass=mass,
                                       dt=dt,
                                       restitution=restitution, friction=friction, n_frames=n_frames,
                                       iterations=iterations, ls_iterations=ls_iterations,
                                       jacobian=jacobian).items() if v is not None}
        other = _MJX_ONLY if dynamics == "box2d" else _BOX2D_ONLY
        for k in other:
            c(NAME, k, k not in given, f"left unset with dynamics={dynamics!r} (it applies to "
              f"dynamics={'mjx' if dynamics == 'box2d' else 'box2d'!r} only)")
        self.dynamics = dynamics
        if dynamics == "mjx":
            from envs.point_mjx import PointStarMJX  # MJX model built only when asked for

            self._mjx = PointStarMJX(num_halls=num_halls, hall_length=hall_length, goal_probs=goal_probs,
                                     episode_length=episode_length, obs_velocity=obs_velocity, **given)
            self.star, self.xml, self.sys = self._mjx.star, self._mjx.xml, self._mjx.sys
            self.top_speed, self.dt = self._mjx.top_speed, self._mjx.dt
        else:
            self._mjx = None
            self._check_box2d(num_halls, hall_length, episode_length, obs_velocity, given)
            self.star = Star(num_halls=num_halls, hall_length=float(hall_length), goal_probs=goal_probs,
                             end_cap=1.0, wall_thickness=0.5, layout="released", name=NAME)
            d = box2d_point.Params()
            self.params = box2d_point.Params(
                mass=float(given.get("mass", d.mass)), damping=float(given.get("damping", d.damping)),
                restitution=float(given.get("restitution", d.restitution)),
                friction=float(given.get("friction", d.friction)), dt=float(given.get("dt", d.dt)))
            self.force = float(given.get("force", 1.0))
            self.dt = self.params.dt
            self.top_speed = self.params.max_translation / self.params.dt
            self.walls = box2d_point.Walls.of(self.star)
            self._reset_noise = float(given.get("reset_noise", 0.0))
        vars(self).update(self.star.env_attributes(episode_length))
        self.obs_velocity = obs_velocity

    @staticmethod
    def _check_box2d(num_halls, hall_length, episode_length, obs_velocity, given):
        c = _envs.check
        c(NAME, "num_halls", isinstance(num_halls,
                                        int) and not isinstance(num_halls, bool) and num_halls >= 3,
          "an integer >= 3")
        c(NAME, "hall_length", _num(hall_length) and hall_length > 0, "a positive number")
        c(NAME, "episode_length", isinstance(episode_length, int) and not isinstance(episode_length, bool)
          and episode_length >= 1, "an integer >= 1")
        c(NAME, "obs_velocity", isinstance(obs_velocity, bool), "True or False")
        for f in ("force", "damping", "mass", "dt"):
            if f in given:
                c(NAME, f, _num(given[f]) and given[f] > 0, "a positive number")
        for f in ("restitution", "friction"):
            if f in given:
                c(NAME, f, _num(given[f], 0.0, 1.0), "a number in [0, 1]")
        if "reset_noise" in given:
            c(NAME, "reset_noise", _num(given["reset_noise"], 0.0, 0.5), "a number in [0, 0.5]")

    # ---- brax Env ---------------------------------------------------------------------------------
    def _metrics(self, xy):
        f = jnp.float32
        return {"goal": self.star.goal_index(xy).astype(f), "x": xy[0], "y": xy[1],
                "hall": self.star.hall_index(xy).astype(f)}

    def _obs(self, ps: PointState):
        return jnp.concatenate([ps.x, ps.v]) if self.obs_velocity else ps.x

    def reset(self, rng: jax.Array) -> State:
        if self._mjx is not None:
            return self._mjx.reset(rng)
        n = self._reset_noise
        ps = PointState(x=jax.random.uniform(rng, (2,), minval=-n, maxval=n), v=jnp.zeros(2))
        zero = jnp.zeros((), jnp.float32)
        return State(pipeline_state=ps, obs=self._obs(ps), reward=zero, done=zero,
                     metrics=self._metrics(ps.x), info={})

    def step(self, state: State, action: jax.Array) -> State:
        if self._mjx is not None:
            return self._mjx.step(state, action)
        ps = state.pipeline_state
        force = self.force * jnp.clip(action, -1.0, 1.0)
        x, v = box2d_point.step(self.walls, ps.x, ps.v, force, self.params)
        ps = PointState(x=x, v=v)
        return state.replace(pipeline_state=ps, obs=self._obs(ps), reward=self.star.r_goal(x),
                             done=jnp.zeros((), jnp.float32), metrics=dict(state.metrics, **self._metrics(x)))

    @property
    def observation_size(self) -> int:
        return 4 if self.obs_velocity else 2

    @property
    def action_size(self) -> int:
        return 2

    @property
    def backend(self) -> str:
        return "mjx" if self._mjx is not None else "jax"
