"""Test-time adaptation of a trained mixture to a new sparse reward (paper section 4, Question 3).

(a) ``pz_posterior``: the p(z) posterior from per-skill success counts (the released code's
    ``update_p_z_prior_coeff``), so new episodes favour the skills that reached the new goal;
    ``make_goal_search`` runs the released code's whole test protocol with it: episodes of the
    trained mixture, no gradient updates, p(z) updated after every episode.
(b) ``make_finetune``: fine-tunes a trained agent on the sparse reward of one goal, 1(s in goal g),
    for a number of episodes with SAC's reward only (no state entropy, no discriminator term, no
    bonus), an empty replay buffer and z drawn from the given p(z); returns the episode of the
    first success. Pure: the whole fine-tuning is one scan of the trainer's epochs.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from smm_jax import config as config_lib
from smm_jax.configure import override as configure_override
from smm_jax import history as history_lib
from smm_jax.evaluate import make_rollout
from smm_jax.methods import SAC_REWARD
from smm_jax.train import make_train, tied_state


def pz_posterior(successes, trials, prior_logits=None, coeff: float = 1.0):
    """log p(z | the new task) ∝ log p(z) + log (1 + successes_z) / (coeff + trials_z), the released
    code's posterior (``update_p_z_prior_coeff`` = ``coeff``; a larger coeff keeps p(z) more uniform)."""
    successes, trials = jnp.asarray(successes, jnp.float32), jnp.asarray(trials, jnp.float32)
    prior = jnp.zeros_like(successes) if prior_logits is None else jnp.asarray(prior_logits)
    logits = jax.nn.log_softmax(prior) + jnp.log((successes + 1.0) / (trials + coeff))
    return jax.nn.log_softmax(logits)


def make_goal_search(cfg: config_lib.Config, env, episodes: int, coeff: float = 1.0,
                     on_policy_prob: float = 1.0, num_policies: int = 10, spec=None):
    """``search(trained, key) -> (first_success, hits (episodes,), p_z (episodes, K))``: the released
    code's test protocol on ``env`` (a goal task: ``metrics["goal"]`` >= 0 inside the goal).

    ``episodes`` episodes one after another, no gradient updates: each draws z from the p(z)
    posterior of the episodes before it (``pz_posterior`` with ``coeff``) and its actor, with
    probability ``on_policy_prob`` the trained policy, else one drawn uniformly from
    ``num_policies`` policies: the trained one and the newest ``num_policies - 1`` snapshots (the
    released code's ``num_historical_policies`` 10: 9 checkpoints and the final one). The default,
    ``on_policy_prob`` 1, is the released test's default (``test_no_ha``: the trained policy alone);
    its ``test_ha`` is 0.1. Actions are sampled. An episode succeeds if the goal is entered at any step;
    ``first_success`` is the 1-based episode of the first success, ``episodes + 1`` if none.
    ``p_z`` is the p(z) each episode drew from."""
    K = cfg.smm.num_skills
    rollout = make_rollout(cfg, env, spec=spec)

    def search(trained, key):
        policy = trained.sac.policy
        H = 0 if trained.history is None else jax.tree.leaves(trained.history)[0].shape[0]
        params = jax.tree.map(lambda p: p[None],
                              policy) if H == 0 else history_lib.stacked(trained.history, policy)
        filled = jnp.minimum(trained.history_count, min(H, num_policies - 1))   # snapshots to draw from
        newest = (trained.history_count - 1) % max(H, 1)

        def episode(carry, k):
            successes, trials = carry
            kz, kon, ka, kr = jax.random.split(k, 4)
            logits = pz_posterior(successes, trials, coeff=coeff)
            z = jax.random.categorical(kz, logits)
            age = jax.random.randint(ka, (), 0, filled + 1)           # 0 = newest snapshot; filled = trained
            on = jax.random.bernoulli(kon, on_policy_prob) | (age == filled)
            actor = jnp.where(on, H, (newest - age) % max(H, 1))
            _, goal, _, _ = rollout(params, actor[None], z[None], kr)
            hit = jnp.any(goal >= 0)
            carry = (successes.at[z].add(hit.astype(jnp.float32)), trials.at[z].add(1.0))
            return carry, (hit, jnp.exp(logits))

        zeros = jnp.zeros(K, jnp.float32)
        _, (hits, p_z) = jax.lax.scan(episode, (zeros, zeros), jax.random.split(key, episodes))
        return first_success(hits, episodes), hits, p_z

    return search


