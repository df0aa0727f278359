"""The config's fields, each declared once: its default, a one-line help and what it allows.

``leaf(...)`` declares a number a sweep may vary: a pytree leaf, so ``jax.vmap`` sweeps it like a
seed (``config.stack``). ``static(...)`` declares a size or a switch: a static field, part of the
compiled program. Either takes the field's allowed values, ``choices=(...)``, or its range, ``ge``,
``gt``, ``le`` (on each item of a list field). ``smm_jax.validate`` checks every field against its
declaration, ``allowed`` words it for error messages, and ``config.markdown`` lists the fields for
docs/config.md; checks that tie fields together stay explicit code in ``validate``.
"""
from __future__ import annotations

from flax import struct

from smm_jax.methods import METHODS


def _field(leaf: bool, default, help: str, choices=None, ge=None, gt=None, le=None):
    meta = {"help": help, "choices": choices, "ge": ge, "gt": gt, "le": le}
    return struct.field(pytree_node=leaf, default=default, metadata=meta)


def leaf(default, help: str, **allowed):
    """A number a sweep may vary (a pytree leaf)."""
    return _field(True, default, help, **allowed)


def static(default, help: str, **allowed):
    """A size, a switch or a name (static: part of the compiled program)."""
    return _field(False, default, help, **allowed)


def allowed(f) -> str:
    """What dataclass field ``f`` allows, in words ('' when its declaration restricts nothing)."""
    m, default = f.metadata, f.default
    if m.get("choices") is not None:
        return "one of " + ", ".join(map(str, m["choices"]))
    if isinstance(default, bool):
        return "true or false"
    ge, gt, le = m.get("ge"), m.get("gt"), m.get("le")
    if ge is None and gt is None and le is None:
        return ""
    if ge is not None and le is not None:
        rng = f"in [{ge:g}, {le:g}]"
    else:
        rng = f">= {ge:g}" if ge is not None else f"> {gt:g}"
    if isinstance(default, tuple) or f.type.startswith("tuple"):
        return f"a non-empty list of integers {rng}"
    return f"an integer {rng}" if isinstance(default, int) else rng


@struct.dataclass
class EnvConfig:
    name: str = static("point_star", "the env: one of `smm-jax envs`, or brax:NAME for brax's own")
    options: tuple = static((), "keyword options of envs.make(name), set as env.OPTION keys")

    def kwargs(self) -> dict:
        return dict(self.options)


@struct.dataclass
class SACConfig:
    learning_rate: float = leaf(3e-4, "Adam learning rate of the policy, Q and V", gt=0)
    discount: float = leaf(0.99, "gamma", ge=0, le=1)
    tau: float = leaf(0.005, "Polyak rate of the target V (v1) or the target Qs (twin_q)", ge=0, le=1)
    init_alpha: float = leaf(1.0, "alpha, fixed at this value unless learn_alpha", gt=0)
    alpha_learning_rate: float = leaf(3e-4, "Adam learning rate of alpha (learn_alpha)", gt=0)
    hidden: tuple = static((300, 300), "hidden layer sizes of the policy, Q and V", ge=1)
    net_init: str = static("rlkit", "init of the policy, Q, V, d(z|s) and ICM: rlkit (released) | flax "
                                    "(flax's "
                           "defaults)", choices=("rlkit", "flax"))
    variant: str = static("v1", "v1: Q + V (released, rlkit) | twin_q: two Q heads, no V",
                          choices=("v1", "twin_q"))
    policy_reg: float = leaf(1e-3, "L2 on the policy's mean and log std (released)")
    action_entropy: bool = static(True, "False: no entropy term at all (Fig. 6a ablation)")
    learn_alpha: bool = static(False, "True: tune alpha to target_entropy (the paper fixes it at 1)")
    target_entropy: float | None = static(None, "alpha's target entropy (learn_alpha); null: -action_size")


@struct.dataclass
class SMMConfig:
    num_skills: int = static(4, "K, the number of mixture components z", ge=1)
    state_entropy_coeff: float = leaf(1.0, "c_state, on -log q(s|z)")
    latent_conditional_entropy_coeff: float = leaf(1.0, "c_lc, on log d(z|s)")
    latent_entropy_coeff: float = leaf(1.0, "c_latent, on -log p(z)")
    rl_coeff: float = leaf(1.0, "c_rl, on log p*(s) = reward_scale * r_env")
    reward_scale: float = leaf(10.0, "multiplies the env's reward r_env")
    released_code_sign: bool = static(False, "True: +(-log d(z|s)) as the released code did")
    reward_state: str = static("s", "the state q and d score: a transition's s (released) | its s2 = s'",
                               choices=("s", "s2"))
    disc_learning_rate: float = leaf(1e-3, "Adam learning rate of d(z|s)", gt=0)
    disc_hidden: tuple = static((300, 300), "hidden layer sizes of d(z|s)", ge=1)
    disc_axes: tuple | None = static(None, "observation axes d(z|s) sees; null: the density's axes", ge=0)
    history_size: int = static(10, "H, the policy snapshots kept (0: none)", ge=0)
    history_every_epochs: int = static(1, "M: a snapshot every M epochs", ge=1)
    history_prob: float = static(0.0, "the chance that an episode acts with a snapshot", ge=0, le=1)
    history_sampling: str = static("uniform", "which snapshot an episode draws",
                                   choices=("uniform", "exponential", "last"))


