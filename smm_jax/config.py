"""Configuration: frozen dataclasses (declared in ``smm_jax.schema``, one declaration per field),
dotted overrides, flat dicts and stacked sweeps; the checks are ``smm_jax.validate``. Plain data:
nothing here knows an env. An env's defaults and options meet the config in ``smm_jax.configure``
(``smm_jax.default_config`` and ``smm_jax.override``), which hands this module the env's options.

Numbers a sweep may vary (learning rates, coefficients, reward scale) are pytree leaves, so
``jax.vmap`` can sweep them like seeds (see ``stack``); sizes and switches are static fields.
Every field is reachable by a dotted key, e.g. ``override(cfg, {"smm.num_skills": 8})``, which is
also what the CLI's ``--set smm.num_skills=8`` does; ``smm-jax keys`` and docs/config.md list them.
"""
from __future__ import annotations

import dataclasses
import difflib
import json
from typing import Any, Mapping

import jax
import jax.numpy as jnp
import numpy as np
import yaml

from smm_jax.schema import (SECTIONS, BonusConfig, Config, DensityConfig, EnvConfig, SACConfig,  # noqa: F401
                            SMMConfig, TrainConfig, allowed)
from smm_jax.validate import ConfigError, _concrete, check, validate  # noqa: F401 (config.validate: the API)

_METHOD = next(f for f in dataclasses.fields(Config) if f.name == "method")


def keys(cfg: Config, env_options: Mapping | None = None) -> list[str]:
    """All dotted keys of ``cfg``: its fields, ``env.name`` and ``env.OPTION`` for each of
    ``env_options`` (the env's options; None: the options ``cfg`` sets)."""
    out = ["method"]
    for section in SECTIONS:
        out += [f"{section}.{f.name}" for f in dataclasses.fields(getattr(cfg, section))]
    opts = cfg.env.kwargs() if env_options is None else env_options
    return out + ["env.name"] + [f"env.{k}" for k in opts]


def _coerce(key: str, value, current):
    """Turns a CLI string or a loaded value into the type the field holds, or raises ConfigError."""
    if isinstance(value, str) and isinstance(current, float) and not isinstance(current, bool):
        try:
            value = float(value)
        except ValueError:
            raise ConfigError(f"{key} must be a number; got {value!r}") from None
    if isinstance(value, str) and not isinstance(current, str):
        try:
            value = yaml.safe_load(value)
        except yaml.YAMLError as e:
            raise ConfigError(f"{key}: cannot parse {value!r}: {e.problem}") from None
    if isinstance(current, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{key} must be true or false; got {value!r}")
        return value
    if isinstance(current, int) and not isinstance(current, bool):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if not isinstance(value, int) or isinstance(value, bool):
            raise ConfigError(f"{key} must be an integer; got {value!r}")
        return value
    if isinstance(current, float):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.ndarray, jax.Array)):
            raise ConfigError(f"{key} must be a number; got {value!r}")
        return float(value) if isinstance(value, (int, float)) else value
    if isinstance(current, tuple) or (current is None and isinstance(value, (list, tuple))):
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = [value]
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key} must be a list; got {value!r}")
        return tuple(tuple(v) if isinstance(v, (list, tuple)) else v for v in value)   # hashable: static
    if isinstance(current, str) and not isinstance(value, str):
        raise ConfigError(f"{key} must be a string; got {value!r}")
    return value


def override(cfg: Config, updates: Mapping[str, Any], validate_now: bool = True,
             env_options: Mapping | None = None) -> Config:
    """Returns ``cfg`` with dotted-key ``updates`` applied; unknown keys name the nearest match.

    ``env_options``: the options of ``cfg``'s env with their defaults; an ``env.OPTION`` key must be
    one of them and takes its default's type. None (plain data, no env at hand): any ``env.OPTION``
    is taken, typed like the value it replaces. ``smm_jax.override`` passes the env's.
    """
    for key, value in updates.items():
        if key == "method":
            check(key, _METHOD, value)   # at once: the name picks the method's presets
            cfg = cfg.replace(method=value)
            continue
        if key == "env.name":
            cfg = cfg.replace(env=EnvConfig(name=_coerce(key, value, cfg.env.name)))
            continue
        known = keys(cfg, env_options)
        if key not in known and not (env_options is None and key.startswith("env.") and len(key) > 4):
            near = difflib.get_close_matches(key, known, n=1, cutoff=0.5)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            if key.startswith("env.") and env_options is not None:
                hint += f" {cfg.env.name}'s options: {', '.join(env_options) or '(none)'}"
            raise ConfigError(f"unknown config key {key!r}{hint}")
        section, field = key.split(".", 1)
        if section == "env":
            opts = cfg.env.kwargs()
            opts[field] = _coerce(key, value, opts.get(field, (env_options or {}).get(field)))
            cfg = cfg.replace(env=cfg.env.replace(options=tuple(sorted(opts.items()))))
            continue
        sub = getattr(cfg, section)
        current = getattr(sub, field)
        cfg = cfg.replace(**{section: sub.replace(**{field: _coerce(key, value, current)})})
    if validate_now:
        validate(cfg)
    return cfg