def finetune_overrides(cfg: config_lib.Config, episodes: int, num_envs: int, episode_length: int) -> dict:
    """The dotted overrides that turn ``cfg`` into SAC on the env's reward alone, for ``episodes``
    episodes of ``episode_length`` steps in ``num_envs`` envs: no SMM terms, no bonus, no historical
    policies, learning from the first step. The caller adds what makes the env's reward the new
    task (``env.goal_probs`` for the star envs, ``env.task = "goal"`` for fetch_table)."""
    T = episode_length
    return {**SAC_REWARD, "bonus.kind": "none", "smm.history_prob": 0.0,
            "train.num_envs": num_envs, "train.steps_per_epoch": num_envs * T,
            "train.total_env_steps": episodes * num_envs * T,
            "train.learning_starts": 0,          # the trained policy acts from the first step
            "train.batch_size": min(cfg.train.batch_size, num_envs * T)}


def finetune_config(cfg: config_lib.Config, goal: int, episodes: int, num_envs: int = 1,
                    episode_length: int | None = None) -> config_lib.Config:
    """cfg for fine-tuning on goal ``goal`` alone: p*(s) puts all mass on that goal."""
    import envs

    env = envs.make(cfg.env.name, **cfg.env.kwargs())
    if not 0 <= goal < env.num_goals:
        raise config_lib.ConfigError(f"goal must be in [0, {env.num_goals}) for {cfg.env.name}; got {goal}")
    probs = [1.0 if i == goal else 0.0 for i in range(env.num_goals)]
    over = finetune_overrides(cfg, episodes, num_envs, episode_length or env.default_episode_length)
    return configure_override(cfg, {"env.goal_probs": probs, **over})


def graft(ts, trained, z_logits, key):
    """A fresh trainer state ``ts`` carrying ``trained``'s SAC, discriminator and historical
    policies, with p(z) = softmax(``z_logits``) and the first episodes' skills redrawn from it (the
    fresh state drew them from the uniform p(z))."""
    ts = ts.replace(sac=trained.sac, d=trained.d,
                    history=trained.history, history_count=trained.history_count,
                    z_logits=jnp.asarray(z_logits, jnp.float32))
    ts = ts.replace(z=jax.random.categorical(jax.random.fold_in(key, 1), ts.z_logits, shape=ts.z.shape))
    return tied_state(ts, key)   # batched from the start under vmap over keys (goals, seeds)


def first_success(goal_hits, episodes: int):
    """1-based epoch (= episode when an epoch is one episode) of the first nonzero ``goal_hits``
    (shape (epochs,)); ``episodes + 1`` if none."""
    hit = goal_hits > 0
    return jnp.where(jnp.any(hit), jnp.argmax(hit) + 1, episodes + 1)


def make_finetune(cfg: config_lib.Config, goal: int, episodes: int, num_envs: int = 1):
    """``finetune(trained, z_logits, key) -> (state, first_success, metrics)``.

    ``trained`` is a TrainState of ``cfg``'s trainer; ``first_success`` is the number of episodes
    (per env) run until goal ``goal`` was first entered (1 = in the first episode), or
    ``episodes + 1`` if it never was within the budget."""
    ft_cfg = finetune_config(cfg, goal, episodes, num_envs)
    train = make_train(ft_cfg)

    def finetune(trained, z_logits, key):
        ts = graft(train.init(key), trained, z_logits, key)
        ts, m = jax.lax.scan(lambda s, _: train.epoch(s), ts, None, length=train.num_epochs)
        return ts, first_success(m["goal_hits"][:, goal], episodes), m

    finetune.config, finetune.train = ft_cfg, train
    return finetune
