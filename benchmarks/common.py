"""Shared helpers for the benchmarks: the machine's description, timing, and ``record`` (a JSON per
run in ``results/`` and one line in ``RESULTS.md``), so every number keeps its command and machine."""
from __future__ import annotations

import datetime
import json
import os
import platform
import sys
import time
from pathlib import Path

import jax

# The benchmarks' ``--set KEY=VALUE`` items become config overrides exactly as ``smm-jax train --set``
# reads them: the package's own parser, re-exported here.
from smm_jax.config_file import parse_sets  # noqa: F401

HERE = Path(__file__).resolve().parent


def machine() -> str:
    dev = jax.devices()[0]
    kind = getattr(dev, "device_kind", dev.platform)
    return (f"{platform.node() or 'host'}: {os.cpu_count()} cpu cores, "
            f"jax {jax.__version__} on {dev.platform} ({kind})")


def timed(fn, *args, repeats: int = 3):
    """(compile_s, best_run_s, output): first call compiles, then the best of ``repeats`` runs."""
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    compile_s = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return compile_s, best, out


def add_record_option(p) -> None:
    """``--no-record``: print the numbers, write no JSON and no RESULTS.md line (a quick try)."""
    p.add_argument("--no-record", action="store_true",
                   help="print the results only: no benchmarks/results/*.json, no line in "
                        "benchmarks/RESULTS.md")


def script_path(argv0: str) -> str:
    """The script as a path from the repository root when it lies inside it, so a recorded command
    reads the same whatever checkout ran it (``python -m`` gives ``sys.argv[0]`` as an absolute path)."""
    try:
        return Path(argv0).resolve().relative_to(HERE.parent).as_posix()
    except ValueError:
        return argv0


def record(name: str, results: dict, summary: str, line: bool = True) -> Path:
    """Writes results/NAME-<date>.json (NAME-<date>-<n>.json for the n-th run of a day, so an
    earlier run is never overwritten) and, unless ``line`` is False, appends one line to RESULTS.md."""
    today = datetime.date.today().isoformat()
    command = " ".join([Path(sys.executable).name, script_path(sys.argv[0])] + sys.argv[1:])
    if os.environ.get("XLA_FLAGS"):      # part of what was measured (e.g. a command-buffer A/B)
        command = f"XLA_FLAGS='{os.environ['XLA_FLAGS']}' {command}"
    payload = {"benchmark": name, "date": today, "machine": machine(), "command": command,
               "results": results}
    out = HERE / "results" / f"{name}-{today}.json"
    n = 2
    while out.exists():
        out, n = HERE / "results" / f"{name}-{today}-{n}.json", n + 1
    out.parent.mkdir(exist_ok=True)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(payload, indent=2))
    os.replace(tmp, out)
    if not line:
        return out
    md = HERE / "RESULTS.md"
    if not md.exists():
        md.write_text("# Benchmark results\n\nOne line per run: date | benchmark | machine | command | "
                      "numbers.\n"
                      "Ratios are measured side by side in the same process.\n\n")
    with md.open("a") as f:
        f.write(f"- {today} | {name} | {payload['machine']} | `{payload['command']}` | {summary}\n")
    return out
