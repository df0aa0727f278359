"""Environments for smm-jax, as real brax envs (``brax.envs.Env``).

``envs.make(name, **kwargs)`` builds one and checks its options; ``envs.names()`` lists them.
Every name is also registered with brax, so ``brax.envs.get_environment(name)`` works. The envs of
brax's own registry are here too, as ``brax:NAME`` (``envs.brax_names()``), built on brax's MJX
backend with one more option, ``episode_length`` (brax's training default, 1000; a stock brax env
built by brax itself gets the same default from the trainer, ``brax_episode_length``): they declare
none of the other attributes below, so the trainer takes them from the config (``smm_jax.env_spec``).

Contract every env here keeps (the trainer relies on nothing else):
  * ``reset(key) -> State`` / ``step(state, action) -> State``, jit- and vmap-able, actions in [-1, 1];
  * ``state.metrics`` holds per-env scalar floats, kept through ``step``: at least ``goal`` (index of
    the goal region the agent is in, -1 if none); star envs add ``x``, ``y`` and ``hall``;
  * attributes ``num_goals`` (int), ``default_episode_length`` (int), ``density_axes`` (indices of the
    observation that q(s|z) and d(z|s) look at) and ``density_bounds`` ((low, high), one pair per axis).
    An env from elsewhere may leave any of them out (see ``smm_jax.env_spec``);
  * optionally a class attribute ``DEFAULTS``: the trainer's config defaults on this env, as dotted
    keys (``smm_jax.configure`` applies them before the method's);
  * optionally ``VIDEO_CAMERA``, for an env whose physics is a MuJoCo model: the ``mujoco.MjvCamera``
    fields its videos are drawn from (``trackbodyid`` makes it a tracking camera; ``smm_jax.video``).
This package imports nothing from ``smm_jax``.
"""
from __future__ import annotations

import contextlib
import difflib
import importlib
import inspect
import io
import os
import sys
import warnings

# MuJoCo picks its OpenGL backend when it is first imported (here): headless EGL for the videos'
# offscreen renderer, unless the user chose one. mujoco catches a backend that fails to load, so a
# machine without EGL still imports and trains; only rendering fails (smm_jax.video says why). EGL is
# Linux's: mujoco rejects the name elsewhere (macOS has cgl, Windows wgl), so there it stays unset.
if sys.platform.startswith("linux"):
    os.environ.setdefault("MUJOCO_GL", "egl")
# mujoco.mjx prints "Failed to import warp" to stdout when the optional warp backend is absent;
# MJX's JAX backend, which we use, does not need it, so keep it out of the CLI's output.
with contextlib.redirect_stdout(io.StringIO()):
    import mujoco.mjx  # noqa: F401
from envs import lapack_cpu
from brax import envs as _brax_envs
from brax.envs.base import Wrapper

lapack_cpu.install()   # MJX's batched Cholesky and triangular solves cannot hang an old jaxlib's CPU pool

# name -> (module, class). Modules are imported when the env is first built.
_REGISTRY: dict[str, tuple[str, str]] = {
    "point_star": ("envs.point_star", "PointStar"),
    "ant_star": ("envs.ant_star", "AntStar"),
    "two_state": ("envs.two_state", "TwoState"),
    "bandit": ("envs.bandit", "Bandit"),
    "fetch_table": ("envs.fetch_table", "FetchTable"),
    "fetch": ("envs.fetch", "Fetch"),
}


class EnvError(ValueError):
    """A bad env name or option; the message names the field and what is allowed."""


BRAX = "brax:"
BRAX_EPISODE_LENGTH = 1000   # brax.envs.create's default, which brax's own trainers use
BRAX_NOTES = {"episode_length": "steps per episode (the env has no time limit of its own)",
              "backend": "brax's physics pipeline: mjx | generalized | positional | spring"}


def names() -> list[str]:
    """The names of this package's envs, sorted."""
    return sorted(_REGISTRY)


