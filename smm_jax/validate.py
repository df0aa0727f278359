"""The checks of a config: ranges and consistency of every field, each failure a ConfigError that
names the field and the values allowed. ``config.override`` runs them after every change."""
from __future__ import annotations

import jax
import numpy as np

from smm_jax.methods import METHODS
from smm_jax.icm import VARIANTS as ICM_VARIANTS
from smm_jax.networks import INITS

BONUSES = ("none", "count", "pseudocount", "icm")
DENSITIES = ("histogram", "vae")
VAE_Z_MODES = ("reconstruct", "condition")

HISTORY_SAMPLING = ("uniform", "exponential", "last")
WARMUP_ACTIONS = ("policy", "uniform")
REWARD_STATES = ("s", "s2")
SAC_VARIANTS = ("v1", "twin_q")
EVAL_ACTIONS = ("sample", "mean")
RESETS = ("fresh", "first")


class ConfigError(ValueError):
    """A bad config value; the message names the field and the allowed values."""


def _concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def validate(cfg):
    """Checks a ``config.Config``'s ranges and consistency and returns it; raises ConfigError naming the field and what is allowed."""
    t, s, d, q = cfg.train, cfg.sac, cfg.smm, cfg.density

    def need(ok, field, allowed):
        if not ok:
            raise ConfigError(f"{field} must be {allowed}")

    need(cfg.method in METHODS, "method", "one of " + ", ".join(METHODS))
    need(d.num_skills >= 1, "smm.num_skills", f"an integer >= 1 (got {d.num_skills})")
    for name in ("total_env_steps", "num_envs", "steps_per_epoch", "batch_size", "buffer_capacity"):
        v = getattr(t, name)
        need(v >= 1, f"train.{name}", f"an integer >= 1 (got {v})")
    u = t.updates_per_env_step
    need(u >= 0 and abs(u * t.num_envs - round(u * t.num_envs)) < 1e-9, "train.updates_per_env_step",
         f">= 0 and a multiple of 1/train.num_envs = 1/{t.num_envs} (updates come in whole numbers per step "
         f"of all envs; 0 switches learning off; got {u:g})")
    need(t.learning_starts >= 0, "train.learning_starts", f"an integer >= 0 (got {t.learning_starts})")
    need(t.steps_per_epoch % t.num_envs == 0, "train.steps_per_epoch",
         f"a multiple of train.num_envs={t.num_envs} (got {t.steps_per_epoch})")
    need(t.total_env_steps >= t.steps_per_epoch, "train.total_env_steps",
         f">= train.steps_per_epoch={t.steps_per_epoch} (got {t.total_env_steps})")
    need(t.batch_size <= t.buffer_capacity, "train.batch_size",
         f"<= train.buffer_capacity={t.buffer_capacity} (got {t.batch_size})")
    need(q.kind in DENSITIES, "density.kind", "one of " + ", ".join(DENSITIES))
    need(s.variant in SAC_VARIANTS, "sac.variant", "one of " + ", ".join(SAC_VARIANTS))
    need(s.net_init in INITS, "sac.net_init", "one of " + ", ".join(INITS))
    need(t.eval_episodes >= 0, "train.eval_episodes", f"an integer >= 0 (got {t.eval_episodes})")
    need(t.eval_actions in EVAL_ACTIONS, "train.eval_actions", "one of " + ", ".join(EVAL_ACTIONS))
    need(t.reset in RESETS, "train.reset", "one of " + ", ".join(RESETS))
    need(t.warmup_actions in WARMUP_ACTIONS, "train.warmup_actions", "one of " + ", ".join(WARMUP_ACTIONS))
    need(d.reward_state in REWARD_STATES, "smm.reward_state", "one of " + ", ".join(REWARD_STATES))
    need(cfg.bonus.kind in BONUSES, "bonus.kind", "one of " + ", ".join(BONUSES))
    need(cfg.bonus.icm_variant in ICM_VARIANTS, "bonus.icm_variant", "one of " + ", ".join(ICM_VARIANTS))
    need(q.bin_width > 0, "density.bin_width", f"> 0 (got {q.bin_width})")
    need(q.vae_z in VAE_Z_MODES, "density.vae_z", "one of " + ", ".join(VAE_Z_MODES))
    need(isinstance(q.vae_sample, bool), "density.vae_sample", f"true or false (got {q.vae_sample!r})")
    for name in ("vae_layers", "vae_hidden", "vae_code"):
        v = getattr(q, name)
        need(isinstance(v, int) and not isinstance(v, bool) and v >= 1, f"density.{name}",
             f"an integer >= 1 (got {v!r})")
    if q.axes is not None:
        need(len(q.axes) >= 1 and all(isinstance(a, int) and not isinstance(a, bool) and a >= 0 for a in q.axes),
             "density.axes", f"a list of observation indices >= 0 (got {list(q.axes)})")
    if q.bounds is not None:
        need(all(isinstance(b, tuple) and len(b) == 2 and all(isinstance(x, (int, float)) for x in b) and b[0] < b[1]
                 for b in q.bounds), "density.bounds", f"a list of [lo, hi] pairs with lo < hi (got {list(q.bounds)})")
        need(q.axes is None or len(q.axes) == len(q.bounds), "density.bounds",
             f"one [lo, hi] per axis of density.axes={list(q.axes or ())} (got {len(q.bounds)})")
    need(d.history_size >= 0, "smm.history_size", f"an integer >= 0 (got {d.history_size})")
    need(d.history_every_epochs >= 1, "smm.history_every_epochs", "an integer >= 1")
    need(0.0 <= d.history_prob <= 1.0, "smm.history_prob", "in [0, 1]")
    need(d.history_prob == 0.0 or d.history_size > 0, "smm.history_prob",
         "0 when smm.history_size is 0")
    need(d.history_sampling in HISTORY_SAMPLING, "smm.history_sampling",
         "one of " + ", ".join(HISTORY_SAMPLING))
    for name in ("hidden",):
        need(len(s.hidden) >= 1 and all(int(h) >= 1 for h in s.hidden), f"sac.{name}", "a list of positive sizes")
    need(len(d.disc_hidden) >= 1 and all(int(h) >= 1 for h in d.disc_hidden), "smm.disc_hidden",
         "a list of positive sizes")
    for section, names in (("sac", ("learning_rate", "alpha_learning_rate", "init_alpha")),
                           ("smm", ("disc_learning_rate",)), ("density", ("vae_learning_rate",)),
                           ("bonus", ("icm_learning_rate",))):
        for name in names:
            v = getattr(getattr(cfg, section), name)
            if _concrete(v):
                need(bool(np.all(np.asarray(v) > 0)), f"{section}.{name}", f"> 0 (got {v})")
    for name in ("discount", "tau"):
        v = getattr(s, name)
        if _concrete(v):
            need(bool(np.all((np.asarray(v) >= 0) & (np.asarray(v) <= 1))), f"sac.{name}", f"in [0, 1] (got {v})")
    import envs  # noqa: PLC0415

    opts = envs.options(cfg.env.name)
    for k, _ in cfg.env.options:
        need(k in opts, f"env.{k}", f"one of the options of {cfg.env.name}: {', '.join(opts)}")
    return cfg
