"""State density models q(s|z): ``histogram`` (counts on a grid) and ``vae``.

Both give ``log_prob(state, s, z)``; the histogram learns by ``observe`` (every collected state,
in the trainer's env step), the VAE by ``update`` (a gradient step on a replay batch).
``make_density`` gives the trainer one ``fit`` for either.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from smm_jax.density import histogram, vae


class Density(NamedTuple):
    init: Any    # init(key) -> the VAE's state, or None (the histogram's counts are the trainer's visits)
    fit: Any     # fit(state, visits, s, z, noise) -> (state, log q(s|z), gain, metrics)
    noise: Any   # noise(key, updates, batch) -> the random draws of that many fits at once, or None


def make_density(cfg, spec, num_skills: int) -> Density:
    """q(s|z) of ``cfg.density`` on the env's ``spec`` (``smm_jax.env_spec``). ``fit`` takes the
    VAE's step on the batch and scores it after the step (a sampled code with
    ``density.vae_sample``); ``gain`` is (log q before, after) of the mean code, which the
    pseudocount bonus reads (None for the histogram). Without a grid the histogram scores 0: the
    reward then does not read q (``env_spec.needs_grid``).

    ``noise`` draws what the fits of a step's updates need in one call (the VAE: a code's noise
    for its step and one for its score, per update), as the trainer draws their replay rows:
    threefry on a CPU runs each draw as a loop of small kernels, so one large draw costs far less
    than many small ones."""
    q = cfg.density
    if q.kind == "vae":
        scale = spec.grid if spec.grid is not None and spec.grid.axes == tuple(spec.axes) else None
        v_init, v_update, v_log_prob, v_noise = vae.make(
            spec.axes, scale, num_skills, q.vae_hidden, q.vae_code,
            q.vae_beta, q.vae_learning_rate, q.vae_layers, q.vae_z)

        def noise(key, updates, batch):
            # materialised once: else XLA copies the normal's erfinv into each reader of eps
            return jax.lax.optimization_barrier(v_noise(key, (updates, 2, batch)))

        def fit_vae(st, visits, s, z, eps):
            """``eps``: (2, batch, code), the noise of the step's code and of the score's."""
            before = v_log_prob(st, s, z)
            st, m = v_update(st, s, z, eps[0])
            after = v_log_prob(st, s, z)
            log_q = v_log_prob(st, s, z, eps[1]) if q.vae_sample else after
            return st, log_q, (before, after), m
        return Density(v_init, fit_vae, noise)

    def fit_histogram(st, visits, s, z, noise):
        if visits is None:
            return st, jnp.zeros(z.shape), None, {}
        return st, histogram.log_prob(visits, s, z, q.count_floor), None, {}
    return Density(lambda key: None, fit_histogram, lambda key, updates, batch: None)
