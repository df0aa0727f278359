"""The million-step run: point_star SMM (K=4, histogram q), 1M env steps per seed at one gradient
update per env step, 8 seeds vmapped, against the GPU target of <= 5 minutes on one GPU.

Runs the real training epoch by epoch (one compiled ``vmap_epoch``) and stops after --seconds of
steady state if the budget is not done by then, reporting the measured rate, the fixed cost (init,
lowering, compile, first epoch) and the projected time for the whole budget. More envs per seed
(--num-envs) share one env step among more updates (N per vector step at one update per env step).

    python -m benchmarks.million_steps --seeds 8 --num-envs 128 --seconds 60     # GPU
    python -m benchmarks.million_steps --seeds 1 --num-envs 4 --hidden 32 --steps 2400 \\
        --steps-per-epoch 800 --capacity 5000 --seconds 5 --no-record             # CPU: a quick try
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import jax

from benchmarks.common import add_record_option, record
from smm_jax import default_config, make_train, override, vmap_epoch


def million_sets(n: int, steps_per_epoch: int = 10_000, steps: int = 1_000_000, hidden: int = 300,
                 capacity: int = 1_000_000) -> dict:
    """The run's config overrides of point_star SMM (also ab_trees' ``million`` preset): K=4,
    histogram q, n envs, 1 update per env step (n per vector step), hidden x hidden nets (d too)."""
    spe = (steps_per_epoch // n) * n
    return {"smm.num_skills": 4, "density.kind": "histogram", "train.num_envs": n,
            "train.updates_per_env_step": 1.0, "train.steps_per_epoch": spe,
            "train.total_env_steps": (steps // spe) * spe, "sac.hidden": (hidden, hidden),
            "smm.disc_hidden": (hidden, hidden), "train.buffer_capacity": capacity}


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, default=8)
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--steps", type=int, default=1_000_000, help="env steps per seed")
    p.add_argument("--steps-per-epoch", type=int, default=10_000)
    p.add_argument("--hidden", type=int, default=300)
    p.add_argument("--seconds", type=float, default=240.0, help="stop after this much steady state")
    p.add_argument("--capacity", type=int, default=1_000_000, help="replay capacity per seed")
    add_record_option(p)
    return p


def main(argv=None):
    args = parser().parse_args(argv)
    n = args.num_envs
    sets = million_sets(n, args.steps_per_epoch, args.steps, args.hidden, args.capacity)
    spe = sets["train.steps_per_epoch"]
    train = make_train(override(default_config("point_star", "smm"), sets))
    keys = jax.random.split(jax.random.key(0), args.seeds)
    t0 = time.perf_counter()
    ts = jax.block_until_ready(jax.jit(jax.vmap(train.init))(keys))
    t_init = time.perf_counter()
    lowered = jax.jit(vmap_epoch(train.epoch)).lower(ts)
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
    res = {**split, "seeds": args.seeds, "num_envs": n, "capacity": args.capacity, "updates_per_env_step": 1,
           "hidden": args.hidden, "env_steps_per_seed": train.num_epochs * spe, "epochs_run": done,
           "compile_and_first_epoch_s": compile_and_first,
           "env_steps_per_s_per_seed": steps_per_s, "env_steps_per_s_total": steps_per_s * args.seeds,
           "updates_per_s_total": steps_per_s * args.seeds, "projected_total_s": projected,
           "goal_hits_last_epoch": jax.device_get(m["goal_hits"]).tolist()}
    ran = "ran to the end" if done == train.num_epochs else f"{done} of {train.num_epochs} epochs run"
    summary = (f"point_star SMM K=4, {args.seeds} seeds x {train.num_epochs * spe:,} env steps, 1 update/env "
               "step, "
               f"N={n}, {args.hidden}x{args.hidden}, replay {args.capacity:,}: {steps_per_s:.0f} env steps/s "
               "per seed "
               f"({steps_per_s * args.seeds:.0f} total = updates/s total), compile+first epoch "
               f"{compile_and_first:.0f} s (init {split['init_s']:.1f}, lower {split['lower_s']:.1f}, "
               "compile "
               f"{split['compile_s']:.1f}, first epoch {split['first_epoch_s']:.1f}), projected "
               f"{projected:.0f} s for "
               "the whole run "
               f"({ran})")
    print(summary)
    if not args.no_record:
        record("million_steps", res, summary)
    return res


if __name__ == "__main__":
    main()
