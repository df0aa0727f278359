"""Fig. 6b (App. C.4): ant_star, epochs (of 5k env steps) until any goal is first reached vs hall length.

SAC vs SMM (K=1, which differs from SAC only in the state-entropy coefficient, so both run as one
program per setting), 500-step episodes; plus a 750-step horizon at the shortest hall length, where
the paper reports SAC needs ~700 epochs (and fails for longer halls).
"""
from __future__ import annotations

from experiments import command_line, report
from experiments.hall_length import SAC, time_to_goal_sweep
from smm_jax import default_config, override

SCALES = {
    "smoke": {"lengths": (3.0,), "epochs": 2, "steps_per_epoch": 1000, "num_envs": 8,
              "updates_per_env_step": 0.125,
              "hidden": (32, 32), "learning_starts": 500, "long_horizon": False, "eval_episodes": 1},
    "paper": {"lengths": (3.0, 5.0), "epochs": 100, "steps_per_epoch": 5000, "num_envs": 50,
              "updates_per_env_step": 1.0, "hidden": (300, 300), "learning_starts": 5000,
              "long_horizon": True,
              "eval_episodes": 2},   # 2 x 500 steps: the released code's 1000 evaluation steps per epoch
}
SEEDS = {"smoke": 2, "paper": 20}
METHODS = {"SAC": SAC, "SMM K=1": {}}


def main(argv=None):
    args = command_line.parse_args("ant", __doc__, argv, SEEDS)
    scale = SCALES[args.scale]
    epochs = args.epochs or scale["epochs"]
    xs = command_line.settings(args, scale["lengths"])
    h = list(scale["hidden"])
    base = override(default_config("ant_star", "smm"), {
        "smm.num_skills": 1, "train.steps_per_epoch": scale["steps_per_epoch"],
        "train.total_env_steps": scale["steps_per_epoch"] * epochs, "train.num_envs": scale["num_envs"],
        "train.updates_per_env_step": scale["updates_per_env_step"],
        "train.learning_starts": scale["learning_starts"],
        "sac.hidden": h, "smm.disc_hidden": h, "train.eval_episodes": scale["eval_episodes"]})
    base = command_line.with_sets(args, base)
    groups = {"500-step episodes": ({"env.episode_length": 500},
                                    {f"{k}, T=500": v for k, v in METHODS.items()})}
    if scale["long_horizon"]:
        # the paper's long-horizon check is at hall length 3 only (skipped when --at leaves 3 out)
        groups["750-step episodes"] = ({"env.episode_length": 750, "only": [3.0]},
                                       {f"{k}, T=750": v for k, v in METHODS.items()})
    rep = report.Report(
        args, "Fig. 6b: ant_star, epochs to reach any goal vs hall length",
        "SMM solves 3-D (Ant) navigation much faster than SAC; with 750-step episodes SAC solves hall "
        "length 3 after ~700 epochs but fails for longer halls, while SMM solves all hall lengths with "
        "either horizon; state entropy matters most for the Ant.",
        f"ant_star (maze scaled for the Ant: hall width 3, centre radius 4, goal radius 1), 3 halls, p* "
        f"uniform on the 3 goals, hall lengths {list(xs)}, {epochs} epochs of {base.train.steps_per_epoch} "
        f"env steps ({base.train.num_envs} envs, {base.train.updates_per_env_step:g} updates per env step, "
        f"nets {list(base.sac.hidden)}, reward "
        f"scale {base.smm.reward_scale:g}, {base.train.learning_starts} warm-up steps); 'reached' = any "
        "goal region entered by the torso during training; 'in eval' = by one of the "
        f"{base.train.eval_episodes} evaluation episodes of the policy (sampled actions) after an epoch.")
    return time_to_goal_sweep(args, rep, base, xs, epochs, groups,
                              f"ant_star ({args.scale} scale, {args.seeds} seeds, 95% CI)",
                              notes=[f"1 epoch = {scale['steps_per_epoch']} env steps at this scale"])


if __name__ == "__main__":
    main()
