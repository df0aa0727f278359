"""Interleaved A/B of the trainer's benchmark-only variants, in one process: each variant x method
is compiled once, then their epochs are timed round by round in a shuffled order, so the drift of a
shared machine (10% over minutes on the 2-core VM) falls on all of them alike. Separate processes
run one after the other read that drift as a difference.

Variants: ``base`` (the package as it is) and the names of ``benchmarks.common.VARIANTS``
(``copy_params``, ``copied_q_input``, ``flat_opt``, ``one_hot_log_d``, ``per_leaf_metrics``), or
several joined by ``+`` (``copy_params+copied_q_input``). Methods: ``sac`` (K=1) and ``smm`` (K=4,
histogram q, d). Settings as vs_brax_sac (point_star, N=16, batch 128, 256x256, 1 update per
vector step).

    python -m benchmarks.ab_variants                                 # base and every variant, both methods
    python -m benchmarks.ab_variants --variants base copied_q_input --methods smm --rounds 12
"""
from __future__ import annotations

import argparse
import random
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import jax  # noqa: E402

from benchmarks.common import VARIANTS, record, switched  # noqa: E402
from benchmarks.vs_brax_sac import smm_config  # noqa: E402
from smm_jax import make_train  # noqa: E402

METHODS = {"sac": 1, "smm": 4}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--variants", nargs="+", default=["base", *VARIANTS], metavar="NAME[+NAME]",
                   help=f"base, or any of {', '.join(VARIANTS)}, or several joined by +")
    p.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    p.add_argument("--rounds", type=int, default=8, help="timed epochs of each variant x method")
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--updates-per-step", type=int, default=1, help="gradient updates per vector env step")
    p.add_argument("--steps-per-epoch", type=int, default=8192)
    p.add_argument("--hidden", type=int, default=256)
    a = p.parse_args(argv)
    if "base" not in a.variants:
        p.error("--variants must include base (the ratios are against it)")
    for v in a.variants:
        bad = [] if v == "base" else [n for n in v.split("+") if n not in VARIANTS]
        if bad:
            p.error(f"--variants: unknown {', '.join(bad)}; allowed: base, {', '.join(VARIANTS)} (or joined by +)")
    progs = {}
    for v in a.variants:
        for m in a.methods:
            cfg = smm_config(m, METHODS[m], argparse.Namespace(**vars(a), batch_size=128, learning_starts=1024,
                                                               epochs=a.rounds))
            with switched(*([] if v == "base" else v.split("+"))):
                train = make_train(cfg)
                ts = jax.block_until_ready(jax.jit(train.init)(jax.random.key(0)))
                epoch = jax.jit(train.epoch).lower(ts).compile()
            ts, _ = jax.block_until_ready(epoch(ts))           # the warm-up epoch, untimed
            progs[(v, m)] = [epoch, ts, []]
            print(f"compiled {v} {m}", flush=True)
    order = list(progs)
    rng = random.Random(0)
    for _ in range(a.rounds):
        rng.shuffle(order)
        for key in order:
            epoch, ts, times = progs[key]
            t0 = time.perf_counter()
            progs[key][1], _ = jax.block_until_ready(epoch(ts))
            times.append(time.perf_counter() - t0)
    res = {"env": "point_star", "num_envs": a.num_envs, "updates_per_step": a.updates_per_step,
           "batch_size": 128, "hidden": [a.hidden, a.hidden], "steps_per_epoch": a.steps_per_epoch,
           "rounds": a.rounds, "runs": []}
    parts = []
    for m in a.methods:
        base = progs[("base", m)][2]
        for v in a.variants:
            times = progs[(v, m)][2]
            r = {"variant": v, "method": m, "best_env_steps_per_s": a.steps_per_epoch / min(times),
                 "median_env_steps_per_s": a.steps_per_epoch / statistics.median(times),
                 "best_vs_base": min(base) / min(times), "median_vs_base": statistics.median(base) / statistics.median(times),
                 "epoch_s": times}
            res["runs"].append(r)
            print(f"{m} {v:15s} best {r['best_env_steps_per_s']:6.0f} median {r['median_env_steps_per_s']:6.0f} "
                  f"env steps/s = {r['best_vs_base']:.2f}x / {r['median_vs_base']:.2f}x base", flush=True)
            parts.append(f"{m} {v} {r['best_env_steps_per_s']:.0f}/{r['median_env_steps_per_s']:.0f}"
                         + ("" if v == "base" else f" ({r['best_vs_base']:.2f}x/{r['median_vs_base']:.2f}x)"))
    summary = (f"point_star N={a.num_envs} B=128 {a.hidden}x{a.hidden} {a.updates_per_step} upd per vector step, "
               f"{a.rounds} interleaved rounds, best/median env steps/s (x base): " + ", ".join(parts))
    print(summary)
    record("ab_variants", res, summary)


if __name__ == "__main__":
    main()
