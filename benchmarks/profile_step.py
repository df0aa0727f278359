"""Where a train step's device time goes: a jax.profiler trace of one epoch of the seed-scaling
config (point_star SMM K=4, histogram q, discriminator d), at S vmapped seeds, summarised per
kernel (GPU) or per XLA op (CPU).

For each S it reports the device time per train step, the number of kernels launched per train
step, the top kernels by time with their share, and the time and kernels per piece of the trainer:
each kernel's HLO instruction is looked up in the compiled program, whose metadata names the
``smm.*`` scopes (``jax.named_scope``) it was traced in, e.g. ``update/sac/critic (grad)``
(XLA:CPU's library GEMMs carry no op_name and count as ``other``). The raw trace
(``*.xplane.pb``), the compiled program (``epoch.hlo.txt.gz``) and ``meta.json`` are kept under
``--trace-dir``/S<seeds>; ``--from-trace DIR`` summarises them again without running anything
(copy those three files per S back from a GPU machine and re-read them here).

    python -m benchmarks.profile_step --seeds 1 64 --set train.num_envs=16 train.updates_per_env_step=0.0625 \
        train.steps_per_epoch=1024
"""
from __future__ import annotations

import argparse
import collections
import gzip
import json
import re
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import jax  # noqa: E402

from benchmarks.common import record  # noqa: E402
from smm_jax import default_config, make_train, override, vmap_epoch  # noqa: E402
from smm_jax.cli import parse_sets  # noqa: E402


def kernel_events(xplane: Path):
    """(name, hlo_op, launch, duration_ns) of every device kernel (the GPU planes' stream lines; launch
    is its grid and block, e.g. ``grid:8,1,1 block:64,1,1``) or, with no GPU plane, of every XLA:CPU
    thunk on the host plane's lines (launch empty)."""
    prof = jax.profiler.ProfileData.from_file(str(xplane))
    gpu = [p for p in prof.planes if p.name.startswith("/device:GPU")]
    out = []
    if gpu:
        for plane in gpu:
            for line in plane.lines:
                if line.name.startswith("Stream") or "Compute" in line.name:
                    out += [(ev.name, _hlo_op(ev), _launch(ev), ev.duration_ns) for ev in line.events]
        return "gpu", out
    for plane in prof.planes:
        if plane.name.startswith("/host:CPU"):
            for line in plane.lines:
                for ev in line.events:
                    # XLA:CPU thunks are named after their HLO instructions (fusion.12, dot.3, ...)
                    # (containers -- while, conditional, call -- are left out: their bodies are counted)
                    if (re.match(r"^[a-z_\-]+(\.\d+)*$", ev.name) and not ev.name.startswith("py")
                            and not re.match(r"^(while|conditional|call)\b", ev.name)):
                        out.append((ev.name, _hlo_op(ev), "", ev.duration_ns))
    return "cpu", out


def _stat(ev, key: str) -> str:
    return next((str(v) for k, v in ev.stats if k == key), "")


def _hlo_op(ev) -> str:
    """The HLO instruction a kernel event ran: its ``hlo_op`` stat, except where that names the
    CUDA graph the kernel ran in (``command_buffer_N``, XLA's default on a GPU), else the event's
    name (on a GPU the fusion's name as a kernel name, which ``op_names`` also knows)."""
    op = _stat(ev, "hlo_op")
    return ev.name if not op or op.startswith("command_buffer") else op


def _launch(ev) -> str:
    """A GPU kernel's grid and block sizes, from its ``kernel_details`` stat (a GEMM on a grid of
    a few blocks leaves most of the GPU's SMs idle)."""
    details = _stat(ev, "kernel_details")
    return " ".join(w for w in details.split() if w.startswith(("grid:", "block:")))


