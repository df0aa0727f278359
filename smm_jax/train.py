"""``make_train(config, env) -> train(key) -> (TrainState, metrics)``: a whole SMM run as one scan.

One *step* acts in all ``num_envs`` envs at once (pi(a|s,z), z ~ p(z) per episode), stores the
transitions and counts the new states in the visitation histogram; then, past the warm-up, it does
``updates_per_env_step * num_envs`` updates, each the paper's loop on one replay batch:

    sample a batch -> fit q(s|z) -> fit d(z|s) -> pseudo-reward (Eq. 5) -> SAC step

An *epoch* is a ``lax.scan`` over steps; the run is a ``lax.scan`` over epochs. During the first
``learning_starts`` env steps the untrained policy acts (``train.warmup_actions = "uniform"``:
uniform random actions) and nothing is learned; this warm-up is part of the first epoch(s), so one
scan body (and one compilation of the env step) serves the whole run.

``train.init(key)``, ``train.epoch(state)`` and ``train.num_epochs`` run it epoch by epoch
(progress, checkpoints) with one compiled ``epoch``, to the same numbers. ``jax.vmap(train)(keys)``
runs seeds as one program (epoch by epoch: ``vmap_epoch(train.epoch)``); ``jax.vmap`` over
``config.stack(cfg, ...)`` sweeps hyperparameters too. With ``train.eval_episodes`` E > 0 each
epoch ends with E evaluation episodes of the mixture (``eval_return``, ``eval_goal_hits``), as the
released code's evaluation paths, from a key of their own, so the run does not change.

Each piece has its own module (``acting``, the env half; ``env_spec``, ``density``,
``discriminator``, ``rewards``, ``bonus``, ``sac``, ``history``, ``replay``, ``batching``), traced
under ``smm.*`` named scopes (``smm.env_step``, ``smm.update``, ``smm.sac``, ...), so a profile
can say which piece a kernel is.
"""
from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from smm_jax import config as config_lib
from smm_jax import history, replay
from smm_jax.acting import make_acting
from smm_jax.batching import raw_key, summed_scan, tied_state, vmap_epoch  # noqa: F401 (vmap_epoch: API)
from smm_jax.bonus import make_bonus
from smm_jax.density import histogram, make_density
from smm_jax.discriminator import discriminator_of
from smm_jax.env_spec import spec_of
from smm_jax.evaluate import make_rollout
from smm_jax.rewards import smm_reward
from smm_jax.sac import Batch, SACState, make_sac


@struct.dataclass
class TrainState:
    env_state: Any           # batched brax State (EpisodeWrapper) of the num_envs envs
    # train.reset = "first": their first reset states, swapped in when an episode ends
    first_state: Any
    z: jax.Array             # (N,) skill of each env's episode
    actor: jax.Array         # (N,) policy acting this episode: H = current, else a history slot
    ep_return: jax.Array     # (N,) env return of the running episodes
    sac: SACState
    d: Any                   # d(z|s)'s DState (None when K = 1)
    q: Any                   # the VAE density's state (None for the histogram: its counts are visits)
    bonus: Any               # the baseline bonus's state (ICM's; else None)
    z_logits: jax.Array      # (K,) p(z) that new episodes draw z from (uniform; test-time posterior)
    # per-skill counts of every collected state (= q for the histogram; None: no grid)
    visits: Any
    buffer: replay.Buffer
    history: Any             # (H, ...) stacked policy snapshots (None when H = 0)
    history_count: jax.Array  # snapshots taken so far
    env_steps: jax.Array
    epoch: jax.Array
    rng: jax.Array


def make_env(cfg: config_lib.Config):
    """The env ``cfg.env`` names, built with its options."""
    import envs
    return envs.make(cfg.env.name, **cfg.env.kwargs())


def warmup_steps(cfg: config_lib.Config) -> int:
    """Env steps of warm-up before the first update (learning_starts, at least one batch)."""
    n = cfg.train.num_envs
    return n * math.ceil(max(cfg.train.learning_starts, cfg.train.batch_size) / n)


def num_epochs(cfg: config_lib.Config) -> int:
    return cfg.train.total_env_steps // cfg.train.steps_per_epoch


