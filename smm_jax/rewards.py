"""The SMM pseudo-reward (paper Eq. 5, section 3.3).

r(s, z) = c_rl * reward_scale * r_env(s)      log p*(s), since p*(s) ∝ exp(r_env(s))
          - c_state * log q(s|z)              (c) visit states this skill has rarely visited
          + c_lc * log d(z|s)                 (b) be distinguishable from the other skills
          - c_latent * log p(z)               (d) constant for a uniform p(z) = 1/K

The released PyTorch code adds -log d(z|s) instead of +log d(z|s); ``released_code_sign`` does that.
With K = 1 and c_state = 0 this is plain reward-scaled RL (SAC).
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


# --- Exploration bonuses of the baselines (paper section 4: count, pseudocount, ICM) -------------

def count_bonus(count):
    """Count-based bonus 1 / sqrt(N(s)) (N floored at 1); the caller multiplies by c."""
    return jax.lax.rsqrt(jnp.maximum(count, 1.0))


def pseudocount(log_q, log_q_after, scale):
    """Pseudo-count N = 1 / (exp(scale * PG) - 1) from the prediction gain PG = relu(log q' - log q)
    of one density update on s (Bellemare et al. 2016; ``scale`` = c / sqrt(n) as Ostrovski et al.
    2017, or 1). PG = 0 gives N = inf."""
    gain = jax.nn.relu(log_q_after - log_q)
    return 1.0 / jnp.expm1(scale * gain)


def pseudocount_bonus(log_q, log_q_after, scale):
    """1 / sqrt(N) for the pseudo-count above, written as sqrt(exp(scale * PG) - 1): finite at PG = 0."""
    return jnp.sqrt(jnp.expm1(scale * jax.nn.relu(log_q_after - log_q)))
