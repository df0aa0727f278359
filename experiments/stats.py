"""Statistics over seeds: bootstrap intervals, time-to-goal with "never" censored at the budget,
paired differences on common seed keys, and their table cells."""
from __future__ import annotations

from typing import Sequence

import numpy as np

NOT_REACHED = "not reached"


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


def budget_note(budget: int, unit: str = "epochs") -> str:
    """The table note that says how a ``censored_summary`` and its plot (``figures.censored_plot``)
    treat a seed that never reached the goal."""
    return (f"epochs are 1-based (epoch e covers env steps (e-1)·steps_per_epoch .. e·steps_per_epoch); "
            f"a seed that never reached counts as {budget} {unit} (the budget), so a mean marked ≥ is a "
            f"lower bound; hollow markers in the plot and the dotted line mark censoring")


def fmt_ci(mean: float, lo: float, hi: float, digits: int = 3) -> str:
    """A table cell: ``mean [lo, hi]`` with ``digits`` decimals."""
    return f"{mean:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"
