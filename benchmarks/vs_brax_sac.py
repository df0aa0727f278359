"""brax's own SAC vs smm-jax (SAC mode K=1, and full SMM K=4 + histogram + d), same env and settings.

One process, one after the other: brax.training.agents.sac.train, then smm-jax ``sac`` (K=1, no
density / discriminator terms), then smm-jax ``smm`` (K=4, histogram q, discriminator d), all with
num_envs N, batch B, 256x256 networks and the same number of gradient updates per vector env step
(brax's grad_updates_per_step == smm-jax's train.updates_per_env_step * N: one update per N env steps at 1).

Steady state: env steps/s and gradient updates/s of the best epoch after the first (brax: its own
``training/sps`` from progress_fn, which times only the training epoch, not the evaluation; smm-jax:
wall time of one jitted epoch). Set-up: brax's one-off time before its steady state, from progress_fn
timestamps: (end of the first epoch's report - start) - one steady epoch - one steady evaluation
(the initial evaluation, prefill, and every compilation; evaluation run time excluded). smm-jax:
make_train + jit(init) + jit(epoch).lower().compile(), i.e. everything before its first epoch.

Envs: ``point_star`` (this repo) and brax's ``ant`` (backend mjx) as neutral ground. brax's ant is
built with exclude_current_positions_from_observation=False (obs[0:2] = torso xy, 29 dims) for both
trainers, so the SMM histogram can bin xy; smm-jax takes the stock env, the bins from its config.

``--rounds R`` repeats the three runs R times, every other round in reverse order, and reports the
median of the rounds' ratios (each against its own round's brax run): a shared machine's speed
drifts over minutes, so one round's order shows up in its ratios.

    python -m benchmarks.vs_brax_sac --env point_star
    python -m benchmarks.vs_brax_sac --env point_star --epochs 4 --rounds 3
    python -m benchmarks.vs_brax_sac --env ant --steps-per-epoch 8192
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import jax
import jax.numpy as jnp
import numpy as np

import envs  # before brax's envs, so mujoco.mjx's warp notice stays quiet
from brax import envs as brax_envs
from benchmarks.common import add_record_option, record
from smm_jax import default_config, make_train, override


def _device_put_replicated(tree, devices):
    """jax.device_put_replicated was removed from jax; brax 0.14.2's SAC still calls it."""
    return jax.device_put(jax.tree.map(lambda x: jnp.stack([x] * len(devices)), tree), devices[0])


# brax's ant declares none of what smm-jax's trainer reads beyond brax's Env, so the config gives
# it (smm_jax/env_spec.py): the episode length, and q / d on the torso xy within +-50 m.
BRAX_ANT = {"env.episode_length": 1000, "density.axes": (0, 1),
            "density.bounds": ((-50.0, 50.0), (-50.0, 50.0))}


def build_env(name: str):
    """(env, config overrides smm-jax needs for it, episode length)."""
    if name == "ant":
        raw = brax_envs.get_environment("ant", backend="mjx",
                                        exclude_current_positions_from_observation=False)
        return raw, BRAX_ANT, 1000
    env = envs.make(name)
    return env, {}, env.default_episode_length


