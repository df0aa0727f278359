"""ant_star under uniform random actions: is the physics plausible, and how far do random ants get?

For each contact-solver setting (``--settings``: ``solver:iterations:ls_iterations``, default the
env's own), ``--episodes`` envs (vmapped, one jitted scan, no auto-reset) take i.i.d. uniform actions
in [-1, 1]^8 for ``--steps`` steps at ``--hall-length``. Reported, with termination off (the whole
episode) and on (each episode up to and including its first unhealthy step, torso z outside the
env's healthy_z_range or a non-finite state, as the trainer stores that transition and then
resets):

  * max torso z, and the share of steps with z > 1.0 (the top of gym's healthy range) and z < 0.2;
  * the xy distance from the episode's start: the max over episodes, and the mean / median of each
    episode's max; the number of episodes that enter any goal region (and which goals);
  * with termination on: how many episodes terminate, and their mean length;
  * raw env steps/s of the rollout itself (``--episodes`` envs; the compile is timed apart) and,
    with ``--throughput-n``, of jit(scan(vmap(step))) at other N (``benchmarks.env_throughput``).

With ``--no-terminate`` the env is built with terminate=False (its done stays 0; the "on" numbers
are then computed here from z); otherwise the env's done is checked against that computation.
Writes benchmarks/results/ant_random-<date>.json (``--no-record``: nothing), and with ``--md`` a line
in benchmarks/RESULTS.md too (``benchmarks.common.record``).

    python -m benchmarks.ant_random --episodes 50 --hall-length 3
    python -m benchmarks.ant_random --iterations 4 --ls-iterations 10 --no-terminate
    python -m benchmarks.ant_random --settings newton:1:4 newton:4:10 cg:10:10 --throughput-n 256
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import jax
import numpy as np

import envs
from benchmarks.common import record
from envs.ant_star import SOLVERS


def parse_setting(spec: str) -> dict:
    """``solver:iterations:ls_iterations`` (e.g. ``newton:4:10``) -> env options."""
    parts = spec.split(":")
    if len(parts) != 3:
        raise SystemExit(f"--settings: {spec!r} is not solver:iterations:ls_iterations")
    return {"solver": parts[0], "iterations": int(parts[1]), "ls_iterations": int(parts[2])}


def physics_state(ps):
    """What mjx.step reads of a state here: qpos, qvel and the solver's warm start."""
    return ps.q, ps.qd, ps.qacc_warmstart


def one_step_fn(env):
    """jit((q, qd, warmstart, action), batched -> qd after one env step from that state)."""
    def one(q, qd, warm, a):
        ps = env.pipeline_init(q, qd).replace(qacc_warmstart=warm)
        return env.pipeline_step(ps, a).qd
    return jax.jit(jax.vmap(one))


def one_step_error(env, ref_step, before, acts, every):
    """One env step from states of the rollout (every ``every``-th step of each episode), with
    ``env``'s solver setting and with the reference's (``ref_step``, a ``one_step_fn``): how far the
    new velocities are apart, relative to the reference's velocity change."""
    q, qd, warm = (np.asarray(x)[::every].reshape((-1,) + x.shape[2:]) for x in before)
    a = np.asarray(acts)[::every].reshape(-1, acts.shape[-1])
    mine, ref = one_step_fn(env)(q, qd, warm, a), ref_step(q, qd, warm, a)
    mine, ref = np.asarray(mine), np.asarray(ref)
    rel = np.linalg.norm(mine - ref, axis=-1) / np.maximum(np.linalg.norm(ref - qd, axis=-1), 1e-9)
    lin = np.linalg.norm(mine[:, :3] - ref[:, :3], axis=-1)            # torso linear velocity, m/s
    return {"states": int(q.shape[0]), "rel_dqd_median": float(np.median(rel)),
            "rel_dqd_p90": float(np.percentile(rel, 90)), "rel_dqd_p99": float(np.percentile(rel, 99)),
            "rel_dqd_max": float(rel.max()), "torso_vel_err_median": float(np.median(lin)),
            "torso_vel_err_p90": float(np.percentile(lin, 90)),
            "torso_vel_err_p99": float(np.percentile(lin, 99)),
            "torso_vel_err_max": float(lin.max())}


