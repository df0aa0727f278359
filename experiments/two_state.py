"""Fig. 5 (App. C.2): state marginal P(A) over training on the two-state MDP, SMM (K=1) vs SAC.

SAC (max action entropy, no reward) acts uniformly at random, whose state marginal is ~40/60; SMM
should reach 50/50. SMM maximises H[s] + alpha H[a|s], so it runs at the protocol's alpha = 1 (App.
D's "all entropy scales 1") and at alpha = 0.1, where the state entropy weighs more. All differ only
in pytree leaves (coefficients, alpha), so they run as one program with the same seeds.
"""
from __future__ import annotations

from envs.two_state import state_marginal
from experiments import command_line, engine, figures, report, stats
from smm_jax import default_config, override
from smm_jax.methods import SAC_REWARD

SCALES = {
    "smoke": {"train.total_env_steps": 6000, "train.steps_per_epoch": 400, "train.learning_starts": 400,
              "train.updates_per_env_step": 0.25},
    "paper": {"train.total_env_steps": 50_000, "train.steps_per_epoch": 1000},
}
SEEDS = {"smoke": 2, "paper": 20}
METHODS = {  # label -> leaf overrides on the SMM config (K = 1)
    "SMM (K=1)": {},
    "SMM (K=1), alpha 0.1": {"sac.init_alpha": 0.1},
    "SAC": SAC_REWARD,
}


def main(argv=None):
    args = command_line.parse_args("two_state", __doc__, argv, SEEDS)
    if args.groups is not None:
        args.parser.error("--groups: two_state runs SMM and SAC as one program; it has no groups to choose")
    scale = dict(SCALES[args.scale])
    if args.epochs:
        scale["train.total_env_steps"] = args.epochs * scale["train.steps_per_epoch"]
    cfg = override(default_config("two_state", "smm"), scale)   # K = 1, U = 8, 64-unit nets, 8 envs
    cfg = command_line.with_sets(args, cfg)
    episode = dict(cfg.env.options).get("episode_length", 100)
    random_pa = float(state_marginal(0.5, episode)[0])
    rep = report.Report(
        args, "Fig. 5: two-state MDP, state marginal P(A) over training",
        "SMM converges to the uniform marginal (50/50); a max-action-entropy policy (SAC) does not "
        f"(random actions: P(A) = {random_pa:.3f} for {episode}-step episodes from A).",
        f"two_state, {episode}-step episodes from A, {cfg.train.total_env_steps:,} env steps per run "
        f"({cfg.train.num_envs} envs, {cfg.train.updates_per_env_step:g} updates per env step, nets "
        f"{list(cfg.sac.hidden)}), P(A) = fraction of visited states that are A in an epoch "
        f"({cfg.train.steps_per_epoch} steps); 'final' = mean over the last quarter of epochs.")
    g = rep.add(engine.run_group(cfg, METHODS, args.seeds, args.first_seed))
    header = ["method", "final P(A) [95% CI]", "distance from 0.5", "first-epoch P(A)", "seeds"]
    rows, curves = [], {}
    for label, m in g["metrics"].items():
        pa = m["obs_mean"][..., 0]                       # (seeds, epochs)
        curves[label] = pa
        q = max(1, pa.shape[1] // 4)
        final = pa[:, -q:].mean(1)
        mean, lo, hi = stats.bootstrap_ci(final)
        rows.append([label, stats.fmt_ci(mean, lo, hi), f"{abs(mean - 0.5):.3f}", f"{pa[:, 0].mean():.3f}",
                     args.seeds])
    rows.append(["uniform-random policy (exact)", f"{random_pa:.3f}", f"{abs(random_pa - 0.5):.3f}", "", ""])
    rows.append(["target (uniform marginal)", "0.500", "0.000", "", ""])
    rep.write(header, rows, notes=[f"epoch 1 is mostly warm-up ({cfg.train.warmup_actions} actions) "
                                   f"({cfg.train.learning_starts} steps)"])

    fig, (ax,) = figures.figure()
    x = g["metrics"]["SAC"]["env_steps"][0]
    for label, pa in curves.items():
        figures.band(ax, x, pa, label)
    ax.axhline(0.5, color="k", ls="--", lw=1, label="uniform (0.5)")
    ax.axhline(random_pa, color="0.5", ls=":", lw=1, label=f"random policy ({random_pa:.3f})")
    ax.set_xlabel("env steps")
    ax.set_ylabel("P(state A) in epoch")
    ax.legend(fontsize=8)
    figures.save(fig, rep.png, f"two-state MDP ({args.scale} scale, {args.seeds} seeds, 95% CI)")
    print(rep.md)
    return rep.md


if __name__ == "__main__":
    main()