def run_brax(env, episode_length, a):
    from brax.training.agents.sac import networks as sac_networks
    from brax.training.agents.sac import train as sac

    # set here, not on import, so importing this changes nothing
    if not hasattr(jax, "device_put_replicated"):
        jax.device_put_replicated = _device_put_replicated   # benchmark-only shim, never in the package
    stamps = []

    def progress(step, metrics):
        stamps.append((time.perf_counter(), int(step), {k: float(v) for k, v in metrics.items()
                                                          if k in ("training/sps", "training/walltime")}))

    epochs = a.epochs + 1                               # the first includes compilation
    t0 = time.perf_counter()
    sac.train(environment=env, num_timesteps=a.learning_starts + epochs * a.steps_per_epoch,
              episode_length=episode_length, num_envs=a.num_envs, num_eval_envs=a.num_envs,
              batch_size=a.batch_size, min_replay_size=a.learning_starts,
              max_replay_size=a.learning_starts + epochs * a.steps_per_epoch,
              grad_updates_per_step=a.updates_per_step, num_evals=epochs + 1, seed=0,
              network_factory=lambda **kw: sac_networks.make_sac_networks(
                  **kw, hidden_layer_sizes=(a.hidden, a.hidden)),
              progress_fn=progress)
    total = time.perf_counter() - t0
    train_sps = [m["training/sps"] for _, _, m in stamps[1:]]   # stamps[0]: initial eval, step 0
    steady_sps = max(train_sps[1:])
    epoch_s = a.steps_per_epoch / steady_sps
    evals = [(stamps[i + 1][0] - stamps[i][0]) - a.steps_per_epoch / train_sps[i]
             for i in range(1, len(train_sps))]
    eval_s = min(evals)
    setup = (stamps[1][0] - t0) - epoch_s - eval_s
    return {"env_steps_per_s": steady_sps, "updates_per_s": steady_sps / a.num_envs * a.updates_per_step,
            "env_steps_per_s_each_epoch": train_sps, "setup_s": setup,
            "first_report_s": stamps[0][0] - t0, "eval_s": eval_s, "total_s": total}


def smm_config(method: str, k: int, a, extra=None):
    """smm-jax's side of the comparison: point_star's config for ``method`` with K
    skills, histogram q, a.hidden x a.hidden nets (d too), a.num_envs, a.batch_size,
    a.updates_per_step, a.learning_starts, and a.epochs + 1 epochs of a.steps_per_epoch; SAC as
    brax's (twin Q, learned alpha, no policy penalty, random actions while the replay fills,
    bootstrapping through time limits) rather than the protocol's v1, so both do the same work."""
    return override(default_config("point_star", method), {
        "sac.variant": "twin_q", "sac.policy_reg": 0.0, "sac.learn_alpha": True,
        "train.warmup_actions": "uniform", "train.bootstrap_time_limit": True,
        "smm.num_skills": k, "density.kind": "histogram",
        "train.num_envs": a.num_envs, "train.updates_per_env_step": a.updates_per_step / a.num_envs,
        "train.batch_size": a.batch_size, "sac.hidden": (a.hidden, a.hidden),
        "smm.disc_hidden": (a.hidden, a.hidden), "train.steps_per_epoch": a.steps_per_epoch,
        "train.learning_starts": a.learning_starts,
        "train.total_env_steps": (a.epochs + 1) * a.steps_per_epoch, **(extra or {})})


def run_smm(env, method, k, a, extra=None):
    t0 = time.perf_counter()
    train = make_train(smm_config(method, k, a, extra), env)
    t_make = time.perf_counter()
    ts = jax.block_until_ready(jax.jit(train.init)(jax.random.key(0)))
    t_init = time.perf_counter()
    epoch = jax.jit(train.epoch).lower(ts).compile()
    t_compile = time.perf_counter()
    ts, m = jax.block_until_ready(epoch(ts))              # contains the warm-up (no updates)
    times = []
    for _ in range(a.epochs):
        t = time.perf_counter()
        ts, m = jax.block_until_ready(epoch(ts))
        times.append(time.perf_counter() - t)
    best = min(times)
    ups = a.steps_per_epoch // a.num_envs * a.updates_per_step
    return {"env_steps_per_s": a.steps_per_epoch / best, "updates_per_s": ups / best,
            "env_steps_per_s_each_epoch": [a.steps_per_epoch / t for t in times],
            "setup_s": t_compile - t0, "make_train_s": t_make - t0, "init_s": t_init - t_make,
            "epoch_compile_s": t_compile - t_init, "updates_in_last_epoch": int(m["updates"])}


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="point_star", help="point_star (or another envs name) or ant (brax mjx)")
    p.add_argument("--num-envs", type=int, default=16)
    p.add_argument("--batch-size", type=int, default=128)
    p.add_argument("--hidden", type=int, default=256)
    p.add_argument("--updates-per-step", type=int, default=1, help="gradient updates per vector env step")
    p.add_argument("--steps-per-epoch", type=int, default=8192, help="env steps (all envs) per epoch")
    p.add_argument("--epochs", type=int, default=2, help="timed epochs after the first")
    p.add_argument("--learning-starts", type=int, default=1024)
    p.add_argument("--only", nargs="+", default=["brax_sac", "smm_jax_sac", "smm_jax_smm_k4"])
    p.add_argument("--rounds", type=int, default=1,
                   help="repeat the runs, every other round in reverse order; each round's ratios use that "
                        "round's brax run (the machine drifts over minutes), and the median ratio is "
                        "reported")
    add_record_option(p)
    return p


