"""Fig. 2c (section 4, Question 3; App. D.2): fetch_table, goals on the table found by fine-tuning.

SAC and SMM (K = 4 and 8) are trained on the same p* (log p* = r_goal + r_robot + r_action: the
block on the table, the gripper near it, small actions). Then, for goals g sampled uniformly on the
table (away from the block's start in the centre), each trained agent is fine-tuned on the sparse
reward 1(||s_obj - g|| < eps) alone (the env's ``task="goal"``; no SMM terms, fresh replay buffer,
z from the uniform p(z), its own reward scale: ``--finetune-reward-scale``, 1 by default, so a
training scale set with ``--set smm.reward_scale=...`` does not also shrink the goal reward) for a
number of episodes, and we record the episode in which the block first entered the goal ball.
``--finetune-updates 0`` leaves the trained policy as it is (no gradient updates): the episodes then
measure the goals that the exploration policy itself visits. One program per method: train (seeds
vmapped), then fine-tune every (seed, goal) pair (vmapped; the goal is a traced input through
``FetchTable.with_goal``).
"""
from __future__ import annotations

import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from envs.fetch_table import BLOCK_REST_Z, TABLE_HALF
from experiments import command_line, engine, figures, report, stats
from smm_jax import adapt, default_config, override
from smm_jax.methods import SAC_REWARD
from smm_jax.train import make_env, make_train

SCALES = {
    "smoke": {"epochs": 2, "num_envs": 8, "steps_per_epoch": 400, "learning_starts": 200, "batch": 32,
              "hidden": (32, 32), "vae": (32, 8), "updates_per_env_step": 0.125, "goals": 3, "episodes": 4, "skills": (4,),
              "episode_length": 20},
    "paper": {"epochs": 250, "num_envs": 8, "steps_per_epoch": 400, "learning_starts": 2000, "batch": 128,
              "hidden": (300, 300), "vae": (150, 128), "updates_per_env_step": 1.0, "goals": 50, "episodes": 100,
              "skills": (4, 8), "episode_length": 50},
}
SEEDS = {"smoke": 1, "paper": 5}
SAC = {"smm.num_skills": 1, **SAC_REWARD}
MARKS = (10, 50, 100)          # "goals found within N episodes" columns
GOAL_EPS = 0.05
MIN_GOAL_DIST = 0.1            # goals at least this far from the block's start (the table centre)
FINETUNE_REWARD_SCALE = 1.0    # the sparse goal reward's scale in fine-tuning, whatever training used
FINETUNE_UPDATES = 1           # gradient updates per fine-tuning env step (0: the trained policy only acts)
RAW = "fetch_goals_raw.npz"    # per-seed results, written next to the table


def sample_goals(n: int, seed: int = 0) -> np.ndarray:
    """(n, 3) goals uniform on the table top (inset by the block's half size), >= MIN_GOAL_DIST from
    the centre, at the resting block height."""
    rng = np.random.default_rng(seed)
    inset = 0.03
    out = []
    while len(out) < n:
        xy = rng.uniform([-TABLE_HALF[0] + inset, -TABLE_HALF[1] + inset],
                         [TABLE_HALF[0] - inset, TABLE_HALF[1] - inset])
        if np.hypot(*xy) >= MIN_GOAL_DIST:
            out.append([xy[0], xy[1], BLOCK_REST_Z])
    return np.asarray(out, np.float32)


def finetune_config(cfg, episodes: int, num_envs: int = 1, reward_scale: float = FINETUNE_REWARD_SCALE,
                    updates: int = FINETUNE_UPDATES):
    """cfg for goal fine-tuning: the env's sparse goal reward alone, times ``reward_scale``, with
    ``updates`` gradient updates per env step (smm_jax.adapt's overrides, with task="goal" where the
    star envs set goal_probs)."""
    over = adapt.finetune_overrides(cfg, episodes, num_envs, make_env(cfg).default_episode_length)
    return override(cfg, {**over, "env.task": "goal", "env.goal_eps": GOAL_EPS, "smm.reward_scale": reward_scale,
                          "train.updates_per_env_step": updates,
                          "density.kind": "histogram"})   # q(s|z) is unused at c_state = 0: skip the VAE


