"""Where a config meets an env: the env's defaults resolved and its options checked, once.

``configure(env, method, overrides)`` is the one way from an env's name to a complete, validated
config: the env's own defaults (its class's ``DEFAULTS``: the paper's App. D where it gives them,
else the released code's, docs/protocol.md), then the method's (``smm_jax.methods``), then
``overrides``. ``override`` is ``config.override`` with the env's options at hand, so an
``env.OPTION`` key is checked against the env and typed like its default. The layers below
(``config``, ``validate``) are plain data and import no env; ``smm_jax.default_config``,
``smm_jax.override`` and ``smm_jax.from_dict`` are this module's.
"""
from __future__ import annotations

from typing import Any, Mapping

import envs
from smm_jax import config as config_lib
from smm_jax.config import Config, EnvConfig
from smm_jax.methods import METHOD_DEFAULTS


def configure(env: str = "point_star", method: str = "smm", overrides: Mapping[str, Any] | None = None,
              validate_now: bool = True) -> Config:
    """The config of ``method`` on env ``env``: the env's defaults, the method's, then ``overrides``.
    An unknown env raises EnvError listing the known ones; a bad key or value, ConfigError."""
    cls = envs.env_class(env)
    cfg = config_lib.override(Config(env=EnvConfig(name=env)), {"method": method}, validate_now=False)
    cfg = override(cfg, getattr(cls, "DEFAULTS", {}), validate_now=False)
    cfg = override(cfg, METHOD_DEFAULTS[method], validate_now=False)
    return override(cfg, overrides or {}, validate_now)


def default_config(env: str = "point_star", method: str = "smm") -> Config:
    """The default config for ``env`` trained with ``method`` (``configure`` without overrides)."""
    return configure(env, method)


def override(cfg: Config, updates: Mapping[str, Any], validate_now: bool = True) -> Config:
    """Returns ``cfg`` with dotted-key ``updates`` applied (``config.override``); ``env.name`` must
    be a known env, and each ``env.OPTION`` one of that env's options, typed like its default."""
    for key, value in updates.items():
        if key == "env.name":
            envs.env_class(value)   # unknown env -> EnvError listing the known ones
        cfg = config_lib.override(cfg, {key: value}, validate_now=False,
                                  env_options=envs.options(cfg.env.name))
    return config_lib.validate(cfg) if validate_now else cfg


def from_dict(d: Mapping[str, Any]) -> Config:
    """Inverse of ``config.to_dict``: defaults for d's env and method, then d's values."""
    d = dict(d)
    return configure(d.pop("env.name", "point_star"), d.pop("method", "smm"), d)
