"""Where a compiled program's time goes on this machine, by named scope: one trainer epoch (per
update) or one env rollout (per env step), traced with jax's profiler, each XLA op's time summed
under the named scope it was traced in.

    python -m benchmarks.profile_ops train --method smm --set density.kind=vae   # point_star's defaults
    python -m benchmarks.profile_ops train --method sac
    python -m benchmarks.profile_ops env --env fetch --n 1 --steps 20

An op's scope is the innermost name in its HLO metadata (``op_name``) that matches ``--scopes``:
the trainer's ``smm.*`` scopes (``smm.sac/smm.critic``, ``smm.q_fit``, ``smm.d``, ``smm.adam``,
...) and MuJoCo MJX's (``fwd_position``, ``fwd_acceleration``, ...); ``--depth`` keeps that many
levels of the path. Gradients count with their forward's scope (``transpose(jvp(smm.d))`` is
``smm.d``). A fusion without metadata of its own takes its fused computation's. Loops and
conditionals are not counted themselves (their bodies' ops are), so the ops' times add up to the
time the XLA threads were busy; on a CPU an op may use several threads, and ops on different threads
may overlap, so the sum is not the wall time (both are printed). The profiler slows the run down a
little; the untraced epoch's (or rollout's) wall time is printed beside it.
"""
from __future__ import annotations

import argparse
import collections
import glob
import re
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import jax

from benchmarks.common import add_record_option, parse_sets, record

SCOPES = r"smm\.\w+|forward|fwd_\w+|euler|implicit|rungekutta4|_advance|_integrate_pos"
CONTAINERS = {"while", "conditional", "call"}   # their bodies' ops are timed on their own


def hlo_index(hlo: str):
    """(instruction -> (opcode, op_name)) of an optimized HLO module's text. An instruction without
    an op_name of its own (XLA's rewrites drop some, e.g. a dot of a one-head vmap) takes the first
    one inside its fused computation, else its first operand's that has one."""
    ops, calls, args, comp_name, current = {}, {}, {}, {}, None
    for line in hlo.splitlines():
        head = re.match(r"^(?:ENTRY )?%?([\w.\-]+) .*\{\s*$", line)
        if head and "=" not in line.split("(")[0]:
            current = head.group(1)
            continue
        m = re.match(r"\s*(?:ROOT )?%?([\w.\-]+) = [^ ]+(?: [^ ]+)*? ([\w\-]+)\(", line)
        if not m:
            continue
        name, opcode = m.group(1), m.group(2)
        on = re.search(r'op_name="([^"]*)"', line)
        ops[name] = (opcode, on.group(1) if on else "")
        if on and current and current not in comp_name:
            comp_name[current] = on.group(1)
        c = re.search(r"calls=%?([\w.\-]+)", line)
        if c:
            calls[name] = c.group(1)
        args[name] = re.findall(r"%([\w.\-]+)", line[m.end():].split(")")[0])
    for name, comp in calls.items():
        if not ops[name][1] and comp in comp_name:
            ops[name] = (ops[name][0], comp_name[comp])
    for _ in range(4):                         # through chains of bitcasts and copies
        for name, (opcode, on) in ops.items():
            if not on:
                on = next((ops[x][1] for x in args.get(name, ()) if x in ops and ops[x][1]), "")
                ops[name] = (opcode, on)
    return ops


def scope_of(op_name: str, pattern: re.Pattern, depth: int) -> str:
    names = [n for part in op_name.split("/") for n in re.findall(r"[\w.]+", part) if pattern.fullmatch(n)]
    path = list(dict.fromkeys(names))      # a forward's and its gradient's parts name it once
    return "/".join(path[-depth:]) if path else "(no scope)"


def profile(compiled, run, pattern: str, depth: int):
    """Runs ``run()`` (which calls ``compiled``) under the profiler; (scope -> [ns, ops]), wall s."""
    ops = hlo_index(compiled.as_text())
    rx = re.compile(pattern)
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        jax.profiler.start_trace(d)
        run()
        jax.profiler.stop_trace()
        wall = time.perf_counter() - t
        trace = sorted(glob.glob(f"{d}/**/*.xplane.pb", recursive=True))[-1]
        data = jax.profiler.ProfileData.from_file(trace)
    table = collections.defaultdict(lambda: [0, 0])
    for plane in data.planes:
        for line in plane.lines:
            if line.name == "python":
                continue
            for ev in line.events:
                if ev.name not in ops or ops[ev.name][0] in CONTAINERS:
                    continue
                row = table[scope_of(ops[ev.name][1], rx, depth)]
                row[0] += ev.duration_ns
                row[1] += 1
    return dict(table), wall


