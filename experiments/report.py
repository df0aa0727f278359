"""An experiment's report: NAME.md with the paper's claim, the setup, the table and the run details
(seeds, env steps, wall and compile time, machine, date, code version, command), next to NAME.png.

Written through a temporary file and a rename after every group, so a reader (or a killed run)
finds a whole table, marked partial until the last group.
"""
from __future__ import annotations

import datetime
import os
import platform
import re
import subprocess
import time
from pathlib import Path
from typing import Sequence

import jax

from smm_jax.runs.rundir import atomic_write_text


def code_version() -> str:
    """The git commit the experiment ran from (noting uncommitted changes to tracked files), or "unknown"."""
    root = Path(__file__).resolve().parents[1]
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True,
                             text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown (not a git checkout)"
    return f"commit {rev}" + (" + uncommitted changes" if dirty else "")


def machine() -> str:
    """Host, CPU model and cores, accelerator, jax version: enough to know where a number came from."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    devs = jax.devices()
    kind = getattr(devs[0], "device_kind", devs[0].platform)
    return (f"{platform.node() or 'host'}: {cpu}, {os.cpu_count()} cores; "
            f"jax {jax.__version__} on {len(devs)} x {devs[0].platform} ({kind})")


SEEDS_LINE = re.compile(r"^- seeds per setting: \d+ \(seeds (\d+)-", re.M)   # Report.write's line


def first_seed(text: str) -> int:
    """The first seed of a table that ``Report.write`` wrote (older tables, without the range: 0)."""
    m = SEEDS_LINE.search(text)
    return int(m[1]) if m else 0


def seed_order(parts: list, n_seeds):
    """Sorts ``parts`` (tuples whose first item is a run's first seed) by that seed, in place, and
    returns the first two neighbours whose seeds overlap (``n_seeds(part)`` seeds from its first), or
    None: runs made apart join only when their seeds are disjoint."""
    parts.sort(key=lambda part: part[0])
    return next(((a, b) for a, b in zip(parts, parts[1:]) if b[0] < a[0] + n_seeds(a)), None)


def markdown_table(header: Sequence[str], rows: Sequence[Sequence]) -> str:
    """A GitHub markdown table of ``rows`` under ``header`` (cells as ``str`` gives them)."""
    lines = ["| " + " | ".join(map(str, header)) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(map(str, r)) + " |" for r in rows]
    return "\n".join(lines)


class Report:
    """Collects an experiment's metadata and writes NAME.md (table + run details) next to NAME.png."""

    def __init__(self, args, title: str, claim: str, setup: str):
        self.args, self.title, self.claim, self.setup = args, title, claim, setup
        self.t0 = time.perf_counter()
        self.compile_s = self.run_s = 0.0
        self.env_steps = 0      # total over all runs (variants x seeds x settings)
        self.runs = 0
        self.machine = machine()
        self.commit = code_version()
        self.md = args.out / f"{args.name}.md"
        self.png = args.out / f"{args.name}.png"

    def add(self, group: dict) -> dict:
        """Counts a group that ``engine.execute`` ran (runs, env steps, compile and run time)."""
        n_runs = sum(next(iter(m.values())).shape[0] for m in group["metrics"].values())
        self.runs += n_runs
        self.env_steps += n_runs * group["env_steps"]
        self.compile_s += group["compile_s"]
        self.run_s += group["run_s"]
        return group

    def write(self, header, rows, notes: Sequence[str] = (), partial: bool = False) -> Path:
        """Writes NAME.md: the table, ``notes`` as bullets, then the run details; ``partial``
        marks a table that later groups will still add to."""
        a = self.args
        wall = time.perf_counter() - self.t0
        scale = ("**smoke scale** (a tiny budget that only checks the pipeline; its numbers are not "
                 "evidence for or against the paper)" if a.scale == "smoke" else "paper scale")
        parts = [f"# {self.title}", ""]
        if partial:
            parts += ["**PARTIAL: the run was still going (or was stopped) when this was written; "
                      "settings missing below were not run.**", ""]
        parts += [f"Paper's claim: {self.claim}", "", f"Setup ({scale}): {self.setup}", "",
                  markdown_table(header, rows), ""]
        parts += [f"- {n}" for n in notes]
        if a.sets:
            parts += ["- config overrides of every run (--set): "
                      + ", ".join(f"{k}={v}" for k, v in a.sets.items())]
        cache = jax.config.jax_compilation_cache_dir
        if cache:
            parts += [f"- persistent compilation cache on ({cache}): compile times may be cache hits"]
        first = getattr(a, "first_seed", 0)
        parts += [f"- seeds per setting: {a.seeds} (seeds {first}-{first + a.seeds - 1}; 95% intervals: "
                  "percentile bootstrap over seeds, 10k resamples)",
                  f"- env steps: {self.env_steps:,} in total over {self.runs} runs",
                  f"- wall time: {wall:.0f} s (compile {self.compile_s:.0f} s summed over programs, run "
                  f"{self.run_s:.0f} s)",
                  f"- machine: {self.machine}",
                  f"- date: {datetime.date.today().isoformat()}",
                  f"- code: {self.commit}",
                  f"- command: `{a.command}`",
                  f"- plot: {self.png.name}", ""]
        atomic_write_text(self.md, "\n".join(parts))
        return self.md
