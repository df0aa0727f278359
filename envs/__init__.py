"""Environments for smm-jax, as real brax envs (``brax.envs.Env``).

``envs.make(name, **kwargs)`` builds one and checks its options; ``envs.names()`` lists them.
Every name is also registered with brax, so ``brax.envs.get_environment(name)`` works.

Contract every env here keeps (the trainer relies on nothing else):
  * ``reset(key) -> State`` / ``step(state, action) -> State``, jit- and vmap-able, actions in [-1, 1];
  * ``state.metrics`` holds per-env scalar floats, kept through ``step``: at least ``goal`` (index of
    the goal region the agent is in, -1 if none); star envs add ``x``, ``y`` and ``hall``;
  * attributes ``num_goals`` (int), ``default_episode_length`` (int), ``density_axes`` (indices of the
    observation that q(s|z) and d(z|s) look at) and ``density_bounds`` ((low, high), one pair per axis).
This package imports nothing from ``smm_jax``.
"""
from __future__ import annotations

import contextlib
import difflib
import importlib
import inspect
import io

# mujoco.mjx prints "Failed to import warp" to stdout when the optional warp backend is absent;
# MJX's JAX backend, which we use, does not need it, so keep it out of the CLI's output.
with contextlib.redirect_stdout(io.StringIO()):
    import mujoco.mjx  # noqa: F401
from brax import envs as _brax_envs  # noqa: E402

# name -> (module, class). Modules are imported when the env is first built.
_REGISTRY: dict[str, tuple[str, str]] = {
    "point_star": ("envs.point_star", "PointStar"),
    "ant_star": ("envs.ant_star", "AntStar"),
    "two_state": ("envs.two_state", "TwoState"),
    "bandit": ("envs.bandit", "Bandit"),
    "fetch_table": ("envs.fetch_table", "FetchTable"),
}


class EnvError(ValueError):
    """A bad env name or option; the message names the field and what is allowed."""


def names() -> list[str]:
    """The registered env names, sorted."""
    return sorted(_REGISTRY)


def env_class(name: str) -> type:
    if name not in _REGISTRY:
        near = difflib.get_close_matches(name, names(), n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise EnvError(f"unknown env {name!r}{hint}; known envs: {', '.join(names())}")
    module, cls = _REGISTRY[name]
    return getattr(importlib.import_module(module), cls)


def options(name: str) -> dict[str, object]:
    """The keyword options of env ``name`` with their defaults."""
    sig = inspect.signature(env_class(name).__init__)
    return {k: p.default for k, p in sig.parameters.items()
            if k != "self" and p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)}


def make(name: str, **kwargs):
    """Builds env ``name``; an unknown option raises EnvError naming it and the allowed ones."""
    cls = env_class(name)
    allowed = options(name)
    for key in kwargs:
        if key not in allowed:
            near = difflib.get_close_matches(key, list(allowed), n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise EnvError(f"{name}: unknown option {key!r}{hint}; allowed: {', '.join(allowed)}")
    return cls(**kwargs)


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
