"""The SMM pseudo-reward (paper Eq. 5, section 3.3).

r(s, z) = c_rl * reward_scale * r_env(s)      log p*(s), since p*(s) ∝ exp(r_env(s))
          - c_state * log q(s|z)              (c) visit states this skill has rarely visited
          + c_lc * log d(z|s)                 (b) be distinguishable from the other skills
          - c_latent * log p(z)               (d) constant for a uniform p(z) = 1/K

The released PyTorch code adds -log d(z|s) instead of +log d(z|s); ``released_code_sign`` does that.
With K = 1 and c_state = 0 this is plain reward-scaled RL (SAC). The baselines' bonuses are in
``smm_jax.bonus``.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp


@jax.named_scope("smm.reward")
def smm_reward(r_env, log_q, log_d, log_pz, c):
    """Total pseudo-reward and its four terms (a dict, for logging); ``c`` is an SMMConfig."""
    lc = -log_d if c.released_code_sign else log_d
    terms = {
        "reward_env": c.rl_coeff * c.reward_scale * r_env,
        "reward_state_entropy": -c.state_entropy_coeff * log_q,
        "reward_latent_conditional": c.latent_conditional_entropy_coeff * lc,
        "reward_latent_entropy": -c.latent_entropy_coeff * jnp.broadcast_to(log_pz, jnp.shape(r_env)),
    }
    return sum(terms.values()), terms
