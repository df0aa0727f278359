"""Shared code of the paper-figure experiments: one place for running, statistics, tables, plots.

Each experiment (``python -m experiments.NAME --scale smoke|paper [--seeds N] [--out DIR]``) is a
list of *groups*. A group is one static config (env options, K, network sizes, step counts: what
changes the compiled program) and a few *variants* that differ only in config leaves (coefficients,
learning rates), e.g. SAC and SMM K=1 differ only in the three SMM coefficients. ``run_group`` runs
all variants x all seeds of a group as ONE jit-compiled program (``config.stack`` + nested
``vmap``), so a figure costs one compilation per group, not per method and seed. Every variant of a
group sees the same seed keys (common random numbers: paired comparisons).

After every group the experiment rewrites its table (marked partial until the last group), so a run
killed by a time limit still leaves the numbers it measured.
"""
from __future__ import annotations

import argparse
import datetime
import os
import platform
import shlex
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Callable, Mapping, Sequence

import jax
import numpy as np

from smm_jax import config as config_lib
from smm_jax.cli import UsageError, parse_sets
from smm_jax.runs.plots import pyplot, save_figure
from smm_jax.train import make_env, make_train

RESULTS = Path(__file__).resolve().parent / "results"
SCALES = ("smoke", "paper")
NOT_REACHED = "not reached"


# ---- command line ---------------------------------------------------------------------------------

def parse_args(name: str, doc: str, argv: Sequence[str] | None, default_seeds: Mapping[str, int],
               extra: Callable[[argparse.ArgumentParser], None] | None = None):
    """The options every experiment shares; ``extra(parser)`` adds a script's own."""
    p = argparse.ArgumentParser(prog=f"python -m experiments.{name}", description=doc.splitlines()[0])
    p.add_argument("--scale", choices=SCALES, default="smoke",
                   help="smoke: tiny, 2 CPU cores in about a minute (what the tests run); "
                        "paper: the paper's budget, for one GPU")
    p.add_argument("--seeds", type=int, default=None,
                   help=f"seeds per setting (default: {', '.join(f'{k} {v}' for k, v in default_seeds.items())})")
    p.add_argument("--epochs", type=int, default=None, help="override the scale's epoch budget")
    p.add_argument("--at", type=float, nargs="+", default=None, metavar="X",
                   help="run only these settings (hall lengths; numbers of halls for num_halls) "
                        "instead of the scale's list")
    p.add_argument("--groups", nargs="+", default=None, metavar="NAME",
                   help="run only these groups of methods (the names a run prints after 'group', e.g. "
                        "--groups K=4 count); the table then holds only their rows")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config key of every run, e.g. --set sac.init_alpha=0.1 (repeatable); "
                        "applied to the script's base config, under each setting's, group's and method's own")
    p.add_argument("--compile-workers", type=int, default=1,
                   help="groups compiled at once in threads (default 1; a GPU host with many cores: 3-4)")
    p.add_argument("--out", type=Path, default=None,
                   help=f"output folder (default: {RESULTS} at paper scale, {RESULTS / 'smoke'} at smoke scale)")
    if extra is not None:
        extra(p)
    args = p.parse_args(argv)
    if args.seeds is None:
        args.seeds = default_seeds[args.scale]
    if args.seeds < 1:
        p.error("--seeds must be >= 1")
    if args.epochs is not None and args.epochs < 1:
        p.error("--epochs must be >= 1")
    try:
        args.sets = parse_sets(args.set)
    except UsageError as e:
        p.error(str(e))
    if args.out is None:
        args.out = RESULTS if args.scale == "paper" else RESULTS / "smoke"
    args.parser = p
    args.name = name
    args.command = "python -m " + shlex.join([f"experiments.{name}"] + list(sys.argv[1:] if argv is None else argv))
    args.out.mkdir(parents=True, exist_ok=True)
    return args


def settings(args, default: Sequence) -> tuple:
    """The settings (the x axis) to run: ``--at`` if given, in the type of the scale's own list
    (an int setting such as the number of halls must be a whole number), else ``default``."""
    if args.at is None:
        return tuple(default)
    kind = type(default[0])
    if any(kind(x) != x for x in args.at):
        args.parser.error(f"--at: {args.name}'s settings are {kind.__name__}s like {list(default)} (got {args.at})")
    return tuple(kind(x) for x in args.at)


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


# ---- machine --------------------------------------------------------------------------------------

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


# ---- running --------------------------------------------------------------------------------------

def _get(cfg, key):
    section, field = key.split(".", 1)
    return getattr(getattr(cfg, section), field)


