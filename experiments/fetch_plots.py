"""Fig. 2c's plots (``experiments.fetch_goals``): the share of goals found vs test episodes, and the
goals on the table coloured by the episodes each method took to find them."""
from __future__ import annotations

import numpy as np

from envs import fetch as fetch_env
from envs.fetch_table import TABLE_HALF
from experiments import figures


def table_box(env: str):
    """(x0, y0, width, height) of the table top and the block's start (x, y), in the env's frame."""
    if env == "fetch":
        (x0, x1), (y0, y1) = fetch_env.TABLE_XY_RANGE
        return (x0, y0, x1 - x0, y1 - y0), fetch_env.TABLE_CENTER
    return (-TABLE_HALF[0], -TABLE_HALF[1], 2 * TABLE_HALF[0], 2 * TABLE_HALF[1]), (0.0, 0.0)


def plot(results: dict, goals, episodes: int, png, env: str, title: str) -> None:
    """``png`` (found vs episodes) and, unless ``goals`` is None, STEM_scatter.png beside it (the
    goals coloured by the episodes each method took to find them)."""
    from matplotlib.patches import Rectangle

    fig, (ax,) = figures.figure()
    x = np.arange(0, episodes + 1)
    for lab, r in results.items():
        frac = (r["first"][..., None] <= x).mean(1)     # (seeds, episodes + 1)
        figures.band(ax, x, frac, lab)
    ax.set_xlabel("test episodes")
    ax.set_ylabel("fraction of goals found")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=8)
    figures.save(fig, png, title)
    if goals is None:
        return
    box, start = table_box(env)
    fig, axes = figures.figure(ncols=len(results), width=3.2, height=3.6)
    for ax, (lab, r) in zip(axes, results.items()):
        ep = np.minimum(r["first"], episodes + 1).mean(0)  # mean over seeds, never = budget + 1
        sc = ax.scatter(goals[:, 0], goals[:, 1], c=ep, cmap="coolwarm", vmin=0, vmax=episodes + 1, s=25)
        ax.add_patch(Rectangle(box[:2], box[2], box[3], fill=False, color="0.5"))
        ax.plot([start[0]], [start[1]], "k+")
        ax.set_aspect("equal")
        ax.set_title(lab, fontsize=9)
        ax.set_xlabel("goal x")
    axes[0].set_ylabel("goal y")
    fig.colorbar(sc, ax=axes[-1], fraction=0.05, pad=0.04, label=f"episodes to find (> {episodes}: never)")
    figures.save(fig, png.with_name(png.stem + "_scatter.png"))
