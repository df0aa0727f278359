"""Soft actor-critic on skill-conditioned networks, alpha fixed (the paper's entropy scale, 1 by
default) or learned (``sac.learn_alpha``). Two variants (``sac.variant``):

* ``"v1"`` (default): the SAC of the paper's time and of the released code (rlkit's
  ``SoftActorCritic``): one Q, a value net V with a Polyak target; Q regresses to
  r + gamma V_target(s'), V to Q(s, a~pi) - alpha log pi(a|s); the actor minimises
  alpha log pi - Q plus an L2 penalty (``sac.policy_reg``) on its mean and log std.
* ``"twin_q"``: the later SAC (and brax's): two Q heads and their targets, the minimum of both in
  the target and the actor's loss, no V.

``sac.action_entropy = False`` drops the entropy term from both the critic target and the actor
loss (alpha = 0), the "no action entropy" ablation of Fig. 6a. ``done`` cuts the bootstrap. The
trainer sets it at a time limit too, as the released code does, unless ``train.bootstrap_time_limit``;
then it stores the true last observation s' of a truncated episode (not the reset one), so the
target bootstraps from it.

One update takes the critic's and the actor's gradients from the same parameters and then steps
both (as rlkit's SAC, which the paper's released code builds on, does), rather than the actor
seeing the just-updated critic; neither gradient waits for the other's step. In v1 the critic's
V target reuses the actor's sample of a ~ pi(s) and its Q there (values, not gradients), as rlkit
does, so each update runs the policy and Q on s once.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import struct

from smm_jax import optim
from smm_jax.networks import MLP, Policy, QEnsemble, sample_action


@struct.dataclass
class SACState:
    policy: Any
    critic: Any          # twin_q: the two Q heads; v1: {"Q": the Q head, "V": V}
    critic_target: Any   # twin_q: the target Q heads; v1: the target V
    log_alpha: jax.Array
    policy_opt: Any
    critic_opt: Any
    alpha_opt: Any


class Batch(NamedTuple):
    s: jax.Array
    z: jax.Array        # one-hot skill
    a: jax.Array
    r: jax.Array        # the (pseudo-)reward
    s2: jax.Array
    done: jax.Array     # 1 where the bootstrap is cut (a termination, or a time limit; see above)


class SAC(NamedTuple):
    policy: Policy
    critic_heads: QEnsemble
    init: Any
    update: Any
    act: Any
    critic_values: Any  # critic_values(critic, s, z, a) -> (heads, batch) Q(s, z, a) estimates


def make_sac(c, obs_size: int, action_size: int, num_skills: int) -> SAC:
    """``c`` is a SACConfig; returns the networks and the pure init / update / act functions."""
    v1 = c.variant == "v1"
    policy = Policy(tuple(c.hidden), action_size, c.net_init)
    # Q and V: the critic (q is the density q(s|z))
    Q = QEnsemble(tuple(c.hidden), 1 if v1 else 2, c.net_init)
    V = MLP(tuple(c.hidden), 1, c.net_init)
    policy_opt = optax.adam(c.learning_rate)
    critic_opt = optax.adam(c.learning_rate)   # Adam is elementwise: one optimizer over Q and V is two
    alpha_opt = optax.adam(c.alpha_learning_rate)
    target_entropy = -float(action_size) if c.target_entropy is None else float(c.target_entropy)

    def v_of(vp, s, z):
        return V.apply(vp, jnp.concatenate([s, z], -1))[..., 0]

    def critic_values(critic, s, z, a):
        return Q.apply(critic["Q"] if v1 else critic, s, z, a)

    def init(key) -> SACState:
        k1, k2, k3 = jax.random.split(key, 3)
        s, z, a = jnp.zeros((1, obs_size)), jnp.zeros((1, num_skills)), jnp.zeros((1, action_size))
        pp = policy.init(k1, s, z)
        qp = Q.init(k2, s, z, a)
        if v1:
            vp = V.init(k3, jnp.concatenate([s, z], -1))
            critic, target = {"Q": qp, "V": vp}, vp
        else:
            critic, target = qp, qp
        log_alpha = jnp.log(jnp.asarray(c.init_alpha, jnp.float32))
        return SACState(pp, critic, target, log_alpha, policy_opt.init(pp), critic_opt.init(critic),
                        alpha_opt.init(log_alpha))

    def alpha_of(st):
        return jnp.exp(st.log_alpha) if c.action_entropy else jnp.zeros(())

    @jax.named_scope("smm.act")
    def act(params, s, z, key):
        mean, log_std = policy.apply(params, s, z)
        return sample_action(mean, log_std, key)

    @jax.named_scope("smm.actor")
    def actor_loss(pp, st, b: Batch, key):
        """alpha log pi - Q at a ~ pi(s); aux: (log pi, the min of the Q heads there), for the
        entropy and, in v1, V's target."""
        mean, log_std = policy.apply(pp, b.s, b.z)
        a, logp = sample_action(mean, log_std, key)
        qmin = jnp.min(critic_values(st.critic, b.s, b.z, a), axis=0)
        reg = c.policy_reg * (jnp.mean(mean ** 2) + jnp.mean(log_std ** 2))
        return jnp.mean(alpha_of(st) * logp - qmin) + reg, (logp, qmin)

    @jax.named_scope("smm.critic")
    def critic_loss(cp, st, b: Batch, key, logp, q_pi):
        if v1:   # Q to r + gamma V_target(s'); V to Q(s, a~pi) - alpha log pi (rlkit's SAC), at the
            # actor's sample, as rlkit does: one policy and one Q pass serve both losses
            target = b.r + c.discount * (1.0 - b.done) * v_of(st.critic_target, b.s2, b.z)
            qs = Q.apply(cp["Q"], b.s, b.z, b.a)[0]
            v_target = q_pi - alpha_of(st) * logp
            v_loss = jnp.mean((v_of(cp["V"], b.s, b.z) - jax.lax.stop_gradient(v_target)) ** 2)
            return jnp.mean((qs - jax.lax.stop_gradient(target)) ** 2) + v_loss, jnp.mean(qs)
        a2, logp2 = act(st.policy, b.s2, b.z, key)
        q2 = jnp.min(Q.apply(st.critic_target, b.s2, b.z, a2), axis=0) - alpha_of(st) * logp2
        target = jax.lax.stop_gradient(b.r + c.discount * (1.0 - b.done) * q2)
        qs = Q.apply(cp, b.s, b.z, b.a)
        return 0.5 * jnp.mean(jnp.sum((qs - target) ** 2, axis=0)), jnp.mean(qs)

    @jax.named_scope("smm.sac")
    def update(st: SACState, b: Batch, key):
        kc, ka = jax.random.split(key)
        # Both gradients from the same parameters (as rlkit's SAC, the released code's base).
        (lp, (logp, q_pi)), gp = jax.value_and_grad(actor_loss, has_aux=True)(st.policy, st, b, ka)
        logp, q_pi = jax.lax.stop_gradient((logp, q_pi))
        (lq, qmean), gq = jax.value_and_grad(critic_loss, has_aux=True)(st.critic, st, b, kc, logp, q_pi)
        gq, gp = optim.after_all((gq, gp))   # both joined: no parameter copied before its in-place step
        critic, critic_opt_state = optim.apply(critic_opt, st.critic, st.critic_opt, gq)
        policy_params, policy_opt_state = optim.apply(policy_opt, st.policy, st.policy_opt, gp)
        st = st.replace(critic=critic, critic_opt=critic_opt_state, policy=policy_params,
                        policy_opt=policy_opt_state)
        entropy = -jnp.mean(logp)
        la = jnp.zeros(())
        if c.action_entropy and c.learn_alpha:
            @jax.named_scope("smm.alpha")
            def alpha_loss(log_alpha):
                return log_alpha * jax.lax.stop_gradient(entropy - target_entropy), None
            log_alpha, alpha_opt_state, la, _ = optim.step(alpha_loss, alpha_opt, st.log_alpha, st.alpha_opt)
            st = st.replace(log_alpha=log_alpha, alpha_opt=alpha_opt_state)
        with jax.named_scope("smm.target"):
            online = st.critic["V"] if v1 else st.critic
            st = st.replace(critic_target=optax.incremental_update(online, st.critic_target, c.tau))
        return st, {"critic_loss": lq, "actor_loss": lp, "alpha_loss": la, "alpha": alpha_of(st),
                    "critic_value": qmean, "action_entropy": entropy}

    return SAC(policy, Q, init, update, act, critic_values)