def prepare(cfg: config_lib.Config, variants: Mapping[str, Mapping[str, float]], seeds: int,
            seed: int = 0) -> dict:
    """Traces and compiles one group: every variant x seed of one static ``cfg`` as one program.

    ``variants``: label -> {dotted key: value} of config *leaves*; a static field raises ConfigError
    (it needs its own group). Thread-safe, so ``sweep`` can compile several groups at once.
    """
    labels = list(variants)
    env = make_env(cfg)
    keys = jax.random.split(jax.random.key(seed), seeds)
    swept = sorted(set().union(*[set(v) for v in variants.values()]))
    if len(labels) == 1:
        one = config_lib.override(cfg, dict(variants[labels[0]]))
        train = make_train(one, env)
        fn = jax.jit(lambda k: jax.tree.map(lambda x: x[None], jax.vmap(lambda kk: train(kk)[1])(k)))
        arg = keys
    else:
        for lab in labels:   # each variant as a concrete config first: clear messages, static checks
            make_train(config_lib.override(cfg, dict(variants[lab])), env)
        stacked = config_lib.stack(cfg, {k: [variants[lab].get(k, _get(cfg, k)) for lab in labels]
                                         for k in swept})

        def per_variant(c):
            return jax.vmap(lambda k: make_train(c, env)(k)[1])(keys)

        fn = jax.jit(jax.vmap(per_variant))
        arg = stacked
    t0 = time.perf_counter()
    compiled = fn.lower(arg).compile()
    return {"compiled": compiled, "arg": arg, "labels": labels, "seeds": seeds, "cfg": cfg,
            "compile_s": time.perf_counter() - t0}


def execute(p: dict, log: Callable[[str], None] | None = None) -> dict:
    """Runs a prepared group. Returns {"metrics": {label: {metric: array (seeds, epochs, ...)}},
    "compile_s", "run_s", "env_steps" (per run), "epochs"}."""
    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    t0 = time.perf_counter()
    out = jax.block_until_ready(p["compiled"](p["arg"]))
    run_s = time.perf_counter() - t0
    out = jax.tree.map(np.asarray, out)
    labels = p["labels"]
    metrics = {lab: {k: v[i] for k, v in out.items()} for i, lab in enumerate(labels)}
    epochs = int(out["env_steps"].shape[-1])
    log(f"  {', '.join(labels)}: {len(labels)} x {p['seeds']} runs of {p['cfg'].train.total_env_steps} "
        f"env steps, compile {p['compile_s']:.1f} s, run {run_s:.1f} s")
    return {"metrics": metrics, "compile_s": p["compile_s"], "run_s": run_s,
            "env_steps": int(out["env_steps"].reshape(-1, epochs)[0, -1]), "epochs": epochs}


def run_group(cfg: config_lib.Config, variants: Mapping[str, Mapping[str, float]], seeds: int,
              seed: int = 0, log: Callable[[str], None] | None = None) -> dict:
    """``prepare`` then ``execute``: all variants x seeds of one static config as one program."""
    return execute(prepare(cfg, variants, seeds, seed), log)


# ---- statistics -----------------------------------------------------------------------------------

def bootstrap_ci(values, stat=np.mean, level: float = 0.95, n_boot: int = 10_000, seed: int = 0):
    """(stat(values), low, high): percentile bootstrap interval over the first axis (seeds)."""
    v = np.asarray(values, float)
    point = float(stat(v, axis=0)) if v.ndim == 1 else stat(v, axis=0)
    if v.shape[0] < 2:
        return point, point, point
    idx = np.random.default_rng(seed).integers(0, v.shape[0], size=(n_boot, v.shape[0]))
    boots = stat(v[idx], axis=1)
    lo, hi = np.percentile(boots, [50 * (1 - level), 50 * (1 + level)], axis=0)
    if v.ndim == 1:
        return point, float(lo), float(hi)
    return point, lo, hi


def first_epoch(hit: np.ndarray) -> np.ndarray:
    """Per seed, the 1-based epoch of the first True along the last axis; 0 where never (censored)."""
    hit = np.asarray(hit, bool)
    return np.where(hit.any(-1), hit.argmax(-1) + 1, 0)


def epochs_to_goal(goal_hits: np.ndarray, goals: Sequence[int] | None = None) -> np.ndarray:
    """(seeds,) epoch (1-based) in which any of ``goals`` (default: all) was first entered; 0: never."""
    g = goal_hits if goals is None else goal_hits[..., list(goals)]
    return first_epoch(g.sum(-1) > 0)