def make_finetune(cfg, episodes: int, num_envs: int = 1, reward_scale: float = FINETUNE_REWARD_SCALE,
                  updates: int = FINETUNE_UPDATES):
    """``finetune(trained, goal_xyz, key) -> (first_success, metrics)``; ``goal_xyz`` may be traced.

    As smm_jax.adapt.make_finetune (the same ``graft``), with p(z) uniform; ``first_success`` is
    the 1-based episode of the first entry into the goal ball, ``episodes + 1`` if never."""
    ft_cfg = finetune_config(cfg, episodes, num_envs, reward_scale, updates)
    base_env = make_env(ft_cfg)

    def finetune(trained, goal, key):
        train = make_train(ft_cfg, base_env.with_goal(goal))
        ts = adapt.graft(train.init(key), trained, jnp.zeros_like(trained.z_logits), key)
        ts, m = jax.lax.scan(lambda s, _: train.epoch(s), ts, None, length=train.num_epochs)
        return adapt.first_success(m["goal_hits"][:, 0], episodes), m

    finetune.config = ft_cfg
    return finetune


def prepare_method(cfg, goals: np.ndarray, episodes: int, seeds: int,
                   finetune_reward_scale: float = FINETUNE_REWARD_SCALE,
                   finetune_updates: int = FINETUNE_UPDATES) -> dict:
    """Compiles training ``seeds`` agents of ``cfg`` and fine-tuning each on every goal as one
    program (thread-safe, so methods can compile at once)."""
    train = make_train(cfg)
    finetune = make_finetune(cfg, episodes, reward_scale=finetune_reward_scale, updates=finetune_updates)
    goals_j = jnp.asarray(goals)

    def one_seed(key):
        k_train, k_ft = jax.random.split(key)
        ts, m = train(k_train)
        first, _ = jax.vmap(lambda g, k: finetune(ts, g, k))(goals_j, jax.random.split(k_ft, len(goals)))
        return first, m["r_env"], m["obs_mean"]

    keys = jax.random.split(jax.random.key(0), seeds)
    t0 = time.perf_counter()
    compiled = jax.jit(jax.vmap(one_seed)).lower(keys).compile()
    return {"compiled": compiled, "keys": keys, "compile_s": time.perf_counter() - t0, "cfg": cfg,
            "goals": len(goals), "episodes": episodes}


def execute_method(p: dict, log) -> dict:
    t0 = time.perf_counter()
    first, r_env, obs_mean = jax.tree.map(np.asarray, jax.block_until_ready(p["compiled"](p["keys"])))
    run_s = time.perf_counter() - t0
    log(f"  compile {p['compile_s']:.1f} s, run {run_s:.1f} s")
    cfg = p["cfg"]
    T = cfg.env.kwargs().get("episode_length", 50)
    steps = cfg.train.total_env_steps + p["goals"] * p["episodes"] * T
    return {"first": first, "r_env": r_env, "obs_mean": obs_mean, "compile_s": p["compile_s"], "run_s": run_s,
            "env_steps": steps}


def base_config(sc: dict, epochs: int):
    """The training config of a scale (before a method's overrides)."""
    h = list(sc["hidden"])
    return override(default_config("fetch_table", "smm"), {
        "env.episode_length": sc["episode_length"],
        "train.num_envs": sc["num_envs"], "train.steps_per_epoch": sc["steps_per_epoch"],
        "train.total_env_steps": sc["steps_per_epoch"] * epochs, "train.learning_starts": sc["learning_starts"],
        "train.batch_size": sc["batch"], "train.updates_per_env_step": sc["updates_per_env_step"],
        "sac.hidden": h, "smm.disc_hidden": h, "density.vae_hidden": sc["vae"][0], "density.vae_code": sc["vae"][1]})


