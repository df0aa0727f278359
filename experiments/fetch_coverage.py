"""Fig. 2c diagnostic: where does the block go while each method trains on p*?

Trains the agents of ``fetch_goals`` (same scale, env, config and seed keys, so the same agents it
tests) and reads every block position the replay buffer holds (the buffer keeps all of training
at these budgets). Reports, per method: how far the block moved from its start (share of steps
beyond 5 / 10 / 20 cm, the largest distance), the share of the table's 5 cm cells the block
entered, and the share of fetch_goals' goals whose ball (fetch: 0.1 m, fetch_table: 0.05 m) the
block entered at least once during training -- goals that training itself already solved once.
``--env fetch`` (default) or ``fetch_table``, as fetch_goals. Plot: the block's xy visits on the
table, pooled over seeds, one panel per method.
"""
from __future__ import annotations

import sys
import time
from typing import NamedTuple

import jax
import numpy as np

from experiments import command_line, engine, fetch_goals, figures, report, stats
from smm_jax import override
from smm_jax.train import make_env, make_train

SEEDS = {"smoke": 1, "paper": 5}
CELL = 0.05                       # table cell for "cells entered", metres: the count baseline's block bin
MOVED = (0.05, 0.10, 0.20)        # "block moved more than" thresholds, metres
GOALS = fetch_goals.SCALES["paper"]["goals"]   # every scale: checking goals costs nothing here


def train_blocks(cfg, seeds: int, first_seed: int = 0):
    """(block xyz of every stored transition, (seeds, T, 3); compile s; run s) for ``seeds`` agents
    trained with fetch_goals' keys."""
    train = make_train(cfg)

    def one_seed(key):
        ts, _ = train(jax.random.split(key)[0])          # fetch_goals: k_train, k_ft = split(key)
        return ts.buffer.data["s2"][:, 3:6], ts.buffer.size

    keys = engine.seed_keys(seeds, first_seed)
    t0 = time.perf_counter()
    compiled = jax.jit(jax.vmap(one_seed), compiler_options=train.compiler_options).lower(keys).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    block, size = jax.block_until_ready(compiled(keys))
    run_s = time.perf_counter() - t0
    block, size = np.asarray(block), np.asarray(size)
    return block[:, : int(size.min())], compile_s, run_s


class Table(NamedTuple):
    """The block's start (x, y), the table top's (lo, hi) in x and in y, and the goal radius."""
    start: tuple
    x: tuple
    y: tuple
    radius: float


def table_of(goal_env) -> Table:
    """Where the block starts and where the table is, from the env (its density bounds are the top)."""
    start = np.asarray(jax.jit(goal_env.reset, compiler_options=getattr(goal_env, "compiler_options", None))(
        jax.random.key(0)).obs)[3:5]
    (x, y) = goal_env.density_bounds[:2]
    return Table(tuple(map(float, start)), tuple(x), tuple(y), fetch_goals.goal_radius(goal_env))


def coverage(block: np.ndarray, goals: np.ndarray, table: Table) -> dict:
    """Per-seed coverage numbers from (seeds, T, 3) block positions."""
    d = np.linalg.norm(block[..., :2] - np.asarray(table.start), axis=-1)
    nx, ny = round((table.x[1] - table.x[0]) / CELL), round((table.y[1] - table.y[0]) / CELL)
    ix = np.clip(((block[..., 0] - table.x[0]) / CELL).astype(int), 0, nx - 1)
    iy = np.clip(((block[..., 1] - table.y[0]) / CELL).astype(int), 0, ny - 1)
    on = ((block[..., 0] >= table.x[0]) & (block[..., 0] <= table.x[1])
          & (block[..., 1] >= table.y[0]) & (block[..., 1] <= table.y[1]))
    cells = np.array([len(set(zip(ix[s][on[s]], iy[s][on[s]]))) / (nx * ny) for s in range(len(block))])
    hit = np.stack([(np.linalg.norm(block - g, axis=-1) < table.radius).any(-1) for g in goals], -1)
    return {"moved": {t: (d > t).mean(-1) for t in MOVED}, "max": d.max(-1), "cells": cells,
            "goals": hit.mean(-1), "steps": block.shape[1]}


