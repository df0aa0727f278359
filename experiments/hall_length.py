"""Fig. 2a: point_star with p* on one hallway's goal; epochs until that goal is first reached vs hall length.

SAC, SMM K=1, SMM K=4 and the paper's exploration baselines (SAC plus a count, pseudocount or ICM
bonus) get the same env steps per run (1 epoch = 1k env steps). Programs per hall length: {SAC,
SMM K=1} (one program: they differ only in SMM coefficients), {SMM K=4}, and one per baseline (the
bonus kind is static).
"""
from __future__ import annotations

from experiments import command_line, engine, figures, report, stats
from smm_jax import default_config, override
from smm_jax.methods import METHOD_DEFAULTS, SAC_REWARD

SCALES = {
    # smoke: 1 length (compiles dominate) and a quarter update per env step, to run in minutes on a CPU
    "smoke": {"lengths": (5.0,), "epochs": 8, "hidden": (64, 64), "updates_per_env_step": 0.25,
              "eval_episodes": 4},
    # eval: 10 episodes of 100 steps after each epoch, the released code's 1000 evaluation steps.
    # Lengths from where random actions often reach a goal to where they (almost) never do, under the
    # released dynamics (experiments/results/hall_chance.md).
    "paper": {"lengths": (5.0, 10.0, 20.0, 30.0, 40.0), "epochs": 100, "hidden": (300, 300),
              "eval_episodes": 10},
}
SEEDS = {"smoke": 2, "paper": 20}
SAC = SAC_REWARD   # leaves: SAC runs in the K = 1 program beside SMM K=1
GROUPS = {
    "K=1": ({"smm.num_skills": 1}, {"SAC": SAC, "SMM K=1": {}}),
    "K=4": ({"smm.num_skills": 4}, {"SMM K=4": {}}),
    **{name: (METHOD_DEFAULTS[name], {label: {}})       # the presets of `smm-jax train --method`
       for name, label in (("count", "count"), ("pseudocount", "pseudocount"), ("icm", "ICM"))},
}
TARGET_GOAL = 0   # goal_probs = (1, 0, 0): all of p*'s mass on hall 0's goal


def base_config(scale: dict, epochs: int, num_halls: int = 3, goal_probs=None):
    h = list(scale["hidden"])
    return override(default_config("point_star", "smm"), {
        "env.num_halls": num_halls,
        "env.goal_probs": list(goal_probs) if goal_probs is not None else [1.0] + [0.0] * (num_halls - 1),
        "train.steps_per_epoch": 1000, "train.total_env_steps": 1000 * epochs, "train.num_envs": 8,
        "train.updates_per_env_step": scale.get("updates_per_env_step", 1.0), "sac.hidden": h,
        "smm.disc_hidden": h,
        "train.eval_episodes": scale.get("eval_episodes", 0)})


EVAL_PER_SEED = "eval epochs per seed (0: never)"


def time_to_goal_table(results, xs, xname: str, budget: int):
    """Rows (method, x, reached, median, mean [CI], per-seed epochs) and the header, from censored
    summaries; the per-seed column lets tables of separate runs be merged and re-plotted. Summaries
    with an ``eval`` one (the first epoch whose evaluation episodes reach the goal) add its
    reached, median and per-seed columns."""
    header = ["method", xname, "reached", "median epochs to goal", "mean epochs to goal [95% CI]",
              "epochs per seed (0: never)"]
    with_eval = any("eval" in s for by_x in results.values() for s in by_x.values())
    if with_eval:
        header += ["reached in eval", "median epochs to goal in eval", EVAL_PER_SEED]
    rows = []
    for label, by_x in results.items():
        for x in (x for x in xs if x in by_x):
            s = by_x[x]
            row = [label, f"{x:g}", *stats.fmt_censored(s), " ".join(map(str, s["first"]))]
            if with_eval:
                e = s.get("eval")
                row += [*stats.fmt_censored(e)[:2], " ".join(map(str, e["first"]))] if e else ["", "", ""]
            rows.append(row)
    return header, rows