def op_names(hlo_text: str) -> dict:
    """HLO instruction name -> its metadata op_name, for every instruction of a compiled program,
    also under the name its GPU kernel gets (``.`` -> ``_``: ``gemm_fusion_dot.69`` runs as
    ``gemm_fusion_dot_69``); an instruction with none (XLA:CPU's library fusions) takes the one its
    called computation's root (else first named instruction) has."""
    inst = re.compile(r'^\s+(ROOT\s+)?%?([\w.\-]+)\s*=')
    named, calls, comp_op = {}, {}, {}
    comp = None
    for line in hlo_text.splitlines():
        if line[:1] not in ("", " ") and line.rstrip().endswith("{"):        # a computation's header
            comp = line.split()[1 if line.startswith("ENTRY") else 0].lstrip("%")
            continue
        m = inst.match(line)
        if not m:
            continue
        op = re.search(r'op_name="([^"]*)"', line)
        if op:
            named[m.group(2)] = op.group(1)
            if m.group(1) or comp not in comp_op:
                comp_op[comp] = op.group(1)
        else:
            c = re.search(r"calls=%?([\w.\-]+)", line)
            if c:
                calls[m.group(2)] = c.group(1)
    named.update({k: comp_op[c] for k, c in calls.items() if c in comp_op})
    return {**{k.replace(".", "_"): v for k, v in named.items()}, **named}


def scope(op_name: str) -> str:
    """The chain of ``smm.*`` named scopes in an op_name, e.g. ``update/sac/critic (grad)``; a
    backward pass (``transpose(jvp(...))``) is marked; no smm scope -> ``other``."""
    first = op_name.split(";")[0]
    parts = list(dict.fromkeys(re.findall(r"smm\.(\w+)", first)))   # once each, in order
    if not parts:
        return "other"
    return "/".join(parts) + (" (grad)" if "transpose(" in first else "")


def family(name: str) -> str:
    """Groups kernel names: GEMMs, fusions by kind, scatters, copies, ..."""
    n = name.lower()
    for key, fam in (("gemm", "gemm (matmul)"), ("cublas", "gemm (matmul)"), ("cutlass", "gemm (matmul)"),
                     ("xmma", "gemm (matmul)"), ("dot", "gemm (matmul)"), ("scatter", "scatter"),
                     ("reduce", "reduction"), ("copy", "copy/memcpy"), ("memcpy", "copy/memcpy"),
                     ("memset", "copy/memcpy"), ("transpose", "transpose"), ("select", "select"),
                     ("gather", "gather"), ("dynamic", "dynamic-slice/update"), ("sort", "sort"),
                     ("rng", "rng"), ("threefry", "rng")):
        if key in n:
            return fam
    return "elementwise/other fusion"


def summarise(d: Path, top: int) -> dict:
    """The traced epoch under ``d`` (its ``*.xplane.pb``, ``epoch.hlo.txt.gz`` and ``meta.json``):
    device time and kernels per train step, by kernel family and by smm scope, and the top kernels."""
    meta = json.loads((d / "meta.json").read_text())
    s, steps = meta["seeds"], meta["train_steps_per_epoch"]
    with gzip.open(d / "epoch.hlo.txt.gz", "rt") as f:
        names = op_names(f.read())
    xplane = sorted(d.rglob("*.xplane.pb"))[-1]
    kind, evs = kernel_events(xplane)
    total = sum(t for *_, t in evs)
    by_name, count = collections.Counter(), collections.Counter()
    by_scope, scope_count = collections.Counter(), collections.Counter()
    scope_of, launch_of = {}, {}
    for name, op, launch, t in evs:
        by_name[name] += t
        count[name] += 1
        sc = scope(names.get(op, ""))
        by_scope[sc] += t
        scope_count[sc] += 1
        scope_of.setdefault(name, sc)
        launch_of.setdefault(name, launch)
    fams = collections.Counter()
    for name, t in by_name.items():
        fams[family(name)] += t
    return {"seeds": s, "device": kind, "trace": str(xplane),
            "device_us_per_train_step": total / 1e3 / steps, "kernels_per_train_step": len(evs) / steps,
            "families": {k: v / total for k, v in fams.most_common()},
            "scopes": [{"scope": k, "share": v / total, "us_per_train_step": v / 1e3 / steps,
                        "kernels_per_train_step": scope_count[k] / steps} for k, v in by_scope.most_common()],
            "top": [{"name": n[:160], "share": t / total, "us_per_train_step": t / 1e3 / steps,
                     "calls_per_train_step": count[n] / steps, "scope": scope_of[n], "launch": launch_of[n]}
                    for n, t in by_name.most_common(top)]}


