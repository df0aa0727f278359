"""What the CLI's per-epoch reporting costs: the same jitted epoch in a bare loop vs. the CLI's loop
(next epoch dispatched before reading this one's metrics, metrics.jsonl append + fsync, TensorBoard
scalars, progress line). Compile time is excluded (one warm-up epoch first).

    python benchmarks/progress_overhead.py [--env two_state] [--epochs 20] [--set key=value ...]

Writes JSON to stdout: steps/s of each loop and the overhead in percent.
"""
from __future__ import annotations

import argparse
import io
import json
import sys
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

from smm_jax import default_config, override
from smm_jax.cli import Runner, parse_sets
from smm_jax.runs import MetricsLog, TensorBoard, jsonable
from smm_jax.runs.progress import LineProgress
from smm_jax.train import make_train


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--env", default="two_state")
    ap.add_argument("--epochs", type=int, default=20)
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    cfg = override(default_config(a.env), parse_sets(a.set), validate_now=False)
    cfg = override(cfg, {"train.total_env_steps": cfg.train.learning_starts + cfg.train.steps_per_epoch
                         * (a.epochs * (2 * a.repeats + 1) + 2)})
    train = make_train(cfg)
    runner = Runner(train, [0])
    ts = runner.init(runner.keys)
    ts, m = runner.epoch(ts)
    jax.block_until_ready(m)

    def bare(ts):
        t0 = time.perf_counter()
        for _ in range(a.epochs):
            ts, m = runner.epoch(ts)
        jax.block_until_ready((ts, m))
        return ts, time.perf_counter() - t0

    def reporting(ts, d):
        log, tb = MetricsLog(Path(d) / "metrics.jsonl"), TensorBoard(Path(d) / "tb", [0])
        bar = LineProgress(a.epochs, 0, cfg.train.steps_per_epoch, stream=io.StringIO(), every=1)
        t0 = time.perf_counter()
        pending = runner.epoch(ts)
        for e in range(1, a.epochs + 1):
            ts, metrics = pending
            pending = runner.epoch(ts) if e < a.epochs else None
            host = runner.per_seed(jax.device_get(metrics))
            rec = {"seed": 0, "epoch": e}
            rec.update(jsonable({k: v[0] for k, v in host.items()}))
            log.append([rec])
            tb.add(0, rec)
            bar.update(e, int(host["env_steps"][0]), {k: rec.get(k) for k in ("episode_return", "reward")})
        jax.block_until_ready(ts)
        dt = time.perf_counter() - t0
        tb.close()
        return ts, dt

    times = {"bare": [], "reporting": []}
    with tempfile.TemporaryDirectory() as d:
        for r in range(a.repeats):      # interleaved, so drift hits both
            ts, dt = bare(ts)
            times["bare"].append(dt)
            ts, dt = reporting(ts, Path(d) / str(r))
            times["reporting"].append(dt)
    steps = a.epochs * cfg.train.steps_per_epoch
    best = {k: min(v) for k, v in times.items()}
    out = {"env": a.env, "epochs": a.epochs, "steps_per_epoch": cfg.train.steps_per_epoch,
           "epoch_seconds_bare": best["bare"] / a.epochs,
           "steps_per_s_bare": steps / best["bare"], "steps_per_s_reporting": steps / best["reporting"],
           "overhead_percent": 100 * (best["reporting"] / best["bare"] - 1),
           "times": times, "device": str(jax.devices()[0])}
    json.dump(out, sys.stdout, indent=2)
    print()


if __name__ == "__main__":
    main()
