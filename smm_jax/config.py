"""Configuration: frozen dataclasses, dotted overrides, defaults per env (each env's ``DEFAULTS``)
and per method (``smm_jax.methods``); the checks of ranges and consistency are ``smm_jax.validate``.

Numbers a sweep may vary (learning rates, coefficients, reward scale) are pytree leaves, so
``jax.vmap`` can sweep them like seeds (see ``stack``); sizes and switches are static fields.
Every field is reachable by a dotted key, e.g. ``override(cfg, {"smm.num_skills": 8})``, which is
also what the CLI's ``--set smm.num_skills=8`` does.
"""
from __future__ import annotations

import dataclasses
import difflib
from typing import Any, Mapping

import jax
import jax.numpy as jnp
import numpy as np
import yaml
from flax import struct

from smm_jax.methods import METHOD_DEFAULTS, METHODS
from smm_jax.validate import ConfigError, _concrete, validate  # noqa: F401 (config.validate: the API)



def static(default):
    return struct.field(pytree_node=False, default=default)


@struct.dataclass
class EnvConfig:
    name: str = static("point_star")
    options: tuple = static(())          # (("num_halls", 3), ...): keyword options of envs.make(name)

    def kwargs(self) -> dict:
        return dict(self.options)


@struct.dataclass
class SACConfig:
    learning_rate: float = 3e-4
    discount: float = 0.99
    tau: float = 0.005
    init_alpha: float = 1.0               # alpha, fixed at this value unless learn_alpha
    alpha_learning_rate: float = 3e-4
    hidden: tuple = static((300, 300))
    net_init: str = static("rlkit")       # rlkit: the release's init of the policy, Q, V and d(z|s) | flax
    variant: str = static("v1")           # v1: Q + V (released, rlkit) | twin_q: two Q heads, no V
    policy_reg: float = 1e-3              # L2 on the policy's mean and log std (released)
    action_entropy: bool = static(True)   # False: no entropy term at all (Fig. 6a ablation)
    learn_alpha: bool = static(False)     # True: tune alpha to target_entropy (the paper fixes it at 1)
    target_entropy: float | None = static(None)   # None: -action_size


@struct.dataclass
class SMMConfig:
    num_skills: int = static(4)                      # K, the number of mixture components z
    state_entropy_coeff: float = 1.0                 # c_state, on -log q(s|z)
    latent_conditional_entropy_coeff: float = 1.0    # c_lc, on log d(z|s)
    latent_entropy_coeff: float = 1.0                # c_latent, on -log p(z)
    rl_coeff: float = 1.0                            # c_rl, on log p*(s) = reward_scale * r_env
    reward_scale: float = 10.0
    released_code_sign: bool = static(False)         # True: +(-log d(z|s)) as the released code did
    reward_state: str = static("s")                  # s: q and d score a transition's s (released); s2: its s'
    disc_learning_rate: float = 1e-3
    disc_hidden: tuple = static((300, 300))
    disc_axes: tuple | None = static(None)           # observation axes d(z|s) sees; None: density axes
    history_size: int = static(10)                   # H policy snapshots kept (0: none)
    history_every_epochs: int = static(1)            # a snapshot every M epochs
    history_prob: float = static(0.0)                # chance an episode acts with a snapshot
    history_sampling: str = static("uniform")        # uniform | exponential | last


@struct.dataclass
class DensityConfig:
    kind: str = static("histogram")                  # histogram | vae
    axes: tuple | None = static(None)                # observation axes q(s|z) sees; None: env's, else all
    bounds: tuple | None = static(None)              # ([lo, hi], ...) one per axis; None: env's
    bin_width: float = static(1.0)                   # histogram bins (also the visitation grid); released 1.0
    count_floor: float = 1.0                         # unseen bins count as this many visits
    vae_hidden: int = static(150)
    vae_layers: int = static(2)                      # hidden layers of the encoder and of the decoder
    vae_code: int = static(128)
    vae_z: str = static("reconstruct")               # reconstruct: one-hot z in the input (released) | condition
    vae_sample: bool = static(True)                  # SMM's log q from a sampled code (released) or the mean
    vae_beta: float = 0.5
    vae_learning_rate: float = 1e-2


