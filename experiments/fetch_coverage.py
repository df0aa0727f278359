"""Fig. 2c diagnostic: where does the block go while each method trains on p*?

Trains the agents of ``fetch_goals`` (same scale, config and seed keys, so the same agents it
fine-tunes) and reads every block position the replay buffer holds (the buffer keeps all of
training at these budgets). Reports, per method: how far the block moved from its start (share
of steps beyond 5 / 10 / 20 cm, the largest distance), the share of the table's 5 cm cells the
block entered, and the share of fetch_goals' goals whose 5 cm ball the block entered at least once
during training -- the goals that fine-tuning could find by replaying what training already did.
Plot: the block's xy visits on the table, pooled over seeds, one panel per method.
"""
from __future__ import annotations

import sys
import time

import jax
import numpy as np

from envs.fetch_table import TABLE_HALF
from experiments import command_line, fetch_goals, figures, report, stats
from smm_jax import override
from smm_jax.train import make_env, make_train

SEEDS = {"smoke": 1, "paper": 5}
CELL = 0.05                       # the count baseline's block bin (issue 6)
MOVED = (0.05, 0.10, 0.20)        # "block moved more than" thresholds, metres


def train_blocks(cfg, seeds: int):
    """(block xyz of every stored transition, (seeds, T, 3); compile s; run s) for ``seeds`` agents
    trained with fetch_goals' keys."""
    train = make_train(cfg)

    def one_seed(key):
        ts, _ = train(jax.random.split(key)[0])          # fetch_goals: k_train, k_ft = split(key)
        return ts.buffer.data["s2"][:, 3:6], ts.buffer.size

    keys = jax.random.split(jax.random.key(0), seeds)
    t0 = time.perf_counter()
    compiled = jax.jit(jax.vmap(one_seed), compiler_options=train.compiler_options).lower(keys).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    block, size = jax.block_until_ready(compiled(keys))
    run_s = time.perf_counter() - t0
    block, size = np.asarray(block), np.asarray(size)
    return block[:, : int(size.min())], compile_s, run_s


def coverage(block: np.ndarray, goals: np.ndarray) -> dict:
    """Per-seed coverage numbers from (seeds, T, 3) block positions."""
    d = np.linalg.norm(block[..., :2], axis=-1)                  # from the start (the table centre)
    nx, ny = round(2 * TABLE_HALF[0] / CELL), round(2 * TABLE_HALF[1] / CELL)
    ix = np.clip(((block[..., 0] + TABLE_HALF[0]) / CELL).astype(int), 0, nx - 1)
    iy = np.clip(((block[..., 1] + TABLE_HALF[1]) / CELL).astype(int), 0, ny - 1)
    on = (np.abs(block[..., 0]) <= TABLE_HALF[0]) & (np.abs(block[..., 1]) <= TABLE_HALF[1])
    cells = np.array([len(set(zip(ix[s][on[s]], iy[s][on[s]]))) / (nx * ny) for s in range(len(block))])
    hit = np.stack([(np.linalg.norm(block - g, axis=-1) < fetch_goals.GOAL_EPS).any(-1) for g in goals], -1)
    return {"moved": {t: (d > t).mean(-1) for t in MOVED}, "max": d.max(-1), "cells": cells,
            "goals": hit.mean(-1), "steps": block.shape[1]}


def main(argv=None):
    args = command_line.parse_args("fetch_coverage", __doc__, argv, SEEDS)
    sc = fetch_goals.SCALES[args.scale]
    epochs = args.epochs or sc["epochs"]
    base = command_line.with_sets(args, fetch_goals.base_config(sc, epochs, "fetch_table"))
    methods = command_line.select_groups(args, fetch_goals.methods_of(sc))
    goals = fetch_goals.goals_of(make_env(fetch_goals.goal_config(base)), sc["goals"])
    rep = report.Report(
        args, "Fig. 2c diagnostic: block positions during training on p* (fetch_table)",
        "(Fig. 2c's premise) p*'s goal term is uniform over block positions on the table, so an agent "
        "that matches it moves the block over the table, and fine-tuning can then find goals anywhere; SMM "
        "finds most goals, SAC on the same p* fails on over 70%.",
        f"fetch_goals' {args.scale} training ({epochs} epochs of {sc['steps_per_epoch']} env steps, "
        f"{sc['num_envs']} envs, nets {list(sc['hidden'])}, same seed keys); every block position in the "
        f"replay buffer; goals: fetch_goals' {len(goals)} goals, 'reached' = block within "
        f"{fetch_goals.GOAL_EPS} m of the goal at some training step.")
    header = (["method"] + [f"steps with block > {100 * t:g} cm from start" for t in MOVED]
              + ["largest distance (m)", f"table cells entered ({100 * CELL:g} cm)",
                 "goals reached in training [95% CI]", "seeds"])
    results = {}
    log = lambda s: print(s, file=sys.stderr, flush=True)  # noqa: E731

    def write(partial):
        rows = []
        for lab, r in results.items():
            c = r["cov"]
            rows.append([lab] + [f"{c['moved'][t].mean():.3f}" for t in MOVED]
                        + [f"{c['max'].mean():.2f} (max {c['max'].max():.2f})", f"{c['cells'].mean():.3f}",
                           stats.fmt_ci(*stats.bootstrap_ci(c["goals"]), digits=2), args.seeds])
        steps = next(iter(results.values()))["cov"]["steps"]      # written after each method: never empty
        rep.write(header, rows, partial=partial, notes=[
            "columns are means over seeds; the block starts at the table centre",
            f"steps: the {steps:,} transitions per seed in the buffer (all of training)"])
        plot(results, rep.png)

    for lab in methods:
        cfg = override(base, methods[lab])
        log(f"fetch_coverage: {lab}")
        block, compile_s, run_s = train_blocks(cfg, args.seeds)
        log(f"  compile {compile_s:.1f} s, run {run_s:.1f} s")
        results[lab] = {"cov": coverage(block, goals), "block": block}
        rep.compile_s += compile_s
        rep.run_s += run_s
        rep.env_steps += args.seeds * cfg.train.total_env_steps
        rep.runs += args.seeds
        write(partial=lab != list(methods)[-1])
    print(rep.md)
    return rep.md


def plot(results: dict, path) -> None:
    fig, axes = figures.figure(len(results), width=3.4, height=4.0)
    ext = (-TABLE_HALF[0], TABLE_HALF[0], -TABLE_HALF[1], TABLE_HALF[1])
    bins = (round(2 * TABLE_HALF[0] / 0.01), round(2 * TABLE_HALF[1] / 0.01))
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
