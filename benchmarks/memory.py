"""Memory of the trainer: the TrainState pytree (per field) and the replay buffer's bytes per
transition, for the default point_star config and a 1M-env-step run, for 1 seed and 64 vmapped.

Sizes come from jax.eval_shape (nothing allocated), so they hold on any device. With --run, each
config is also initialised and run for --epochs epochs in a fresh process, with the epoch donating
its input state as the CLI does, and the device's ``memory_stats()`` peak_bytes_in_use is reported
(GPU; CPU has no memory_stats: null) next to the process's peak resident memory (ru_maxrss: on a
CPU that holds the states, plus the runtime and the compiler's own peak). ``--no-donate`` also
runs every config without donation (the epoch copies its input state, so two states are live).

    python -m benchmarks.memory                 # sizes only
    python -m benchmarks.memory --run --no-donate --seeds 1 8   # plus measured peaks, donated or not
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import jax
import numpy as np

from benchmarks.common import add_record_option, record
from smm_jax import default_config, make_train, override, vmap_epoch


def nbytes(tree) -> int:
    return int(sum(np.prod(x.shape) * x.dtype.itemsize for x in jax.tree.leaves(tree)))


def peak_bytes():
    stats = jax.devices()[0].memory_stats()
    return None if not stats else int(stats.get("peak_bytes_in_use", stats.get("bytes_in_use", 0)))


def sizes(train, seeds: int):
    keys = jax.random.split(jax.random.key(0), seeds)
    shape = jax.eval_shape(jax.vmap(train.init), keys)
    fields = {f: nbytes(getattr(shape, f)) for f in shape.__dataclass_fields__}
    buf = shape.buffer
    capacity = jax.tree.leaves(buf.data)[0].shape[1]
    per_transition = {k: nbytes(v) // (seeds * capacity) for k, v in buf.data.items()}
    return {"seeds": seeds, "train_state_bytes": nbytes(shape), "fields_bytes": fields,
            "buffer_capacity": capacity, "buffer_bytes_per_transition": sum(per_transition.values()),
            "buffer_bytes_per_transition_by_field": per_transition,
            "buffer_share": fields["buffer"] / nbytes(shape)}


def measured(label: str, seeds: int, epochs: int, donate: bool = True) -> dict:
    """Peak device and resident bytes of one config, in a fresh process (both peaks never go down)."""
    import json
    import subprocess
    out = subprocess.run([sys.executable, "-m", "benchmarks.memory", "--measure", label, str(seeds),
                          "--epochs", str(epochs)] + ([] if donate else ["--no-donate"]),
                         capture_output=True, text=True, cwd=Path(__file__).resolve().parent.parent)
    lines = [x for x in out.stdout.splitlines() if x.startswith("{")]
    if out.returncode or not lines:
        print(out.stderr[-2000:], file=sys.stderr)
        return {"peak_device_bytes": None, "peak_rss_bytes": None}
    return json.loads(lines[-1])


def measure_here(train, seeds: int, epochs: int, donate: bool) -> dict:
    import resource
    keys = jax.random.split(jax.random.key(0), seeds)
    ts = jax.jit(jax.vmap(train.init))(keys)
    epoch = jax.jit(vmap_epoch(train.epoch), donate_argnums=0 if donate else ())
    for _ in range(epochs):
        ts, m = epoch(ts)
    jax.block_until_ready((ts, m))
    rss_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss     # KiB on Linux
    return {"peak_device_bytes": peak_bytes(), "peak_rss_bytes": rss_kib * 1024}


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 64])
    p.add_argument("--run", action="store_true", help="also run each config and read its peaks (GPU "
                                                      "memory_stats, resident memory)")
    p.add_argument("--epochs", type=int, default=2)
    p.add_argument("--no-donate", action="store_true",
                   help="with --run: also run each config without donating the epoch's input (child: only "
                        "that)")
    p.add_argument("--measure", nargs=2, metavar=("CONFIG", "SEEDS"), help=argparse.SUPPRESS)
    add_record_option(p)
    return p


def main(argv=None):
    a = parser().parse_args(argv)
    base = default_config("point_star", "smm")
    configs = {"default": base,
               "1M_steps": override(base, {"train.total_env_steps": 1_000_000})}
    if a.measure:      # child process of --run
        import json
        cfg = configs[a.measure[0]]
        cfg = override(cfg, {"train.learning_starts": cfg.train.batch_size})
        print(json.dumps(measure_here(make_train(cfg), int(a.measure[1]), a.epochs, donate=not a.no_donate)))
        return None
    res, parts = {"device": str(jax.devices()[0])}, []
    for label, cfg in configs.items():
        train = make_train(cfg)
        res[label] = {"total_env_steps": cfg.train.total_env_steps, "num_envs": cfg.train.num_envs,
                      "hidden": list(cfg.sac.hidden), "num_skills": cfg.smm.num_skills, "runs": []}
        for s in a.seeds:
            r = sizes(train, s)
            peak = ""
            if a.run:
                r.update(measured(label, s, a.epochs))
                if a.no_donate:
                    r["not_donated"] = measured(label, s, a.epochs, donate=False)
                for name, key in (("device", "peak_device_bytes"), ("RSS", "peak_rss_bytes")):
                    if r.get(key):
                        peak += f", peak {name} {r[key] / 2**20:.0f} MiB"
                        if r.get("not_donated", {}).get(key):
                            peak += f" ({r['not_donated'][key] / 2**20:.0f} not donated)"
            res[label]["runs"].append(r)
            line = (f"{label} S={s}: TrainState {r['train_state_bytes'] / 2**20:.1f} MiB "
                    f"(buffer {100 * r['buffer_share']:.0f}%, {r['buffer_bytes_per_transition']} "
                    "B/transition x "
                    f"{r['buffer_capacity']}){peak}")
            print(line, flush=True)
            parts.append(line)
    summary = "point_star SMM K=4: " + "; ".join(parts)
    print(summary)
    if not a.no_record:
        record("memory", res, summary)
    return res


if __name__ == "__main__":
    main()