@struct.dataclass
class BonusConfig:
    """The baselines' exploration bonus, added to the reward as coeff * bonus (method presets set it)."""
    kind: str = static("none")                       # none | count | pseudocount | icm
    coeff: float = 1.0
    pg_scale: float = 1.0                            # pseudocount: c in N = 1/(exp(c/sqrt(n) PG) - 1)
    pg_decay: bool = static(False)                   # pseudocount: scale c/sqrt(n) (True) or c
    icm_variant: str = static("released")            # released | pathak (smm_jax.icm)
    icm_hidden: tuple = static((300, 300))           # the released code's net_size for phi and f
    icm_embed: int = static(300)
    icm_learning_rate: float = 1e-3
    icm_forward_weight: float = 0.2                  # pathak only: beta


@struct.dataclass
class TrainConfig:
    total_env_steps: int = static(100_000)
    num_envs: int = static(8)
    steps_per_epoch: int = static(1000)              # env steps (all envs together) per epoch
    batch_size: int = static(128)
    updates_per_env_step: float = static(1.0)        # gradient updates per env transition (0: none)
    buffer_capacity: int = static(1_000_000)
    learning_starts: int = static(1000)              # env steps before the first update
    warmup_actions: str = static("policy")           # before learning_starts: policy (released) | uniform
    bootstrap_time_limit: bool = static(False)       # False: a time limit ends the return (released)
    reset: str = static("fresh")                     # fresh: a new reset draw per episode (gym) | first (brax)
    eval_episodes: int = static(0)                   # mixture episodes evaluated after each epoch (0: none)
    eval_actions: str = static("sample")             # evaluation acts by sampling pi (released) | its mean
    seed: int = static(0)

    @property
    def updates_per_vector_step(self) -> int:
        """Gradient updates per step of all ``num_envs`` envs together."""
        return int(round(self.updates_per_env_step * self.num_envs))


@struct.dataclass
class Config:
    method: str = static("smm")
    env: EnvConfig = EnvConfig()
    sac: SACConfig = SACConfig()
    smm: SMMConfig = SMMConfig()
    density: DensityConfig = DensityConfig()
    bonus: BonusConfig = BonusConfig()
    train: TrainConfig = TrainConfig()


SECTIONS = ("sac", "smm", "density", "bonus", "train")


def default_config(env: str = "point_star", method: str = "smm") -> Config:
    """The default config for ``env`` trained with ``method`` (``smm_jax.methods``): the env's own
    defaults (its class's ``DEFAULTS``: the paper's App. D where it gives them, else the released
    code's, docs/protocol.md), then the method's."""
    import envs  # noqa: PLC0415 (kept local: config is imported by envs-free code too)

    cls = envs.env_class(env)  # unknown env -> EnvError listing the known ones
    if method not in METHODS:
        raise ConfigError(_choice("method", method, METHODS))
    cfg = Config(method=method, env=EnvConfig(name=env))
    cfg = override(cfg, getattr(cls, "DEFAULTS", {}), validate_now=False)
    return override(cfg, METHOD_DEFAULTS[method])


def _choice(field: str, value, allowed) -> str:
    return f"{field} must be one of {', '.join(map(str, allowed))}; got {value!r}"


def keys(cfg: Config) -> list[str]:
    """All dotted keys of ``cfg`` (env options included)."""
    out = ["method"]
    for section in SECTIONS:
        out += [f"{section}.{f.name}" for f in dataclasses.fields(getattr(cfg, section))]
    out += ["env.name"] + [f"env.{k}" for k in _env_options(cfg.env.name)]
    return out


def _env_options(name: str) -> dict:
    import envs  # noqa: PLC0415

    return envs.options(name)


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


def override(cfg: Config, updates: Mapping[str, Any], validate_now: bool = True) -> Config:
    """Returns ``cfg`` with dotted-key ``updates`` applied; unknown keys name the nearest match."""
    for key, value in updates.items():
        if key == "method":
            if value not in METHODS:
                raise ConfigError(_choice("method", value, METHODS))
            cfg = cfg.replace(method=value)
            continue
        if key == "env.name":
            import envs  # noqa: PLC0415

            envs.env_class(value)
            cfg = cfg.replace(env=EnvConfig(name=value))
            continue
        known = keys(cfg)
        if key not in known:
            near = difflib.get_close_matches(key, known, n=1, cutoff=0.5)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise ConfigError(f"unknown config key {key!r}{hint}")
        section, field = key.split(".", 1)
        if section == "env":
            opts = cfg.env.kwargs()
            default = _env_options(cfg.env.name)[field]
            opts[field] = _coerce(key, value, opts.get(field, default))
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


def from_dict(d: Mapping[str, Any]) -> Config:
    """Inverse of ``to_dict``: defaults for d's env and method, then d's values."""
    d = dict(d)
    cfg = default_config(d.pop("env.name", "point_star"), d.pop("method", "smm"))
    return override(cfg, d)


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
