"""Trainer throughput vs the raw env, side by side in one process.

For one env and N envs: raw env steps/s (vmapped step in a scan, random actions), then the full
SMM trainer (K skills, histogram q, discriminator) and the SAC-only config, as env steps/s and
gradient updates/s of one compiled epoch (compile excluded, best of 3), plus compile time.

    python benchmarks/train_throughput.py --env point_star --num-envs 16 --updates-per-step 1
"""
from __future__ import annotations

import argparse

import jax

import envs
from benchmarks.common import record, timed
from smm_jax import default_config, make_train, override


def raw_env(env, n: int, steps: int):
    step = jax.vmap(env.step)

    def run(key):
        state = jax.vmap(env.reset)(jax.random.split(key, n))

        def body(carry, k):
            a = jax.random.uniform(k, (n, env.action_size), minval=-1, maxval=1)
            return step(carry, a), ()

        state, _ = jax.lax.scan(body, state, jax.random.split(key, steps))
        return state.obs

    return jax.jit(run)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="point_star")
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--updates-per-step", type=int, default=1)
    p.add_argument("--batch-size", type=int, default=128)
    p.add_argument("--hidden", type=int, default=256)
    p.add_argument("--steps-per-epoch", type=int, default=2048)
    args = p.parse_args(argv)
    n = args.num_envs
    env = envs.make(args.env)
    steps = args.steps_per_epoch // n
    c_raw, t_raw, _ = timed(raw_env(env, n, steps), jax.random.key(0))
    results = {"env": args.env, "num_envs": n, "updates_per_step": args.updates_per_step,
               "batch_size": args.batch_size, "hidden": args.hidden,
               "raw_env": {"env_steps_per_s": n * steps / t_raw, "compile_s": c_raw}}
    for label, method, k in (("smm_k4", "smm", 4), ("sac", "sac", 1)):
        cfg = override(default_config(args.env, method), {
            "smm.num_skills": k, "train.num_envs": n, "train.updates_per_env_step": args.updates_per_step / n,
            "train.batch_size": args.batch_size, "sac.hidden": (args.hidden, args.hidden),
            "smm.disc_hidden": (args.hidden, args.hidden), "train.steps_per_epoch": n * steps,
            "train.learning_starts": 1000, "train.total_env_steps": 1000 + 10 * n * steps})
        train = make_train(cfg, env)
        ts = jax.jit(train.init)(jax.random.key(0))
        epoch = jax.jit(train.epoch)
        c, t, _ = timed(epoch, ts)
        results[label] = {"env_steps_per_s": n * steps / t, "updates_per_s": steps * args.updates_per_step / t,
                          "compile_s": c, "vs_raw_env": (n * steps / t) / results["raw_env"]["env_steps_per_s"]}
    r = results
    summary = (f"{args.env} N={n} utd={args.updates_per_step}/step batch={args.batch_size} {args.hidden}x{args.hidden}: "
               f"raw env {r['raw_env']['env_steps_per_s']:.0f} steps/s; "
               f"SMM K=4 {r['smm_k4']['env_steps_per_s']:.0f} steps/s, {r['smm_k4']['updates_per_s']:.0f} upd/s "
               f"(compile {r['smm_k4']['compile_s']:.1f} s); "
               f"SAC {r['sac']['env_steps_per_s']:.0f} steps/s, {r['sac']['updates_per_s']:.0f} upd/s "
               f"(compile {r['sac']['compile_s']:.1f} s)")
    print(summary)
    record("train_throughput", results, summary)


if __name__ == "__main__":
    main()