def brax_names() -> list[str]:
    """brax's own registered envs, as ``brax:NAME``."""
    return [BRAX + n for n in sorted(set(_brax_envs._envs) - set(_REGISTRY))]


def _unknown(name: str) -> EnvError:
    near = (difflib.get_close_matches(name, names() + brax_names(), n=2)
            or difflib.get_close_matches(BRAX + name.removeprefix(BRAX), brax_names(), n=1))
    hint = f" (did you mean {' or '.join(map(repr, near))}?)" if near else ""
    brax = ", ".join(n.removeprefix(BRAX) for n in brax_names())
    return EnvError(f"unknown env {name!r}{hint}; known envs: {', '.join(names())}; brax's as brax:NAME: "
                    f"{brax}")


def env_class(name: str) -> type:
    if name.startswith(BRAX) and name in brax_names():
        return _brax_envs._envs[name.removeprefix(BRAX)]
    if name not in _REGISTRY:
        raise _unknown(name)
    module, cls = _REGISTRY[name]
    return getattr(importlib.import_module(module), cls)


def options(name: str) -> dict[str, object]:
    """The keyword options of env ``name`` with their defaults."""
    sig = inspect.signature(env_class(name).__init__)
    opts = {k: p.default for k, p in sig.parameters.items()
            if k != "self" and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)}
    if name.startswith(BRAX):
        opts.update(backend="mjx", episode_length=BRAX_EPISODE_LENGTH)
    return opts


def option_notes(name: str) -> dict[str, str]:
    """One line per option that needs explaining (shown by ``smm-jax envs``)."""
    return dict(BRAX_NOTES) if name.startswith(BRAX) else dict(getattr(env_class(name), "OPTION_NOTES", {}))


class BraxEnv(Wrapper):
    """A brax registry env with the one attribute every brax trainer gives it from outside: its
    episode length. Everything else passes through to the env."""

    def __init__(self, env, episode_length: int):
        super().__init__(env)
        self.default_episode_length = episode_length


def brax_episode_length(env) -> int | None:
    """The episode length of an env of brax's own registry that declares none: brax's training
    default (``BRAX_EPISODE_LENGTH``), as ``make("brax:NAME")`` gives it. None for any other env,
    whose length cannot be guessed."""
    cls = type(getattr(env, "unwrapped", env))
    stock = any(cls is c for n, c in _brax_envs._envs.items() if n not in _REGISTRY)
    return BRAX_EPISODE_LENGTH if stock else None


def make(name: str, **kwargs):
    """Builds env ``name``; an unknown option raises EnvError naming it and the allowed ones."""
    cls = env_class(name)
    allowed = options(name)
    for key in kwargs:
        if key not in allowed:
            near = difflib.get_close_matches(key, list(allowed), n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise EnvError(f"{name}: unknown option {key!r}{hint}; allowed: {', '.join(allowed)}")
    if not name.startswith(BRAX):
        return cls(**kwargs)
    kwargs = {**{k: allowed[k] for k in ("backend", "episode_length")}, **kwargs}
    length = kwargs.pop("episode_length")
    check(name, "episode_length", isinstance(length, int) and not isinstance(length, bool) and length >= 1,
          "an integer >= 1")
    with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
        # brax's model loader warns on every build that brax's own pipelines are unmaintained; we use MJX's
        warnings.filterwarnings("ignore", message="Brax System, piplines")
        env = _brax_envs.get_environment(name.removeprefix(BRAX), **kwargs)
    return BraxEnv(env, length)


def check(name: str, field: str, ok: bool, allowed: str) -> None:
    """Raises EnvError ``{name}.{field} ...`` unless ``ok``; used by the env constructors."""
    if not ok:
        raise EnvError(f"{name}: option {field!r} must be {allowed}")


class _Lazy:
    """A brax-registry entry that imports the env module on first use."""

    def __init__(self, name: str):
        self.name = name

    def __call__(self, **kwargs):
        return make(self.name, **kwargs)


for _name in _REGISTRY:
    _brax_envs.register_environment(_name, _Lazy(_name))
