"""``make_train(config, env) -> train(key) -> (TrainState, metrics)``: a whole SMM run as one scan.

One *step* acts in all ``num_envs`` envs at once, stores the transitions, counts the new states in
the visitation histogram and then does ``updates_per_env_step * num_envs`` gradient updates, each: sample a batch
-> VAE step (if q is the VAE) -> pseudo-reward (with d before its step) -> d step -> SAC step. An
*epoch* is a ``lax.scan`` over steps; the run is a ``lax.scan`` over epochs. During the first
``learning_starts`` env steps the untrained policy acts (``train.warmup_actions = "uniform"``:
uniform random actions) and nothing is learned; updates start once that many (and at
least one batch) are stored; this warm-up is part of the first epoch(s), so one scan body (and one
compilation of the env step) serves the whole run.

The returned ``train`` also carries ``train.init(key)``, ``train.epoch(state)`` and
``train.num_epochs``, so a caller can run epoch by epoch (progress, checkpoints) with one compiled
``epoch``; the scan and that loop give the same numbers. ``jax.vmap(train)(keys)`` runs seeds as
one program (epoch by epoch: ``jax.vmap(train.init)`` and ``vmap_epoch(train.epoch)``);
``jax.vmap(lambda c, k: make_train(c, env)(k))(config.stack(cfg, ...), keys)`` sweeps
hyperparameters too.

The pieces are traced under ``smm.*`` named scopes (``smm.env_step``, ``smm.env``, ``smm.update``,
``smm.d``, ``smm.sac``, ``smm.critic``, ``smm.actor``, ``smm.adam``, ...), so a profile (xprof, or
``python -m benchmarks.profile_step``) can say which piece each kernel belongs to.
"""
from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import optax
from brax.envs.wrappers.training import EpisodeWrapper
from flax import struct
from jax.flatten_util import ravel_pytree

from smm_jax import config as config_lib
from smm_jax import networks, replay
from smm_jax.density import histogram, vae
from smm_jax.env_spec import spec_of
from smm_jax.icm import make_icm
from smm_jax.networks import MLP
from smm_jax.rewards import count_bonus, pseudocount_bonus, smm_reward
from smm_jax.sac import Batch, SACState, make_sac


@struct.dataclass
class TrainState:
    env_state: Any           # batched brax State (EpisodeWrapper) of the num_envs envs
    first_state: Any         # their reset states, swapped in when an episode ends
    z: jax.Array             # (N,) skill of each env's episode
    actor: jax.Array         # (N,) policy acting this episode: H = current, else a history slot
    ep_return: jax.Array     # (N,) env return of the running episodes
    sac: SACState
    disc: Any                # d(z|s) params (None when K = 1)
    disc_opt: Any
    vae: Any                 # VAE density state (None for the histogram)
    icm: Any                 # ICM baseline state (None unless bonus.kind = icm)
    z_logits: jax.Array      # (K,) p(z) that new episodes draw z from (uniform; test-time posterior)
    visits: histogram.Histogram   # per-skill counts of every collected state (= q for histogram)
    buffer: replay.Buffer
    history: Any             # (H, ...) stacked policy snapshots (None when H = 0)
    history_count: jax.Array  # snapshots taken so far
    env_steps: jax.Array
    epoch: jax.Array
    rng: jax.Array


def make_env(cfg: config_lib.Config):
    """The env ``cfg.env`` names, built with its options."""
    import envs  # noqa: PLC0415

    return envs.make(cfg.env.name, **cfg.env.kwargs())


def warmup_steps(cfg: config_lib.Config) -> int:
    """Env steps of warm-up before the first update (learning_starts, at least one batch)."""
    n = cfg.train.num_envs
    return n * math.ceil(max(cfg.train.learning_starts, cfg.train.batch_size) / n)


def num_epochs(cfg: config_lib.Config) -> int:
    return cfg.train.total_env_steps // cfg.train.steps_per_epoch


def _raw_key(key):
    return jax.random.key_data(key) if jnp.issubdtype(key.dtype, jax.dtypes.prng_key) else key


