"""Updates/s of SAC, SMM with the VAE and SMM with the histogram at the released code's settings,
against the released code's recorded rates on this machine.

Settings, as the release runs the star maze: point_star, K = 4 (SMM), SAC v1 (Q + V) with 300x300
networks and d 300x300, batch 128, one gradient update per env step (point_star's defaults: N = 8
envs, 8 updates per vector step), the release's VAE (2 x 150 per side, a 128-d code). The
released PyTorch code is not run here (no torch in this venv): its rates are the ones recorded on
the same 2-core VM with torch on 2 threads and its own StarEnv (``RELEASED``); the rate of ours
is env steps/s = updates/s at one update per env step.

Each (tree, method) runs in a worker process of its own (``benchmarks.ab_trees``' worker), all
compiled first, then their epochs timed round by round in a shuffled order, so the machine's
drift falls on all alike; ``--trees`` compares source trees (an older commit exported with
``git archive``) side by side in the same rounds. Best and median epoch rates are reported, and
ratios to the release's rate.

    python -m benchmarks.vs_released --rounds 6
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

# The released code's updates/s on the 2-core AMD EPYC VM (torch, 2 threads, its StarEnv, the
# settings above); SMM with the histogram is not a configuration the release runs.
RELEASED = {"sac": 65.0, "smm_vae": 33.0, "smm_histogram": None}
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
    p.add_argument("--rounds", type=int, default=6, help="timed epochs of each (tree, method)")
    p.add_argument("--steps-per-epoch", type=int, default=400, help="env steps (= updates) per timed epoch")
    add_record_option(p)
    a = p.parse_args(argv)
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
            runs.append((t, name))
            jobs.append((t, spec, f"{name} of {t}"))
    ready, times, load_before = run_interleaved(jobs, a.rounds)
    load = (load_before, os.getloadavg()[0])    # a shared machine: what else ran beside the rounds
    res = {"steps_per_epoch": spe, "rounds": a.rounds, "released_updates_per_s": RELEASED, "load_1min": load,
           "runs": []}
    parts = []
    for (t, name), r, ts in zip(runs, ready, times):
        best, median = spe / min(ts), spe / statistics.median(ts)
        rel = RELEASED[name]
        run = {"tree": str(t), "commit": _commit(t), "method": name, **r, "epoch_s": ts,
               "best_updates_per_s": best, "median_updates_per_s": median,
               "median_vs_released": median / rel if rel else None}
        res["runs"].append(run)
        vs = f" = {median / rel:.2f}x released {rel:.0f}" if rel else ""
        print(f"{run['commit']:>16s} {name:14s} best {best:6.1f} median {median:6.1f} updates/s{vs}",
              flush=True)
        parts.append(f"{run['commit']} {name} {best:.0f}/{median:.0f}"
                     + (f" ({median / rel:.2f}x)" if rel else ""))
    summary = (f"point_star, 1 update/env step (N=8), batch 128, 300x300 SAC v1 and d, K=4, {a.rounds} "
               "interleaved "
               f"rounds of {spe} updates, 1-min load {load[0]:.1f} before / {load[1]:.1f} after the rounds, "
               "best/median updates/s (median x the release's recorded "
               f"SAC {RELEASED['sac']:.0f} / SMM-VAE {RELEASED['smm_vae']:.0f}): " + ", ".join(parts))
    print(summary)
    if not a.no_record:
        record("vs_released", res, summary)
    return res


if __name__ == "__main__":
    main()