def main(argv=None):
    a = parser().parse_args(argv)
    raw, extra, ep_len = build_env(a.env)
    res = {"env": a.env, "num_envs": a.num_envs, "batch_size": a.batch_size, "hidden": [a.hidden, a.hidden],
           "updates_per_vector_step": a.updates_per_step, "steps_per_epoch": a.steps_per_epoch,
           "timed_epochs": a.epochs, "rounds": a.rounds}
    runs = {"brax_sac": lambda: run_brax(raw, ep_len, a),
            "smm_jax_sac": lambda: run_smm(raw, "sac", 1, a, extra),
            "smm_jax_smm_k4": lambda: run_smm(raw, "smm", 4, a, extra)}
    unknown = [x for x in a.only if x not in runs]
    if unknown:
        raise SystemExit(f"--only: unknown {unknown[0]!r} (allowed: {', '.join(runs)})")
    each = []   # one dict per round
    for i in range(a.rounds):
        rd = {}
        for label in (a.only if i % 2 == 0 else a.only[::-1]):
            r = rd[label] = runs[label]()
            print(f"round {i}: {label:16s} {r['env_steps_per_s']:8.0f} env steps/s {r['updates_per_s']:7.0f} "
                  "upd/s "
                  f"setup {r['setup_s']:.1f} s", flush=True)
        for label in ("smm_jax_sac", "smm_jax_smm_k4"):
            if label in rd and "brax_sac" in rd:
                rd[label]["vs_brax_sac"] = rd[label]["env_steps_per_s"] / rd["brax_sac"]["env_steps_per_s"]
        each.append(rd)
    for label in a.only:   # one round: that round's result; more: medians, and every round's result
        res[label] = dict(each[0][label])
        if a.rounds > 1:
            res[label]["each_round"] = [rd[label] for rd in each]
            for key in ("env_steps_per_s", "updates_per_s", "vs_brax_sac"):
                if key in each[0][label]:
                    res[label][key] = float(np.median([rd[label][key] for rd in each]))
    parts = []
    for label in a.only:
        r = res[label]
        ratio = f" = {r['vs_brax_sac']:.2f}x brax" if "vs_brax_sac" in r else ""
        if "vs_brax_sac" in r and a.rounds > 1:
            per_round = ", ".join(f"{x['vs_brax_sac']:.2f}" for x in r["each_round"])
            ratio += f" (median; rounds {per_round})"
        parts.append(f"{label} {r['env_steps_per_s']:.0f} steps/s{ratio}, {r['updates_per_s']:.0f} upd/s, "
                     f"setup {r['setup_s']:.0f} s")
    summary = (f"{a.env} N={a.num_envs} B={a.batch_size} {a.hidden}x{a.hidden} {a.updates_per_step} upd per "
               f"{a.num_envs} env steps: " + "; ".join(parts))
    print(summary)
    if not a.no_record:
        record(f"vs_brax_sac_{a.env}", res, summary)
    return res


if __name__ == "__main__":
    main()
