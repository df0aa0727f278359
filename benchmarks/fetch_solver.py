"""Fetch's contact solver settings, each measured for speed and for physics, side by side in one run.

Speed: raw env steps/s of N vmapped envs under uniform random actions (as ``env_throughput``), the
variants' programs compiled first, then timed in interleaved rounds (best of --repeats). Physics,
against MuJoCo C on the same model with the model's own solver (Newton, 100 / 50 iterations,
tolerance 1e-8, float64): two scripted episodes of 50 steps, closed-loop on the observation (a push:
the fingers lowered behind the block and driven through it along -x; a grasp-and-lift: above the
block, down, fingers closed, up), the largest distance between the two block trajectories (mm); and
--random episodes of uniform random actions (the same actions in C and in MJX), the block's
displacement from its start after 50 steps (mean and 90th percentile, m, each side) and the largest
per-episode difference. Also the solver's iterations per physics step (mean, max) in the batch.

    python -m benchmarks.fetch_solver --n 16 --variants base=20,20,1e-8 tol=20,20,1e-5 it4=4,4,1e-8

A variant is NAME=ITERATIONS,LS_ITERATIONS,TOLERANCE[,MAX_CONTACT_POINTS][,timestep=S,n_frames=N]
(the env options ``iterations``, ``ls_iterations``, ``tolerance``, ``max_contact_points``, and the
physics step and steps per env step; MuJoCo C keeps the model's 0.002 s x 20):

    python -m benchmarks.fetch_solver --n 64 --variants base=10,10,1e-8,4 \
        dt4=10,10,1e-8,4,timestep=0.004,n_frames=10
"""
from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

import envs
from envs import fetch_model
from benchmarks.common import add_record_option, record
from benchmarks.env_throughput import random_rollout

T = 50
SPEED_STEPS = 25   # env steps per timed rollout


def script(kind, grip, block, t):
    """The scripted action (4,) at step t from the grip and block positions (numpy or jax)."""
    xp = jnp if isinstance(grip, jax.Array) else np
    if kind == "push":     # behind the block (+x), down to its height, 1.5 cm per step along -x, still
        target = block + xp.array([0.07, 0.0, 0.0]) + xp.where(t < 8, 0.08, 0.0) * xp.array([0.0, 0.0, 1.0])
        grip_cmd = -1.0
    else:                  # grasp and lift: above, down, close (holding still), then 2 cm up per step
        above = block + xp.array([0.0, 0.0, 0.08])
        target = xp.where(t < 10, above, xp.where(t < 25, block, grip))
        grip_cmd = xp.where(t < 20, 1.0, -1.0)
    move = xp.clip((target - grip) / 0.05, -1.0, 1.0)
    if kind == "push":
        move = xp.where(t >= 15, xp.where(t < 30, xp.array([-0.3, 0.0, 0.0]), xp.zeros(3)), move)
    else:
        move = xp.where(t >= 30, xp.array([0.0, 0.0, 0.4]), move)
    return xp.concatenate([move, xp.reshape(grip_cmd, (1,)) * xp.ones(1)])


def reference_model():
    """MuJoCo C's model: the same edits, the model's own solver (Newton 100 / 50, every contact)."""
    mj = fetch_model.fetch_spec(100, 50, 1e-8, None).compile()
    mj.eq_data[0, :7] = [0, 0, 0, 0, 0, 0, 1]     # gym's reset_mocap_welds, as the env's start state
    return mj


def run_c(env, mj, actions=None, kind=None):
    """Block positions (steps + 1, 3) of one episode in MuJoCo C (float64) on ``reference_model()``:
    the given actions (steps, 4), else T steps of the script ``kind``."""
    d = mujoco.MjData(mj)
    for k, v in env._start.items():
        getattr(d, k)[:] = np.asarray(v, np.float64)
    mujoco.mj_forward(mj, d)
    out = [d.site_xpos[env._obj_site].copy()]
    for t in range(T if actions is None else len(actions)):
        a = actions[t] if actions is not None else script(kind, d.site_xpos[env._grip_site].copy(),
                                                          d.site_xpos[env._obj_site].copy(), t)
        env._mj_step(mj, d, np.asarray(a, np.float64), env._n_frames)
        out.append(d.site_xpos[env._obj_site].copy())
    return np.array(out)


def run_mjx(env, actions=None, kinds=()):
    """Block positions (B, T + 1, 3): scripted (``kinds``) or given actions (B, T, 4), all vmapped."""
    B = len(kinds) if actions is None else actions.shape[0]

    def episodes(key):
        s = jax.vmap(env.reset)(jax.random.split(key, B))

        def body(s, t):
            if actions is None:
                a = jnp.stack([script(k, s.obs[i, 0:3], s.obs[i, 3:6], t) for i, k in enumerate(kinds)])
            else:
                a = jnp.asarray(actions)[:, t]
            s = jax.vmap(env.step)(s, a)
            return s, s.obs[:, 3:6]
        s0 = s.obs[:, 3:6]
        _, blocks = jax.lax.scan(body, s, jnp.arange(T))
        return jnp.concatenate([s0[None], blocks]).transpose(1, 0, 2)
    return np.asarray(jax.jit(episodes, compiler_options=env.compiler_options)(jax.random.PRNGKey(0)))


