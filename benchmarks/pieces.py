"""Where one train step's time goes: each piece jitted alone in a scan of --iters iterations, at the
vs_brax_sac settings (N envs, batch B, HxH nets), next to the whole train step (one vector env
step + U updates) measured the same way. Microseconds per call, best of --repeats.

Pieces: env step (EpisodeWrapper, N envs), policy act (N), replay add (N rows into the ring),
histogram observe (N states, scatter-add), replay sample (B rows, gather), histogram log_prob (B),
discriminator update (B), SAC update (critic + actor + alpha + polyak, B), and one dense HxH layer
on B rows (matmul + bias + relu): the matmul rate this machine gives the updates' shapes. The two
updates' FLOPs (XLA's cost analysis) over their time, next to that layer's rate, say how close the
updates run to the matmul bound ("roofline" in the output).

    python -m benchmarks.pieces --env point_star
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import optax  # noqa: E402
from brax.envs.wrappers.training import EpisodeWrapper  # noqa: E402

import envs  # noqa: E402
from benchmarks.common import record  # noqa: E402
from smm_jax import default_config, make_train, override  # noqa: E402
from smm_jax import replay  # noqa: E402
from smm_jax.density import histogram  # noqa: E402
from smm_jax.networks import MLP  # noqa: E402
from smm_jax.sac import Batch, make_sac  # noqa: E402


COMPILE = {}   # first call (trace + compile + one run) of each piece's scan


def per_call(body, carry, iters, repeats):
    """Microseconds per iteration of ``carry = body(carry, key)`` inside one jitted scan."""
    def run(c, key):
        return jax.lax.scan(lambda c, k: (body(c, k), None), c, jax.random.split(key, iters))[0]
    f = jax.jit(run)
    t0 = time.perf_counter()
    jax.block_until_ready(f(carry, jax.random.key(1)))
    COMPILE[body] = time.perf_counter() - t0
    best = float("inf")
    for r in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(f(carry, jax.random.key(r + 2)))
        best = min(best, time.perf_counter() - t0)
    return 1e6 * best / iters


def flops(fn, *args) -> float:
    """FLOPs of one call of ``fn(*args)``, from XLA's cost analysis of the compiled program."""
    cost = jax.jit(fn).lower(*args).compile().cost_analysis()
    cost = cost[0] if isinstance(cost, (list, tuple)) else cost
    return float(cost["flops"])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="point_star")
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--batch-size", type=int, default=128)
    p.add_argument("--hidden", type=int, default=256)
    p.add_argument("--skills", type=int, default=4)
    p.add_argument("--capacity", type=int, default=100_000)
    p.add_argument("--iters", type=int, default=256)
    p.add_argument("--repeats", type=int, default=3)
    a = p.parse_args(argv)
    N, B, K, H = a.num_envs, a.batch_size, a.skills, (a.hidden, a.hidden)
    env = envs.make(a.env)
    cfg = override(default_config(a.env, "smm"), {
        "smm.num_skills": K, "train.num_envs": N, "train.updates_per_env_step": 1 / N, "train.batch_size": B,
        "sac.hidden": H, "smm.disc_hidden": H, "train.steps_per_epoch": N * a.iters,
        "train.learning_starts": 0, "train.buffer_capacity": a.capacity,
        "train.total_env_steps": max(a.capacity, 3 * N * a.iters)})
    train = make_train(cfg, env)
    ts = jax.jit(train.init)(jax.random.key(0))
    us = {}
    wrapped = EpisodeWrapper(env, env.default_episode_length, 1)
    v_step = jax.vmap(wrapped.step)
    act_size, obs_size = env.action_size, env.observation_size

    def env_body(s, k):
        return v_step(s, jax.random.uniform(k, (N, act_size), minval=-1, maxval=1))
    us["env_step"] = per_call(env_body, ts.env_state, a.iters, a.repeats)

    sac = make_sac(cfg.sac, obs_size, act_size, K)
    obs = ts.env_state.obs
    z1 = jax.nn.one_hot(jnp.zeros(N, jnp.int32), K)

    def act_body(c, k):
        act, _ = sac.act(ts.sac.policy, obs + c[:, :1].sum() * 0, z1, k)
        return c + act[:, :1]
    us["policy_act"] = per_call(act_body, jnp.zeros((N, act_size)), a.iters, a.repeats)

    tr = {"s": obs, "z": jnp.zeros(N, jnp.int32), "a": jnp.zeros((N, act_size)), "r_env": jnp.zeros(N),
          "s2": obs, "done": jnp.zeros(N), "truncation": jnp.zeros(N)}
    us["replay_add"] = per_call(lambda b, k: replay.add(b, tr), ts.buffer, a.iters, a.repeats)
    us["histogram_observe"] = per_call(
        lambda h, k: histogram.observe(h, obs + jax.random.normal(k, obs.shape), tr["z"]),
        ts.visits, a.iters, a.repeats)
    full = replay.add(ts.buffer, jax.tree.map(lambda x: jnp.repeat(x, 64, 0), tr))

    def sample_body(c, k):
        b = replay.sample(full, k, B)
        return c + jnp.sum(b["s2"]) + jnp.sum(b["a"]) + jnp.sum(b["s"])
    us["replay_sample"] = per_call(sample_body, jnp.zeros(()), a.iters, a.repeats)
    s_b = jax.random.normal(jax.random.key(3), (B, obs_size))
    z_b = jax.random.randint(jax.random.key(4), (B,), 0, K)
    us["histogram_log_prob"] = per_call(
        lambda c, k: c + jnp.sum(histogram.log_prob(ts.visits, s_b + c, z_b)), jnp.zeros(()), a.iters, a.repeats)

    disc_net, disc_opt = MLP(H, K), optax.adam(1e-3)
    axes = jnp.asarray(env.density_axes)

    def disc_body(c, k):
        p, o = c
        def loss(p):
            lg = disc_net.apply(p, s_b[:, axes])
            return -jnp.mean(jnp.take_along_axis(jax.nn.log_softmax(lg), z_b[:, None], -1))
        g = jax.grad(loss)(p)
        u, o = disc_opt.update(g, o, p)
        return optax.apply_updates(p, u), o
    dp = disc_net.init(jax.random.key(5), s_b[:, axes])
    us["disc_update"] = per_call(disc_body, (dp, disc_opt.init(dp)), a.iters, a.repeats)

    # s2, a and r distinct from s and from zeros: with s2 = s, XLA merges the policy's forward passes
    # on s and s2 (the critic's target and the actor's loss) and the piece does less than an update.
    kb = jax.random.split(jax.random.key(6), 3)
    batch = Batch(s_b, jax.nn.one_hot(z_b, K), jax.random.uniform(kb[0], (B, act_size), minval=-1, maxval=1),
                  jax.random.normal(kb[1], (B,)), s_b + 0.1 * jax.random.normal(kb[2], (B, obs_size)), jnp.zeros(B))
    def sac_body(st, k):
        return sac.update(st, batch, k)[0]
    us["sac_update"] = per_call(sac_body, ts.sac, a.iters, a.repeats)
    w, bias = jnp.eye(a.hidden) * 0.5, jnp.zeros(a.hidden)
    us["dense_layer"] = per_call(lambda x, k: jax.nn.relu(x @ w + bias) + 1e-3, jnp.ones((B, a.hidden)),
                                 a.iters, a.repeats)
    mflop = {"disc_update": flops(disc_body, (dp, disc_opt.init(dp)), jax.random.key(0)) / 1e6,
             "sac_update": flops(sac_body, ts.sac, jax.random.key(0)) / 1e6,
             "dense_layer": 2 * B * a.hidden * a.hidden / 1e6}
    gflops = {k: v / us[k] * 1e3 for k, v in mflop.items()}   # MFLOP / us = TFLOP/s

    # The whole step: one epoch of a iters vector steps, all learning (warm-up = one batch only),
    # and the same with updates switched off (train.updates_per_env_step=0).
    def whole(tr):
        epoch = jax.jit(tr.epoch)
        ts2 = jax.jit(tr.init)(jax.random.key(0))
        t0 = time.perf_counter()
        ts2, _ = jax.block_until_ready(epoch(ts2))
        COMPILE[tr] = time.perf_counter() - t0
        best = float("inf")
        for _ in range(a.repeats):
            t0 = time.perf_counter()
            ts2, _ = jax.block_until_ready(epoch(ts2))
            best = min(best, time.perf_counter() - t0)
        return 1e6 * best / a.iters
    us["whole_step_no_updates"] = whole(make_train(override(cfg, {"train.updates_per_env_step": 0}), env))
    us["whole_train_step"] = whole(train)
    parts = [k for k in us if not k.startswith("whole") and k != "dense_layer"]
    first_call_s = dict(zip(us, COMPILE.values()))   # insertion order: one entry per measurement
    us["sum_of_pieces"] = sum(us[k] for k in parts)
    res = {"env": a.env, "num_envs": N, "batch_size": B, "hidden": list(H), "skills": K,
           "capacity": a.capacity, "microseconds_per_call": us, "first_call_s": first_call_s,
           "share_of_sum": {k: us[k] / us["sum_of_pieces"] for k in parts},
           "mflop_per_call": mflop, "gflop_per_s": gflops,
           "roofline": {k: gflops[k] / gflops["dense_layer"] for k in ("disc_update", "sac_update")}}
    print("GFLOP/s", {k: round(v) for k, v in gflops.items()}, "of the dense layer's:",
          {k: round(v, 2) for k, v in res["roofline"].items()}, flush=True)
    for k, v in us.items():
        print(f"{k:22s} {v:9.1f} us   first call {first_call_s.get(k, float('nan')):5.1f} s", flush=True)
    summary = (f"{a.env} N={N} B={B} {a.hidden}x{a.hidden} K={K}, us per call: "
               + ", ".join(f"{k} {v:.0f}" for k, v in us.items())
               + "; GFLOP/s: " + ", ".join(f"{k} {v:.0f} ({mflop[k]:.0f} MFLOP)" for k, v in gflops.items())
               + ", i.e. " + ", ".join(f"{k} at {v:.0%} of the dense layer's rate" for k, v in res["roofline"].items()))
    record(f"pieces_{a.env}_N{N}", res, summary)
    return res


if __name__ == "__main__":
    main()