def train_program(a):
    from smm_jax import default_config, make_train, override
    from smm_jax.train import warmup_steps
    cfg = override(default_config("point_star", a.method),
                   {"train.steps_per_epoch": a.steps, "train.learning_starts": 1000,
                    "train.total_env_steps": 100 * a.steps, **parse_sets(a.set)})
    train = make_train(cfg)
    state = {"ts": jax.jit(train.init)(jax.random.key(0))}
    compiled = jax.jit(train.epoch, compiler_options=train.compiler_options).lower(state["ts"]).compile()

    def run():
        state["ts"], m = jax.block_until_ready(compiled(state["ts"]))
        return m
    for _ in range(-(-warmup_steps(cfg) // a.steps) + 1):   # past the warm-up, one epoch with updates
        m = run()
    return compiled, run, int(m["updates"]), "update"


def env_program(a):
    from benchmarks.env_throughput import build, random_rollout
    env = build(a.env)
    f = jax.jit(random_rollout(env, a.n, a.steps), compiler_options=getattr(env, "compiler_options", None))
    compiled = f.lower(jax.random.PRNGKey(0)).compile()
    run = lambda: jax.block_until_ready(compiled(jax.random.PRNGKey(0)))
    run()
    return compiled, run, a.n * a.steps, "env step"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="what", required=True)
    t = sub.add_parser("train", help="one trainer epoch on point_star (its defaults, then --set)")
    t.add_argument("--method", default="smm", help="smm, sac, ... (default smm)")
    t.add_argument("--steps", type=int, default=400, help="env steps per epoch (default 400)")
    t.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    e = sub.add_parser("env", help="a rollout of random actions (benchmarks.env_throughput's program)")
    e.add_argument("--env", default="fetch", help="env name with options, as env_throughput takes")
    e.add_argument("--n", type=int, default=1)
    e.add_argument("--steps", type=int, default=20)
    for s in (t, e):
        s.add_argument("--scopes", default=SCOPES, help="regex of the names that count as scopes")
        s.add_argument("--depth", type=int, default=2, help="levels of the scope path kept")
        add_record_option(s)
    a = p.parse_args(argv)
    compiled, run, units, unit = (train_program if a.what == "train" else env_program)(a)
    t0 = time.perf_counter()
    run()
    untraced = (time.perf_counter() - t0) * 1e6 / units
    table, traced = profile(compiled, run, a.scopes, a.depth)
    per = {s: (ns / 1e3 / units, n / units) for s, (ns, n) in sorted(table.items(), key=lambda kv: -kv[1][0])}
    busy = sum(us for us, _ in per.values())
    print(f"{units} {unit}s; wall {untraced:.0f} us per {unit} untraced, {traced * 1e6 / units:.0f} traced; "
          f"XLA ops busy {busy:.0f} us per {unit}")
    print(f"{'scope':40s} {'us/' + unit:>12s} {'share':>6s} {'ops/' + unit:>10s} {'us/op':>7s}")
    for scope, (us, n) in per.items():
        print(f"{scope:40s} {us:12.1f} {100 * us / busy:5.1f}% {n:10.1f} {us / n:7.2f}")
    results = {"what": a.what, "units": units, "unit": unit, "wall_us_per_unit": untraced,
               "busy_us_per_unit": busy, "scopes": {s: {"us_per_unit": us, "ops_per_unit": n}
                                                    for s, (us, n) in per.items()}}
    if not a.no_record:
        top = ", ".join(f"{s} {us:.0f}" for s, (us, _) in list(per.items())[:8])
        out = record("profile_ops", results, f"{units} {unit}s, wall {untraced:.0f} us per {unit} untraced, "
                     f"XLA ops busy {busy:.0f} (traced); us per {unit} by scope: {top}")
        print(f"wrote {out} and a line in benchmarks/RESULTS.md")
    return results


if __name__ == "__main__":
    main()