def make_train(cfg: config_lib.Config, env=None):
    """Builds the pure ``train(key)`` for ``cfg`` on ``env`` (default: the env cfg names)."""
    # ---- config, env and the learners --------------------------------------------------------
    if all(config_lib._concrete(x) for x in jax.tree.leaves(cfg)):
        config_lib.validate(cfg)
    env = make_env(cfg) if env is None else env
    t, c, bc = cfg.train, cfg.smm, cfg.bonus
    n_epochs, warm = num_epochs(cfg), warmup_steps(cfg)
    if warm >= n_epochs * t.steps_per_epoch:
        raise config_lib.ConfigError(
            f"train.learning_starts must be < train.total_env_steps ({n_epochs * t.steps_per_epoch} in whole "
            f"epochs), or nothing is learned; got {t.learning_starts} (at least one batch, {warm} steps)")
    N, K, U, B, H = t.num_envs, c.num_skills, t.updates_per_vector_step, t.batch_size, c.history_size
    spec = spec_of(cfg, env)
    obs_size, act_size, num_goals, grid = spec.observation_size, env.action_size, spec.num_goals, spec.grid
    log_pz, E = -jnp.log(float(K)), t.eval_episodes
    rollout = make_rollout(cfg, env, actions=t.eval_actions, spec=spec) if E > 0 else None
    sac = make_sac(cfg.sac, obs_size, act_size, K)
    density = make_density(cfg, spec, K)
    bonus = make_bonus(cfg, obs_size, act_size)
    if K > 1:
        disc = discriminator_of(cfg, spec)
        fit_d, init_d = disc.fit, disc.init
    else:   # one skill: log d(z|s) = 0
        init_d = lambda key: None
        no_d = {"disc_loss": jnp.zeros(()), "disc_accuracy": jnp.ones(())}
        fit_d = lambda st, s, z: (st, jnp.zeros(z.shape), no_d)

    # ---- acting (smm_jax.acting): pi(a|s,z) in N envs, auto-reset, new z and acting policy -----
    env_step, no_env_metrics, v_reset = make_acting(cfg, env, spec, sac)

    # ---- one update: sample -> fit q -> fit d -> pseudo-reward -> SAC step ----------------------
    @jax.named_scope("smm.update")
    def update(ts: TrainState, draws):
        """``draws``: (the batch's replay rows, a key, q's noise), the rows and the noise drawn for
        all of a step's updates at once."""
        idx, key, q_noise = draws
        b = replay.take(ts.buffer, idx)
        s, z = b[c.reward_state], b["z"]     # q(s|z) and d(z|s) score s (released) or s'
        q_state, log_q, gain, m_q = density.fit(ts.q, ts.visits, s, z, q_noise)
        d_state, log_d, m_d = fit_d(ts.d, s, z)
        r, terms = smm_reward(b["r_env"], log_q, log_d, log_pz, c)
        bonus_state, m_b = ts.bonus, {}
        if bc.kind != "none":
            bonus_state, r_bonus, m_b = bonus.apply(ts.bonus, b, ts.visits, ts.env_steps, gain)
            terms["reward_bonus"] = bc.coeff * r_bonus
            r = r + terms["reward_bonus"]
        sac_state, m_sac = sac.update(ts.sac,
                                      Batch(b["s"], jax.nn.one_hot(z, K), b["a"], r, b["s2"], b["done"]),
                                      key)
        m = {**m_q, **m_d, **m_b, **{k: jnp.mean(v) for k, v in terms.items()}, **m_sac,
             "reward": jnp.mean(r), "log_q": jnp.mean(log_q)}
        return ts.replace(sac=sac_state, d=d_state, q=q_state, bonus=bonus_state), m

    # ---- the step, the epoch and the run ----------------------------------------------------------
    shapes = {}   # the update is traced once per make_train: tracing it again costs lowering time

    def no_updates(ts: TrainState):
        if "update" not in shapes:
            shapes["update"] = jax.eval_shape(
                lambda t: update(t, jax.tree.map(lambda x: x[0], step_draws(t.rng, t.rng, n=1)))[1], ts)
        return ts, jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), shapes["update"])

    def step_draws(k_rows, key, buffer=None, n=U):
        """The n updates' (rows, keys, q's noise), each drawn once for all of them (the replay
        does not change during the updates): each random draw inside the loop would be a few small
        kernels per update (on a CPU, threefry is a loop of them). Without a buffer: rows 0."""
        idx = jnp.zeros((n, B), jnp.int32) if buffer is None else replay.rows(buffer, k_rows, (n, B))
        if cfg.density.kind == "vae":
            key, k_noise = jax.random.split(key)
            return idx, jax.random.split(key, n), density.noise(k_noise, n, B)
        return idx, jax.random.split(key, n), None

    def updates(ts: TrainState):
        if U == 0:   # updates switched off (benchmarks: trainer overhead over the raw env)
            return no_updates(ts)
        rng, k_rows, key = jax.random.split(ts.rng, 3)
        ts, zeros = no_updates(ts.replace(rng=rng))
        ts, total = summed_scan(update, ts, zeros, step_draws(k_rows, key, ts.buffer), like=key)
        return ts, jax.tree.map(lambda v: v / U, total)

    def step(ts: TrainState):
        """One env step in every env, then U updates once past the warm-up; (ts, metrics)."""
        policy_acts = ts.env_steps >= t.learning_starts   # else uniform actions, if warmup_actions asks
        updating = ts.env_steps >= warm                   # learning_starts, and one batch in the buffer
        ts, em = env_step(ts, policy_acts)
        ts, um = jax.lax.cond(updating, updates, no_updates, ts)
        return ts, (em, um, updating.astype(jnp.int32))

    def init(key) -> TrainState:
        key = raw_key(key)
        k_env, k_sac, k_d, k_q, k_z, k_bonus, k_rest = jax.random.split(key, 7)
        env_state = v_reset(jax.random.split(k_env, N))
        sac_state = sac.init(k_sac)
        example = {"s": env_state.obs[0], "z": jnp.zeros((), jnp.int32), "a": jnp.zeros(act_size),
                   "r_env": jnp.zeros(()), "s2": env_state.obs[0], "done": jnp.zeros(()),
                   "truncation": jnp.zeros(())}
        ts = TrainState(
            env_state=env_state, first_state=env_state if t.reset == "first" else None,
            z=jax.random.randint(k_z, (N,), 0, K),
            actor=jnp.full((N,), H, jnp.int32), ep_return=jnp.zeros(N), sac=sac_state, d=init_d(k_d),
            q=density.init(k_q), bonus=bonus.init(k_bonus), z_logits=jnp.zeros(K),
            visits=None if grid is None else histogram.init(K, grid),
            buffer=replay.init(example, min(t.buffer_capacity, t.total_env_steps)),
            history=history.init(sac_state.policy, H), history_count=jnp.zeros((), jnp.int32),
            env_steps=jnp.zeros((), jnp.int32), epoch=jnp.zeros((), jnp.int32), rng=k_rest)
        return tied_state(ts, key, cfg)

    def epoch(ts: TrainState):
        """``steps_per_epoch`` env steps with updates; returns the new state and the epoch's metrics."""
        steps = t.steps_per_epoch // N
        zeros = (no_env_metrics(), no_updates(ts)[1], jnp.zeros((), jnp.int32))
        ts, (em, um, n_learned) = summed_scan(lambda ts, _: step(ts), ts, zeros, None, steps, like=ts.rng)
        episodes = em["episodes"]
        metrics = {k: v / jnp.maximum(n_learned, 1) for k, v in um.items()}   # over the steps that updated
        metrics.update({
            "updates": n_learned * U,
            "env_steps": ts.env_steps,
            "episodes": episodes,
            "episode_return": jnp.where(episodes > 0, em["return_sum"] / jnp.maximum(episodes, 1), jnp.nan),
            "obs_mean": em["obs_sum"] / (steps * N),
            "goal_hits": em["goal_hits"],
            "r_env": em["r_env"] / steps,
        })
        losses = [metrics[k] for k in ("critic_loss", "actor_loss", "alpha_loss", "disc_loss", "vae_loss",
                                       "icm_loss") if k in metrics]
        metrics["nonfinite"] = ~jnp.all(jnp.isfinite(jnp.stack(losses)))
        if E > 0:   # E episodes of the mixture (z ~ p(z)), from a key of their own: the run is unchanged
            k_z, k_roll = jax.random.split(jax.random.fold_in(ts.rng, 1))
            z = jax.random.categorical(k_z, ts.z_logits, shape=(E,))
            _, goal, reward, _ = rollout(jax.tree.map(lambda p: p[None], ts.sac.policy),
                                         jnp.zeros(E, jnp.int32), z,
                                         k_roll)
            metrics["eval_return"] = jnp.mean(jnp.sum(reward, -1))
            entered = jnp.any(goal[..., None] == jnp.arange(num_goals), axis=1)          # (E, goals)
            metrics["eval_goal_hits"] = jnp.mean(entered.astype(jnp.float32), axis=0)   # share of episodes
        if H > 0:
            hist, count = history.take(ts.history, ts.history_count, ts.sac.policy,
                                       ts.epoch % c.history_every_epochs == 0)
            ts = ts.replace(history=hist, history_count=count)
        return ts.replace(epoch=ts.epoch + 1), metrics

    def train(key):
        ts = init(key)
        return jax.lax.scan(lambda s, _: epoch(s), ts, None, length=n_epochs)

    train.init, train.epoch, train.num_epochs, train.env, train.spec = init, epoch, n_epochs, env, spec
    train.grid, train.compiler_options = grid, spec.compiler_options
    return train
