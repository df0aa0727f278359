"""Merges the tables of one figure's runs made apart into one table and plot: time to a goal (Fig. 2a,
6a, 6b), the fraction of goals visited (Fig. 2b) or of test goals found (Fig. 2c).

    python -m experiments.merge --out experiments/results/hall_length.md a/hall_length.md b/hall_length.md

A figure run in parts (``--at`` / ``--groups``, e.g. to fit each part in a time limit) writes one
table per part; each row keeps its per-seed values ("epochs per seed" or "goals visited per seed"
column), so the merged cells are
recomputed from the seeds themselves (same bootstrap as a single run), not averaged from summaries.
The merged file lists every source run's machine, code, command and wall time. A (method, setting)
cell present in two sources joins their seeds when the sources ran disjoint seeds (``--first-seed``:
seed i has the same key in every run), in seed order; the same seed in two sources is an error:
merging must not silently pick one run over another.
``TABLE::METHOD,METHOD`` takes only those methods' rows of a table, e.g. Fig. 6a's SAC and SMM K=1
reference rows from a Fig. 2a run (the same program):

    python -m experiments.merge --out ablation.md abl/ablation.md 'hl/hall_length.md::SAC,SMM K=1'
"""
from __future__ import annotations

import argparse
import re
import shlex
import sys
from pathlib import Path

import numpy as np

from experiments import fetch_report, report, stats
from experiments.hall_length import EVAL_PER_SEED, time_to_goal_plot, time_to_goal_table
from experiments.num_halls import GOALS_PER_SEED, fraction_plot, fraction_summary, fraction_table
from smm_jax.runs.rundir import atomic_write_text

PER_SEED = "epochs per seed (0: never)"
RUN_LINES = ("seeds per setting", "env steps", "wall time", "machine", "date", "code", "command")


class MergeError(ValueError):
    pass


