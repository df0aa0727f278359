"""What the trainer needs from an env beyond brax's ``Env``: taken from the env where it declares
it, else from the config, and checked before anything compiles.

* episode length: ``env.default_episode_length``, else the config's ``env.episode_length``, else,
  for an env of brax's own registry, brax's training default of 1000 steps
  (``envs.brax_episode_length``, the default ``smm-jax train --env brax:NAME`` runs with), logged
  once per env class;
* goals: ``env.num_goals`` (absent: 0, and no ``goal_hits``); an env with goals reports the goal
  region it is in as ``state.metrics["goal"]`` (-1 in none);
* density axes (what q(s|z) and, by default, d(z|s) look at): ``density.axes``, else
  ``env.density_axes``, else every observation axis;
* density bounds: ``density.bounds``, else the env's for those axes (``env.density_bounds``, one
  (lo, hi) per ``env.density_axes``). With ``density.bin_width`` they make the grid of the histogram
  q(s|z) and of the visit counts behind the heatmaps and the count bonus. A VAE q on axes without
  bounds (e.g. the whole observation) keeps the env's own grid on ``env.density_axes`` for the visit
  counts, heatmaps and count bonus. Without any bounds there is no grid: the histogram density and
  the count bonuses need one, and its absence is an error naming the keys to set; the VAE density
  and SAC run without one (no visit counts, no heatmap);
* XLA compiler options: ``env.compiler_options`` (absent: none), a dict that every program holding
  the env is compiled with (``jax.jit(..., compiler_options=train.compiler_options)``), for an env
  whose physics one of XLA's defaults compiles badly.

Every env of ``envs`` declares all of them; a stock brax env declares none.
"""
from __future__ import annotations

import dataclasses
import logging

import envs
from smm_jax import config as config_lib
from smm_jax.density import histogram


_log = logging.getLogger(__name__)
_told_default_length: set[str] = set()   # env classes whose guessed episode length was logged


@dataclasses.dataclass(frozen=True)
class EnvSpec:
    observation_size: int            # read once: a brax PipelineEnv runs a reset to answer it
    episode_length: int
    num_goals: int
    axes: tuple                      # observation axes of q(s|z) and (by default) d(z|s)
    # visit counts (and the histogram q); None: no bounds, and nothing needs them
    grid: histogram.Grid | None
    compiler_options: dict | None = None   # XLA options for the programs that hold the env


def _label(env) -> str:
    return type(getattr(env, "unwrapped", env)).__name__


def needs_grid(cfg: config_lib.Config) -> bool:
    """Whether the run's reward reads the histogram: q is the histogram and its coefficient may be
    nonzero (a swept, traced coefficient counts as nonzero), or a count bonus is on."""
    q, bc, c_state = cfg.density, cfg.bonus, cfg.smm.state_entropy_coeff
    uses_q = not (isinstance(c_state, (int, float)) and c_state == 0.0)   # an array may be swept
    return (q.kind == "histogram" and uses_q) or bc.kind == "count" or (bc.kind == "pseudocount"
                                                                         and q.kind == "histogram")


def _brax_default_length(env, name: str) -> int:
    """brax's training default for a stock brax env (said once per env class); a ConfigError for
    any other env that declares no episode length."""
    length = envs.brax_episode_length(env)
    if length is None:
        raise config_lib.ConfigError(
            f"{name} declares no episode length and is not one of brax's registered envs (those default to "
            f"{envs.BRAX_EPISODE_LENGTH}); set env.episode_length to an integer >= 1, e.g. "
            f"--set env.episode_length={envs.BRAX_EPISODE_LENGTH}")
    if name not in _told_default_length:
        _told_default_length.add(name)
        _log.warning("%s declares no episode length: using brax's training default, %d steps "
                     "(set env.episode_length to change it)", name, length)
    return length


def spec_of(cfg: config_lib.Config, env) -> EnvSpec:
    """The env's :class:`EnvSpec` under ``cfg``; a ConfigError names the keys to set if one is missing."""
    need = config_lib.ConfigError
    name = _label(env)
    length = getattr(env, "default_episode_length", None) or cfg.env.kwargs().get("episode_length")
    if length is None:
        length = _brax_default_length(env, name)
    obs_size = int(env.observation_size)
    env_axes = tuple(getattr(env, "density_axes", ()) or ())
    axes = tuple(cfg.density.axes or env_axes or range(obs_size))
    if max(axes) >= obs_size:
        raise need(f"density.axes must be indices < {name}'s observation size {obs_size}; got {list(axes)}")
    if cfg.smm.disc_axes is not None and max(cfg.smm.disc_axes, default=0) >= obs_size:
        raise need(f"smm.disc_axes must be indices < {name}'s observation size {obs_size}; "
                   f"got {list(cfg.smm.disc_axes)}")
    if cfg.density.bounds is not None:
        bounds = cfg.density.bounds
        if len(bounds) != len(axes):
            raise need(f"density.bounds must give one [lo, hi] per density axis {list(axes)}; got "
                       f"{len(bounds)}")
    elif set(axes) <= set(env_axes):
        bounds = [env.density_bounds[env_axes.index(a)] for a in axes]
    else:
        bounds = None
    grid = None if bounds is None else histogram.make_grid(axes, bounds, cfg.density.bin_width)
    if grid is None and cfg.density.kind != "histogram" and env_axes and hasattr(env, "density_bounds"):
        grid = histogram.make_grid(env_axes, env.density_bounds, cfg.density.bin_width)   # visits only
    if grid is None and needs_grid(cfg):
        bonus = cfg.bonus.kind in ("count", "pseudocount")
        what = f"bonus.kind={cfg.bonus.kind}" if bonus else "density.kind=histogram"
        raise need(f"{what} needs density.bounds: {name} declares no bounds for density axes {list(axes)}; "
                   "set "
                   "density.axes (observation indices) and density.bounds (one [lo, hi] per axis), e.g. "
                   "--set 'density.axes=[0]' --set 'density.bounds=[[-1,1]]'")
    options = getattr(env, "compiler_options", None)
    return EnvSpec(obs_size, int(length), int(getattr(env, "num_goals", 0)), axes, grid,
                   dict(options) if options else None)