def methods_of(sc: dict) -> dict:
    """Method name -> config overrides: SAC, then SMM with each of the scale's K."""
    return {"SAC": SAC, **{f"SMM K={k}": {"smm.num_skills": k} for k in sc["skills"]}}


def main(argv=None):
    def extra(p):
        p.add_argument("--finetune-reward-scale", type=float, default=FINETUNE_REWARD_SCALE, metavar="S",
                       help="scale of the sparse goal reward in fine-tuning (default %(default)g), apart from "
                            "training's smm.reward_scale")
        p.add_argument("--finetune-updates", type=int, default=FINETUNE_UPDATES, metavar="U",
                       help="gradient updates per fine-tuning env step (default %(default)s; 0: no updates, "
                            "the trained policy only acts, so the episodes count goals it visits)")

    args = command_line.parse_args("fetch_goals", __doc__, argv, SEEDS, extra)
    if not args.finetune_reward_scale > 0:
        args.parser.error(f"--finetune-reward-scale must be > 0; got {args.finetune_reward_scale:g}")
    if args.finetune_updates < 0:
        args.parser.error(f"--finetune-updates must be >= 0; got {args.finetune_updates}")
    sc = SCALES[args.scale]
    epochs = args.epochs or sc["epochs"]
    h = list(sc["hidden"])
    base = command_line.with_sets(args, base_config(sc, epochs))
    methods = command_line.select_groups(args, methods_of(sc))
    goals = sample_goals(sc["goals"])
    E = sc["episodes"]
    acting = " (the trained policy only acts)" if args.finetune_updates == 0 else ""
    marks = [m for m in MARKS if m <= E] or [E]
    rep = report.Report(
        args, "Fig. 2c: fetch_table, fraction of goals found vs fine-tuning episodes",
        "SMM explores the table and finds most goals quickly; SAC, trained on the same p*, fails to find "
        "over 70% of them within 100 episodes.",
        f"fetch_table (two-finger gripper, 5 cm block, table top {2 * TABLE_HALF[0]:g} x {2 * TABLE_HALF[1]:g} m), "
        f"{sc['episode_length']}-step episodes; training: {epochs} epochs of {sc['steps_per_epoch']} env steps "
        f"({sc['num_envs']} envs, {sc['updates_per_env_step']:g} updates per env step, nets {h}, VAE density on the block xyz "
        f"{list(sc['vae'])}, reward scale {base.smm.reward_scale:g}); then for each of {len(goals)} goals "
        f"(uniform on the table, >= {MIN_GOAL_DIST} m from the start, fixed across methods and seeds) "
        f"fine-tuning on {args.finetune_reward_scale:g} * 1(||block - g|| < {GOAL_EPS}) for {E} episodes with 1 env "
        f"and {args.finetune_updates} update(s) per step{acting}; 'found at N' = "
        f"fraction of (seed, goal) pairs whose block entered the goal ball within N episodes.")
    log = lambda s: print(s, file=sys.stderr, flush=True)  # noqa: E731
    results = {}

    def write(partial):
        header = ["method"] + [f"found ≤ {m} ep [95% CI]" for m in marks] + ["mean r_env, last epoch", "seeds"]
        rep.write(header, table_rows(results, marks), partial=partial, notes=[
            f"found = block centre within {GOAL_EPS} m of the goal at any step; a goal not found counts as "
            f"> {E} episodes (the budget)",
            "r_env: the env's log p* per step (r_goal + r_robot + r_action) in training's last epoch",
            "intervals: bootstrap over seeds of the per-seed fraction of goals found (one seed: no interval)",
            f"env steps count training and fine-tuning ({len(goals)} goals x {E} episodes per seed)",
            f"plots: {rep.png.name} (found vs episodes), fetch_goals_scatter.png (goals coloured by "
            "episodes to find)",
            f"per-seed results: {RAW} (per method: first = episode of first success, (seeds, goals); "
            "r_env, (seeds, epochs)), from which a table of runs made apart can be merged"])
        if results:
            plot(results, goals, E, args)
            save_raw(results, args.out / RAW)

    compiled = engine.compiled_in_order(
        list(methods), lambda lab: prepare_method(override(base, methods[lab]), goals, E, args.seeds,
                                   args.finetune_reward_scale, args.finetune_updates),
        args.compile_workers)
    for lab, p in compiled:
        log(f"fetch_goals: {lab}")
        r = execute_method(p, log)
        del p
        results[lab] = r
        rep.compile_s += r["compile_s"]
        rep.run_s += r["run_s"]
        rep.env_steps += args.seeds * r["env_steps"]
        rep.runs += args.seeds
        write(partial=lab != list(methods)[-1])
    print(rep.md)
    return rep.md


