"""How close one update runs to what its arithmetic allows on this machine.

For SAC, SMM with the VAE and SMM with the histogram at ``benchmarks.vs_released``'s settings
(point_star, K = 4, SAC v1 300x300, d 300x300, the release's VAE, batch 128), it reports:

- the floating-point operations of one update, from XLA's cost analysis of the update's parts
  compiled alone, the same functions the trainer calls: SAC's step, q's fit (the VAE's step and its
  scores), d's fit. (XLA counts a loop's body once, so the trainer's scanned update cannot be asked.)
- the trainer's updates/s (epochs of one update per env step, methods timed in alternating rounds),
  and the GFLOP/s that makes;
- two reference rates measured in the same run: a dependent chain of the update's commonest
  matmul, (batch, 300) x (300, 300) (a rate its layers can run at; the update's independent ops
  can overlap on several cores, so an update may beat it), and a large square matmul, the machine's
  dense rate. ``ceiling`` is the updates/s an update would reach if all its flops ran at the dense
  rate, with nothing else to do.

    python -m benchmarks.roofline --rounds 6
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import add_record_option, machine, record
from benchmarks.vs_released import METHODS
from smm_jax import default_config, make_train, override
from smm_jax.density import make_density
from smm_jax.discriminator import discriminator_of
from smm_jax.env_spec import spec_of
from smm_jax.sac import Batch, make_sac
from smm_jax.train import make_env, warmup_steps


def flops(fn, *args) -> float:
    ca = jax.jit(fn).lower(*args).compile().cost_analysis()
    ca = ca[0] if isinstance(ca, (list, tuple)) else ca
    return float(ca.get("flops", 0.0))


def update_flops(cfg) -> dict:
    """Flops of one update's parts, each compiled alone on a batch of zeros."""
    env = make_env(cfg)
    spec = spec_of(cfg, env)
    K, B, c = cfg.smm.num_skills, cfg.train.batch_size, cfg.smm
    obs, act = spec.observation_size, env.action_size
    key = jax.random.key(0)
    s, z = jnp.zeros((B, obs)), jnp.zeros((B,), jnp.int32)
    sac = make_sac(cfg.sac, obs, act, K)
    batch = Batch(s, jax.nn.one_hot(z, K), jnp.zeros((B, act)), jnp.zeros(B), s, jnp.zeros(B))
    out = {"sac": flops(sac.update, sac.init(key), batch, key)}
    if c.num_skills > 1:
        d = discriminator_of(cfg, spec)
        out["d"] = flops(d.fit, d.init(key), s, z)
    if cfg.density.kind == "vae":
        q = make_density(cfg, spec, K)
        eps = q.noise(key, 1, B)[0]
        out["q"] = flops(lambda st, s, z, e: q.fit(st, None, s, z, e)[:2], q.init(key), s, z, eps)
    return out


def matmul_rate(m: int, k: int, n: int, reps: int) -> float:
    """GFLOP/s of a dependent chain of (m, k) x (k, n) matmuls (n = k), best of three."""
    w = jax.random.normal(jax.random.key(1), (k, n)) / k ** 0.5
    x = jax.random.normal(jax.random.key(2), (m, k))
    chain = jax.jit(lambda x, w: jax.lax.fori_loop(0, reps, lambda i, x: jnp.tanh(x @ w), x))
    jax.block_until_ready(chain(x, w))
    best = float("inf")
    for _ in range(3):
        t = time.perf_counter()
        jax.block_until_ready(chain(x, w))
        best = min(best, time.perf_counter() - t)
    return 2.0 * m * k * n * reps / best / 1e9


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    p.add_argument("--rounds", type=int, default=6, help="timed epochs of each method")
    p.add_argument("--steps-per-epoch", type=int, default=400, help="env steps (= updates) per timed epoch")
    add_record_option(p)
    a = p.parse_args(argv)
    spe, runs = a.steps_per_epoch, {}
    for name in a.methods:
        method, sets = METHODS[name]
        cfg = override(default_config("point_star", method),
                       {**sets, "train.steps_per_epoch": spe, "train.learning_starts": 1000})
        untimed = -(-warmup_steps(cfg) // spe) + 1
        cfg = override(cfg, {"train.total_env_steps": (untimed + a.rounds + 1) * spe})
        train = make_train(cfg)
        ts = train.init(jax.random.key(0))
        epoch = jax.jit(train.epoch).lower(ts).compile()
        for _ in range(untimed):
            ts, _ = jax.block_until_ready(epoch(ts))
        parts = update_flops(cfg)
        runs[name] = {"epoch": epoch, "ts": ts, "parts": parts, "flops": sum(parts.values()),
                      "updates_per_epoch": spe * cfg.train.updates_per_env_step, "rates": []}
    B = int(cfg.train.batch_size)
    layer = matmul_rate(B, 300, 300, 2000)
    dense = matmul_rate(1024, 1024, 1024, 20)   # before the rounds; the layer rate before and after
    for _ in range(a.rounds):              # alternating rounds: the VM's drift falls on all alike
        for r in runs.values():
            t = time.perf_counter()
            r["ts"], _ = jax.block_until_ready(r["epoch"](r["ts"]))
            r["rates"].append(r["updates_per_epoch"] / (time.perf_counter() - t))
    layer = (layer + matmul_rate(B, 300, 300, 2000)) / 2   # before and after the rounds
    results, lines = {"layer_gflops": layer, "dense_gflops": dense, "methods": {}}, []
    print(f"{machine()}\nmatmul ({B}, 300) x (300, 300): {layer:.0f} GFLOP/s; 1024^3: {dense:.0f} GFLOP/s")
    for name, r in runs.items():
        rate = statistics.median(r["rates"])
        gf = rate * r["flops"] / 1e9
        ceiling = dense * 1e9 / r["flops"]
        parts = ", ".join(f"{k} {v / 1e6:.0f}" for k, v in r["parts"].items())
        results["methods"][name] = {"flops": r["flops"], "parts": r["parts"], "updates_per_s": r["rates"],
                                    "median": rate, "gflops": gf, "ceiling": ceiling}
        line = (f"{name}: {r['flops'] / 1e6:.0f} MFLOP per update ({parts}), {rate:.0f} updates/s, "
                f"{gf:.0f} GFLOP/s = {gf / layer:.0%} of the layer rate, {gf / dense:.0%} of the dense rate, "
                f"ceiling {ceiling:.0f} updates/s")
        print(line)
        lines.append(line)
    if not a.no_record:
        record("roofline", results, f"point_star, vs_released's settings, {a.rounds} rounds of {spe} "
               f"updates; matmul ({B}, 300) x (300, 300) {layer:.0f} GFLOP/s, 1024^3 {dense:.0f} GFLOP/s; "
               + "; ".join(lines))


if __name__ == "__main__":
    main()