def rollout_fn(env, n, steps):
    """jit(key -> (start xy (n, 2), per-step (z, xy, goal, done, unhealthy), the physics state
    before each step and its action)), each with leading axes (steps, n)."""
    def run(key):
        k_reset, k_act = jax.random.split(key)
        s = jax.vmap(env.reset)(jax.random.split(k_reset, n))

        def body(s, k):
            a = jax.random.uniform(k, (n, env.action_size), minval=-1.0, maxval=1.0)
            before = physics_state(s.pipeline_state)
            s = jax.vmap(env.step)(s, a)
            ps = s.pipeline_state
            out = (ps.q[:, 2], ps.q[:, :2], s.metrics["goal"], s.done, jax.vmap(env.unhealthy)(ps))
            return s, (out, before, a)
        s0_xy = s.pipeline_state.q[:, :2]
        _, (out, before, acts) = jax.lax.scan(body, s, jax.random.split(k_act, steps))
        return s0_xy, out, before, acts
    return jax.jit(run)


def stats(z, dist, goal, alive, num_goals):
    """Statistics over the steps where ``alive`` (steps, n) is true."""
    n = z.shape[1]
    zs = z[alive]
    ep_max = np.where(alive, dist, 0.0).max(0)                        # (n,)
    entered = [(np.where(alive, goal, -1) == g).any(0) for g in range(num_goals)]   # each (n,)
    any_goal = np.any(entered, axis=0)
    return {
        "steps": int(alive.sum()),
        "max_z": float(zs.max()),
        "share_z_above_1": float((zs > 1.0).mean()),
        "share_z_below_0.2": float((zs < 0.2).mean()),
        "max_dist": float(ep_max.max()),
        "mean_ep_max_dist": float(ep_max.mean()),
        "median_ep_max_dist": float(np.median(ep_max)),
        "episodes": n,
        "episodes_z_above_1": int(((z > 1.0) & alive).any(0).sum()),
        "episodes_z_below_0.2": int(((z < 0.2) & alive).any(0).sum()),
        "episodes_reaching_a_goal": int(any_goal.sum()),
        "episodes_per_goal": [int(e.sum()) for e in entered],
    }