def log_d_of(logits, z):
    """log d(z|s) from d's logits, for integer skills z."""
    return jnp.take_along_axis(jax.nn.log_softmax(logits), z[..., None], -1)[..., 0]


def tied(tree, *refs):
    """``tree`` with the same values, each leaf made to depend on ``refs``' traced leaves
    (``where(p, x, x)``; XLA folds it in an unbatched program, and with no traced ref it is not
    emitted at all). Under a ``vmap`` over a seed key or a swept config leaf among ``refs``,
    every leaf of ``tree`` is then batched from the start. ``lax.scan``'s batching rule finds the
    batched carries by a fixpoint instead, batching the body once per pass, and nested scans
    multiply the passes (the trainer's state zeros took them there: ``jax.vmap(train)`` over 2
    seeds of point_star's default config traced in 10.5 s, now 8.4 s; unbatched 3.1 s)."""
    traced = [r for r in jax.tree.leaves(refs) if not config_lib._concrete(r)]
    if not traced:
        return tree
    p = jnp.zeros((), bool)
    for r in traced:
        p = p | jnp.any(jnp.ravel(_raw_key(r))[:1] == 0)
    return jax.tree.map(lambda x: jnp.where(p, x, x), tree)


def summed_scan(body, carry, zeros, xs=None, length=None, like=None):
    """``lax.scan`` of ``body(carry, x) -> (carry, metrics)``, returning ``(carry, the metrics summed
    over the steps)``; ``zeros`` is the metrics pytree at zero. The sum is kept in the scan's carry
    as one flat vector (``ravel_pytree``): one fused add per step, where a sum per metric leaf is
    one small kernel each on a GPU (the loop is kernel-bound there: 1.03x for the 8-seed
    million-step run on an H100, ``benchmarks/README.md``), and where stacked outputs
    would add a dynamic-update-slice per metric per step and the reductions after. Integer
    metrics (counts) ride along as float32: exact below 2**24. ``like`` (optional): an array that is
    batched under vmap where the sums will be (the state's key): the sums are ``tied`` to it."""
    flat0, unravel = ravel_pytree(zeros)
    if like is not None:
        flat0 = tied(flat0, like)

    def f(c, x):
        c, total = c
        c, m = body(c, x)
        return (c, total + ravel_pytree(m)[0]), None
    (carry, total), _ = jax.lax.scan(f, (carry, flat0), xs, length=length)
    return carry, unravel(total)


