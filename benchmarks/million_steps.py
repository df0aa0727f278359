"""Issue 9's GPU target: point_star SMM (K=4, histogram q), 1M env steps at 1 update per env step,
8 seeds vmapped, in <= 5 minutes on one GPU.

Runs the real training epoch by epoch (one compiled vmapped epoch) and stops after --seconds of
steady state if the budget is not done by then, reporting the measured rate and the projected time
for the full budget.

    python -m benchmarks.million_steps --seeds 8 --num-envs 16 --seconds 240
"""
from __future__ import annotations

import argparse
import time

import jax

from benchmarks.common import (add_plain_vmap_option, add_variant_options, apply_variants, record, seeds_epoch,
                               unroll_substeps, variant_tags)
from smm_jax import default_config, make_train, override
from smm_jax.train import make_env


def million_sets(n: int, steps_per_epoch: int = 10_000, steps: int = 1_000_000, hidden: int = 300,
                 capacity: int = 1_000_000) -> dict:
    """The target's config overrides of point_star SMM (also ab_trees' ``million`` preset): K=4,
    histogram q, n envs, 1 update per env step (n per vector step), hidden x hidden nets (d too)."""
    spe = (steps_per_epoch // n) * n
    return {"smm.num_skills": 4, "train.num_envs": n, "train.updates_per_env_step": 1.0,
            "train.steps_per_epoch": spe, "train.total_env_steps": (steps // spe) * spe,
            "sac.hidden": (hidden, hidden), "smm.disc_hidden": (hidden, hidden),
            "train.buffer_capacity": capacity}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=8)
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--steps", type=int, default=1_000_000)
    p.add_argument("--steps-per-epoch", type=int, default=10_000)
    p.add_argument("--hidden", type=int, default=300)
    p.add_argument("--seconds", type=float, default=240.0, help="stop after this much steady state")
    p.add_argument("--capacity", type=int, default=1_000_000, help="replay capacity per seed")
    add_plain_vmap_option(p)
    p.add_argument("--unroll-substeps", action="store_true",
                   help="the env's physics substeps unrolled (benchmarks.common.unroll_substeps), for an A/B")
    add_variant_options(p)
    args = p.parse_args(argv)
    variants = apply_variants(args)
    n = args.num_envs
    sets = million_sets(n, args.steps_per_epoch, args.steps, args.hidden, args.capacity)
    spe = sets["train.steps_per_epoch"]
    cfg = override(default_config("point_star", "smm"), sets)
    train = make_train(cfg, unroll_substeps(make_env(cfg)) if args.unroll_substeps else None)
    keys = jax.random.split(jax.random.key(0), args.seeds)
    t0 = time.perf_counter()
    ts = jax.block_until_ready(jax.jit(jax.vmap(train.init))(keys))
    t_init = time.perf_counter()
    lowered = jax.jit(seeds_epoch(train, args.plain_vmap)).lower(ts)
    t_lower = time.perf_counter()
    epoch = lowered.compile()
    t_compile = time.perf_counter()
    ts, m = epoch(ts)
    jax.block_until_ready(m)
    t_first = time.perf_counter()
    compile_and_first = t_first - t0
    split = {"init_s": t_init - t0, "lower_s": t_lower - t_init, "compile_s": t_compile - t_lower,
             "first_epoch_s": t_first - t_compile}
    done, t1 = 1, time.perf_counter()
    while done < train.num_epochs and time.perf_counter() - t1 < args.seconds:
        ts, m = epoch(ts)
        jax.block_until_ready(m)
        done += 1
    steady = time.perf_counter() - t1
    steps_per_s = (done - 1) * spe / max(steady, 1e-9)           # per seed
    projected = compile_and_first + (train.num_epochs - 1) * spe / max(steps_per_s, 1e-9)
    res = {"vmap": "plain jax.vmap" if args.plain_vmap else "vmap_epoch",
           "unroll_substeps": args.unroll_substeps, **variants, **split, "seeds": args.seeds, "num_envs": n, "capacity": args.capacity, "updates_per_env_step": 1, "hidden": args.hidden,
           "env_steps_per_seed": train.num_epochs * spe, "epochs_run": done, "compile_and_first_epoch_s": compile_and_first,
           "env_steps_per_s_per_seed": steps_per_s, "env_steps_per_s_total": steps_per_s * args.seeds,
           "updates_per_s_total": steps_per_s * args.seeds, "projected_total_s": projected,
           "goal_hits_last_epoch": jax.device_get(m["goal_hits"]).tolist()}
    summary = (f"point_star SMM K=4, {args.seeds} seeds x {train.num_epochs * spe:,} env steps, 1 update/env step, "
               f"N={n}, {args.hidden}x{args.hidden}, replay {args.capacity:,}{', plain jax.vmap' if args.plain_vmap else ''}"
               f"{', substeps unrolled' if args.unroll_substeps else ''}"
               f"{variant_tags(variants)}: {steps_per_s:.0f} env steps/s per seed "
               f"({steps_per_s * args.seeds:.0f} total = updates/s total), compile+first epoch "
               f"{compile_and_first:.0f} s (init {split['init_s']:.1f}, lower {split['lower_s']:.1f}, compile "
               f"{split['compile_s']:.1f}, first epoch {split['first_epoch_s']:.1f}), projected {projected:.0f} s for the whole run "
               f"({'ran to the end' if done == train.num_epochs else f'{done} of {train.num_epochs} epochs run'})")
    print(summary)
    record("million_steps", res, summary)


if __name__ == "__main__":
    main()
