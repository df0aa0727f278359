"""Interleaved A/B of whole source trees of smm-jax (two commits, say) on one config: each tree's
trainer is compiled in a worker process of its own (that tree first on ``sys.path``), then their
epochs are timed round by round in a shuffled order, so a machine's drift falls on all of them
alike (separate runs one after the other read a shared machine's drift as a difference). The first
tree is the base of the ratios. A change is A/B'd as the package it lands in, with no benchmark-only
copy of the old code: export the old commit's ``smm_jax`` and ``envs`` into a folder.

    mkdir -p .ab/OLD && git archive OLD smm_jax envs | tar -x -C .ab/OLD && echo OLD > .ab/OLD/COMMIT
    python -m benchmarks.ab_trees --trees . .ab/OLD --preset smm
    python -m benchmarks.ab_trees --trees . .ab/OLD --preset million --seeds 8 --rounds 4   # GPU

Presets (point_star): ``sac`` and ``smm`` are vs_brax_sac's settings (N=16, batch 128, 256x256, 1
update per vector step; K=1, and K=4 with histogram q and d); ``million`` is million_steps' (K=4,
N=128, 1 update per env step, 300x300, replay 1M); ``scaling`` is seed_scaling's GPU config (N=16,
1 update per vector step, 1024 steps per epoch); ``default`` is point_star's own defaults (what
``smm-jax train`` runs: N=8, one update per env step). ``--seeds S`` vmaps S seeds (``vmap_epoch``);
``--set key=value ...`` overrides the preset.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import statistics
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import add_record_option, parse_sets, record
from benchmarks.million_steps import million_sets
from smm_jax import default_config, override
from smm_jax.train import warmup_steps

SMALL = {"density.kind": "histogram", "train.num_envs": 16, "train.updates_per_env_step": 1 / 16,
         "train.batch_size": 128, "sac.hidden": [256, 256], "smm.disc_hidden": [256, 256],
         "train.steps_per_epoch": 8192, "train.learning_starts": 1024}
PRESETS = {   # name: (method, config overrides)
    "sac": ("sac", {**SMALL, "smm.num_skills": 1}),
    "smm": ("smm", {**SMALL, "smm.num_skills": 4}),
    "million": ("smm", million_sets(128)),
    "default": ("smm", {"train.steps_per_epoch": 2000}),   # point_star's defaults
    "scaling": ("smm", {"smm.num_skills": 4, "density.kind": "histogram", "train.num_envs": 16,
                        "train.updates_per_env_step": 1 / 16, "train.steps_per_epoch": 1024,
                        "train.learning_starts": 128}),
}

WORKER = r"""
import json, sys, time
tree, spec = sys.argv[1], json.loads(sys.argv[2])
sys.path.insert(0, tree)
import jax
import smm_jax
from smm_jax import default_config, make_train, override
from smm_jax.train import vmap_epoch
assert smm_jax.__file__.startswith(tree), (smm_jax.__file__, tree)
cfg = override(default_config("point_star", spec["method"]), spec["set"])
train = make_train(cfg)
t0 = time.perf_counter()
if spec["seeds"]:
    ts = jax.block_until_ready(
        jax.jit(jax.vmap(train.init))(jax.random.split(jax.random.key(0), spec["seeds"])))
    t1 = time.perf_counter()
    epoch = jax.jit(vmap_epoch(train.epoch)).lower(ts).compile()
else:
    ts = jax.block_until_ready(jax.jit(train.init)(jax.random.key(0)))
    t1 = time.perf_counter()
    epoch = jax.jit(train.epoch).lower(ts).compile()
t2 = time.perf_counter()
for _ in range(spec["untimed_epochs"]):   # the warm-up (random actions, no updates) and the first epoch
    ts, m = jax.block_until_ready(epoch(ts))
print(json.dumps({"init_s": t1 - t0, "compile_s": t2 - t1, "first_epoch_s": time.perf_counter() - t2,
                  "package": smm_jax.__file__}), flush=True)
for line in sys.stdin:
    if line.strip() != "epoch":
        break
    t = time.perf_counter()
    ts, m = jax.block_until_ready(epoch(ts))
    print(json.dumps({"epoch_s": time.perf_counter() - t}), flush=True)
