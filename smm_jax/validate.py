"""The checks of a config: every field against its declaration (``smm_jax.schema``: its choices or
range), then the checks that tie fields together, each failure a ConfigError that names the field
and the values allowed. ``config.override`` runs them after every change. Plain data: nothing here
knows an env (its options are checked where a config meets it, ``smm_jax.configure``)."""
from __future__ import annotations

import dataclasses

import jax
import numpy as np

from smm_jax.schema import SECTIONS, allowed


class ConfigError(ValueError):
    """A bad config value; the message names the field and the allowed values."""


def _concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def _int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _in_range(x, m) -> bool:
    """All of ``x`` (a number or an array of them) within the declared ge / gt / le."""
    a = np.asarray(x)
    ok = np.ones(a.shape, bool)
    if m["ge"] is not None:
        ok &= a >= m["ge"]
    if m["gt"] is not None:
        ok &= a > m["gt"]
    if m["le"] is not None:
        ok &= a <= m["le"]
    return bool(np.all(ok))


def _field_ok(f, v) -> tuple[bool, str]:
    """Whether value ``v`` keeps field ``f``'s declaration, and what to say when it does not."""
    m = f.metadata
    if m.get("choices") is not None:
        return v in m["choices"], allowed(f)
    if isinstance(f.default, bool):
        return isinstance(v, bool), f"true or false (got {v!r})"
    if all(m.get(k) is None for k in ("ge", "gt", "le")):
        return True, ""
    if f.type.startswith("tuple"):
        if v is None and f.default is None:
            return True, ""
        ok = isinstance(v, tuple) and len(v) >= 1 and all(_int(x) and _in_range(x, m) for x in v)
        return ok, f"{allowed(f)} (got {list(v) if isinstance(v, tuple) else v!r})"
    if _int(f.default):
        return _int(v) and _in_range(v, m), f"{allowed(f)} (got {v!r})"
    return (not _concrete(v)) or _in_range(v, m), f"{allowed(f)} (got {v})"   # a traced leaf: swept


def check(key: str, f, v) -> None:
    """Raises ConfigError ``{key} must be ...`` unless value ``v`` keeps field ``f``'s declaration."""
    ok, what = _field_ok(f, v)
    if not ok:
        raise ConfigError(f"{key} must be {what}")


def validate(cfg):
    """Checks a ``config.Config``'s fields and their consistency and returns it; raises ConfigError
    naming the field and what is allowed."""
    t, d, q = cfg.train, cfg.smm, cfg.density

    def need(ok, field, allowed):
        if not ok:
            raise ConfigError(f"{field} must be {allowed}")

    fields = [("", f, cfg) for f in dataclasses.fields(cfg) if f.name == "method"]
    fields += [(f"{s}.", f, getattr(cfg, s)) for s in SECTIONS for f in dataclasses.fields(getattr(cfg, s))]
    for prefix, f, sub in fields:
        check(prefix + f.name, f, getattr(sub, f.name))
    u = t.updates_per_env_step
    need(abs(u * t.num_envs - round(u * t.num_envs)) < 1e-9, "train.updates_per_env_step",
         f">= 0 and a multiple of 1/train.num_envs = 1/{t.num_envs} (updates come in whole numbers per step "
         f"of all envs; 0 switches learning off; got {u:g})")
    need(t.steps_per_epoch % t.num_envs == 0, "train.steps_per_epoch",
         f"a multiple of train.num_envs={t.num_envs} (got {t.steps_per_epoch})")
    need(t.total_env_steps >= t.steps_per_epoch, "train.total_env_steps",
         f">= train.steps_per_epoch={t.steps_per_epoch} (got {t.total_env_steps})")
    need(t.batch_size <= t.buffer_capacity, "train.batch_size",
         f"<= train.buffer_capacity={t.buffer_capacity} (got {t.batch_size})")
    if q.bounds is not None:
        need(all(isinstance(b, tuple) and len(b) == 2 and all(isinstance(x, (int, float)) for x in b)
                 and b[0] < b[1] for b in q.bounds),
             "density.bounds", f"a list of [lo, hi] pairs with lo < hi (got {list(q.bounds)})")
        need(q.axes is None or len(q.axes) == len(q.bounds), "density.bounds",
             f"one [lo, hi] per axis of density.axes={list(q.axes or ())} (got {len(q.bounds)})")
    need(d.history_prob == 0.0 or d.history_size > 0, "smm.history_prob",
         "0 when smm.history_size is 0")
    return cfg