def make_train(cfg: config_lib.Config, env=None):
    """Builds the pure ``train(key)`` for ``cfg`` on ``env`` (default: the env cfg names)."""
    if all(config_lib._concrete(x) for x in jax.tree.leaves(cfg)):
        config_lib.validate(cfg)
    env = make_env(cfg) if env is None else env
    t, c = cfg.train, cfg.smm
    n_epochs, warm = num_epochs(cfg), warmup_steps(cfg)
    if warm >= n_epochs * t.steps_per_epoch:
        raise config_lib.ConfigError(
            f"train.learning_starts must be < train.total_env_steps ({n_epochs * t.steps_per_epoch} in whole "
            f"epochs), or nothing is learned; got {t.learning_starts} (at least one batch, {warm} steps)")
    N, K, U, B = t.num_envs, c.num_skills, t.updates_per_vector_step, t.batch_size
    H = c.history_size
    steps_per_epoch = t.steps_per_epoch // N
    capacity = min(t.buffer_capacity, t.total_env_steps)
    spec = spec_of(cfg, env)
    obs_size, act_size, num_goals, grid = env.observation_size, env.action_size, spec.num_goals, spec.grid
    disc_axes = jnp.asarray(spec.axes if c.disc_axes is None else tuple(c.disc_axes))
    log_pz = -jnp.log(float(K))

    wrapped = EpisodeWrapper(env, spec.episode_length, 1)
    v_reset, v_step = jax.vmap(wrapped.reset), jax.vmap(wrapped.step)
    sac = make_sac(cfg.sac, obs_size, act_size, K)
    disc_net = MLP(tuple(c.disc_hidden), K)
    disc_opt = optax.adam(c.disc_learning_rate)
    q = cfg.density
    if q.kind == "vae":
        vae_init, vae_update, vae_log_prob = vae.make(spec.axes, grid, K, q.vae_hidden, q.vae_code, q.vae_beta,
                                                      q.vae_learning_rate)
    bc = cfg.bonus
    if bc.kind == "icm":
        icm = make_icm(obs_size, act_size, bc.icm_hidden, bc.icm_embed, bc.icm_learning_rate,
                       bc.icm_forward_weight)

    def where_done(done, x, y):
        d = jnp.reshape(done, done.shape + (1,) * (x.ndim - done.ndim))
        return jnp.where(d, x, y)

    def draw_actor(key, count):
        """Which policy acts in a new episode: a history slot with prob history_prob, else H (current)."""
        if c.history_prob == 0.0:
            return jnp.full((N,), H, jnp.int32)
        ku, ks = jax.random.split(key)
        filled = jnp.minimum(count, H)
        newest = (count - 1) % H
        if c.history_sampling == "last":
            slot = jnp.full((N,), newest)
        elif c.history_sampling == "uniform":
            slot = jax.random.randint(ks, (N,), 0, jnp.maximum(filled, 1))
        else:  # exponential: age k (0 = newest) with weight 2^-k
            ages = jnp.arange(H)
            logits = jnp.where(ages < filled, -ages * jnp.log(2.0), -jnp.inf)
            slot = (newest - jax.random.categorical(ks, logits, shape=(N,))) % H
        use = jax.random.bernoulli(ku, c.history_prob, (N,)) & (filled > 0)
        return jnp.where(use, slot, H).astype(jnp.int32)

    def act(ts: TrainState, key, learning):
        """pi(a|s,z) of each env's acting policy; before learning_starts the (untrained) policy acts, or
        uniform random actions with ``train.warmup_actions = "uniform"``."""
        obs = ts.env_state.obs
        k_pi, k_rand = jax.random.split(key)
        z1 = jax.nn.one_hot(ts.z, K)
        if c.history_prob > 0.0:   # every env's action from its own policy: snapshots + current (slot H)
            params = jax.tree.map(lambda h, p: jnp.concatenate([h, p[None]]), ts.history, ts.sac.policy)
            a_all, _ = jax.vmap(sac.act, in_axes=(0, None, None, None))(params, obs, z1, k_pi)
            a = a_all[ts.actor, jnp.arange(N)]
        else:
            a, _ = sac.act(ts.sac.policy, obs, z1, k_pi)
        if t.warmup_actions == "policy":
            return a
        return jnp.where(learning, a, jax.random.uniform(k_rand, (N, act_size), minval=-1.0, maxval=1.0))

    @jax.named_scope("smm.env_step")
    def env_step(ts: TrainState, learning):
        """Acts in all envs, stores the transitions, auto-resets finished episodes."""
        rng, k_act, k_z, k_actor = jax.random.split(ts.rng, 4)
        a = act(ts, k_act, learning)
        with jax.named_scope("smm.env"):
            nstate = v_step(ts.env_state, a)
        s2, done, trunc = nstate.obs, nstate.done, nstate.info["truncation"]
        r_env = nstate.reward
        transition = {"s": ts.env_state.obs, "z": ts.z, "a": a, "r_env": r_env, "s2": s2,
                      "done": done * (1.0 - trunc) if t.bootstrap_time_limit else done, "truncation": trunc}
        buffer = replay.add(ts.buffer, transition)
        visits = None if grid is None else histogram.observe(ts.visits, s2, ts.z)
        ep_return = ts.ep_return + r_env
        done_b = done > 0
        env_metrics = {
            "return_sum": jnp.sum(jnp.where(done_b, ep_return, 0.0)),
            "episodes": jnp.sum(done),
            "obs_sum": jnp.sum(s2, axis=0),
            "goal_hits": jnp.zeros(0),
            "r_env": jnp.mean(r_env),
        }
        if num_goals > 0:
            goal = nstate.metrics["goal"].astype(jnp.int32)
            env_metrics["goal_hits"] = jnp.sum(jax.nn.one_hot(goal, num_goals), axis=0)
        # Auto-reset (as brax's AutoResetWrapper, but the true s' was stored above).
        reset = nstate.replace(
            pipeline_state=jax.tree.map(lambda x, y: where_done(done_b, x, y),
                                        ts.first_state.pipeline_state, nstate.pipeline_state),
            obs=where_done(done_b, ts.first_state.obs, s2),
            done=jnp.zeros_like(done),
            info=dict(nstate.info, steps=jnp.where(done_b, 0.0, nstate.info["steps"])))
        z = jnp.where(done_b, jax.random.categorical(k_z, ts.z_logits, shape=(N,)), ts.z)
        actor = jnp.where(done_b, draw_actor(k_actor, ts.history_count), ts.actor)
        ts = ts.replace(env_state=reset, z=z, actor=actor, ep_return=jnp.where(done_b, 0.0, ep_return),
                        buffer=buffer, visits=visits, env_steps=ts.env_steps + N, rng=rng)
        return ts, env_metrics

    def no_env_metrics():
        """env_step's metrics at zero (what the epoch's sums start from)."""
        return {"return_sum": jnp.zeros(()), "episodes": jnp.zeros(()), "obs_sum": jnp.zeros(obs_size),
                "goal_hits": jnp.zeros(num_goals), "r_env": jnp.zeros(())}

    @jax.named_scope("smm.update")
    def update(ts: TrainState, rows_and_key):
        """One gradient update of q (VAE), d and SAC on a replay batch: ``rows_and_key`` is (the
        batch's replay rows, drawn for all the step's updates at once in ``updates``, a key)."""
        idx, key = rows_and_key
        b = replay.take(ts.buffer, idx)
        m = {}
        s_scored = b[c.reward_state]     # the state q(s|z) and d(z|s) score: s (released) or s'
        vae_state = ts.vae
        if q.kind == "vae":
            k_vae, key = jax.random.split(key)
            log_q_before = vae_log_prob(ts.vae, s_scored, b["z"])
            vae_state, vm = vae_update(ts.vae, s_scored, b["z"], k_vae)
            m.update(vm)
            log_q = vae_log_prob(vae_state, s_scored, b["z"])
        elif grid is not None:
            log_q = histogram.log_prob(ts.visits, s_scored, b["z"], q.count_floor)
        else:   # no grid: the reward does not read q (env_spec.needs_grid)
            log_q = jnp.zeros((B,))
        icm_state = ts.icm
        if bc.kind == "count":
            bonus = count_bonus(histogram.marginal_count(ts.visits, b["s2"]))
        elif bc.kind == "pseudocount":
            n = ts.env_steps.astype(jnp.float32)
            if q.kind == "vae":   # prediction gain of the VAE step just taken on this batch
                before, after = log_q_before, log_q
            else:                 # the histogram's gain from one more visit to s, in closed form
                count = jnp.maximum(histogram.marginal_count(ts.visits, b["s2"]), q.count_floor)
                before, after = jnp.log(count / n), jnp.log((count + 1.0) / (n + 1.0))
            scale = bc.pg_scale / jnp.sqrt(n) if bc.pg_decay else bc.pg_scale
            bonus = pseudocount_bonus(before, after, scale)
        elif bc.kind == "icm":
            bonus = icm.bonus(ts.icm, b["s"], b["a"], b["s2"])
            icm_state, im = icm.update(ts.icm, b["s"], b["a"], b["s2"])
            m.update(im)
        disc, disc_opt_state = ts.disc, ts.disc_opt
        if K > 1:
            x = s_scored[..., disc_axes]

            @jax.named_scope("smm.d")
            def disc_loss(p):
                logits = disc_net.apply(p, x)
                return -jnp.mean(log_d_of(logits, b["z"])), logits
            # The reward takes log d(z|s) from d *before* its step, as the released code does: it
            # reuses the loss's forward pass, and the d step and the SAC step then don't depend on
            # each other.
            (ld, logits), g = jax.value_and_grad(disc_loss, has_aux=True)(ts.disc)
            g = networks.after_all(g)
            with jax.named_scope("smm.adam"):
                upd, disc_opt_state = disc_opt.update(g, ts.disc_opt, ts.disc)
                disc = optax.apply_updates(ts.disc, upd)
            log_d = log_d_of(logits, b["z"])       # aux output: already outside the gradient
            m["disc_loss"] = ld   # cross-entropy: an estimate of H[z|s]
            m["disc_accuracy"] = jnp.mean(jnp.argmax(logits, -1) == b["z"])
        else:
            log_d = jnp.zeros((B,))
            m["disc_loss"] = jnp.zeros(())
            m["disc_accuracy"] = jnp.ones(())
        r, terms = smm_reward(b["r_env"], log_q, log_d, log_pz, c)
        if bc.kind != "none":
            terms["reward_bonus"] = bc.coeff * bonus
            r = r + terms["reward_bonus"]
        m.update({k: jnp.mean(v) for k, v in terms.items()})
        m["reward"] = jnp.mean(r)
        m["log_q"] = jnp.mean(log_q)
        batch = Batch(b["s"], jax.nn.one_hot(b["z"], K), b["a"], r, b["s2"], b["done"])
        sac_state, sm = sac.update(ts.sac, batch, key)
        m.update(sm)
        return ts.replace(sac=sac_state, disc=disc, disc_opt=disc_opt_state, vae=vae_state, icm=icm_state), m

    def zeros_like_tree(shapes):
        return jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), shapes)

    shapes = {}   # traced once per make_train: tracing the update again costs lowering time

    def no_updates(ts: TrainState):
        if "update" not in shapes:
            shapes["update"] = jax.eval_shape(lambda t: update(t, (jnp.zeros(B, jnp.int32), t.rng))[1], ts)
        return ts, zeros_like_tree(shapes["update"])

    def updates(ts: TrainState):
        if U == 0:   # updates switched off (benchmarks: trainer overhead over the raw env)
            return no_updates(ts)
        rng, k_rows, key = jax.random.split(ts.rng, 3)
        ts, zeros = no_updates(ts.replace(rng=rng))
        # Every update's batch rows in one draw (the replay does not change during the updates):
        # on a GPU each random draw inside the loop is a few small kernels per update.
        idx = replay.rows(ts.buffer, k_rows, (U, B))
        ts, total = summed_scan(update, ts, zeros, (idx, jax.random.split(key, U)), like=key)
        return ts, jax.tree.map(lambda v: v / U, total)

    def step(ts: TrainState):
        """One env step in every env, then U updates once past the warm-up; (ts, metrics)."""
        learning = ts.env_steps >= warm
        ts, em = env_step(ts, ts.env_steps >= t.learning_starts)
        ts, um = jax.lax.cond(learning, updates, no_updates, ts)
        return ts, (em, um, learning.astype(jnp.int32))


    def init(key) -> TrainState:
        key = _raw_key(key)
        k_env, k_sac, k_disc, k_vae, k_z, k_icm, k_rest = jax.random.split(key, 7)
        env_state = v_reset(jax.random.split(k_env, N))
        sac_state = sac.init(k_sac)
        if K > 1:
            disc = disc_net.init(k_disc, jnp.zeros((1, disc_axes.shape[0])))
            disc_state = disc_opt.init(disc)
        else:
            disc, disc_state = None, None
        example = {"s": env_state.obs[0], "z": jnp.zeros((), jnp.int32), "a": jnp.zeros(act_size),
                   "r_env": jnp.zeros(()), "s2": env_state.obs[0], "done": jnp.zeros(()),
                   "truncation": jnp.zeros(())}
        history = None
        if H > 0:
            history = jax.tree.map(lambda p: jnp.broadcast_to(p, (H,) + p.shape), sac_state.policy)
        ts = TrainState(
            env_state=env_state, first_state=env_state, z=jax.random.randint(k_z, (N,), 0, K),
            actor=jnp.full((N,), H, jnp.int32), ep_return=jnp.zeros(N), sac=sac_state, disc=disc,
            disc_opt=disc_state, vae=vae_init(k_vae) if q.kind == "vae" else None,
            icm=icm.init(k_icm) if bc.kind == "icm" else None, z_logits=jnp.zeros(K),
            visits=None if grid is None else histogram.init(K, grid), buffer=replay.init(example, capacity), history=history,
            history_count=jnp.zeros((), jnp.int32), env_steps=jnp.zeros((), jnp.int32),
            epoch=jnp.zeros((), jnp.int32), rng=k_rest)
        return tied_state(ts, key, cfg)

    def epoch(ts: TrainState):
        """``steps_per_epoch`` env steps with updates; returns the new state and the epoch's metrics."""
        zeros = (no_env_metrics(), no_updates(ts)[1], jnp.zeros((), jnp.int32))
        ts, (em, um, n_learned) = summed_scan(lambda ts, _: step(ts), ts, zeros, None, steps_per_epoch,
                                              like=ts.rng)
        episodes = em["episodes"]
        # update metrics average over the steps that did update
        metrics = {k: v / jnp.maximum(n_learned, 1) for k, v in um.items()}
        metrics.update({
            "updates": n_learned * U,
            "env_steps": ts.env_steps,
            "episodes": episodes,
            "episode_return": jnp.where(episodes > 0, em["return_sum"] / jnp.maximum(episodes, 1), jnp.nan),
            "obs_mean": em["obs_sum"] / (steps_per_epoch * N),
            "goal_hits": em["goal_hits"],
            "r_env": em["r_env"] / steps_per_epoch,
        })
        losses = jnp.stack([metrics[k] for k in ("critic_loss", "actor_loss", "alpha_loss", "disc_loss")]
                           + ([metrics["vae_loss"]] if q.kind == "vae" else [])
                           + ([metrics["icm_loss"]] if bc.kind == "icm" else []))
        metrics["nonfinite"] = ~jnp.all(jnp.isfinite(losses))
        if H > 0:
            take = ts.epoch % c.history_every_epochs == 0
            slot = ts.history_count % H
            history = jax.tree.map(lambda h, p: h.at[slot].set(jnp.where(take, p, h[slot])),
                                   ts.history, ts.sac.policy)
            ts = ts.replace(history=history, history_count=ts.history_count + take.astype(jnp.int32))
        return ts.replace(epoch=ts.epoch + 1), metrics

    def train(key):
        ts = init(key)
        return jax.lax.scan(lambda s, _: epoch(s), ts, None, length=n_epochs)

    train.init, train.epoch, train.num_epochs, train.env, train.spec = init, epoch, n_epochs, env, spec
    train.grid = grid
    return train


