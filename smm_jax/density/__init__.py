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
    init: Any   # init(key) -> the VAE's state, or None (the histogram's counts are the trainer's visits)
    fit: Any    # fit(state, visits, s, z, key) -> (state, log q(s|z), gain, metrics)


def make_density(cfg, spec, num_skills: int) -> Density:
    """q(s|z) of ``cfg.density`` on the env's ``spec`` (``smm_jax.env_spec``). ``fit`` takes the
    VAE's step on the batch and scores it after the step (a sampled code with
    ``density.vae_sample``); ``gain`` is (log q before, after) of the mean code, which the
    pseudocount bonus reads (None for the histogram). Without a grid the histogram scores 0: the
    reward then does not read q (``env_spec.needs_grid``)."""
    q = cfg.density
    if q.kind == "vae":
        scale = spec.grid if spec.grid is not None and spec.grid.axes == tuple(spec.axes) else None
        v_init, v_update, v_log_prob = vae.make(spec.axes, scale, num_skills, q.vae_hidden, q.vae_code,
                                                q.vae_beta, q.vae_learning_rate, q.vae_layers, q.vae_z)

        def fit_vae(st, visits, s, z, key):
            k_fit, k_code = jax.random.split(key)
            before = v_log_prob(st, s, z)
            st, m = v_update(st, s, z, k_fit)
            after = v_log_prob(st, s, z)
            log_q = v_log_prob(st, s, z, k_code) if q.vae_sample else after
            return st, log_q, (before, after), m
        return Density(v_init, fit_vae)

    def fit_histogram(st, visits, s, z, key):
        if visits is None:
            return st, jnp.zeros(z.shape), None, {}
        return st, histogram.log_prob(visits, s, z, q.count_floor), None, {}
    return Density(lambda key: None, fit_histogram)
