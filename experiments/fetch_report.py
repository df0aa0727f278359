"""Fig. 2c's test goals and its table (``experiments.fetch_goals``): goals drawn as the released
sampler draws them, the table's rows, and the per-seed arrays from which ``merge`` joins tables of
runs made apart (``python -m experiments.merge`` calls it for Fig. 2c tables)."""
from __future__ import annotations

import functools
import re
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from experiments import fetch_plots, report, stats
from smm_jax.runs.rundir import atomic_write_text

RAW = "fetch_goals_raw.npz"    # per-seed results next to fetch_goals.md: a table's stem + "_raw.npz"
FOUND = "found ≤ "             # the table's columns "found ≤ N ep [95% CI]"
GOALS = "goals"                # the raw file's key of the test goals (no "/": not a method's array)
KEYS = ("first", "pz_max", "r_env")   # a method's per-seed arrays
NOTES = ("- found =", "- max p(z)", "- r_env", "- intervals")   # a table's notes that a merge keeps


def goals_of(goal_env, n: int, seed: int = 0, redraw: bool = True) -> tuple[np.ndarray, int]:
    """(n, 3) test goals from the env's ``sample_goal`` (fetch: the release's uniform prior on the
    table with a 0.1 m margin; fetch_table: uniform, >= 0.1 m from the block's start), and how many
    draws were rejected: with ``redraw`` a goal the block holds at its start is drawn again (the
    release's sampler), in the order of the draws; the first n draws are the goals without it."""
    draw = jax.jit(jax.vmap(goal_env.sample_goal))
    key, kept, rejected, i = jax.random.key(seed), [], 0, 0
    while len(kept) < n:
        g = np.asarray(draw(jax.random.split(key if i == 0 else jax.random.fold_in(key, i), n)))
        held = solved_at_start(goal_env, g) if redraw else np.zeros(n, bool)
        for goal, h in zip(g, held):
            if len(kept) < n:
                rejected += int(h)
                kept += [] if h else [goal]
        i += 1
    return np.stack(kept), rejected


def solved_at_start(goal_env, goals: np.ndarray) -> np.ndarray:
    """(goals,) bool: the block's start is already inside the goal."""
    return np.asarray(_start_check(goal_env)(jnp.asarray(goals)))


@functools.lru_cache(maxsize=8)
def _start_check(goal_env):
    """The compiled check of ``solved_at_start``, one per env (the redraw rounds and the report reuse it)."""
    start = lambda g: goal_env.with_goal(g).reset(jax.random.key(0)).metrics["goal"] >= 0
    return jax.jit(jax.vmap(start), compiler_options=getattr(goal_env, "compiler_options", None))


def goal_radius(goal_env) -> float:
    """How close the block must come to a goal: fetch's distance_threshold, fetch_table's goal_eps."""
    r = getattr(goal_env, "distance_threshold", None)
    return float(goal_env.goal_eps if r is None else r)


def table_header(marks) -> list[str]:
    return (["method"] + [f"{FOUND}{m} ep [95% CI]" for m in marks]
            + ["max p(z) after the test", "mean r_env, last epoch", "seeds"])


def table_rows(results: dict, marks) -> list:
    """One row per method: fraction of goals found within each mark (episodes) with its bootstrap
    interval over seeds, the mean final max p(z), the last epoch's mean r_env, and the seeds."""
    rows = []
    for lab, r in results.items():
        per_seed = [(r["first"] <= m).mean(1) for m in marks]        # (seeds,) fractions
        cells = [stats.fmt_ci(*stats.bootstrap_ci(p), digits=2) for p in per_seed]
        pz = f"{np.mean(r['pz_max']):.2f}" if "pz_max" in r else "-"
        rows.append([lab] + cells + [pz, f"{np.mean(r['r_env'][:, -1]):.2f}", r["first"].shape[0]])
    return rows


def paired_lines(results: dict, pairs, mark: int) -> list[str]:
    """Markdown lines: for each (A, B) in ``pairs``, A's fraction of goals found within ``mark``
    episodes minus B's, seed by seed (same seed keys and goals), with its bootstrap interval."""
    rows = []
    for a, b in pairs:
        for m in (a, b):
            if m not in results:
                raise ValueError(f"--paired: no method {m!r}; the tables have "
                                 f"{', '.join(map(repr, results))}")
        if results[a]["first"].shape != results[b]["first"].shape:
            raise ValueError(f"--paired {a!r} {b!r}: they ran {results[a]['first'].shape[0]} and "
                             f"{results[b]['first'].shape[0]} seeds; a paired comparison needs the same "
                             "seeds")
        d = (results[a]["first"] <= mark).mean(1) - (results[b]["first"] <= mark).mean(1)
        mean, lo, hi = stats.bootstrap_ci(d)
        rows.append([f"{a} − {b}", f"{mean:+.2f} [{lo:+.2f}, {hi:+.2f}]",
                     f"{(d > 0).sum()} / {(d < 0).sum()} / {(d == 0).sum()} of {len(d)}"])
    header = ["A − B", f"goals found ≤ {mark} ep, A − B [95% CI]", "seeds A more / fewer / tied"]
    return ["Paired over seeds (every method ran the same seed keys on the same goals; positive: A found "
            "more):", "", report.markdown_table(header, rows), ""]


def save_raw(results: dict, path, goals=None) -> None:
    """The per-seed arrays of every method, as ``LABEL/first``, ``LABEL/pz_max``, ``LABEL/r_env``, and
    the (goals, 3) test goals, in one .npz."""
    arrays = {f"{lab}/{k}": np.asarray(r[k]) for lab, r in results.items() for k in KEYS}
    np.savez(path, **arrays, **({} if goals is None else {GOALS: np.asarray(goals)}))


