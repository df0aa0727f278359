"""Fig. 2c's test goals and its table (``experiments.fetch_goals``): goals drawn as the released
sampler draws them, the table's rows and the per-seed arrays that tables made apart merge from."""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from experiments import stats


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


def save_raw(results: dict, path) -> None:
    """The per-seed arrays of every method, as ``LABEL/first``, ``LABEL/pz_max``, ``LABEL/r_env``, in
    one .npz."""
    np.savez(path, **{f"{lab}/{k}": np.asarray(r[k]) for lab, r in results.items()
                      for k in ("first", "pz_max", "r_env")})


def load_raw(path) -> dict:
    """``save_raw``'s file back as {label: {"first": ..., "pz_max": ..., "r_env": ...}} (saved order)."""
    out = {}
    with np.load(path) as f:
        for key in f.files:
            lab, k = key.rsplit("/", 1)
            out.setdefault(lab, {})[k] = f[key]
    return out