"""


def _commit(tree: Path) -> str:
    f = tree / "COMMIT"
    if f.exists():
        return f.read_text().strip()
    r = subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"], capture_output=True,
                       text=True)
    if r.returncode != 0:      # not a git checkout (a device's copy of the tree): its folder's name
        return tree.name
    dirty = subprocess.run(["git", "-C", str(tree), "status", "--porcelain", "--", "smm_jax", "envs"],
                           capture_output=True, text=True).stdout.strip()
    return r.stdout.strip() + ("+changes" if dirty else "")


def _reply(w, tree) -> dict:
    line = w.stdout.readline()
    if not line:
        sys.exit(f"ab_trees: the worker for {tree} stopped (exit {w.wait()}); its stderr is above")
    return json.loads(line)


def run_interleaved(jobs, rounds: int):
    """``jobs``: (tree, worker spec JSON, label), or (tree, spec, label, command) for a worker of
    another program that speaks the same protocol (the released code's: ``released_worker.py``).
    Each job gets a worker process; they compile one at a time (no compile overlaps another), then
    their epochs are timed round by round in a shuffled order, so the machine's drift falls on all
    alike. Returns (each worker's ready reply, its epoch times, the 1-minute load as the rounds
    began)."""
    workers, ready = [], []
    for tree, spec, label, *command in jobs:
        argv = command[0] if command else [sys.executable, "-c", WORKER, str(tree), spec]
        w = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        workers.append(w)
        ready.append(_reply(w, tree))
        print(f"compiled {label}: compile {ready[-1]['compile_s']:.1f} s", flush=True)
    times = [[] for _ in jobs]
    load = os.getloadavg()[0]      # a shared machine: what else runs beside the rounds
    order, rng = list(range(len(jobs))), random.Random(0)
    for _ in range(rounds):
        rng.shuffle(order)
        for i in order:
            workers[i].stdin.write("epoch\n")
            workers[i].stdin.flush()
            times[i].append(_reply(workers[i], jobs[i][0])["epoch_s"])
    for w in workers:
        w.stdin.close()
        w.wait()
    return ready, times, load


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--trees", nargs="+", required=True, metavar="DIR",
                   help="folders holding smm_jax/ and envs/; the first is the base of the ratios")
    p.add_argument("--preset", default="smm", choices=list(PRESETS))
    p.add_argument("--seeds", type=int, default=0, help="vmap this many seeds (vmap_epoch); 0: one unbatched "
                                                        "seed")
    p.add_argument("--rounds", type=int, default=6, help="timed epochs of each tree")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                   help="config overrides on top of the preset, as smm-jax train --set")
    add_record_option(p)
    return p


def main(argv=None):
    p = parser()
    a = p.parse_args(argv)
    trees = [Path(t).resolve() for t in a.trees]
    for t in trees:
        if not (t / "smm_jax" / "train.py").exists() or not (t / "envs").is_dir():
            p.error(f"--trees: {t} holds no smm_jax/train.py and envs/ (export a commit with git archive, "
                    "see --help)")
    method, sets = PRESETS[a.preset]
    sets = {**sets, **parse_sets(a.set)}
    spe = int(sets["train.steps_per_epoch"])
    # untimed: every epoch that holds warm-up steps (a short --set epoch can hold only warm-up), at least one
    untimed = max(1, -(-warmup_steps(override(default_config("point_star", method), sets)) // spe))
    sets["train.total_env_steps"] = (a.rounds + untimed + 1) * spe
    spec = json.dumps({"method": method, "set": sets, "seeds": a.seeds, "untimed_epochs": untimed})
    ready, times, _ = run_interleaved([(t, spec, str(t)) for t in trees], a.rounds)
    res = {"preset": a.preset, "method": method, "set": sets, "seeds": a.seeds, "rounds": a.rounds,
           "trees": []}
    parts = []
    for t, r, ts in zip(trees, ready, times):
        run = {"tree": str(t), "commit": _commit(t), **r, "epoch_s": ts,
               "best_env_steps_per_s_per_seed": spe / min(ts),
               "median_env_steps_per_s_per_seed": spe / statistics.median(ts),
               "best_vs_base": min(times[0]) / min(ts),
               "median_vs_base": statistics.median(times[0]) / statistics.median(ts)}
        res["trees"].append(run)
        print(f"{run['commit']:>16s} best {run['best_env_steps_per_s_per_seed']:8.0f} median "
              f"{run['median_env_steps_per_s_per_seed']:8.0f} env steps/s per seed = "
              f"{run['best_vs_base']:.3f}x / "
              f"{run['median_vs_base']:.3f}x base, compile {r['compile_s']:.1f} s, init {r['init_s']:.1f} s",
              flush=True)
        parts.append(f"{run['commit']} "
                     f"{run['best_env_steps_per_s_per_seed']:.0f}/{run['median_env_steps_per_s_per_seed']:.0f}"
                     + (f" ({run['best_vs_base']:.3f}x/{run['median_vs_base']:.3f}x)"
                        if run is not res["trees"][0] else "")
                     + f" compile {r['compile_s']:.1f} s")
    overrides = ", --set " + " ".join(a.set) if a.set else ""
    summary = (f"preset {a.preset} ({method}{overrides}), {a.seeds or 1} seed(s), {a.rounds} interleaved "
               "rounds, "
               f"best/median env steps/s per seed (x the first tree): " + ", ".join(parts))
    print(summary)
    if not a.no_record:
        record("ab_trees", res, summary)
    return res


if __name__ == "__main__":
    main()
