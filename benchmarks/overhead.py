"""What the trainer costs around the env: env steps/s of the full trainer with its updates switched
off (``train.updates_per_env_step=0``: policy inference, EpisodeWrapper and auto-reset, replay add,
histogram count, metrics) against the raw env (``env_throughput``'s ``jit(scan(vmap(step)))``,
random actions), at N parallel envs, side by side in one process. ``--updates-per-step U`` keeps U
gradient updates per vector step of all N envs (``train.updates_per_env_step = U / N``), for the GPU
target of keeping at least half the raw env's steps/s at N = 4096 with one update per vector step.

Both run the same number of vector steps per call; each number is the best of --repeats calls
after compiling (the trainer's first epoch, which holds its random warm-up, is not timed).

    python -m benchmarks.overhead                                  # CPU: N = 1, 64, 1024
    python -m benchmarks.overhead --n 1 64 1024 4096 16384         # GPU
    python -m benchmarks.overhead --n 4096 --updates-per-step 1    # GPU: the 50% target
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import jax

from benchmarks.common import add_record_option, record
from benchmarks.env_throughput import build, measure
from smm_jax import default_config, make_train, override


def trainer_rate(env_name, env, n, steps, repeats, method, updates_per_step=0):
    """The trainer's env steps/s on ``env`` at ``n`` envs, ``steps`` vector steps per epoch and
    ``updates_per_step`` updates per vector step (0: acting only), best of ``repeats`` epochs."""
    cfg = override(default_config(env_name.partition(":")[0], method), {
        "train.num_envs": n, "train.updates_per_env_step": updates_per_step / n,
        "train.steps_per_epoch": n * steps,
        "train.learning_starts": 0, "train.total_env_steps": (repeats + 2) * n * steps})
    train = make_train(cfg, env)
    ts = jax.jit(train.init)(jax.random.key(0))
    t0 = time.perf_counter()
    epoch = jax.jit(train.epoch).lower(ts).compile()
    compile_s = time.perf_counter() - t0
    ts, _ = jax.block_until_ready(epoch(ts))
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        ts, _ = jax.block_until_ready(epoch(ts))
        best = min(best, time.perf_counter() - t0)
    return {"steps_per_s": n * steps / best, "run_s": best, "compile_s": compile_s}


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, nargs="+", default=[1, 64, 1024], help="numbers of parallel envs")
    p.add_argument("--envs", nargs="+", default=["point_star"],
                   help="env names, with options as env_throughput's (point_star:dynamics=mjx)")
    p.add_argument("--method", default="smm", help="smm (K=4, histogram) or sac")
    p.add_argument("--steps", type=int, default=100, help="vector steps per timed call (at least)")
    p.add_argument("--min-env-steps", type=int, default=8192,
                   help="at small N, take enough vector steps for this many env steps")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--updates-per-step", type=int, default=0, metavar="U",
                   help="gradient updates per vector step of all N envs (default 0: acting only)")
    add_record_option(p)
    return p


def main(argv=None):
    p = parser()
    a = p.parse_args(argv)
    if a.updates_per_step < 0:
        p.error(f"--updates-per-step: an integer >= 0 (got {a.updates_per_step})")
    results, parts = {}, []
    for name in a.envs:
        env = build(name)
        results[name] = []
        for n in a.n:
            steps = max(a.steps, -(-a.min_env_steps // n))
            raw = measure(env, n, steps, a.repeats)
            tr = trainer_rate(name, env, n, steps, a.repeats, a.method, a.updates_per_step)
            r = {"n": n, "vector_steps": steps, "updates_per_step": a.updates_per_step, "raw_env": raw,
                 "trainer": tr,
                 "trainer_vs_raw": tr["steps_per_s"] / raw["steps_per_s"]}
            results[name].append(r)
            print(f"{name} N={n:6d} raw {raw['steps_per_s']:10.0f}  trainer {tr['steps_per_s']:10.0f} "
                  "steps/s "
                  f"= {r['trainer_vs_raw']:.2f}x raw (compile {tr['compile_s']:.1f} s)", flush=True)
        parts.append(f"{name} ({a.method}): " + ", ".join(
            f"N={r['n']} raw {r['raw_env']['steps_per_s']:.0f} / trainer {r['trainer']['steps_per_s']:.0f}"
            f" = {r['trainer_vs_raw']:.2f}x" for r in results[name]))
    summary = (f"env steps/s, trainer with {a.updates_per_step} updates per vector step vs raw env: "
               + "; ".join(parts))
    print(summary)
    if not a.no_record:
        record("overhead", results, summary)
    return results


if __name__ == "__main__":
    main()