def main(argv=None):
    def extra(p):
        p.add_argument("--env", choices=fetch_goals.ENVS, default="fetch", help="as fetch_goals")

    args = command_line.parse_args("fetch_coverage", __doc__, argv, SEEDS, extra)
    sc = fetch_goals.SCALES[args.scale]
    epochs = args.epochs or sc["epochs"]
    base = command_line.with_sets(args, fetch_goals.base_config(sc, epochs, args.env))
    methods = command_line.select_groups(args, fetch_goals.methods_of(sc["skills"]))
    goal_env = make_env(fetch_goals.goal_config(base))
    goals, table = fetch_goals.goals_of(goal_env, GOALS)[0], table_of(goal_env)
    rep = report.Report(
        args, f"Fig. 2c diagnostic: block positions during training on p* ({args.env})",
        "(Fig. 2c's premise) p*'s goal term is uniform over block positions on the table, so an agent "
        "that matches it moves the block over the table, and fine-tuning can then find goals anywhere; SMM "
        "finds most goals, SAC on the same p* fails on over 70%.",
        f"fetch_goals' {args.scale} training ({epochs} epochs of {base.train.steps_per_epoch} env steps, "
        f"{base.train.num_envs} envs, nets {list(base.sac.hidden)}, q(s|z) on "
        f"{fetch_goals.q_input(base, goal_env)}, same seed keys); every block position in the replay buffer; "
        "goals: "
        f"fetch_goals' paper-scale {len(goals)} goals, 'reached' = block within {table.radius:g} m of the "
        "goal at some "
        "training step.")
    header = (["method"] + [f"steps with block > {100 * t:g} cm from start" for t in MOVED]
              + ["largest distance (m)", f"table cells entered ({100 * CELL:g} cm)",
                 "goals reached in training [95% CI]", "seeds"])
    results = {}
    log = lambda s: print(s, file=sys.stderr, flush=True)

    def write(partial):
        rows = []
        for lab, r in results.items():
            c = r["cov"]
            rows.append([lab] + [f"{c['moved'][t].mean():.3f}" for t in MOVED]
                        + [f"{c['max'].mean():.2f} (max {c['max'].max():.2f})", f"{c['cells'].mean():.3f}",
                           stats.fmt_ci(*stats.bootstrap_ci(c["goals"]), digits=2), args.seeds])
        steps = next(iter(results.values()))["cov"]["steps"]      # written after each method: never empty
        rep.write(header, rows, partial=partial, notes=[
            f"columns are means over seeds; the block starts at ({table.start[0]:.3f}, {table.start[1]:.3f})",
            f"steps: the {steps:,} transitions per seed in the buffer (all of training)"])
        plot(results, table, rep.png)

    for lab in methods:
        cfg = override(base, methods[lab])
        log(f"fetch_coverage: {lab}")
        block, compile_s, run_s = train_blocks(cfg, args.seeds, args.first_seed)
        log(f"  compile {compile_s:.1f} s, run {run_s:.1f} s")
        results[lab] = {"cov": coverage(block, goals, table), "block": block}
        rep.compile_s += compile_s
        rep.run_s += run_s
        rep.env_steps += args.seeds * cfg.train.total_env_steps
        rep.runs += args.seeds
        write(partial=lab != list(methods)[-1])
    print(rep.md)
    return rep.md


def plot(results: dict, table: Table, path) -> None:
    fig, axes = figures.figure(len(results), width=3.4, height=4.0)
    ext = table.x + table.y
    bins = (round((table.x[1] - table.x[0]) / 0.01), round((table.y[1] - table.y[0]) / 0.01))
    for ax, (lab, r) in zip(axes, results.items()):
        xy = r["block"][..., :2].reshape(-1, 2)
        h, _, _ = np.histogram2d(xy[:, 0], xy[:, 1], bins=bins, range=[ext[:2], ext[2:]])
        ax.imshow(np.log1p(h.T), origin="lower", extent=ext, cmap="viridis")
        ax.set_title(lab, fontsize=9)
        ax.set_xlabel("block x")
    axes[0].set_ylabel("block y")
    figures.save(fig, path, "block xy during training (log(1 + visits), 1 cm bins, all seeds)")


if __name__ == "__main__":
    main()