def time_to_goal_plot(results, xs, xlabel: str, budget: int, path, title: str):
    fig, (ax,) = figures.figure()
    step = 0.012 * (max(xs) - min(xs) if len(xs) > 1 else 1.0)   # side by side, not on top
    for i, (label, by_x) in enumerate(results.items()):
        x = [v for v in xs if v in by_x]
        shift = (i - (len(results) - 1) / 2) * step
        figures.censored_plot(ax, [v + shift for v in x], [by_x[v] for v in x], label, budget)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("epochs to first reach the goal")
    ax.legend(fontsize=8)
    figures.save(fig, path, title)


def time_to_goal_sweep(args, rep, base, xs, epochs: int, groups, plot_title: str, goals=None, notes=()):
    """Runs ``groups`` at every hall length in ``xs`` and writes the epochs-to-goal table and plot
    (shared by Fig. 2a, 6a and 6b); ``goals`` = the goals that count (default: any)."""

    def write(results, partial):
        header, rows = time_to_goal_table(results, xs, "hall length", epochs)
        rep.write(header, rows, notes=[stats.budget_note(epochs), *notes], partial=partial)
        if results:
            time_to_goal_plot(results, xs, "hall length", epochs, rep.png, plot_title)

    def build(x, static):
        return override(base, {"env.hall_length": float(x), **static})

    def summarize(m, cfg):
        s = stats.censored_summary(stats.epochs_to_goal(m["goal_hits"], goals), epochs)
        if "eval_goal_hits" in m:   # the first epoch whose evaluation episodes of the mixture reach it
            s["eval"] = stats.censored_summary(stats.epochs_to_goal(m["eval_goal_hits"], goals), epochs)
        return s

    engine.sweep(rep, xs, command_line.select_groups(args, groups), build, summarize, write, args.seeds,
                 args.compile_workers)
    print(rep.md)
    return rep.md


def main(argv=None):
    args = command_line.parse_args("hall_length", __doc__, argv, SEEDS)
    scale = SCALES[args.scale]
    epochs = args.epochs or scale["epochs"]
    xs = command_line.settings(args, scale["lengths"])
    base = command_line.with_sets(args, base_config(scale, epochs))
    rep = report.Report(
        args, "Fig. 2a: epochs to reach the goal hallway vs hall length (point_star)",
        "only SMM solves the task with long hallways, and mixtures of policies (K=4) solve it faster "
        "than a single policy (5 seeds, 50% CIs in the paper).",
        f"point_star, 3 halls, goal_probs (1, 0, 0) (p* on hall 0's goal), hall lengths {list(xs)}, "
        f"{epochs} epochs of 1000 env steps ({base.train.num_envs} envs, {base.train.updates_per_env_step:g} "
        f"updates per env step, nets {list(base.sac.hidden)}, reward scale {base.smm.reward_scale:g}, "
        f"{base.train.learning_starts} warm-up steps ({base.train.warmup_actions} actions)); 'reached' = "
        "hall 0's goal "
        "region was entered at least once during training; 'in eval' = by one of the "
        f"{base.train.eval_episodes} evaluation episodes of the mixture after an epoch (z ~ p(z), "
        f"{'sampled' if base.train.eval_actions == 'sample' else 'mean'} actions, as the released code's "
        "evaluation). Baselines (SAC + coeff x bonus): "
        + ", ".join(f"{n} coeff {METHOD_DEFAULTS[n]['bonus.coeff']:g}"
                    for n in ("count", "pseudocount", "icm"))
        + " (count: 1/sqrt(N(s)) from the visitation histogram; pseudocount: from the VAE's "
        "prediction gain; ICM: forward-model error).")
    return time_to_goal_sweep(args, rep, base, xs, epochs, GROUPS,
                              f"point_star, one goal hall ({args.scale} scale, {args.seeds} seeds, 95% CI)",
                              goals=[TARGET_GOAL])


if __name__ == "__main__":
    main()