@struct.dataclass
class DensityConfig:
    kind: str = static("histogram", "the density model q(s|z)", choices=("histogram", "vae"))
    axes: tuple | None = static(None, "observation axes q(s|z) sees; null: the env's, else all", ge=0)
    bounds: tuple | None = static(None, "[[lo, hi], ...], one per axis; null: the env's")
    bin_width: float = static(1.0, "histogram bins (also the visitation grid); released 1.0", gt=0)
    count_floor: float = leaf(1.0, "unseen bins count as this many visits")
    vae_hidden: int = static(150, "width of the VAE's hidden layers", ge=1)
    vae_layers: int = static(2, "hidden layers of the VAE's encoder and of its decoder", ge=1)
    vae_code: int = static(128, "size of the VAE's code", ge=1)
    vae_z: str = static("reconstruct", "reconstruct: one-hot z in the input (released) | condition",
                        choices=("reconstruct", "condition"))
    vae_sample: bool = static(True, "SMM's log q from a sampled code (released) or from the mean")
    vae_beta: float = leaf(0.5, "weight of the VAE's KL term")
    vae_learning_rate: float = leaf(1e-2, "Adam learning rate of the VAE", gt=0)


@struct.dataclass
class BonusConfig:
    """The baselines' exploration bonus, added to the reward as coeff * bonus (method presets set it)."""
    kind: str = static("none", "the bonus", choices=("none", "count", "pseudocount", "icm"))
    coeff: float = leaf(1.0, "the bonus's weight in the reward")
    pg_scale: float = leaf(1.0, "pseudocount: c in N = 1/(exp(c/sqrt(n) PG) - 1)")
    pg_decay: bool = static(False, "pseudocount: scale c/sqrt(n) (True) or c")
    icm_variant: str = static("released", "released | pathak (smm_jax.icm)", choices=("released", "pathak"))
    icm_hidden: tuple = static((300, 300), "hidden layer sizes of phi and f (the released code's net_size)",
                               ge=1)
    icm_embed: int = static(300, "size of the embedding phi(s)")
    icm_learning_rate: float = leaf(1e-3, "Adam learning rate of the ICM", gt=0)
    icm_forward_weight: float = leaf(0.2, "pathak only: beta")


@struct.dataclass
class TrainConfig:
    total_env_steps: int = static(100_000, "env steps of the run (all envs together)", ge=1)
    num_envs: int = static(8, "envs stepped in lockstep", ge=1)
    steps_per_epoch: int = static(1000, "env steps (all envs together) per epoch", ge=1)
    batch_size: int = static(128, "transitions per gradient update", ge=1)
    updates_per_env_step: float = static(1.0, "gradient updates per env transition (0: none)", ge=0)
    buffer_capacity: int = static(1_000_000, "transitions the replay buffer holds", ge=1)
    learning_starts: int = static(1000, "env steps before the first update", ge=0)
    warmup_actions: str = static("policy", "before learning_starts: policy (released) | uniform",
                                 choices=("policy", "uniform"))
    bootstrap_time_limit: bool = static(False, "False: a time limit ends the return (released)")
    reset: str = static("fresh", "fresh: a new reset draw per episode (gym) | first: each env's first (brax)",
                        choices=("fresh", "first"))
    eval_episodes: int = static(0, "mixture episodes evaluated after each epoch (0: none)", ge=0)
    eval_actions: str = static("sample", "evaluation acts by sampling pi (released) | its mean",
                               choices=("sample", "mean"))
    seed: int = static(0, "the run's seed")

    @property
    def updates_per_vector_step(self) -> int:
        """Gradient updates per step of all ``num_envs`` envs together."""
        return int(round(self.updates_per_env_step * self.num_envs))


@struct.dataclass
class Config:
    method: str = static("smm", "the method's presets (smm_jax.methods)", choices=METHODS)
    env: EnvConfig = EnvConfig()
    sac: SACConfig = SACConfig()
    smm: SMMConfig = SMMConfig()
    density: DensityConfig = DensityConfig()
    bonus: BonusConfig = BonusConfig()
    train: TrainConfig = TrainConfig()


SECTIONS = ("sac", "smm", "density", "bonus", "train")
