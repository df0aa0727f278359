"""Merges time-to-goal tables (Fig. 2a, 6a, 6b) of runs made apart into one table and plot.

    python -m experiments.merge --out experiments/results/hall_length.md run1/hall_length.md run2/hall_length.md

A run that the device's 10-minute limit cuts into several calls (``--at`` / ``--groups``) writes one
table per call; each row keeps its per-seed epochs ("epochs per seed" column), so the merged cells are
recomputed from the seeds themselves (same bootstrap as a single run), not averaged from summaries.
The merged file lists every source run's machine, code, command and wall time. A (method, setting)
cell present in two sources is an error: merging must not silently pick one run over another.
"""
from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import numpy as np

from experiments import common
from experiments.hall_length import time_to_goal_plot, time_to_goal_table

PER_SEED = "epochs per seed (0: never)"
RUN_LINES = ("seeds per setting", "env steps", "wall time", "machine", "date", "code", "command")


class MergeError(ValueError):
    pass


def read_table(path: Path) -> dict:
    """Title, claim, setup, budget, setting's column name, per-seed rows and run details of one
    time-to-goal table written by ``time_to_goal_sweep``."""
    text = path.read_text()
    lines = text.splitlines()
    header_i = next((i for i, l in enumerate(lines) if l.startswith("| method |")), None)
    if header_i is None or PER_SEED not in lines[header_i]:
        raise MergeError(f"{path}: no time-to-goal table with a '{PER_SEED}' column")
    header = [c.strip() for c in lines[header_i].strip("|").split("|")]
    rows = []
    for line in lines[header_i + 2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows.append((cells[0], float(cells[1]), [int(v) for v in cells[header.index(PER_SEED)].split()]))
    budget = re.search(r"counts as (\d+) epochs", text)
    if budget is None:
        raise MergeError(f"{path}: no budget note ('counts as N epochs')")
    bullets = {m[1]: m[2] for m in re.finditer(r"^- ([a-z ]+?)(?: \([^)]*\))?: (.*)$", text, re.M)}
    field = lambda prefix: next((l[len(prefix):].strip() for l in lines if l.startswith(prefix)), "")
    return {"path": path, "title": lines[0].lstrip("# ").strip(), "claim": field("Paper's claim:"),
            "setup": next((l for l in lines if l.startswith("Setup (")), ""),
            "partial": "**PARTIAL" in text, "budget": int(budget[1]), "xname": header[1],
            "rows": rows, "run": {k: bullets[k] for k in RUN_LINES if k in bullets},
            "notes": [l for l in lines if l.startswith("- epochs are 1-based")]}


def merge(paths, out: Path, title: str | None = None) -> Path:
    """Writes ``out`` (.md) and its .png from the tables at ``paths``; returns the .md path."""
    tables = [read_table(Path(p)) for p in paths]
    first = tables[0]
    for t in tables[1:]:
        for key in ("budget", "xname"):
            if t[key] != first[key]:
                raise MergeError(f"{t['path']}: {key} {t[key]!r} differs from {first['path']}'s "
                                 f"{first[key]!r}; only runs of the same figure and budget merge")
    results, source = {}, {}
    for t in tables:
        for label, x, per_seed in t["rows"]:
            if (label, x) in source:
                raise MergeError(f"{label!r} at {first['xname']} {x:g} is in both {source[label, x]} "
                                 f"and {t['path']}; drop it from one run before merging")
            source[label, x] = t["path"]
            results.setdefault(label, {})[x] = common.censored_summary(np.array(per_seed), first["budget"])
    xs = sorted({x for by_x in results.values() for x in by_x})
    header, rows = time_to_goal_table(results, xs, first["xname"], first["budget"])
    seeds = sorted({s["n"] for by_x in results.values() for s in by_x.values()})
    parts = [f"# {first['title']}", "",
             f"Merged from {len(tables)} runs (`python -m experiments.merge`); every cell is "
             f"recomputed from its seeds' epochs; seeds per cell: {', '.join(map(str, seeds))}.", ""]
    if any(t["partial"] for t in tables):
        parts += ["**PARTIAL: at least one source run was stopped before its last setting; the "
                  "cells below are the ones that were measured.**", ""]
    parts += [f"Paper's claim: {first['claim']}", "", first["setup"], "",
              common.markdown_table(header, rows), ""]
    parts += [*first["notes"], "- 95% intervals: percentile bootstrap over seeds, 10k resamples"]
    for i, t in enumerate(tables, 1):
        cells = ", ".join(f"{label} @ {x:g}" for label, x, _ in t["rows"])
        details = "; ".join(f"{k}: {v}" for k, v in t["run"].items())
        parts += [f"- run {i} ({cells}){' [partial]' if t['partial'] else ''}: {details}"]
    png = out.with_suffix(".png")
    parts += [f"- plot: {png.name}", ""]
    out.parent.mkdir(parents=True, exist_ok=True)
    common._atomic_write(out, "\n".join(parts))
    time_to_goal_plot(results, xs, first["xname"], first["budget"], png,
                      title or f"{first['title'].split(':')[0]} ({', '.join(map(str, seeds))} seeds, 95% CI)")
    return out


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m experiments.merge", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("tables", nargs="+", type=Path, help="NAME.md files written by hall_length, ablation or ant")
    p.add_argument("--out", type=Path, required=True, help="merged NAME.md (its plot: NAME.png)")
    p.add_argument("--title", default=None, help="plot title (default: the figure's name and seeds)")
    args = p.parse_args(argv)
    missing = [str(t) for t in args.tables if not t.is_file()]
    if missing:
        p.error(f"no such table: {', '.join(missing)}")
    try:
        print(merge(args.tables, args.out, args.title))
    except MergeError as e:
        p.error(str(e))


if __name__ == "__main__":
    sys.exit(main())
