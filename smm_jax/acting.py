"""The trainer's acting half: pi(a|s,z) in ``num_envs`` envs, the transitions stored, finished
episodes reset with a new skill z ~ p(z) and a new acting policy (the current one or a snapshot).

``make_acting(cfg, env, spec, sac)`` returns ``env_step(ts, policy_acts) -> (ts, metrics)`` and
``no_env_metrics()`` (its metrics at zero, what an epoch's sums start from). ``ts`` is the trainer's
``TrainState``; this half reads the policy and writes the env state, the replay buffer and the
visitation counts, never the learners (``smm_jax.train``'s update half). ``policy_acts``: whether the
policy acts (past ``train.learning_starts``); before it, the untrained policy acts anyway with
``train.warmup_actions = "policy"`` (released), or uniform random actions with ``"uniform"``.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.wrappers.training import EpisodeWrapper

from smm_jax import history, replay
from smm_jax.density import histogram

RESET_STREAM = 2   # fold_in(rng, RESET_STREAM): the keys of the fresh resets (1: evaluation's)


def where_done(done, x, y):
    """x where an env's episode ended, else y (``done``: (N,), x and y: (N, ...))."""
    d = jnp.reshape(done, done.shape + (1,) * (x.ndim - done.ndim))
    return jnp.where(d, x, y)


def make_acting(cfg, env, spec, sac):
    """``(env_step, no_env_metrics, v_reset)`` for the trainer on ``env`` (see the module's doc)."""
    t, c = cfg.train, cfg.smm
    N, K, H = t.num_envs, c.num_skills, c.history_size
    obs_size, act_size, num_goals, grid = spec.observation_size, env.action_size, spec.num_goals, spec.grid
    wrapped = EpisodeWrapper(env, spec.episode_length, 1)
    v_reset, v_step = jax.vmap(wrapped.reset), jax.vmap(wrapped.step)

    def act(ts, key, policy_acts):
        """pi(a|s,z) of each env's acting policy (uniform actions before ``policy_acts``, if asked)."""
        obs = ts.env_state.obs
        k_pi, k_rand = jax.random.split(key)
        z1 = jax.nn.one_hot(ts.z, K)
        if c.history_prob > 0.0:   # every env's action from its own policy: snapshots + current (slot H)
            params = history.stacked(ts.history, ts.sac.policy)
            a_all, _ = jax.vmap(sac.act, in_axes=(0, None, None, None))(params, obs, z1, k_pi)
            a = a_all[ts.actor, jnp.arange(N)]
        else:
            a, _ = sac.act(ts.sac.policy, obs, z1, k_pi)
        if t.warmup_actions == "policy":
            return a
        return jnp.where(policy_acts, a, jax.random.uniform(k_rand, (N, act_size), minval=-1.0, maxval=1.0))

    def auto_reset(ts, nstate, done_b):
        """Finished episodes restart (the true s' is stored before this): a new reset draw per finished
        episode, as gym, from a key apart from the run's (a reset that draws nothing runs as "first"),
        or brax's first state (``train.reset = "first"``)."""
        keys = jax.random.split(jax.random.fold_in(ts.rng, RESET_STREAM), N)
        start = ts.first_state if t.reset == "first" else jax.lax.cond(
            jnp.any(done_b), v_reset, lambda k: ts.env_state, keys)
        return nstate.replace(
            pipeline_state=jax.tree.map(lambda x, y: where_done(done_b, x, y),
                                        start.pipeline_state, nstate.pipeline_state),
            obs=where_done(done_b, start.obs, nstate.obs),
            done=jnp.zeros_like(nstate.done),
            info=dict(nstate.info, steps=jnp.where(done_b, 0.0, nstate.info["steps"])))

    @jax.named_scope("smm.env_step")
    def env_step(ts, policy_acts):
        """Acts in all envs, stores the transitions, auto-resets finished episodes."""
        rng, k_act, k_z, k_actor = jax.random.split(ts.rng, 4)
        a = act(ts, k_act, policy_acts)
        with jax.named_scope("smm.env"):
            nstate = v_step(ts.env_state, a)
        s2, done, trunc, r_env = nstate.obs, nstate.done, nstate.info["truncation"], nstate.reward
        transition = {"s": ts.env_state.obs, "z": ts.z, "a": a, "r_env": r_env, "s2": s2,
                      "done": done * (1.0 - trunc) if t.bootstrap_time_limit else done, "truncation": trunc}
        buffer = replay.add(ts.buffer, transition)
        visits = None if grid is None else histogram.observe(ts.visits, s2, ts.z)
        ep_return = ts.ep_return + r_env
        done_b = done > 0
        metrics = {"return_sum": jnp.sum(jnp.where(done_b, ep_return, 0.0)), "episodes": jnp.sum(done),
                   "obs_sum": jnp.sum(s2, axis=0), "goal_hits": jnp.zeros(0), "r_env": jnp.mean(r_env)}
        if num_goals > 0:
            goal = nstate.metrics["goal"].astype(jnp.int32)
            metrics["goal_hits"] = jnp.sum(jax.nn.one_hot(goal, num_goals), axis=0)
        reset = auto_reset(ts, nstate, done_b)
        z = jnp.where(done_b, jax.random.categorical(k_z, ts.z_logits, shape=(N,)), ts.z)
        new_actor = history.draw_actor(k_actor, ts.history_count, H, N, c.history_prob, c.history_sampling)
        ts = ts.replace(env_state=reset, z=z, actor=jnp.where(done_b, new_actor, ts.actor),
                        ep_return=jnp.where(done_b, 0.0, ep_return), buffer=buffer, visits=visits,
                        env_steps=ts.env_steps + N, rng=rng)
        return ts, metrics

    def no_env_metrics():
        """env_step's metrics at zero (what the epoch's sums start from)."""
        return {"return_sum": jnp.zeros(()), "episodes": jnp.zeros(()), "obs_sum": jnp.zeros(obs_size),
                "goal_hits": jnp.zeros(num_goals), "r_env": jnp.zeros(())}

    return env_step, no_env_metrics, v_reset
