"""The experiments' plots: a row of panels, seed means with bootstrap bands, censored time-to-goal
points, and saving (atomically, through smm_jax.runs.plots)."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from experiments.stats import bootstrap_ci
from smm_jax.runs.plots import pyplot, save_figure


def figure(ncols: int = 1, width: float = 5.0, height: float = 3.6):
    """(figure, [axes]) of ``ncols`` panels side by side, each ``width`` x ``height`` inches."""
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
    """Writes ``fig`` to ``path`` (with a ``title`` above its panels) and closes it."""
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    save_figure(fig, path)
    return path
