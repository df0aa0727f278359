"""How often uniform random actions find a goal in the Box2D point star maze, per hall length.

For each hall length: the share of N episodes of T uniform random actions in [-1, 1]^2 that enter any
goal (``metrics["goal"] >= 0`` after some step, the trainer's test), with a 95% Wilson score interval
(exact enough at shares near 0, where a bootstrap over episodes collapses to [0, 0]), and the first
step at which a constant full push along hall 0's axis enters hall 0's goal. Every hall length gets
the same action draws (one fixed key), and its N episodes plus the push run as one jit-compiled,
vmapped rollout. This is what places Fig. 2a's hall lengths between "found by chance" and "never".
"""
from __future__ import annotations

import argparse
import datetime
import math
import shlex
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import envs
from experiments import command_line, figures, report
from smm_jax.runs.rundir import atomic_write_text

LENGTHS = (5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 40.0)
Z95 = 1.959964


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """95% Wilson score interval of a binomial share k/n."""
    p, d = k / n, 1 + z * z / n
    mid, half = (p + z * z / (2 * n)) / d, z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return min(p, max(0.0, mid - half)), max(p, min(1.0, mid + half))   # contains p despite rounding


def rollout(env, actions):
    """Goal index after each step, (B, T), of B episodes from reset under ``actions`` (B, T, 2)."""
    def one(key, acts):
        def step(state, a):
            state = env.step(state, a)
            return state, state.metrics["goal"]
        return jax.lax.scan(step, env.reset(key), acts)[1]
    # no reset noise: every reset is the origin
    keys = jax.random.split(jax.random.PRNGKey(0), actions.shape[0])
    return jax.jit(jax.vmap(one))(keys, actions)


def measure(length: float, random_actions: jax.Array) -> dict:
    env = envs.make("point_star", hall_length=length)
    axis = np.asarray(env.star.axes[0])
    push = axis / np.abs(axis).max()                  # full force on the larger component: (1, 0)
    T = random_actions.shape[1]
    acts = jnp.concatenate([random_actions, jnp.tile(jnp.asarray(push, jnp.float32), (1, T, 1))])
    t0 = time.perf_counter()
    goal = np.asarray(rollout(env, acts))
    seconds = time.perf_counter() - t0
    hit = (goal[:-1] >= 0).any(1)
    at0 = np.flatnonzero(goal[-1] == 0)
    return {"k": int(hit.sum()), "n": hit.size, "push_step": int(at0[0]) + 1 if at0.size else None,
            "seconds": seconds}


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m experiments.hall_chance", description=__doc__.splitlines()[0])
    p.add_argument("--at", type=float, nargs="+", default=list(LENGTHS), metavar="L", help="hall lengths")
    p.add_argument("--episodes", type=int, default=1000,
                   help="random episodes per hall length (default 1000)")
    p.add_argument("--steps", type=int, default=100, help="steps per episode (default 100, the paper's)")
    p.add_argument("--seed", type=int, default=0, help="key of the action draws (default 0)")
    p.add_argument("--out", type=Path, default=command_line.RESULTS, help="output folder")
    args = p.parse_args(argv)
    if args.episodes < 1 or args.steps < 1 or any(x <= 0 for x in args.at):
        p.error("--episodes and --steps must be >= 1 and hall lengths > 0")
    command = "python -m " + shlex.join(
        ["experiments.hall_chance"] + list(sys.argv[1:] if argv is None else argv))
    t0 = time.perf_counter()
    actions = jax.random.uniform(jax.random.PRNGKey(args.seed), (args.episodes, args.steps, 2),
                                 minval=-1.0, maxval=1.0)
    rows, results = [], []
    for length in args.at:
        r = measure(length, actions)
        results.append(r)
        lo, hi = wilson(r["k"], r["n"])
        push = r["push_step"] if r["push_step"] is not None else f"not in {args.steps}"
        rows.append([f"{length:g}", f"{r['k']}/{r['n']}", f"{r['k'] / r['n']:.3f} [{lo:.3f}, {hi:.3f}]",
                     push])
        print(" | ".join(map(str, rows[-1])), f"({r['seconds']:.1f} s)", flush=True)

    args.out.mkdir(parents=True, exist_ok=True)
    md, png = args.out / "hall_chance.md", args.out / "hall_chance.png"
    parts = [
        "# Random actions and hall length (Box2D point, 3 halls)", "",
        f"Setup: `envs.make(\"point_star\", hall_length=L)` (released dynamics and layout, reset at the "
        f"origin at rest); {args.episodes} episodes of {args.steps} uniform random actions in [-1, 1]^2 "
        f"per hall length, drawn once with `jax.random.PRNGKey({args.seed})` and shared by every length. "
        "An episode enters a goal if `metrics[\"goal\"] >= 0` after any step (any of the 3 goals). The "
        "push is the constant action (1, 0), full force along hall 0's axis, from the same reset.", "",
        report.markdown_table(["hall length", "episodes entering a goal", "share [95% Wilson interval]",
                               "push enters hall 0's goal at step"], rows), "",
        "- interval: Wilson score interval for a binomial share (z = 1.96), over episodes",
        "- steps are 1-based: step t is the state after the t-th action",
        f"- wall time: {time.perf_counter() - t0:.0f} s (compile and run, "
        + ", ".join(f"{x:g}: {r['seconds']:.1f} s" for x, r in zip(args.at, results)) + ")",
        f"- machine: {report.machine()}", f"- date: {datetime.date.today().isoformat()}",
        f"- code: {report.code_version()}", f"- command: `{command}`", f"- plot: {png.name}", ""]
    atomic_write_text(md, "\n".join(parts))

    fig, (ax,) = figures.figure()
    share = np.array([r["k"] / r["n"] for r in results])
    ci = np.array([wilson(r["k"], r["n"]) for r in results])
    ax.errorbar(args.at, share, yerr=[share - ci[:, 0], ci[:, 1] - share], marker="o", capsize=3)
    ax.set_xlabel("hall length (m)")
    ax.set_ylabel("share of episodes entering a goal")
    figures.save(fig, png, f"{args.episodes} random {args.steps}-step episodes per length (95% Wilson)")
    print(md)
    return md


if __name__ == "__main__":
    main()
