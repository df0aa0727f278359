"""Metrics of a fixed set of small runs, to show that a refactor changes no result.

Every method and density branch of the trainer, the history snapshots, the VAE, the baselines and
the CLI's epoch loop, each on a small config with a fixed seed, on a CPU:

    python -m tests.fingerprint --out /tmp/before.npz          # on the old commit
    python -m tests.fingerprint --compare /tmp/before.npz      # on the new one: bitwise equal?
    python -m tests.fingerprint --compare /tmp/before.npz --renamed q_mean=critic_value

Exit status 1 when a metric differs (it names the run and the metric).
"""
from __future__ import annotations

import argparse
import contextlib
import io
import sys
import tempfile
from pathlib import Path

import jax
import numpy as np

SMALL = {"train.total_env_steps": 1500, "train.steps_per_epoch": 500, "train.learning_starts": 500,
         "train.num_envs": 4, "train.batch_size": 32, "train.updates_per_env_step": 0.25,
         "sac.hidden": (16, 16), "smm.disc_hidden": (16, 16)}
RUNS = {   # name: (env, method, overrides)
    "point_smm": ("point_star", "smm", {}),
    "point_smm_history": ("point_star", "smm", {"smm.history_prob": 0.5,
                                                "smm.history_sampling": "exponential"}),
    "point_sac": ("point_star", "sac", {}),
    "point_count": ("point_star", "count", {}),
    "point_pseudocount_vae": ("point_star", "pseudocount", {}),
    "point_pseudocount_hist": ("point_star", "pseudocount", {"density.kind": "histogram"}),
    "point_icm": ("point_star", "icm", {}),
    "point_smm_vae_twinq": ("point_star", "smm", {"density.kind": "vae",
                                                  "sac.variant": "twin_q", "sac.learn_alpha": True,
                                                  "train.warmup_actions": "uniform"}),
    "two_state_smm": ("two_state", "smm", {}),
    "bandit_smm": ("bandit", "smm", {}),
}


def runs() -> dict[str, np.ndarray]:
    import envs
    from smm_jax import default_config, make_train, override

    out = {}
    for name, (env, method, extra) in RUNS.items():
        cfg = override(default_config(env, method), {**SMALL, **extra})
        _, m = jax.jit(make_train(cfg, envs.make(env)))(jax.random.key(7))
        out.update({f"{name}/{k}": np.asarray(v) for k, v in m.items()})
    out.update(cli_run())
    return out


def cli_run() -> dict[str, np.ndarray]:
    """The CLI's epoch-by-epoch loop with 2 vmapped seeds: metrics.jsonl's numbers."""
    import json

    from smm_jax.cli import main

    with tempfile.TemporaryDirectory() as d:
        sets = sum((["--set", f"{k}={json.dumps(list(v) if isinstance(v, tuple) else v)}"]
                    for k, v in SMALL.items()), [])
        with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
            rc = main(["train", "--seeds", "2", "--out", f"{d}/run", "--no-plot"] + sets)
        if rc != 0:
            raise SystemExit(f"fingerprint: the CLI run failed (exit {rc})")
        rows = [json.loads(line) for line in Path(f"{d}/run/metrics.jsonl").read_text().splitlines()]
    keys = sorted({k for r in rows for k in r})
    return {f"cli/{k}": np.asarray([r[k] for r in rows], dtype=np.float64) for k in keys}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--out", help="write the metrics here (.npz)")
    g.add_argument("--compare", help="compare with metrics written by --out")
    p.add_argument("--renamed", nargs="*", default=[], metavar="OLD=NEW",
                   help="metrics renamed since the --out run (e.g. q_mean=critic_value)")
    a = p.parse_args(argv)
    now = runs()
    if a.out:
        np.savez(a.out, **now)
        print(f"wrote {len(now)} metrics of {len(RUNS) + 1} runs to {a.out}")
        return 0
    before = dict(np.load(a.compare))
    renames = dict(r.split("=", 1) for r in a.renamed)
    before = {"/".join(k.split("/")[:-1] + [renames.get(k.split("/")[-1], k.split("/")[-1])]): v
              for k, v in before.items()}
    bad = [k for k in sorted(set(before) | set(now)) if k not in before or k not in now
           or before[k].shape != now[k].shape or not np.array_equal(before[k], now[k], equal_nan=True)]
    for k in bad:
        print(f"differs: {k}" + ("" if k in before and k in now else " (missing on one side)"))
    print(f"{len(now) - len(bad)} of {len(now)} metrics bitwise equal" if bad else
          f"all {len(now)} metrics of {len(RUNS) + 1} runs bitwise equal")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
