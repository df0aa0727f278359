"""Evaluation of a trained mixture: roll out each skill, the current mixture and the historical
mixture, and measure the state marginal they induce. Pure and jit-able; no I/O.

    ev = make_evaluate(cfg, env, episodes=16)
    out = jax.jit(ev)(ts.sac.policy, ts.history, ts.history_count, key)   # one seed's TrainState

``evaluate_seeds`` runs it for every seed of a restored checkpoint and averages over seeds (what
``smm-jax eval`` writes to eval.json); ``eval_table`` prints that as a table.

Groups of episodes (``groups(K)``): ``skill_<k>`` (the current policy with z = k), ``mixture``
(the current policy, z ~ p(z) per episode) and ``historical`` (a policy snapshot drawn uniformly
from the filled history slots, z ~ p(z); the current policy when there is no history), which is
the mixture fictitious play averages (paper, App. A). For each group:
  * ``visits``: counts of the visited states s_1..s_T on the density grid, shape ``grid.shape``
    (empty, and ``entropy`` NaN, when the run has no grid: ``smm_jax.env_spec``);
  * ``coverage``: (num_goals,) fraction of the group's episodes that enter goal region i (for the
    star mazes, the goal at the end of hall i);
  * ``entropy``: entropy (nats) of the visited-state histogram on the grid (the "state entropy of
    visited xy" for the star mazes, whose grid is xy);
  * ``episode_return``: mean env return of an episode;
  * ``xy``: (episodes, T, 2) the first two grid axes (else density axes) of each step, for drawing
  trajectories;
  * star mazes also: ``hall_visits`` (fraction of visits in the centre and in each hall),
    ``tv_to_target`` and ``kl_to_target`` (total variation and KL(visits || p*) on the grid).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from smm_jax import history as history_lib
from smm_jax.density import histogram
from smm_jax.env_spec import spec_of
from smm_jax.sac import make_sac


def groups(num_skills: int) -> list[str]:
    return [f"skill_{k}" for k in range(num_skills)] + ["mixture", "historical"]


def entropy(counts: jax.Array) -> jax.Array:
    """Entropy (nats) of the distribution ``counts / sum(counts)`` over all its cells."""
    c = jnp.ravel(counts).astype(jnp.float32)
    p = c / jnp.maximum(jnp.sum(c), 1e-12)
    return -jnp.sum(jnp.where(p > 0, p * jnp.log(jnp.where(p > 0, p, 1.0)), 0.0))


def cell_centres(grid) -> jax.Array:
    """(num_bins, len(axes)) centre of every grid cell, in flat bin order."""
    idx = jnp.stack(jnp.unravel_index(jnp.arange(grid.num_bins), grid.shape), -1)
    return jnp.asarray(grid.low) + (idx + 0.5) * grid.bin_width


def target_distribution(cfg, env, grid, sub: int = 8):
    """p*(s) on the grid, for star mazes (None for other envs): each cell's mass is the integral of
    exp(c_rl * reward_scale * r_env(s)) over the part of it where the agent's centre can be (free
    space at least ``env.radius`` from the walls, if the env has one), estimated on ``sub`` x ``sub``
    points per cell, so goal discs cut by the grid or by an end cap weigh what their area does."""
    star = getattr(env, "star", None)
    if star is None:
        return None
    offsets = (jnp.arange(sub) + 0.5) / sub - 0.5
    d = jnp.stack(jnp.meshgrid(offsets, offsets, indexing="ij"), -1).reshape(-1, 2) * grid.bin_width
    xy = cell_centres(grid)[:, None, :2] + d[None]                             # (cells, sub^2, 2)
    log_p = cfg.smm.rl_coeff * cfg.smm.reward_scale * star.r_goal(xy)
    w = jnp.where(star.free(xy, margin=float(getattr(env, "radius", 0.0))), jnp.exp(log_p - jnp.max(log_p)),
                  0.0)
    w = jnp.mean(w, axis=1)
    return w / jnp.sum(w)


def distances_to_target(counts, p_star):
    """Total variation and KL(visits || p*) of the visit histogram (cells with p* = 0 ignored)."""
    c = jnp.ravel(counts).astype(jnp.float32)
    p = c / jnp.maximum(jnp.sum(c), 1e-12)
    tv = 0.5 * jnp.sum(jnp.abs(p - p_star))
    ok = (p > 0) & (p_star > 0)
    kl = jnp.sum(jnp.where(ok, p * (jnp.log(jnp.where(ok, p, 1.0)) - jnp.log(jnp.where(ok, p_star, 1.0))),
                           0.0))
    return tv, kl


def hall_fractions(counts, env, grid):
    """Fraction of visits in the centre (index 0) and in each hall (1..num_halls), for star mazes."""
    hall = env.star.hall_index(cell_centres(grid)[:, :2])                # -1 centre, else the hall
    c = jnp.ravel(counts).astype(jnp.float32)
    frac = jnp.zeros(env.star.num_halls + 1).at[hall + 1].add(c)
    return frac / jnp.maximum(jnp.sum(c), 1e-12)


def make_rollout(cfg, env, horizon: int | None = None, actions: str = "sample", spec=None, record=None,
                 same_start: bool = False):
    """``rollout(params, actor, z, key) -> (obs (E, T, obs), goal (E, T), reward (E, T), alive (E, T))``.

    ``params`` is a stack of policy params with a leading axis; episode e acts with ``params[actor[e]]`` and
    skill ``z[e]``; actions are sampled (the stochastic policy whose state marginal was trained), or with
    ``actions="mean"`` the tanh of the policy's mean. ``alive`` is 1 up to and including the step that ends
    the episode (an env that terminates, as ant_star does) and 0 after it, where the scan keeps stepping; the
    goal is then -1 and the reward 0, so the steps after a termination count nowhere. ``spec``: the env's
    ``EnvSpec`` under ``cfg``, when the caller has it. ``record(state)``, when given, adds a fifth output:
    what it returns of each step's env state, stacked (E, T, ...) (the physics, for drawing it);
    ``same_start``: every episode starts from the first one's reset, so episodes differ by skill and
    policy only (the skills side by side in a video)."""
    K = cfg.smm.num_skills
    spec = spec_of(cfg, env) if spec is None else spec
    T = spec.episode_length if horizon is None else horizon
    sac = make_sac(cfg.sac, spec.observation_size, env.action_size, K)

    def one_episode(params, z, key, start):
        k_reset, k_act = jax.random.split(key)
        state = env.reset(k_reset) if start is None else start
        z1 = jax.nn.one_hot(z, K)

        def step(carry, k):
            state, alive = carry
            if actions == "mean":
                a = jnp.tanh(sac.policy.apply(params, state.obs, z1)[0])
            else:
                a, _ = sac.act(params, state.obs, z1, k)
            state = env.step(state, a)
            goal = state.metrics["goal"].astype(jnp.int32) if spec.num_goals > 0 else jnp.full((), -1)
            goal = jnp.where(alive, goal, -1)
            out = (state.obs, goal, jnp.where(alive, state.reward, 0.0), alive.astype(jnp.float32))
            return (state, alive & (state.done == 0)), out + ((record(state),) if record else ())

        _, out = jax.lax.scan(step, (state, jnp.ones((), bool)), jax.random.split(k_act, T))
        return out

    def rollout(params, actor, z, key):
        per_episode = jax.tree.map(lambda p: p[actor], params)
        keys = jax.random.split(key, z.shape[0])
        if same_start:
            start = env.reset(jax.random.split(keys[0])[0])
            return jax.vmap(one_episode, in_axes=(0, 0, 0, None))(per_episode, z, keys, start)
        return jax.vmap(lambda p, z, k: one_episode(p, z, k, None))(per_episode, z, keys)

    return rollout


def make_evaluate(cfg, env, episodes: int = 16, horizon: int | None = None):
    """``evaluate(policy, history, history_count, key) -> {group: stats}`` for one seed (see the
    module docstring); ``history`` may be None (no snapshots)."""
    K, H, E = cfg.smm.num_skills, cfg.smm.history_size, episodes
    spec = spec_of(cfg, env)
    grid, num_goals = spec.grid, spec.num_goals
    rollout = make_rollout(cfg, env, horizon, spec=spec)
    names = groups(K)
    p_star = None if grid is None else target_distribution(cfg, env, grid)

    def evaluate(policy, history, history_count, key):
        k_mix, k_hist_z, k_slot, k_roll = jax.random.split(key, 4)
        if history is None or H == 0:
            params = jax.tree.map(lambda p: p[None], policy)
            current, hist_actor = 0, jnp.zeros((E,), jnp.int32)
        else:
            params = history_lib.stacked(history, policy)
            current = H
            slot = history_lib.draw_slots(k_slot, history_count, H, E, "uniform")
            hist_actor = jnp.where(history_count > 0, slot, current).astype(jnp.int32)
        z = jnp.concatenate([jnp.repeat(jnp.arange(K), E), jax.random.randint(k_mix, (E,), 0, K),
                             jax.random.randint(k_hist_z, (E,), 0, K)]).astype(jnp.int32)
        actor = jnp.concatenate([jnp.full(((K + 1) * E,), current, jnp.int32), hist_actor])
        obs, goal, reward, alive = rollout(params, actor, z, k_roll)   # (G*E, T, ...)
        G = K + 2
        obs, goal, reward, alive = (x.reshape((G, E) + x.shape[1:]) for x in (obs, goal, reward, alive))
        if grid is not None:
            idx = histogram.bin_index(grid, obs)                        # (G, E, T)
            counts = jax.vmap(lambda i, w: jnp.zeros(grid.num_bins).at[i.ravel()].add(w.ravel()))(idx, alive)
        if num_goals > 0:
            entered = jnp.any(goal[..., None] == jnp.arange(num_goals), axis=2)   # (G, E, goals)
            coverage = jnp.mean(entered.astype(jnp.float32), axis=1)
        else:
            coverage = jnp.zeros((G, 0))
        xy_axes = jnp.asarray((spec.axes if grid is None else grid.axes)[:2])
        out = {}
        for g, name in enumerate(names):
            extra = {}
            if p_star is not None:
                extra["tv_to_target"], extra["kl_to_target"] = distances_to_target(counts[g], p_star)
                extra["hall_visits"] = hall_fractions(counts[g], env, grid)
            out[name] = {**extra,
                "visits": jnp.zeros(0) if grid is None else counts[g].reshape(grid.shape),
                "coverage": coverage[g],
                "goals_reached": jnp.sum(coverage[g] > 0),
                "entropy": jnp.full((), jnp.nan) if grid is None else entropy(counts[g]),
                "episode_return": jnp.mean(jnp.sum(reward[g], axis=-1)),
                "xy": jnp.where(alive[g][..., None] > 0, obs[g][..., xy_axes], jnp.nan),
            }
        return out

    evaluate.groups, evaluate.grid, evaluate.num_goals = names, grid, num_goals
    return evaluate


def evaluate_seeds(cfg, env, raw: dict, seeds: list[int], episodes: int = 16, seed: int = 0):
    """``make_evaluate`` for every seed of ``raw`` (a restored TrainState as a dict, the seed axis
    leading when there are several) and the mean over seeds. Returns (result, trajectories): result
    holds per seed and on average each group's coverage, goals reached, entropy and return (plus
    the visits per seed), and the grid; trajectories are the first seed's xy per group."""
    import numpy as np

    ev = make_evaluate(cfg, env, episodes=episodes)
    run = jax.jit(ev, compiler_options=getattr(env, "compiler_options", None))   # the env's XLA options
    policy, history, count = raw["sac"]["policy"], raw.get("history"), raw["history_count"]
    key = jax.random.key(seed)
    per_seed, trajectories = {}, None
    for i, s in enumerate(seeds):
        pick = (lambda x: x) if len(seeds) == 1 else (lambda x, i=i: x[i])
        out = jax.device_get(run(jax.tree.map(pick, policy),
                                 None if history is None else jax.tree.map(pick, history),
                                 pick(np.asarray(count)), jax.random.fold_in(key, i)))
        per_seed[s] = {g: {"coverage": np.asarray(out[g]["coverage"]).tolist(),
                           "goals_reached": int(out[g]["goals_reached"]), "entropy": float(out[g]["entropy"]),
                           "episode_return": float(out[g]["episode_return"]),
                           "visits": np.asarray(out[g]["visits"]).tolist()} for g in ev.groups}
        if trajectories is None:
            trajectories = {g: np.asarray(out[g]["xy"]) for g in ev.groups}
    mean = {}
    for g in ev.groups:
        rows = [per_seed[s][g] for s in seeds]
        mean[g] = {"coverage": (np.mean([r["coverage"] for r in rows], axis=0).tolist()
                                if ev.num_goals else []),
                   "goals_reached": float(np.mean([r["goals_reached"] for r in rows])),
                   "entropy": float(np.mean([r["entropy"] for r in rows])),
                   "episode_return": float(np.mean([r["episode_return"] for r in rows]))}
    grid = ev.grid
    result = {"epoch": int(np.max(np.asarray(raw["epoch"]))), "episodes": episodes, "seed": seed,
              "grid": None if grid is None else {"axes": list(grid.axes), "low": list(grid.low),
                                                 "bin_width": grid.bin_width, "shape": list(grid.shape)},
              "max_entropy": float(np.log(grid.num_bins)) if grid is not None else float("nan"),
              "num_goals": ev.num_goals, "mean": mean, "seeds": {str(s): v for s, v in per_seed.items()}}
    return result, trajectories


def eval_table(title: str, result: dict) -> str:
    """``evaluate_seeds``' means as a text table, one row per group."""
    goals = result["num_goals"]
    head = f"{'group':<12} {'return':>8} {'entropy':>8} {'goals':>6}"
    if goals:
        head += "  coverage per goal (" + " ".join(f"g{i}" for i in range(goals)) + ")"
    where = f", checkpoint {result['checkpoint']}" if "checkpoint" in result else ""
    lines = [f"{title}{where}, {result['episodes']} episodes per group, mean over {len(result['seeds'])} "
             "seed(s); "
             f"entropy in nats (max {result['max_entropy']:.2f})", head]
    for g, r in result["mean"].items():
        line = f"{g:<12} {r['episode_return']:>8.3f} {r['entropy']:>8.3f} {r['goals_reached']:>6.2f}"
        if goals:
            line += "  " + " ".join(f"{c:.2f}" for c in r["coverage"])
        lines.append(line)
    return "\n".join(lines)