def censored_times(first, budget: int) -> np.ndarray:
    """min(T, budget) per seed as floats: a seed that never reached (0) counts as the budget."""
    first = np.asarray(first)
    return np.where(first > 0, first, budget).astype(float)


def censored_summary(first: np.ndarray, budget: int) -> dict:
    """Time-to-event over seeds with "never" (0) censored at ``budget`` epochs.

    Gives reached (count), median (None if more than half never reached: the median is censored),
    and the mean of min(T, budget) with a 95% bootstrap interval, a lower bound when any seed is
    censored.
    """
    first = np.asarray(first)
    reached = first > 0
    t = censored_times(first, budget)
    mean, lo, hi = bootstrap_ci(t)
    median = float(np.median(t)) if reached.mean() > 0.5 else None
    return {"reached": int(reached.sum()), "n": int(first.size), "median": median, "mean": mean,
            "lo": lo, "hi": hi, "censored": bool((~reached).any()), "budget": budget,
            "first": first.astype(int).tolist()}


def paired_censored(first_a, first_b, budget: int) -> dict:
    """A vs B on the same seed keys (common random numbers): per seed, min(T_a, budget) - min(T_b,
    budget) (negative: A reached the goal sooner), its mean with a 95% bootstrap interval over
    seeds, and how many seeds A was sooner, later, or tied (both never reaching is a tie)."""
    t = [censored_times(f, budget) for f in (first_a, first_b)]
    if t[0].shape != t[1].shape:
        raise ValueError(f"paired runs need the same seeds (got {t[0].size} and {t[1].size})")
    d = t[0] - t[1]
    mean, lo, hi = bootstrap_ci(d)
    return {"mean": mean, "lo": lo, "hi": hi, "sooner": int((d < 0).sum()), "later": int((d > 0).sum()),
            "ties": int((d == 0).sum()), "n": int(d.size)}


def fmt_censored(s: dict) -> tuple[str, str, str]:
    """Table cells (reached, median, mean [CI]) of a ``censored_summary``."""
    reached = f"{s['reached']}/{s['n']}"
    median = f"{s['median']:.0f}" if s["median"] is not None else f"{NOT_REACHED} (> {s['budget']})"
    if s["reached"] == 0:
        mean = f"{NOT_REACHED} (> {s['budget']})"
    else:
        mean = f"{'≥ ' if s['censored'] else ''}{s['mean']:.1f} [{s['lo']:.1f}, {s['hi']:.1f}]"
    return reached, median, mean


def fmt_ci(mean: float, lo: float, hi: float, digits: int = 3) -> str:
    return f"{mean:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


# ---- tables ---------------------------------------------------------------------------------------

def _atomic_write(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.chmod(tmp, 0o644)   # mkstemp makes 0600 files
    os.replace(tmp, path)


def markdown_table(header: Sequence[str], rows: Sequence[Sequence]) -> str:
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
        n_runs = sum(next(iter(m.values())).shape[0] for m in group["metrics"].values())
        self.runs += n_runs
        self.env_steps += n_runs * group["env_steps"]
        self.compile_s += group["compile_s"]
        self.run_s += group["run_s"]
        return group

    def write(self, header, rows, notes: Sequence[str] = (), partial: bool = False) -> Path:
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
        parts += [f"- seeds per setting: {a.seeds} (95% intervals: percentile bootstrap over seeds, "
                  "10k resamples)",
                  f"- env steps: {self.env_steps:,} in total over {self.runs} runs",
                  f"- wall time: {wall:.0f} s (compile {self.compile_s:.0f} s summed over programs, run {self.run_s:.0f} s)",
                  f"- machine: {self.machine}",
                  f"- date: {datetime.date.today().isoformat()}",
                  f"- code: {self.commit}",
                  f"- command: `{a.command}`",
                  f"- plot: {self.png.name}", ""]
        _atomic_write(self.md, "\n".join(parts))
        return self.md


# ---- plots ----------------------------------------------------------------------------------------

def figure(ncols: int = 1, width: float = 5.0, height: float = 3.6):
    plt = pyplot()
    fig, axes = plt.subplots(1, ncols, figsize=(width * ncols, height), squeeze=False)
    return fig, list(axes[0])


def band(ax, x, per_seed: np.ndarray, label: str, **kw):
    """Mean over seeds (axis 0) with a 95% bootstrap band, per x."""
    mean, lo, hi = bootstrap_ci(np.asarray(per_seed, float), n_boot=2000)
    line, = ax.plot(x, mean, label=label, **kw)
    ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, lw=0)
    return line