def measure(opts, a, ref_step=None):
    env = envs.make("ant_star", hall_length=a.hall_length, terminate=not a.no_terminate, **opts)
    run = rollout_fn(env, a.episodes, a.steps)
    key = jax.random.PRNGKey(a.seed)
    t0 = time.perf_counter()
    compiled = run.lower(key).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    s0_xy, (z, xy, goal, done, unhealthy), before, acts = jax.block_until_ready(compiled(key))
    run_s = time.perf_counter() - t0
    z, goal, done, unhealthy = map(np.asarray, (z, goal, done, unhealthy))
    dist = np.linalg.norm(np.asarray(xy) - np.asarray(s0_xy)[None], axis=-1)      # (steps, n)
    bad = unhealthy > 0
    if not a.no_terminate:
        assert np.array_equal(done > 0, bad), "env's done differs from the unhealthy test"
    else:
        assert not done.any(), "terminate=False but done was set"
    first = np.where(bad.any(0), bad.argmax(0), a.steps)               # first unhealthy step, or steps
    t = np.arange(a.steps)[:, None]
    alive = t <= first                                                 # up to and including it
    terminated = first < a.steps
    z_end = z[np.minimum(first, a.steps - 1), np.arange(a.episodes)]    # z at each episode's last step
    lo, hi = env.healthy_z_range
    r = {"options": dict(opts, terminate=not a.no_terminate, hall_length=a.hall_length,
                         healthy_z_range=list(env.healthy_z_range)),
         "termination_off": stats(z, dist, goal, np.ones_like(alive), env.num_goals),
         "termination_on": dict(stats(z, dist, goal, alive, env.num_goals),
                                episodes_terminated=int(terminated.sum()),
                                terminated_high=int((terminated & (z_end > hi)).sum()),
                                terminated_low=int((terminated & (z_end < lo)).sum()),
                                mean_episode_length=float(np.minimum(first + 1, a.steps).mean())),
         "rollout": {"n": a.episodes, "steps": a.steps, "compile_s": compile_s, "run_s": run_s,
                     "steps_per_s": a.episodes * a.steps / run_s}}
    if ref_step is not None:
        r["one_step_vs_reference"] = dict(one_step_error(env, ref_step, before, acts, a.reference_every),
                                          reference=a.reference)
        # the own setting's step from a saved state reproduces the rollout (up to float rounding:
        # a separately compiled program)
        own = one_step_fn(env)(*(x[a.steps // 2] for x in before), acts[a.steps // 2])
        gap = float(np.abs(np.asarray(own) - np.asarray(before[1][a.steps // 2 + 1])).max())
        r["one_step_vs_reference"]["self_check_max_abs"] = gap
        if gap > 1e-2 * max(float(np.abs(np.asarray(own)).max()), 1.0):
            print(f"warning: a step from a saved state is {gap:.3g} from the rollout's", flush=True)
    if a.throughput_n:
        from benchmarks.env_throughput import measure as throughput
        r["throughput"] = [throughput(env, n, a.throughput_steps, 2) for n in a.throughput_n]
    return r


def line(name, r):
    off, on, ro = r["termination_off"], r["termination_on"], r["rollout"]
    e = r.get("one_step_vs_reference")
    err = (f"; one step vs {e['reference']}: rel. velocity-change error p90 {e['rel_dqd_p90']:.3f} "
           f"p99 {e['rel_dqd_p99']:.3f} max {e['rel_dqd_max']:.3f}, torso velocity error p90 "
           f"{e['torso_vel_err_p90']:.3f} p99 {e['torso_vel_err_p99']:.3f} m/s") if e else ""
    tp = "".join(f", N={t['n']} {t['steps_per_s']:.0f}/s" for t in r.get("throughput", []))
    return (f"{name}: off: max z {off['max_z']:.2f}, z>1 {100 * off['share_z_above_1']:.1f}% of steps, "
            f"dist max {off['max_dist']:.2f} mean {off['mean_ep_max_dist']:.2f}, "
            f"eps z>1 {off['episodes_z_above_1']}, goal eps "
            f"{off['episodes_reaching_a_goal']}/{off['episodes']}; "
            f"on: {on['episodes_terminated']} terminated ({on['terminated_high']} high, "
            f"{on['terminated_low']} low; "
            f"mean len {on['mean_episode_length']:.0f}), "
            f"dist max {on['max_dist']:.2f} mean {on['mean_ep_max_dist']:.2f}, "
            f"goal eps {on['episodes_reaching_a_goal']}; "
            f"{ro['steps_per_s']:.0f} steps/s at N={ro['n']} (compile {ro['compile_s']:.0f}s){tp}{err}")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=50, help="episodes (vmapped envs)")
    p.add_argument("--steps", type=int, default=500, help="steps per episode")
    p.add_argument("--hall-length", type=float, default=3.0)
    p.add_argument("--iterations", type=int, help="the solver's iterations (default: the env's)")
    p.add_argument("--ls-iterations", type=int, help="its line-search iterations (default: the env's)")
    p.add_argument("--solver", choices=sorted(SOLVERS),
                   help="newton or cg (default: the env's)")
    p.add_argument("--settings", nargs="+", metavar="SOLVER:IT:LS",
                   help="several solver settings, one after the other (instead of the three above)")
    p.add_argument("--no-terminate", action="store_true", help="build the env with terminate=False")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--reference", metavar="SOLVER:IT:LS", default="newton:100:50",
                   help="compare one env step from rollout states with this setting's ('' for none)")
    p.add_argument("--reference-every", type=int, default=10, help="every n-th step of each episode")
    p.add_argument("--throughput-n", type=int, nargs="*", default=[],
                   help="also time scan(vmap(step)) at these N")
    p.add_argument("--throughput-steps", type=int, default=100)
    p.add_argument("--no-record", action="store_true", help="write no JSON")
    p.add_argument("--md", action="store_true", help="also append a line to benchmarks/RESULTS.md")
    a = p.parse_args(argv)
    if a.settings:
        settings = [parse_setting(s) for s in a.settings]
    else:
        settings = [{k: v for k, v in (("solver", a.solver), ("iterations", a.iterations),
                                       ("ls_iterations", a.ls_iterations)) if v is not None}]
    defaults = envs.options("ant_star")
    ref_step = None
    if a.reference:
        ref_step = one_step_fn(envs.make("ant_star", hall_length=a.hall_length, **parse_setting(a.reference)))
    results = {}
    for opts in settings:
        full = {k: opts.get(k, defaults[k]) for k in ("solver", "iterations", "ls_iterations")}
        name = f"{full['solver']}:{full['iterations']}:{full['ls_iterations']}"
        t0 = time.perf_counter()
        results[name] = measure(opts, a, ref_step)
        results[name]["wall_s"] = time.perf_counter() - t0
        print(line(name, results[name]), flush=True)
    if a.no_record:
        return results
    out = record("ant_random", results, "; ".join(line(k, r) for k, r in results.items()), line=a.md)
    print(f"wrote {out}" + (" and a line in benchmarks/RESULTS.md" if a.md else ""))
    return results


if __name__ == "__main__":
    main()
