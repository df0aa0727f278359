"""Env steps/s for point_star and ant_star (and brax's own mjx ant as the reference).

Random actions, jit(scan(vmap(step))) over --steps steps, compile time reported separately; the
timed number is the best of --repeats runs after compiling. Writes
benchmarks/results/env_throughput-<date>.json and appends one line to benchmarks/RESULTS.md.

    python benchmarks/env_throughput.py --n 1 64 1024            # CPU
    python benchmarks/env_throughput.py --n 1 64 1024 4096 16384 # GPU
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import pathlib
import platform
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from brax import envs as brax_envs  # noqa: E402

import envs  # noqa: E402


def build(name):
    if name == "brax_ant":
        return brax_envs.get_environment("ant", backend="mjx")
    return envs.make(name)


def measure(env, n, steps, repeats):
    def run(key):
        s = jax.vmap(env.reset)(jax.random.split(key, n))

        def body(carry, t):
            s, k = carry
            k, ka = jax.random.split(k)
            a = jax.random.uniform(ka, (n, env.action_size), minval=-1, maxval=1)
            s = jax.vmap(env.step)(s, a)
            return (s, k), ()
        (s, _), _ = jax.lax.scan(body, (s, key), jnp.arange(steps))
        return s.obs
    f = jax.jit(run)
    t0 = time.perf_counter()
    jax.block_until_ready(f(jax.random.PRNGKey(0)))
    compile_s = time.perf_counter() - t0
    best = float("inf")
    for r in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(f(jax.random.PRNGKey(r + 1)))
        best = min(best, time.perf_counter() - t0)
    return {"n": n, "steps": steps, "steps_per_s": n * steps / best, "run_s": best, "compile_s": compile_s}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, nargs="+", default=[1, 64, 1024], help="numbers of parallel envs")
    p.add_argument("--envs", nargs="+", default=["point_star", "ant_star", "brax_ant"])
    p.add_argument("--steps", type=int, default=100, help="env steps per timed scan")
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--no-record", action="store_true", help="do not write JSON / RESULTS.md")
    a = p.parse_args(argv)
    dev = jax.devices()[0]
    machine = {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
               "nproc": os.cpu_count(), "jax": jax.__version__, "device": f"{dev.platform}:{dev.device_kind}"}
    results = {}
    for name in a.envs:
        env = build(name)
        results[name] = []
        for n in a.n:
            r = measure(env, n, a.steps, a.repeats)
            results[name].append(r)
            print(f"{name:10s} N={n:6d}  {r['steps_per_s']:12.0f} steps/s  compile {r['compile_s']:.1f}s", flush=True)
    if a.no_record:
        return results
    date = datetime.datetime.now().strftime("%Y-%m-%d")
    cmd = "python benchmarks/env_throughput.py " + " ".join(argv if argv is not None else sys.argv[1:])
    out = HERE / "results" / f"env_throughput-{date}.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps({"date": date, "machine": machine, "command": cmd, "results": results}, indent=1))
    md = HERE / "RESULTS.md"
    if not md.exists():
        md.write_text("# Benchmark results\n\nOne line per run: date | machine | command | numbers "
                      "(steps/s at each N, compile seconds in brackets).\n\n")
    nums = "; ".join(f"{name}: " + ", ".join(f"N={r['n']} {r['steps_per_s']:.0f} ({r['compile_s']:.0f}s)" for r in rs)
                     for name, rs in results.items())
    mach = f"{machine['processor']}/{machine['nproc']} cores/{machine['device']}"
    with md.open("a") as fh:
        fh.write(f"- {date} | {mach} | `{cmd.strip()}` | {nums}\n")
    print(f"wrote {out} and a line in {md}")
    return results


if __name__ == "__main__":
    main()