def censored_plot(ax, xs: Sequence, summaries: Sequence[dict], label: str, budget: int, **kw):
    """Mean time-to-goal with its interval vs a setting; a seed that never reached counts as the
    budget, and points where any seed was censored are drawn hollow."""
    x = np.asarray(xs, float)
    mean = np.array([s["mean"] for s in summaries])
    err = np.array([[s["mean"] - s["lo"] for s in summaries], [s["hi"] - s["mean"] for s in summaries]])
    line = ax.errorbar(x, mean, yerr=err, label=label, capsize=3, marker="o", **kw)[0]
    cens = np.array([s["censored"] for s in summaries])
    if cens.any():
        ax.plot(x[cens], mean[cens], ls="", marker="o", ms=9, mfc="white", mec=line.get_color(),
                color=line.get_color())   # an explicit colour keeps the cycle for the next method
    ax.axhline(budget, color="0.6", ls=":", lw=1)
    return line


def save(fig, path: Path, title: str | None = None) -> Path:
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)
    return path


def budget_note(budget: int, unit: str = "epochs") -> str:
    return (f"epochs are 1-based (epoch e covers env steps (e-1)·steps_per_epoch .. e·steps_per_epoch); "
            f"a seed that never reached counts as {budget} {unit} (the budget), so a mean marked ≥ is a "
            f"lower bound; hollow markers in the plot and the dotted line mark censoring")


# ---- sweeps over a static setting (hall length, number of halls) --------------------------------

def with_sets(args, cfg: config_lib.Config) -> config_lib.Config:
    """``cfg`` with the ``--set`` overrides; a bad key or value is a usage error naming it."""
    if not args.sets:
        return cfg
    try:
        return config_lib.override(cfg, args.sets)
    except config_lib.ConfigError as e:
        args.parser.error(f"--set: {e}")


def select_groups(args, groups: Mapping) -> dict:
    """``groups`` limited to ``--groups`` (all of them without it), in the script's order; an
    unknown name is a usage error that lists the script's group names."""
    wanted = args.groups
    if wanted is None:
        return dict(groups)
    unknown = [g for g in wanted if g not in groups]
    if unknown:
        args.parser.error(f"--groups: {args.name} has no group {', '.join(map(repr, unknown))}; "
                          f"its groups are {', '.join(map(repr, groups))}")
    return {g: v for g, v in groups.items() if g in wanted}


def sweep(rep: Report, xs: Sequence, groups: Mapping[str, tuple[Mapping, Mapping[str, Mapping]]],
          build: Callable, summarize: Callable, write: Callable, seeds: int, workers: int = 1) -> dict:
    """For each setting x and each group (static overrides, {label: leaf overrides}): builds the
    config ``build(x, static)``, runs the group (one program), stores ``summarize(metrics, cfg)``
    in results[label][x], and calls ``write(results, partial=True)`` so a killed run keeps what it
    measured; finally ``write(results, partial=False)``. A group whose static overrides hold
    ``"only": [...]`` runs only at those settings; with ``--groups``, only the groups it names run.
    ``workers`` > 1 compiles that many groups at once in threads (compilation is mostly
    single-threaded; the runs stay one at a time, in order)."""
    jobs = []
    groups = select_groups(rep.args, groups)
    for x in xs:
        for gname, (static, variants) in groups.items():
            static = dict(static)
            only = static.pop("only", None)
            if only is None or x in only:
                jobs.append((x, gname, build(x, static), variants))
    results: dict = {}
    compiled = compiled_in_order(jobs, lambda job: prepare(job[2], job[3], seeds), workers)
    for (x, gname, cfg, variants), p in compiled:
        print(f"{rep.args.name}: x={x} group {gname}", file=sys.stderr, flush=True)
        g = rep.add(execute(p))
        del p
        for label, m in g["metrics"].items():
            results.setdefault(label, {})[x] = summarize(m, cfg)
        write(results, partial=True)
    write(results, partial=False)
    return results


def compiled_in_order(jobs: Sequence, prepare: Callable, workers: int = 1):
    """Yields (job, prepare(job)) in the order of ``jobs``; with ``workers`` > 1 that many jobs
    compile at once in threads (XLA compilation is mostly single-threaded), ahead of the one the
    caller is running. Unstarted compilations are cancelled if the caller stops early."""
    if workers <= 1:
        for job in jobs:
            yield job, prepare(job)
        return
    pool = ThreadPoolExecutor(workers)
    try:
        futures = [pool.submit(prepare, job) for job in jobs]
        for job, fut in zip(jobs, futures):
            yield job, fut.result()
    finally:
        pool.shutdown(wait=False, cancel_futures=True)
