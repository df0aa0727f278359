"""How many of the CPU's cores XLA:CPU puts to work on smm-jax's shapes (issue 9's CPU SAC-mode
target): why SAC mode on 2 cores runs at about brax SAC's speed, not 1.5x of it.

Measures, each in a fresh subprocess so its XLA_FLAGS / thread settings apply:
- one dense B x 256 x 256 matmul (B = 128, 256, 1024) through XLA, with Eigen's multi-threading
  on (the default) and off (``--xla_cpu_multi_thread_eigen=false``), and through numpy's BLAS
  (OpenBLAS) with 1 and with all threads: XLA's rate at the SAC batch (B = 128) against what one
  core and all cores can do;
- overlap: a scan whose body holds a matmul chain (in a ``lax.cond``, as the trainer's updates) and
  an independent elementwise chain (as the env step), against each alone: if XLA ran independent
  work on two cores at once, "both" would take about the longer part, not the sum;
- smm-jax SAC mode (``vs_brax_sac``'s settings: point_star, N=16, B=128, 256x256) env steps/s with
  Eigen's multi-threading on and off.

    python -m benchmarks.cpu_cores
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

ROOT = Path(__file__).resolve().parent.parent
ONE_THREAD_XLA = "--xla_cpu_multi_thread_eigen=false"
H = 256


def best_us(f, n: int, repeats: int = 5) -> float:
    f()
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            f()
        best = min(best, (time.perf_counter() - t0) / n)
    return 1e6 * best


def child_xla_dense(sizes):
    import jax
    import jax.numpy as jnp
    k = jax.random.key(0)
    f = jax.jit(lambda x, w: x @ w)
    out = {}
    for b in sizes:
        x, w = jax.random.normal(k, (b, H)), jax.random.normal(k, (H, H))
        out[str(b)] = best_us(lambda: f(x, w).block_until_ready(), 300)
    return out


def child_numpy_dense(sizes):
    import numpy as np
    rng = np.random.default_rng(0)
    out = {}
    for b in sizes:
        x, w = rng.standard_normal((b, H), np.float32), rng.standard_normal((H, H), np.float32)
        out[str(b)] = best_us(lambda: x @ w, 1000)
    return out


def child_overlap(iters: int = 200):
    import jax
    import jax.numpy as jnp
    k = jax.random.key(0)
    w = jax.random.normal(k, (4, H, H)) * 0.05
    x0, e0 = jax.random.normal(k, (128, H)), jax.random.normal(k, (16, 64))

    def mm(x):   # the "updates": a chain of 4 dense layers, behind a cond as in the trainer
        for i in range(4):
            x = jnp.tanh(x @ w[i])
        return x

    def el(e):   # the "env step": a chain of small elementwise ops
        return jax.lax.fori_loop(0, 60, lambda i, e: jnp.sin(e) * 1.01 + jnp.cos(e), e)

    def cond_mm(x):
        return jax.lax.cond(x[0, 0] < 100.0, mm, lambda x: x, x)

    bodies = {"both": lambda x, e: (cond_mm(x), el(e)), "matmuls": lambda x, e: (cond_mm(x), e),
              "elementwise": lambda x, e: (x, el(e))}
    out = {}
    for name, body in bodies.items():
        f = jax.jit(lambda c, body=body: jax.lax.scan(lambda c, _: (body(*c), None), c, None, length=iters)[0])
        out[name] = best_us(lambda: jax.block_until_ready(f((x0, e0))), 1) / iters
    return out


def child_sac_mode(epochs: int):
    from benchmarks.vs_brax_sac import build_env, run_smm
    a = argparse.Namespace(num_envs=16, batch_size=128, hidden=256, updates_per_step=1, steps_per_epoch=8192,
                           epochs=epochs, learning_starts=1024)
    env, extra, _ = build_env("point_star")
    return run_smm(env, "sac", 1, a, extra)["env_steps_per_s"]


def in_child(what: str, env: dict, *args) -> dict:
    """Runs ``child_<what>(*args)`` in a fresh python with ``env`` added to the environment."""
    code = (f"import json, sys; sys.path.insert(0, {str(ROOT)!r}); from benchmarks import cpu_cores; "
            f"print('RESULT', json.dumps(cpu_cores.child_{what}(*{args!r})))")
    proc = subprocess.run([sys.executable, "-c", code], env={**os.environ, **env}, cwd=ROOT,
                          capture_output=True, text=True)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        raise SystemExit(f"cpu_cores: child {what} ({env}) failed:\n{proc.stderr[-3000:]}")
    return json.loads(lines[-1][len("RESULT "):])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", type=int, nargs="+", default=[128, 256, 1024], help="batch rows B of the dense layer")
    p.add_argument("--sac-epochs", type=int, default=3, help="timed epochs of SAC mode (0: skip it)")
    a = p.parse_args(argv)
    from benchmarks.common import record
    cores = os.cpu_count()
    flops = {str(b): 2 * b * H * H for b in a.sizes}

    def rate(us):
        return {b: flops[b] / (t * 1e3) for b, t in us.items()}   # GFLOP/s

    res = {"cpu_cores": cores, "hidden": H,
           "xla_dense_us": in_child("xla_dense", {}, a.sizes),
           "xla_dense_one_thread_us": in_child("xla_dense", {"XLA_FLAGS": ONE_THREAD_XLA}, a.sizes),
           "numpy_dense_one_thread_us": in_child("numpy_dense", {"OPENBLAS_NUM_THREADS": "1",
                                                                 "OMP_NUM_THREADS": "1"}, a.sizes),
           "numpy_dense_all_threads_us": in_child("numpy_dense", {"OPENBLAS_NUM_THREADS": str(cores),
                                                                  "OMP_NUM_THREADS": str(cores)}, a.sizes),
           "overlap_us_per_iter": in_child("overlap", {})}
    for k in [k for k in res if k.endswith("_us")]:
        res[k.replace("_us", "_gflops")] = rate(res[k])
    ov = res["overlap_us_per_iter"]
    res["overlap_both_over_sum"] = ov["both"] / (ov["matmuls"] + ov["elementwise"])
    if a.sac_epochs:
        res["sac_mode_env_steps_per_s"] = in_child("sac_mode", {}, a.sac_epochs)
        res["sac_mode_one_thread_env_steps_per_s"] = in_child("sac_mode", {"XLA_FLAGS": ONE_THREAD_XLA},
                                                              a.sac_epochs)
        res["sac_mode_multi_over_one_thread"] = (res["sac_mode_env_steps_per_s"]
                                                 / res["sac_mode_one_thread_env_steps_per_s"])
    b0 = str(a.sizes[0])
    g = {k: res[k][b0] for k in ("xla_dense_gflops", "xla_dense_one_thread_gflops", "numpy_dense_one_thread_gflops",
                                  "numpy_dense_all_threads_gflops")}
    summary = (f"dense {b0}x{H}x{H} GFLOP/s: XLA {g['xla_dense_gflops']:.0f} (one thread "
               f"{g['xla_dense_one_thread_gflops']:.0f}), OpenBLAS one thread {g['numpy_dense_one_thread_gflops']:.0f}, "
               f"{cores} threads {g['numpy_dense_all_threads_gflops']:.0f}; at B={a.sizes[-1]}: XLA "
               f"{res['xla_dense_gflops'][str(a.sizes[-1])]:.0f}, OpenBLAS {cores} threads "
               f"{res['numpy_dense_all_threads_gflops'][str(a.sizes[-1])]:.0f}; overlap: matmuls "
               f"{ov['matmuls']:.0f} + elementwise {ov['elementwise']:.0f} us, both in one scan body {ov['both']:.0f} us "
               f"({res['overlap_both_over_sum']:.2f}x the sum)")
    if a.sac_epochs:
        summary += (f"; SAC mode {res['sac_mode_env_steps_per_s']:.0f} env steps/s, with Eigen on one thread "
                    f"{res['sac_mode_one_thread_env_steps_per_s']:.0f} ({res['sac_mode_multi_over_one_thread']:.2f}x)")
    print(summary)
    record("cpu_cores", res, summary)
    return res


if __name__ == "__main__":
    main()