def to_dict(cfg: Config) -> dict[str, Any]:
    """A flat {dotted key: plain value} view, for saving and for ``from_dict``."""
    out: dict[str, Any] = {"method": cfg.method, "env.name": cfg.env.name}
    out.update({f"env.{k}": v for k, v in cfg.env.options})
    for section in SECTIONS:
        sub = getattr(cfg, section)
        for f in dataclasses.fields(sub):
            v = getattr(sub, f.name)
            out[f"{section}.{f.name}"] = list(v) if isinstance(v, tuple) else _plain(v)
    return out


def _plain(v):
    if isinstance(v, (jax.Array, np.ndarray)):
        return np.asarray(v).tolist()
    return v


def stack(cfg: Config, sweep: Mapping[str, Any]) -> Config:
    """A config whose swept leaves carry a leading axis, for ``jax.vmap(lambda c, k: ...)``.

    ``stack(cfg, {"sac.learning_rate": [1e-3, 3e-4]})``; every swept key must be a pytree leaf.
    """
    lengths = {len(v) for v in sweep.values()}
    if len(lengths) != 1:
        raise ConfigError(f"swept values must all have the same length; got {sorted(lengths)}")
    n = lengths.pop()
    static_keys = [k for k in sweep if not _is_leaf(cfg, k)]
    if static_keys:
        raise ConfigError(f"cannot sweep static field(s) {', '.join(static_keys)} with vmap; "
                          "run one program per value instead")
    out = jax.tree.map(lambda x: jnp.broadcast_to(jnp.asarray(x, jnp.float32), (n,)), cfg)
    for key, values in sweep.items():
        section, field = key.split(".", 1)
        sub = getattr(out, section)
        out = out.replace(**{section: sub.replace(**{field: jnp.asarray(values, jnp.float32)})})
    return out


def _is_leaf(cfg: Config, key: str) -> bool:
    if "." not in key:
        return False
    section, field = key.split(".", 1)
    sub = getattr(cfg, section, None)
    if sub is None or section == "env":
        return False
    for f in dataclasses.fields(sub):
        if f.name == field:
            return f.metadata.get("pytree_node", True)
    return False


def rows(cfg: Config | None = None,
         env_options: Mapping | None = None) -> list[tuple[str, str, str, bool, str]]:
    """(key, default, allowed, leaf, help) per key, from the fields' declarations; defaults from
    ``cfg`` when given (default: the declarations'), one ``env.OPTION`` row per ``env_options``
    (default: one row that stands for them all)."""
    cfg = Config() if cfg is None else cfg
    top = {f.name: f for f in dataclasses.fields(cfg)}
    env_f = {f.name: f for f in dataclasses.fields(cfg.env)}
    out = [("method", cfg.method, allowed(top["method"]), False, top["method"].metadata["help"]),
           ("env.name", cfg.env.name, "", False, env_f["name"].metadata["help"])]
    if env_options is None:
        out.append(("env.OPTION", "", "", False, env_f["options"].metadata["help"]))
    else:
        set_ = cfg.env.kwargs()
        out += [(f"env.{k}", _shown(set_.get(k, v)), "", False, f"an option of {cfg.env.name}")
                for k, v in env_options.items()]
    for section in SECTIONS:
        sub = getattr(cfg, section)
        out += [(f"{section}.{f.name}", _shown(getattr(sub, f.name)), allowed(f), f.metadata["pytree_node"],
                 f.metadata["help"]) for f in dataclasses.fields(sub)]
    return out


def _shown(v) -> str:
    """A value as ``--set`` takes it: lists for tuples, true / false / null."""
    if isinstance(v, str):
        return v
    return json.dumps(list(v) if isinstance(v, tuple) else _plain(v)).replace('"', "")


def markdown() -> str:
    """docs/config.md: every key with its default, what it allows and its help
    (``smm-jax keys --markdown``)."""
    lines = ["# Config keys", "",
             "Every key of the config, as `--set KEY=VALUE` and config files take it. Generated from the",
             "fields' declarations (`smm_jax/schema.py`) by `smm-jax keys --markdown > docs/config.md`;",
             "`tests/test_config.py` checks it is up to date. The defaults are the declarations'; each env's",
             "`DEFAULTS` and each method's presets (`smm_jax/methods.py`) change some of them",
             "(`smm-jax keys --env NAME --method M` shows the result, with the env's options). *sweep*:",
             "a pytree leaf, which `config.stack` can vary across one vmapped program.", "",
             "| key | default | allowed | sweep | help |", "|---|---|---|---|---|"]
    for key, default, allow, leaf, help_ in rows():
        cell = f"`{default}`" if default != "" else ""
        lines.append(f"| `{key}` | {cell} | {allow} | {'yes' if leaf else ''} | "
                     f"{help_.replace('|', chr(92) + '|')} |")
    return "\n".join(lines) + "\n"