def load_raw(path, with_goals: bool = False):
    """``save_raw``'s file back as {label: {"first": ..., "pz_max": ..., "r_env": ...}} (saved order);
    with ``with_goals``, (that, the goals or None where the file has none)."""
    out, goals = {}, None
    with np.load(path) as f:
        for key in f.files:
            if key == GOALS:
                goals = f[key]
                continue
            lab, k = key.rsplit("/", 1)
            out.setdefault(lab, {})[k] = f[key]
    return (out, goals) if with_goals else out


def is_fetch_table(path) -> bool:
    """Whether ``path`` is a table of ``experiments.fetch_goals`` (its columns "found ≤ N ep")."""
    return Path(path).is_file() and f"| {FOUND}" in Path(path).read_text()


def read_fetch_table(path: Path) -> dict:
    """One fetch_goals table and its per-seed arrays (``path``'s stem + "_raw.npz")."""
    text = path.read_text()
    if "Merged from" in text:
        raise ValueError(f"{path}: a merged table; merge the runs' own tables instead")
    raw_path = path.with_name(path.stem + "_raw.npz")
    if not raw_path.is_file():
        raise ValueError(f"{path}: no per-seed file {raw_path.name} beside it; only tables with it merge")
    results, goals = load_raw(raw_path, with_goals=True)
    lines = text.splitlines()
    line = lambda prefix: next((l for l in lines if l.startswith(prefix)), "")
    header = line("| method |")
    bullets = {m[1]: m[2] for m in re.finditer(r"^- (wall time|machine|code|command): (.*)$", text, re.M)}
    return {"path": path, "results": results, "goals": goals, "first_seed": report.first_seed(text),
            "title": lines[0].lstrip("# ").strip(), "claim": line("Paper's claim:"), "setup": line("Setup ("),
            "overrides": line("- config overrides"), "partial": "**PARTIAL" in text,
            "marks": [int(m) for m in re.findall(re.escape(FOUND) + r"(\d+) ep", header)],
            "notes": [l for l in lines if l.startswith(NOTES)],
            "run": bullets}


def merge(paths, out: Path, command: str | None = None, pairs=()) -> Path:
    """Writes ``out`` (.md), its per-seed file and plots from fetch_goals tables of runs with the same
    setup (goals, test, training and overrides) and disjoint seeds of each method, joined in seed
    order (the experiments give seed i the same key in every run), with a paired table of ``pairs``
    of methods; returns the .md path."""
    tables = [read_fetch_table(Path(p)) for p in paths]
    t0 = tables[0]
    for t in tables[1:]:
        for key, what in (("setup", "setup"), ("overrides", "--set overrides"), ("marks", "test episodes")):
            if t[key] != t0[key]:
                raise ValueError(f"{t['path']} and {t0['path']} differ in their {what}; only runs of the "
                                 "same setup merge")
        if (t["goals"] is None) != (t0["goals"] is None) or (
                t["goals"] is not None and not np.array_equal(t["goals"], t0["goals"])):
            raise ValueError(f"{t['path']}: its test goals differ from {t0['path']}'s (or one file lacks "
                             "them)")
    parts_of: dict = {}        # label -> [(first seed, its arrays, path)]
    for t in tables:
        for lab, r in t["results"].items():
            parts_of.setdefault(lab, []).append((t["first_seed"], r, t["path"]))
    results = {}
    for lab, parts in parts_of.items():
        clash = report.seed_order(parts, lambda part: part[1]["first"].shape[0])
        if clash:
            (_, _, pa), (b0, _, pb) = clash
            raise ValueError(f"{lab!r}: seeds from {b0} are in both {pa} and {pb}; drop one run's")
        results[lab] = {k: np.concatenate([part[1][k] for part in parts]) for k in KEYS}
    seeds = sorted({r["first"].shape[0] for r in results.values()})
    lines = [f"# {t0['title']}", "",
             f"Merged from {len(tables)} runs (`python -m experiments.merge`); every cell is recomputed from "
             f"its seeds' values; seeds per method: {', '.join(map(str, seeds))}.", "",
             t0["claim"], "", t0["setup"], "",
             report.markdown_table(table_header(t0["marks"]), table_rows(results, t0["marks"])), "",
             *(paired_lines(results, pairs, t0["marks"][-1]) if pairs else []),
             *t0["notes"], *([t0["overrides"]] if t0["overrides"] else [])]
    for i, t in enumerate(tables, 1):
        cells = ", ".join(f"{lab} seeds {t['first_seed']}-{t['first_seed'] + r['first'].shape[0] - 1}"
                          for lab, r in t["results"].items())
        details = "; ".join(f"{k}: {v}" for k, v in t["run"].items())
        lines += [f"- run {i} ({cells}){' [stopped early: its table was PARTIAL]' if t['partial'] else ''}: "
                  f"{details}"]
    env = re.match(r"Fig\. 2c: (\w+),", t0["title"])
    scatter = "" if t0["goals"] is None else f", {out.stem}_scatter.png"
    lines += ([f"- merged with: `{command}`"] if command else []) + [
        f"- per-seed results: {out.stem}_raw.npz; plots: {out.stem}.png{scatter}", ""]
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, "\n".join(lines))
    save_raw(results, out.with_name(out.stem + "_raw.npz"), t0["goals"])
    env = env[1] if env else "fetch"
    fetch_plots.plot(results, t0["goals"], t0["marks"][-1], out.with_suffix(".png"), env,
                     f"{env} goals (merged, {', '.join(map(str, seeds))} seeds)")
    return out
