"""Seed scaling: the full trainer (SMM K=4, histogram q, discriminator d) over S seeds as one
program (``jax.vmap(train.init)`` and ``vmap_epoch(train.epoch)``, as the CLI's ``--seeds`` runs
them). Reports total env steps/s and gradient updates/s over all seeds, seconds per seed-epoch, the
speed-up over the first S, and the time 1M env steps per seed would take at that rate, all in one
process.

The env's default config (``--set key=value`` overrides it, as ``smm-jax train --set``) with
learning_starts = one batch, so every timed epoch (after the first, which compiles) updates.

    python -m benchmarks.seed_scaling --seeds 1 4 --set train.steps_per_epoch=800    # CPU
    python -m benchmarks.seed_scaling --seeds 1 64 --set train.num_envs=16 \\
        train.updates_per_env_step=0.0625 train.steps_per_epoch=1024               # GPU: the 40x target
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import jax

from benchmarks.common import add_record_option, parse_sets, record
from smm_jax import default_config, make_train, override, vmap_epoch


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 4, 8])
    p.add_argument("--env", default="point_star")
    p.add_argument("--repeats", type=int, default=2, help="timed epochs after the compiling one")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                   help="config overrides, as smm-jax train --set")
    add_record_option(p)
    return p


def main(argv=None):
    a = parser().parse_args(argv)
    cfg = override(default_config(a.env, "smm"), {"smm.num_skills": 4, "density.kind": "histogram",
                                                  **parse_sets(a.set)})
    cfg = override(cfg, {"train.learning_starts": cfg.train.batch_size,
                         "train.total_env_steps": (a.repeats + 2) * cfg.train.steps_per_epoch})
    train = make_train(cfg)
    spe = cfg.train.steps_per_epoch
    ups = spe // cfg.train.num_envs * cfg.train.updates_per_vector_step
    res = {"env": a.env, "num_envs": cfg.train.num_envs,
           "updates_per_step": cfg.train.updates_per_vector_step,
           "batch_size": cfg.train.batch_size, "hidden": list(cfg.sac.hidden), "steps_per_epoch": spe,
           "runs": []}
    for s in a.seeds:
        keys = jax.random.split(jax.random.key(0), s)
        ts = jax.jit(jax.vmap(train.init))(keys)
        t0 = time.perf_counter()
        epoch = jax.jit(vmap_epoch(train.epoch)).lower(ts).compile()
        compile_s = time.perf_counter() - t0
        ts, _ = jax.block_until_ready(epoch(ts))
        best = float("inf")
        for _ in range(a.repeats):
            t0 = time.perf_counter()
            ts, _ = jax.block_until_ready(epoch(ts))
            best = min(best, time.perf_counter() - t0)
        r = {"seeds": s, "env_steps_per_s": s * spe / best, "updates_per_s": s * ups / best,
             "seconds_per_seed_epoch": best / s, "epoch_s": best, "compile_s": compile_s,
             "projected_s_for_1M_env_steps_per_seed": 1e6 / (spe / best)}
        res["runs"].append(r)
        one = res["runs"][0]
        r["speedup_vs_first"] = r["env_steps_per_s"] / one["env_steps_per_s"]   # total throughput ratio
        print(f"S={s:4d} {r['env_steps_per_s']:9.0f} env steps/s {r['updates_per_s']:8.0f} upd/s "
              f"{r['seconds_per_seed_epoch']:.3f} s/seed-epoch, {r['speedup_vs_first']:.1f}x "
              f"(compile {compile_s:.1f} s)", flush=True)
        del ts, epoch
    base = res["runs"][0]
    summary = (f"{a.env} SMM K=4 N={cfg.train.num_envs} utd {cfg.train.updates_per_vector_step}/step "
               f"{cfg.sac.hidden[0]}x{cfg.sac.hidden[1]}: " + ", ".join(
                   f"S={r['seeds']} {r['env_steps_per_s']:.0f} steps/s "
                   f"({r['env_steps_per_s'] / base['env_steps_per_s']:.1f}x"
                   f" S={base['seeds']}, {r['seconds_per_seed_epoch'] * 1000:.0f} ms/seed-epoch, 1M steps "
                   "each in "
                   f"{r['projected_s_for_1M_env_steps_per_seed']:.0f} s)" for r in res["runs"]))
    print(summary)
    if not a.no_record:
        record("seed_scaling", res, summary)
    return res


if __name__ == "__main__":
    main()
