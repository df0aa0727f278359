"""Compile time of the trainer and proof that epochs do not retrace.

For each env's default config (SMM K=4, histogram q): trace+lower time and XLA compile time
(``jax.jit(f).lower(...)`` then ``.compile()``) of ``train.init`` and ``train.epoch`` (the scan of
the full train step: act, env step, replay add, histogram, updates), and with --whole also of the
whole ``train(key)`` (a scan over epochs) and, with --vmap-seeds S, of ``jax.vmap(train)`` over S
keys (how the experiments run seeds; vmap's scan batching is part of its trace time). Then a jitted
epoch whose Python body bumps a counter each time it is traced runs --epochs epochs: the counter
(and jit's cache size) must stay 1.

    python -m benchmarks.compile_time                         # point_star and ant_star
    python -m benchmarks.compile_time --envs point_star --whole
    python -m benchmarks.compile_time --envs point_star --whole --vmap-seeds 2
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import jax

from benchmarks.common import add_record_option, record
from smm_jax import default_config, make_train, override


def lower_compile(fn, *args):
    """{"trace_s", "lower_s" (trace + lowering to StableHLO), "compile_s" (XLA), "total_s"}, compiled."""
    t0 = time.perf_counter()
    traced = jax.jit(fn).trace(*args)
    tt = time.perf_counter()
    lowered = traced.lower()
    t1 = time.perf_counter()
    compiled = lowered.compile()
    t2 = time.perf_counter()
    return {"trace_s": tt - t0, "lower_s": t1 - t0, "compile_s": t2 - t1, "total_s": t2 - t0}, compiled


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--envs", nargs="+", default=["point_star", "ant_star"])
    p.add_argument("--epochs", type=int, default=3, help="epochs run to check for retraces")
    p.add_argument("--steps-per-epoch", type=int, default=1000,
                   help="env steps per epoch (scan length: does not change compile time, keeps the check "
                        "short)")
    p.add_argument("--whole", action="store_true", help="also compile the whole train(key)")
    p.add_argument("--vmap-seeds", type=int, default=0, metavar="S",
                   help="with --whole: also compile jax.vmap(train) over S keys")
    add_record_option(p)
    return p


def main(argv=None):
    a = parser().parse_args(argv)
    res, parts = {}, []
    for name in a.envs:
        cfg = default_config(name, "smm")
        n = cfg.train.num_envs
        spe = n * max(1, a.steps_per_epoch // n)
        cfg = override(cfg, {"train.steps_per_epoch": spe, "train.learning_starts": cfg.train.batch_size,
                             "train.total_env_steps": (a.epochs + 1) * spe})
        key = jax.random.key(0)
        t0 = time.perf_counter()
        train = make_train(cfg)
        r = {"config": {"num_envs": n, "updates_per_vector_step": cfg.train.updates_per_vector_step,
                        "hidden": list(cfg.sac.hidden), "num_skills": cfg.smm.num_skills,
                        "batch_size": cfg.train.batch_size, "steps_per_epoch": spe},
             "make_train_s": time.perf_counter() - t0}
        r["init"], init_c = lower_compile(train.init, key)
        ts = init_c(key)
        r["epoch"], _ = lower_compile(train.epoch, ts)
        if a.whole:
            r["train"], _ = lower_compile(train, key)
            if a.vmap_seeds:
                r["vmap_train"], _ = lower_compile(jax.vmap(train), jax.random.split(key, a.vmap_seeds))
                r["vmap_train"]["seeds"] = a.vmap_seeds
        traces = {"n": 0}

        def counted_epoch(state):
            traces["n"] += 1            # runs only while tracing
            return train.epoch(state)

        epoch = jax.jit(counted_epoch)
        t0 = time.perf_counter()
        for _ in range(a.epochs):
            ts, m = epoch(ts)
        jax.block_until_ready(m)
        r["retrace_check"] = {"epochs": a.epochs, "traces": traces["n"],
                              "jit_cache_size": epoch._cache_size(),
                              "seconds": time.perf_counter() - t0, "env_steps_after": int(m["env_steps"])}
        assert traces["n"] == 1 and epoch._cache_size() == 1, r["retrace_check"]
        res[name] = r
        line = (f"{name}: init {r['init']['total_s']:.1f} s (lower {r['init']['lower_s']:.1f} + compile "
                f"{r['init']['compile_s']:.1f}), epoch {r['epoch']['total_s']:.1f} s (lower "
                f"{r['epoch']['lower_s']:.1f}"
                f" + compile {r['epoch']['compile_s']:.1f})")
        if a.whole:
            line += f", whole train {r['train']['total_s']:.1f} s (lower {r['train']['lower_s']:.1f})"
            if a.vmap_seeds:
                v = r["vmap_train"]
                line += (f", vmap over {a.vmap_seeds} seeds {v['total_s']:.1f} s (trace {v['trace_s']:.1f}, "
                         f"lower {v['lower_s']:.1f}; whole train's trace {r['train']['trace_s']:.1f})")
        line += f"; {traces['n']} trace in {a.epochs} epochs"
        print(line, flush=True)
        parts.append(line)
    summary = "default SMM K=4 configs: " + "; ".join(parts)
    if not a.no_record:
        record("compile_time", res, summary)
    return res


if __name__ == "__main__":
    main()