def _counters(ts: TrainState) -> dict:
    return {"env_steps": ts.env_steps, "epoch": ts.epoch, "history_count": ts.history_count,
            "ptr": ts.buffer.ptr, "size": ts.buffer.size}


def _with_counters(ts: TrainState, c: dict) -> TrainState:
    return ts.replace(env_steps=c["env_steps"], epoch=c["epoch"], history_count=c["history_count"],
                      buffer=ts.buffer.replace(ptr=c["ptr"], size=c["size"]))


def tied_state(ts: TrainState, *refs) -> TrainState:
    """``ts`` with every leaf but its counters ``tied`` to ``refs`` (the key and the config): under
    vmap over seeds or swept config leaves, the state is batched from the start, as vmap_epoch's
    is, and the counters stay unbatched (they decide the learning cond)."""
    return _with_counters(tied(ts, *refs), _counters(ts))


def vmap_epoch(epoch):
    """``jax.vmap(epoch)`` over a leading seed axis of the TrainState, with its counters (env
    steps, epoch, history snapshots, replay ring position and size) read from seed 0 and passed in
    unbatched. They are the same in every seed of a run (they count, they are never drawn), and
    unbatched they keep the learning/no-learning ``lax.cond`` a cond: with a batched predicate vmap
    turns it into a ``select`` that runs the updates in warm-up too and selects every updated
    parameter at every step. ``jax.vmap(train)(keys)`` needs no such help (its counters start
    unbatched inside the vmap). Inputs and outputs keep the seed axis on every leaf."""
    def run(ts: TrainState):
        shared = jax.tree.map(lambda x: x[0], _counters(ts))
        return jax.vmap(lambda t, c: epoch(_with_counters(t, c)), in_axes=(0, None))(ts, shared)
    return run