def speed_program(env, n):
    """The random-action rollout of ``env_throughput`` (25 steps), compiled and run once."""
    run = random_rollout(env, n, SPEED_STEPS)
    t0 = time.perf_counter()
    c = jax.jit(run, compiler_options=env.compiler_options).lower(jax.random.PRNGKey(0)).compile()
    jax.block_until_ready(c(jax.random.PRNGKey(0)))
    return c, time.perf_counter() - t0


def parse_variant(text):
    name, _, vals = text.partition("=")
    it, ls, tol, *rest = vals.split(",")
    kw = {"iterations": int(it), "ls_iterations": int(ls), "tolerance": float(tol)}
    if rest and "=" not in rest[0]:
        kw["max_contact_points"] = int(rest.pop(0))
    for item in rest:                     # timestep=S, n_frames=N
        key, _, value = item.partition("=")
        kw[key] = int(value) if key == "n_frames" else float(value)
    return name, kw


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n", type=int, default=16, help="parallel envs for the speed measurement")
    p.add_argument("--variants", nargs="+", default=["base=20,20,1e-8"], metavar="NAME=IT,LS,TOL")
    p.add_argument("--random", type=int, default=16, help="random-action episodes for the physics check")
    p.add_argument("--repeats", type=int, default=3)
    add_record_option(p)
    a = p.parse_args(argv)
    variants = dict(parse_variant(v) for v in a.variants)
    actions = np.asarray(jax.random.uniform(jax.random.PRNGKey(1), (a.random, T, 4), minval=-1, maxval=1))
    ref_env = envs.make("fetch")
    mj = reference_model()
    c_script = {k: run_c(ref_env, mj, kind=k) for k in ("push", "lift")}
    c_random = np.stack([run_c(ref_env, mj, actions=actions[i]) for i in range(a.random)])
    c_disp = np.linalg.norm(c_random[:, -1] - c_random[:, 0], axis=-1)
    res = {"n": a.n, "T": T, "random": a.random,
           "c": {"push_moved_m": float(np.linalg.norm(c_script["push"][-1] - c_script["push"][0])),
                 "lift_rise_m": float(c_script["lift"][-1, 2] - c_script["lift"][0, 2]),
                 "random_disp_mean": float(c_disp.mean()),
                 "random_disp_p90": float(np.quantile(c_disp, 0.9))},
           "variants": {}}
    progs = {}
    for name, kw in variants.items():
        env = envs.make("fetch", **kw)
        blocks = run_mjx(env, kinds=("push", "lift"))
        rblocks = run_mjx(env, actions=actions)
        disp = np.linalg.norm(rblocks[:, -1] - rblocks[:, 0], axis=-1)
        progs[name], compile_s = speed_program(env, a.n)
        res["variants"][name] = dict(kw, **{
            "push_err_mm": 1e3 * float(np.linalg.norm(blocks[0] - c_script["push"], axis=-1).max()),
            "lift_err_mm": 1e3 * float(np.linalg.norm(blocks[1] - c_script["lift"], axis=-1).max()),
            "lift_rise_m": float(blocks[1, -1, 2] - blocks[1, 0, 2]),
            "random_disp_mean": float(disp.mean()), "random_disp_p90": float(np.quantile(disp, 0.9)),
            "random_final_err_max_mm":
                1e3 * float(np.linalg.norm(rblocks[:, -1] - c_random[:, -1], axis=-1).max()),
            "compile_s": compile_s})
        print(name, ", ".join(f"{k} {v:.4g}" for k, v in res["variants"][name].items()), flush=True)
    best = {k: float("inf") for k in progs}
    for r in range(a.repeats):
        for k, c in progs.items():
            t0 = time.perf_counter()
            jax.block_until_ready(c(jax.random.PRNGKey(r + 1)))
            best[k] = min(best[k], time.perf_counter() - t0)
    first = next(iter(best))
    for k, v in best.items():
        res["variants"][k]["steps_per_s"] = a.n * SPEED_STEPS / v
        res["variants"][k]["speedup"] = best[first] / v
        steps_s = res["variants"][k]["steps_per_s"]
        print(f"{k:10s} {steps_s:8.0f} env steps/s  {best[first] / v:5.2f}x {first}", flush=True)
    print("MuJoCo C:", res["c"], flush=True)
    if a.no_record:
        return res
    c = res["c"]

    def one(k, v):
        mcp = f", {v['max_contact_points']} contacts" if "max_contact_points" in v else ""
        return (f"{k} ({v['iterations']}/{v['ls_iterations']}, tol {v['tolerance']:g}{mcp}) "
                f"{v['steps_per_s']:.0f} steps/s {v['speedup']:.2f}x, push {v['push_err_mm']:.1f} mm, "
                f"lift {v['lift_err_mm']:.1f} mm off C, random disp mean {v['random_disp_mean']:.3f} m, "
                f"final block {v['random_final_err_max_mm']:.1f} mm off C at most")
    line = (f"fetch N={a.n}, MuJoCo C: push moved the block {c['push_moved_m']:.3f} m, lift raised it "
            f"{c['lift_rise_m']:.3f} m, random disp mean {c['random_disp_mean']:.3f} m: "
            + "; ".join(one(k, v) for k, v in res["variants"].items()))
    out = record("fetch_solver", res, line)
    print(f"wrote {out} and a line in benchmarks/RESULTS.md")
    return res


if __name__ == "__main__":
    main()
