"""Policy snapshots: the historical mixture that fictitious play averages (paper, App. A).

Every ``smm.history_every_epochs`` epochs the current policy's parameters go into a ring of H
slots. In training an episode acts with a snapshot with probability ``smm.history_prob`` (its slot
drawn ``uniform``ly among the filled ones, ``exponential``ly by age, or the ``last``), else with the
current policy; evaluation's ``historical`` group draws slots uniformly. Slot H of ``stacked`` is
the current policy.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp


def init(policy, size: int):
    """H copies of ``policy``'s parameters (None when H = 0)."""
    return None if size == 0 else jax.tree.map(lambda p: jnp.broadcast_to(p, (size,) + p.shape), policy)


def stacked(history, policy):
    """The snapshots and the current policy on one leading axis (the current one last, at slot H)."""
    return jax.tree.map(lambda h, p: jnp.concatenate([h, p[None]]), history, policy)


def take(history, count, policy, now):
    """``policy`` into the oldest slot when ``now``: (history, count)."""
    size = jax.tree.leaves(history)[0].shape[0]
    slot = count % size
    history = jax.tree.map(lambda h, p: h.at[slot].set(jnp.where(now, p, h[slot])), history, policy)
    return history, count + now.astype(jnp.int32)


def draw_slots(key, count, size: int, n: int, sampling: str = "uniform"):
    """(n,) snapshot slots: uniform among the filled ones, exponential by age (age k, 0 = newest,
    with weight 2^-k), or the newest (``last``). Callers fall back to the current policy while
    none is filled (``count == 0``)."""
    filled = jnp.minimum(count, size)
    newest = (count - 1) % size
    if sampling == "last":
        return jnp.full((n,), newest)
    if sampling == "uniform":
        return jax.random.randint(key, (n,), 0, jnp.maximum(filled, 1))
    ages = jnp.arange(size)
    logits = jnp.where(ages < filled, -ages * jnp.log(2.0), -jnp.inf)
    return (newest - jax.random.categorical(key, logits, shape=(n,))) % size


def draw_actor(key, count, size: int, n: int, prob: float, sampling: str):
    """Which policy acts in each of n new episodes: a snapshot slot with probability ``prob``
    (once one is filled), else ``size`` (the current policy)."""
    if prob == 0.0:
        return jnp.full((n,), size, jnp.int32)
    ku, ks = jax.random.split(key)
    slot = draw_slots(ks, count, size, n, sampling)
    use = jax.random.bernoulli(ku, prob, (n,)) & (jnp.minimum(count, size) > 0)
    return jnp.where(use, slot, size).astype(jnp.int32)
