"""Updates/s of SAC, SMM with the VAE and SMM with the histogram at the released code's settings,
side by side with the released PyTorch code itself.

Settings, as the release runs the star maze: point_star, K = 4 (SMM), SAC v1 (Q + V) with 300x300
networks and d 300x300, batch 128, one gradient update per env step (point_star's defaults: N = 8
envs, 8 updates per vector step), the release's VAE (2 x 150 per side, a 128-d code). The rate of
ours is env steps/s = updates/s at one update per env step.

``--released PYTHON TREE`` adds the released code (RLAgent/state-marginal-matching, exported to
TREE, run by an interpreter with torch, gym and Box2D: benchmarks/README.md says how) through
``benchmarks/released_worker.py``: its own StarEnv and training step, SAC and SMM with its VAE,
torch on ``--released-threads`` threads (each count a worker of its own; OMP_WAIT_POLICY=PASSIVE,
since OpenMP's spinning threads stall when another process holds a core). Ratios are then to the
release's fastest setting measured in the same rounds. Without it, the ratios are to the rates
recorded once on this VM (``RECORDED``), which say little on a VM whose speed drifts.

Each (tree, method) and each release setting runs in a worker process of its own, all built first,
then their epochs timed round by round in a shuffled order, so the machine's drift falls on all
alike; ``--trees`` compares source trees (an older commit exported with ``git archive``) side by
side in the same rounds. Best and median epoch rates are reported, and ratios of the medians.

    python -m benchmarks.vs_released --rounds 8 --released /work/release-venv/bin/python /work/release
    mkdir -p .ab/OLD && git archive OLD smm_jax envs | tar -x -C .ab/OLD && echo OLD > .ab/OLD/COMMIT
    python -m benchmarks.vs_released --trees . .ab/OLD --rounds 6
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.ab_trees import _commit, run_interleaved
from benchmarks.common import add_record_option, record

# The released code's updates/s recorded once on the 2-core AMD EPYC VM (torch, 2 threads, its
# StarEnv); SMM with the histogram is not a configuration the release runs.
RECORDED = {"sac": 65.0, "smm_vae": 33.0, "smm_histogram": None}
WORKER = Path(__file__).resolve().parent / "released_worker.py"
METHODS = {   # name: (method, overrides on point_star's defaults)
    "sac": ("sac", {}),
    "smm_vae": ("smm", {"density.kind": "vae"}),
    "smm_histogram": ("smm", {"density.kind": "histogram"}),
}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--trees", nargs="+", default=["."], metavar="DIR",
                   help="folders holding smm_jax/ and envs/ (default: this one); the first is the base of "
                        "the ratios")
    p.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    p.add_argument("--released", nargs=2, metavar=("PYTHON", "TREE"),
                   help="run the released code beside ours: an interpreter with torch, gym and Box2D, and "
                        "the release's exported source tree")
    p.add_argument("--released-threads", nargs="+", type=int, default=[1, 2], metavar="N",
                   help="torch threads of the release's workers, one worker per count (default 1 2)")
    p.add_argument("--rounds", type=int, default=6, help="timed epochs of each (tree, method)")
    p.add_argument("--steps-per-epoch", type=int, default=400, help="env steps (= updates) per timed epoch")
    add_record_option(p)
    a = p.parse_args(argv)
    if a.released and not (Path(a.released[1]) / "train.py").is_file():
        p.error(f"--released: {a.released[1]} holds no train.py (the release's exported tree)")
    trees = [Path(t).resolve() for t in a.trees]
    spe, learning_starts = a.steps_per_epoch, 1000
    untimed = -(-learning_starts // spe) + 1     # the warm-up epochs and the first with updates
    runs, jobs = [], []
    for t in trees:
        for name in a.methods:
            method, sets = METHODS[name]
            sets = {**sets, "train.steps_per_epoch": spe, "train.learning_starts": learning_starts,
                    "train.total_env_steps": (a.rounds + untimed + 1) * spe}
            spec = json.dumps({"method": method, "set": sets, "seeds": 0, "untimed_epochs": untimed})
            runs.append((_commit(t), name))
            jobs.append((t, spec, f"{name} of {t}"))
    for n in a.released_threads if a.released else []:
        for name in [m for m in a.methods if RECORDED[m]]:
            spec = json.dumps({"method": name, "steps_per_epoch": spe, "learning_starts": learning_starts,
                               "threads": n, "omp_wait_policy": "PASSIVE"})
            runs.append((f"released-{n}t", name))
            jobs.append((a.released[1], spec, f"{name} of the release, {n} threads",
                         [a.released[0], str(WORKER), a.released[1], spec]))
    ready, times, load_before = run_interleaved(jobs, a.rounds)
    load = (load_before, os.getloadavg()[0])    # a shared machine: what else ran beside the rounds
    rate = [{"best": spe / min(ts), "median": spe / statistics.median(ts)} for ts in times]
    base = dict(RECORDED)
    if a.released:      # the release's fastest setting in these rounds
        for name in RECORDED:
            got = [r["median"] for (who, m), r in zip(runs, rate) if who.startswith("released") and m == name]
            base[name] = max(got) if got else None
    res = {"steps_per_epoch": spe, "rounds": a.rounds, "released_measured": bool(a.released),
           "released_updates_per_s": base, "load_1min": load, "runs": []}
    parts = []
    for (who, name), r, ts, job, q in zip(runs, ready, times, jobs, rate):
        rel = None if who.startswith("released") else base[name]   # ours against the release
        res["runs"].append({"tree": str(job[0]), "commit": who, "method": name, **r, "epoch_s": ts,
                            "best_updates_per_s": q["best"], "median_updates_per_s": q["median"],
                            "median_vs_released": q["median"] / rel if rel else None})
        vs = f" = {q['median'] / rel:.2f}x released {rel:.0f}" if rel else ""
        print(f"{who:>16s} {name:14s} best {q['best']:6.1f} median {q['median']:6.1f} updates/s{vs}",
              flush=True)
        parts.append(f"{who} {name} {q['best']:.0f}/{q['median']:.0f}"
                     + (f" ({q['median'] / rel:.2f}x)" if rel else ""))
    against = ("the release's fastest setting in the same rounds" if a.released else
               f"the release's recorded SAC {RECORDED['sac']:.0f} / SMM-VAE {RECORDED['smm_vae']:.0f}")
    summary = (f"point_star, 1 update/env step (N=8), batch 128, 300x300 SAC v1 and d, K=4, {a.rounds} "
               f"interleaved rounds of {spe} updates, 1-min load {load[0]:.1f} before / {load[1]:.1f} "
               f"after the rounds, best/median updates/s (median x {against}): " + ", ".join(parts))
    print(summary)
    if not a.no_record:
        record("vs_released", res, summary)
    return res


if __name__ == "__main__":
    main()