def read_table(source) -> dict:
    """Title, claim, setup, budget, setting's column name, per-seed rows and run details of one
    time-to-goal table written by ``time_to_goal_sweep`` (kind "time") or one goals-visited table
    of ``num_halls`` (kind "fraction", budget None); ``source`` is a path, or "path::m1,m2" for only
    methods m1, m2."""
    path, _, methods = str(source).partition("::")
    path = Path(path)
    if not path.is_file():
        raise MergeError(f"no such table: {path}")
    text = path.read_text()
    lines = text.splitlines()
    header_i = next((i for i, l in enumerate(lines) if l.startswith("| method |")), None)
    header = [c.strip() for c in lines[header_i].strip("|").split("|")] if header_i is not None else []
    kind = "time" if PER_SEED in header else "fraction" if GOALS_PER_SEED in header else None
    if kind is None:
        raise MergeError(f"{path}: no table with a '{PER_SEED}' or '{GOALS_PER_SEED}' column")
    per_seed_column = PER_SEED if kind == "time" else GOALS_PER_SEED
    rows = []
    for line in lines[header_i + 2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        per_seed = cells[header.index(per_seed_column)].split()
        if not all(v.isdigit() for v in per_seed):
            raise MergeError(f"{path}: row {cells[0]!r} at {header[1]} {cells[1]} has no per-seed values "
                             f"({' '.join(per_seed)!r}); only tables with them can be merged")
        ev = cells[header.index(EVAL_PER_SEED)].split() if EVAL_PER_SEED in header else []
        rows.append((cells[0], float(cells[1]), [int(v) for v in per_seed],
                     [int(v) for v in ev] if ev and all(v.isdigit() for v in ev) else None))
    if methods:
        wanted = [m.strip() for m in methods.split(",")]
        missing = [m for m in wanted if m not in {r[0] for r in rows}]
        if missing:
            raise MergeError(f"{path}: no rows of {', '.join(map(repr, missing))}; its methods are "
                             f"{', '.join(dict.fromkeys(repr(r[0]) for r in rows))}")
        rows = [r for r in rows if r[0] in wanted]
    rows = [(*r, report.first_seed(text)) for r in rows]
    budget = re.search(r"counts as (\d+) epochs", text)
    if kind == "time" and budget is None:
        raise MergeError(f"{path}: no budget note ('counts as N epochs')")
    bullets = {m[1]: m[2] for m in re.finditer(r"^- ([a-z ]+?)(?: \([^)]*\))?: (.*)$", text, re.M)}
    field = lambda prefix: next((l[len(prefix):].strip() for l in lines if l.startswith(prefix)), "")
    return {"path": path, "title": lines[0].lstrip("# ").strip(), "claim": field("Paper's claim:"),
            "setup": next((l for l in lines if l.startswith("Setup (")), ""),
            "partial": "**PARTIAL" in text, "kind": kind, "budget": int(budget[1]) if budget else None,
            "xname": header[1],
            "rows": rows, "run": {k: bullets[k] for k in RUN_LINES if k in bullets},
            "merged_from": [l[2:] for l in lines if re.match(r"- run \d+ \(", l)],   # a merged table's runs
            "notes": [l for l in lines if l.startswith(("- epochs are 1-based", "- every method gets"))]}


def paired_table(results: dict, xs, xname: str, budget: int, pairs) -> list[str]:
    """Markdown lines: for each (A, B) in ``pairs`` and each setting both ran, A's epochs minus B's
    over the same seeds (``stats.paired_censored``)."""
    for a, b in pairs:
        for m in (a, b):
            if m not in results:
                raise MergeError(f"--paired: no method {m!r}; "
                                 f"the tables have {', '.join(map(repr, results))}")
    rows = []
    for a, b in pairs:
        for x in xs:
            if x in results[a] and x in results[b]:
                if results[a][x]["reached"] == results[b][x]["reached"] == 0:
                    continue      # both never reached the goal in any seed: nothing to compare
                if results[a][x]["n"] != results[b][x]["n"]:
                    raise MergeError(f"--paired {a!r} {b!r}: at {xname} {x:g} they ran {results[a][x]['n']} "
                                     f"and {results[b][x]['n']} seeds; a paired comparison needs the same "
                                     "seeds")
                p = stats.paired_censored(results[a][x]["first"], results[b][x]["first"], budget)
                rows.append([f"{a} − {b}", f"{x:g}", f"{p['mean']:+.1f} [{p['lo']:+.1f}, {p['hi']:+.1f}]",
                             f"{p['sooner']} / {p['later']} / {p['ties']} of {p['n']}"])
    header = ["A − B", xname, "mean epochs A − B [95% CI] (never = budget)", "seeds A sooner / later / tied"]
    return ["Paired over seeds (every method ran the same seed keys; negative: A reached the goal sooner; "
            "settings where neither reached the goal in any seed are left out):",
            "", report.markdown_table(header, rows), ""]


def merge(paths, out: Path, title: str | None = None, at=None, pairs=(), command: str | None = None) -> Path:
    """Writes ``out`` (.md) and its .png from the tables at ``paths`` (only settings ``at`` when
    given; ``pairs`` of methods get a paired-difference table); returns the .md path. Fig. 2c's
    tables (``experiments.fetch_goals``) merge from their per-seed files (``fetch_report.merge``)."""
    if fetch_report.is_fetch_table(str(paths[0]).partition("::")[0]):
        if at is not None or any("::" in str(p) for p in paths):
            raise MergeError("Fig. 2c tables merge whole: --at and ::METHOD do not apply")
        try:
            return fetch_report.merge(paths, out, command, pairs)
        except ValueError as e:
            raise MergeError(str(e)) from None
    tables = [read_table(p) for p in paths]
    if at is not None:
        for t in tables:
            t["rows"] = [r for r in t["rows"] if r[1] in {float(x) for x in at}]
    first = tables[0]
    if pairs and first["kind"] == "fraction":
        raise MergeError("--paired compares epochs to a goal; these are goals-visited tables")
    for t in tables[1:]:
        for key in ("kind", "budget", "xname"):
            if t[key] != first[key]:
                raise MergeError(f"{t['path']}: {key} {t[key]!r} differs from {first['path']}'s "
                                 f"{first[key]!r}; only runs of the same figure and budget merge")
    parts_of: dict = {}          # (label, x) -> [(first seed, per-seed epochs, eval epochs, path)]
    for t in tables:
        for label, x, per_seed, per_seed_eval, seed0 in t["rows"]:
            parts_of.setdefault((label, x), []).append((seed0, per_seed, per_seed_eval, t["path"]))
    results = {}
    for (label, x), parts in parts_of.items():
        clash = report.seed_order(parts, lambda part: len(part[1]))
        if clash:
            (a0, a, _, pa), (b0, _, _, pb) = clash
            raise MergeError(f"{label!r} at {first['xname']} {x:g}: seeds {b0}-{a0 + len(a) - 1} are in both "
                             f"{pa} and {pb}; drop it from one run before merging")
        per_seed = np.concatenate([np.array(part[1]) for part in parts])
        if first["kind"] == "fraction":
            results.setdefault(label, {})[x] = fraction_summary(per_seed, x)
            continue
        results.setdefault(label, {})[x] = stats.censored_summary(per_seed, first["budget"])
        if all(part[2] is not None for part in parts):
            ev = np.concatenate([np.array(part[2]) for part in parts])
            results[label][x]["eval"] = stats.censored_summary(ev, first["budget"])
    xs = sorted({x for by_x in results.values() for x in by_x})
    if first["kind"] == "fraction":
        header, rows = fraction_table(results, xs)
        seeds = sorted({len(s["n"]) for by_x in results.values() for s in by_x.values()})
    else:
        header, rows = time_to_goal_table(results, xs, first["xname"], first["budget"])
        seeds = sorted({s["n"] for by_x in results.values() for s in by_x.values()})
    parts = [f"# {first['title']}", "",
             f"Merged from {len(tables)} runs (`python -m experiments.merge`); every cell is "
             f"recomputed from its seeds' values; seeds per cell: {', '.join(map(str, seeds))}.", ""]
    setup = re.sub(r"hall lengths \[[^\]]*\]", f"hall lengths {xs}", first["setup"])
    setup = re.sub(r"halls \[[^\]]*\]", f"halls {[int(x) for x in xs]}", setup)
    parts += [f"Paper's claim: {first['claim']}", "", setup, "",
              report.markdown_table(header, rows), ""]
    if pairs:
        parts += paired_table(results, xs, first["xname"], first["budget"], pairs)
    parts += [*first["notes"], "- 95% intervals: percentile bootstrap over seeds, 10k resamples"]
    for i, t in enumerate(tables, 1):
        cells = ", ".join(f"{label} @ {x:g}" for label, x, *_ in t["rows"])
        details = "; ".join(f"{k}: {v.split(' (95% intervals')[0]}" for k, v in t["run"].items())
        if t["merged_from"]:
            details = f"a merged table ({t['path']}), whose runs were: " + " | ".join(t["merged_from"])
        parts += [f"- run {i} ({cells}){' [stopped early: its table was PARTIAL]' if t['partial'] else ''}: "
                  f"{details}"]
    png = out.with_suffix(".png")
    if command:
        parts += [f"- merged with: `{command}`"]
    parts += [f"- plot: {png.name}", ""]
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, "\n".join(parts))
    title = title or f"{first['title'].split(':')[0]} ({', '.join(map(str, seeds))} seeds, 95% CI)"
    if first["kind"] == "fraction":
        fraction_plot(results, xs, png, title)
    else:
        time_to_goal_plot(results, xs, first["xname"], first["budget"], png, title)
    return out


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m experiments.merge", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("tables", nargs="+", help="NAME.md files written by hall_length, ablation, ant, "
                                             "num_halls or fetch_goals (NAME.md::METHOD,METHOD: only those "
                                             "methods' rows)")
    p.add_argument("--out", type=Path, required=True, help="merged NAME.md (its plot: NAME.png)")
    p.add_argument("--at", type=float, nargs="+", default=None, metavar="X",
                   help="keep only these settings (hall lengths) of every table")
    p.add_argument("--title", default=None, help="plot title (default: the figure's name and seeds)")
    p.add_argument("--paired", nargs=2, action="append", default=[], metavar=("A", "B"),
                   help="add A's epochs minus B's over the same seeds, per setting (Fig. 2c: A's share of "
                        "goals found minus B's) (repeatable); the "
                        "experiments give seed i the same key in every run (jax.random.split is "
                        "partitionable)")
    args = p.parse_args(argv)
    try:
        command = shlex.join(["python", "-m", "experiments.merge", *(sys.argv[1:] if argv is None else argv)])
        print(merge(args.tables, args.out, args.title, args.at, args.paired, command))
    except MergeError as e:
        p.error(str(e))


if __name__ == "__main__":
    sys.exit(main())
