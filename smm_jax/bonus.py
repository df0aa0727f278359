"""The baselines' exploration bonuses (paper section 4), added to the reward as ``bonus.coeff *
bonus``; ``bonus.kind`` picks one (the methods ``count``, ``pseudocount`` and ``icm`` set it):

* count: 1 / sqrt(N(s')), N the visits of s' 's histogram bin over all skills;
* pseudocount: 1 / sqrt(N) for the pseudo-count N of the density's prediction gain on s'
  (Bellemare et al. 2016): the VAE step just taken on the batch, or for the histogram the gain of
  one more visit in closed form; ``bonus.pg_scale`` c (over sqrt(n) with ``bonus.pg_decay``);
* icm: the forward-model error of the Intrinsic Curiosity Module (``smm_jax.icm``), which takes a
  step on the batch too.

One interface: ``b = make_bonus(cfg, obs_size, action_size)``, ``b.init(key)`` (the bonus's own
state: ICM's, else None) and ``b.apply(state, batch, visits, env_steps, gain) -> (state, bonus,
metrics)``; ``gain`` is the VAE's (log q before, log q after) of the batch, or None.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from smm_jax.density import histogram
from smm_jax.icm import make_icm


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


class Bonus(NamedTuple):
    init: Any
    apply: Any


def make_bonus(cfg, obs_size: int, action_size: int) -> Bonus:
    """``cfg`` is the whole Config (the bonus reads the density's kind and count floor too)."""
    bc, q = cfg.bonus, cfg.density
    if bc.kind == "icm":
        icm = make_icm(obs_size, action_size, bc.icm_hidden, bc.icm_embed, bc.icm_learning_rate,
                       bc.icm_forward_weight, bc.icm_variant, cfg.sac.net_init)

    def init(key):
        return icm.init(key) if bc.kind == "icm" else None

    def apply(state, b, visits, env_steps, gain):
        if bc.kind == "count":
            return state, count_bonus(histogram.marginal_count(visits, b["s2"])), {}
        if bc.kind == "pseudocount":
            n = env_steps.astype(jnp.float32)
            if gain is not None:   # the VAE step just taken on this batch
                before, after = gain
            else:                  # the histogram's gain from one more visit to s', in closed form
                count = jnp.maximum(histogram.marginal_count(visits, b["s2"]), q.count_floor)
                before, after = jnp.log(count / n), jnp.log((count + 1.0) / (n + 1.0))
            scale = bc.pg_scale / jnp.sqrt(n) if bc.pg_decay else bc.pg_scale
            return state, pseudocount_bonus(before, after, scale), {}
        if bc.kind == "icm":
            bonus = icm.bonus(state, b["s"], b["a"], b["s2"])
            state, m = icm.update(state, b["s"], b["a"], b["s2"])
            return state, bonus, m
        return state, jnp.zeros_like(b["r_env"]), {}

    return Bonus(init, apply)
