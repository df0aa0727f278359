"""Soft actor-critic on skill-conditioned networks: twin Q, target nets, learned alpha.

``sac.action_entropy = False`` drops the entropy term from both the critic target and the actor
loss (alpha = 0), the "no action entropy" ablation of Fig. 6a. Time-limit truncation needs no mask
here: the trainer stores the true last observation s' of a truncated episode (not the reset one),
so the target bootstraps from it, and only a real termination (done) cuts the bootstrap.

One update takes the critic's and the actor's gradients from the same parameters and then steps
both (as rlkit's SAC, which the paper's released code builds on, does), rather than the actor
seeing the just-updated critic. The two gradients are then independent, which measured faster on
2 CPU cores (an update in ~2.0 ms instead of ~2.5-2.9 ms at 256x256, batch 128), though XLA:CPU
does not run independent work on two cores at once (``python -m benchmarks.cpu_cores``).
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import struct

from smm_jax import networks
from smm_jax.networks import Policy, TwinQ, sample_action


@struct.dataclass
class SACState:
    policy: Any
    q: Any
    q_target: Any
    log_alpha: jax.Array
    policy_opt: Any
    q_opt: Any
    alpha_opt: Any


class Batch(NamedTuple):
    s: jax.Array
    z: jax.Array        # one-hot skill
    a: jax.Array
    r: jax.Array        # the (pseudo-)reward
    s2: jax.Array
    done: jax.Array     # 1 where the episode really terminated (never at a time limit)


class SAC(NamedTuple):
    policy: Policy
    q: TwinQ
    init: Any
    update: Any
    act: Any


def make_sac(c, obs_size: int, action_size: int, num_skills: int) -> SAC:
    """``c`` is a SACConfig; returns the networks and the pure init / update / act functions."""
    policy = Policy(tuple(c.hidden), action_size)
    q = TwinQ(tuple(c.hidden))
    policy_opt = optax.adam(c.learning_rate)
    q_opt = optax.adam(c.learning_rate)
    alpha_opt = optax.adam(c.alpha_learning_rate)
    target_entropy = -float(action_size) if c.target_entropy is None else float(c.target_entropy)

    def init(key) -> SACState:
        k1, k2 = jax.random.split(key)
        s, z, a = jnp.zeros((1, obs_size)), jnp.zeros((1, num_skills)), jnp.zeros((1, action_size))
        pp = policy.init(k1, s, z)
        qp = q.init(k2, s, z, a)
        log_alpha = jnp.log(jnp.asarray(c.init_alpha, jnp.float32))
        return SACState(pp, qp, qp, log_alpha, policy_opt.init(pp), q_opt.init(qp), alpha_opt.init(log_alpha))

    def alpha_of(st):
        return jnp.exp(st.log_alpha) if c.action_entropy else jnp.zeros(())

    @jax.named_scope("smm.act")
    def act(params, s, z, key):
        mean, log_std = policy.apply(params, s, z)
        return sample_action(mean, log_std, key)

    @jax.named_scope("smm.critic")
    def critic_loss(qp, st, b: Batch, key):
        a2, logp2 = act(st.policy, b.s2, b.z, key)
        q2 = jnp.min(q.apply(st.q_target, b.s2, b.z, a2), axis=0) - alpha_of(st) * logp2
        target = jax.lax.stop_gradient(b.r + c.discount * (1.0 - b.done) * q2)
        qs = q.apply(qp, b.s, b.z, b.a)
        return 0.5 * jnp.mean(jnp.sum((qs - target) ** 2, axis=0)), jnp.mean(qs)

    @jax.named_scope("smm.actor")
    def actor_loss(pp, st, b: Batch, key):
        a, logp = act(pp, b.s, b.z, key)
        qmin = jnp.min(q.apply(st.q, b.s, b.z, a), axis=0)
        return jnp.mean(alpha_of(st) * logp - qmin), logp

    @jax.named_scope("smm.sac")
    def update(st: SACState, b: Batch, key):
        kc, ka = jax.random.split(key)
        # Both gradients from the same parameters (as rlkit's SAC, the released code's base).
        (lq, qmean), gq = jax.value_and_grad(critic_loss, has_aux=True)(st.q, st, b, kc)
        (lp, logp), gp = jax.value_and_grad(actor_loss, has_aux=True)(st.policy, st, b, ka)
        gq, gp = networks.after_all((gq, gp))   # no parameter copied before its in-place step
        with jax.named_scope("smm.adam"):
            upd, q_opt_state = q_opt.update(gq, st.q_opt, st.q)
            st = st.replace(q=optax.apply_updates(st.q, upd), q_opt=q_opt_state)
            upd, p_opt_state = policy_opt.update(gp, st.policy_opt, st.policy)
            st = st.replace(policy=optax.apply_updates(st.policy, upd), policy_opt=p_opt_state)
        entropy = -jnp.mean(logp)
        la = jnp.zeros(())
        if c.action_entropy and c.learn_alpha:
            @jax.named_scope("smm.alpha")
            def alpha_loss(log_alpha):
                return log_alpha * jax.lax.stop_gradient(entropy - target_entropy)
            la, ga = jax.value_and_grad(alpha_loss)(st.log_alpha)
            upd, a_opt_state = alpha_opt.update(ga, st.alpha_opt, st.log_alpha)
            st = st.replace(log_alpha=optax.apply_updates(st.log_alpha, upd), alpha_opt=a_opt_state)
        with jax.named_scope("smm.target"):
            st = st.replace(q_target=optax.incremental_update(st.q, st.q_target, c.tau))
        return st, {"critic_loss": lq, "actor_loss": lp, "alpha_loss": la, "alpha": alpha_of(st),
                    "q_mean": qmean, "action_entropy": entropy}

    return SAC(policy, q, init, update, act)