def table_rows(results: dict, marks) -> list:
    """One row per method: fraction of goals found within each mark (episodes) with its bootstrap
    interval over seeds, the last epoch's mean r_env, and the number of seeds."""
    rows = []
    for lab, r in results.items():
        per_seed = [(r["first"] <= m).mean(1) for m in marks]        # (seeds,) fractions
        cells = [stats.fmt_ci(*stats.bootstrap_ci(p), digits=2) for p in per_seed]
        rows.append([lab] + cells + [f"{np.mean(r['r_env'][:, -1]):.2f}", r["first"].shape[0]])
    return rows


def save_raw(results: dict, path) -> None:
    """The per-seed arrays of every method, as ``LABEL/first`` and ``LABEL/r_env`` in one .npz."""
    np.savez(path, **{f"{lab}/{k}": np.asarray(r[k]) for lab, r in results.items() for k in ("first", "r_env")})


def load_raw(path) -> dict:
    """``save_raw``'s file back as {label: {"first": ..., "r_env": ...}} (methods in saved order)."""
    out = {}
    with np.load(path) as f:
        for key in f.files:
            lab, k = key.rsplit("/", 1)
            out.setdefault(lab, {})[k] = f[key]
    return out


def plot(results: dict, goals: np.ndarray, episodes: int, args) -> None:
    fig, (ax,) = figures.figure()
    x = np.arange(0, episodes + 1)
    for lab, r in results.items():
        frac = (r["first"][..., None] <= x).mean(1)     # (seeds, episodes + 1)
        figures.band(ax, x, frac, lab)
    ax.set_xlabel("fine-tuning episodes")
    ax.set_ylabel("fraction of goals found")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=8)
    figures.save(fig, args.out / "fetch_goals.png", f"fetch_table goals ({args.scale} scale, {args.seeds} seeds)")

    fig, axes = figures.figure(ncols=len(results), width=3.2, height=3.6)
    for ax, (lab, r) in zip(axes, results.items()):
        ep = np.minimum(r["first"], episodes + 1).mean(0)  # mean over seeds, never = budget + 1
        sc = ax.scatter(goals[:, 0], goals[:, 1], c=ep, cmap="coolwarm", vmin=0, vmax=episodes + 1, s=25)
        ax.add_patch(__import__("matplotlib.patches", fromlist=["Rectangle"]).Rectangle(
            (-TABLE_HALF[0], -TABLE_HALF[1]), 2 * TABLE_HALF[0], 2 * TABLE_HALF[1], fill=False, color="0.5"))
        ax.plot([0], [0], "k+")
        ax.set_aspect("equal")
        ax.set_title(lab, fontsize=9)
        ax.set_xlabel("goal x")
    axes[0].set_ylabel("goal y")
    fig.colorbar(sc, ax=axes[-1], fraction=0.05, pad=0.04, label=f"episodes to find (> {episodes}: never)")
    figures.save(fig, args.out / "fetch_goals_scatter.png")


if __name__ == "__main__":
    main()