def show(r: dict) -> dict:
    print(f"S={r['seeds']}: {r['device_us_per_train_step']:.0f} us device time and "
          f"{r['kernels_per_train_step']:.0f} kernels per train step ({r['device']})")
    for k, v in r["families"].items():
        print(f"    {v:6.1%}  {k}")
    print("    by smm scope (share, us and kernels per train step):")
    for row in r["scopes"]:
        print(f"    {row['share']:6.1%} {row['us_per_train_step']:8.1f} us {row['kernels_per_train_step']:7.1f}  "
              f"{row['scope']}")
    print("    top kernels (share, us and calls per train step, name, smm scope, launch):")
    for row in r["top"]:
        print(f"    {row['share']:6.1%} {row['us_per_train_step']:8.1f} us {row['calls_per_train_step']:6.1f}x  "
              f"{row['name'][:60]}  [{row['scope']}] {row['launch']}")
    return r


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 8])
    p.add_argument("--env", default="point_star")
    p.add_argument("--top", type=int, default=12)
    p.add_argument("--trace-dir", type=Path, default=None, help="keep the traces here (default: a temp dir)")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="config overrides, as smm-jax train --set")
    p.add_argument("--from-trace", type=Path, default=None, metavar="DIR",
                   help="summarise the traces kept under DIR (a --trace-dir of an earlier run, e.g. one copied back "
                        "from a GPU machine) again, without running anything; records nothing")
    a = p.parse_args(argv)
    if a.from_trace:
        runs = [d for d in sorted(a.from_trace.glob("S*")) if (d / "meta.json").exists()]
        if not runs:
            raise SystemExit(f"--from-trace: no S<seeds>/meta.json under {a.from_trace} (a --trace-dir of this benchmark)")
        return [show(summarise(d, a.top)) for d in runs]
    cfg = override(default_config(a.env, "smm"), {"smm.num_skills": 4, "density.kind": "histogram",
                                                  **parse_sets(a.set)})
    cfg = override(cfg, {"train.learning_starts": cfg.train.batch_size,
                         "train.total_env_steps": 3 * cfg.train.steps_per_epoch})
    train = make_train(cfg)
    steps = cfg.train.steps_per_epoch // cfg.train.num_envs        # train steps per epoch
    root = a.trace_dir or Path(tempfile.mkdtemp(prefix="smm_profile_"))
    res = {"env": a.env, "num_envs": cfg.train.num_envs, "updates_per_step": cfg.train.updates_per_vector_step,
           "batch_size": cfg.train.batch_size, "hidden": list(cfg.sac.hidden), "train_steps_per_epoch": steps,
           "runs": []}
    for s in a.seeds:
        ts = jax.jit(jax.vmap(train.init))(jax.random.split(jax.random.key(0), s))
        epoch = jax.jit(vmap_epoch(train.epoch)).lower(ts).compile()   # run what op_names reads
        d = root / f"S{s}"
        d.mkdir(parents=True, exist_ok=True)
        with gzip.open(d / "epoch.hlo.txt.gz", "wt") as f:     # kept with the trace, for --from-trace
            f.write(epoch.as_text())
        (d / "meta.json").write_text(json.dumps({"seeds": s, "train_steps_per_epoch": steps}))
        ts, _ = jax.block_until_ready(epoch(ts))       # the warm-up epoch
        ts, _ = jax.block_until_ready(epoch(ts))       # one learning epoch untraced
        with jax.profiler.trace(str(d)):
            ts, _ = jax.block_until_ready(epoch(ts))
        res["runs"].append(show(summarise(d, a.top)))
        del ts, epoch
    summary = (f"{a.env} SMM K=4 N={cfg.train.num_envs} utd {cfg.train.updates_per_vector_step}/step "
               f"{'x'.join(map(str, cfg.sac.hidden))}, per train step: " + "; ".join(
                   f"S={r['seeds']} {r['device_us_per_train_step']:.0f} us device, {r['kernels_per_train_step']:.0f} "
                   f"kernels, " + ", ".join(f"{k} {v:.0%}" for k, v in list(r["families"].items())[:3])
                   for r in res["runs"]))
    print(summary)
    record("profile_step", res, summary)
    return res


if __name__ == "__main__":
    main()
