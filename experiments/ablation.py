"""Fig. 6a (App. C.3): ablation of SMM's two entropy terms on point_star (one goal hallway).

SMM (K=4) vs without the state-entropy term (smm.state_entropy_coeff = 0) vs without the action
entropy (sac.action_entropy = false) vs neither; SAC and SMM K=1 as references. Metric: epochs until
hall 0's goal is first reached (1 epoch = 1k env steps), vs hall length. Action entropy is a static
switch, so each hall length runs three programs: K=4 with it, K=4 without it, and {SAC, SMM K=1}.
"""
from __future__ import annotations

from experiments import command_line, report
from experiments.hall_length import SAC, TARGET_GOAL, base_config, time_to_goal_sweep

SCALES = {
    "smoke": {"lengths": (5.0,), "epochs": 8, "hidden": (64, 64), "updates_per_env_step": 0.25,
              "eval_episodes": 4},
    # 20 and 40, not 10: under the released dynamics an untrained policy reaches a 10 m hall's goal
    # in most seeds (docs/results.md, "The untrained policy"), so 10 measures chance, not exploration.
    "paper": {"lengths": (20.0, 40.0), "epochs": 100, "hidden": (300, 300), "eval_episodes": 10},
}
SEEDS = {"smoke": 2, "paper": 20}
NO_SE = {"smm.state_entropy_coeff": 0.0}
GROUPS = {
    "K=4, action entropy": ({"smm.num_skills": 4},
                            {"SMM K=4": {}, "no state entropy": NO_SE}),
    "K=4, no action entropy": ({"smm.num_skills": 4, "sac.action_entropy": False},
                               {"no action entropy": {}, "neither": NO_SE}),
    "K=1": ({"smm.num_skills": 1}, {"SAC": SAC, "SMM K=1": {}}),
}


def main(argv=None):
    args = command_line.parse_args("ablation", __doc__, argv, SEEDS)
    scale = SCALES[args.scale]
    epochs = args.epochs or scale["epochs"]
    xs = command_line.settings(args, scale["lengths"])
    base = command_line.with_sets(args, base_config(scale, epochs))
    rep = report.Report(
        args, "Fig. 6a: ablation of state entropy and action entropy (point_star, one goal hallway)",
        "SMM relies on both terms: without conditional state entropy, without action entropy, or "
        "without both (\"i.e. SAC\" in the paper) it is slower, and both together are fastest.",
        f"point_star, 3 halls, goal_probs (1, 0, 0), hall lengths {list(xs)}, {epochs} epochs of 1000 "
        f"env steps ({base.train.num_envs} envs, {base.train.updates_per_env_step:g} updates per env step, "
        "nets "
        f"{list(base.sac.hidden)}). The four ablation rows use K=4 (latent-conditional coefficient 1), "
        "so 'neither' still has the discriminator term log d(z|s); SAC (K=1, no SMM terms) is the "
        "paper's 'neither' in the strict sense. 'in eval': reached by one of the "
        f"{base.train.eval_episodes} evaluation episodes of the mixture (sampled actions) after an epoch.")
    return time_to_goal_sweep(args, rep, base, xs, epochs, GROUPS,
                              f"ablation, point_star ({args.scale} scale, {args.seeds} seeds, 95% CI)",
                              goals=[TARGET_GOAL])


if __name__ == "__main__":
    main()
