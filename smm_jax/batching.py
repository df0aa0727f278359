"""How the trainer's scans and vmaps are batched: the helpers that keep ``jax.vmap`` over seeds
(or swept config leaves) cheap to trace and keep the learning ``lax.cond`` a cond under it.

* ``tied``: a tree made to depend on traced refs, so a vmap batches it from the start;
* ``summed_scan``: a ``lax.scan`` that sums its per-step metrics in one flat carry;
* ``vmap_epoch``: ``jax.vmap`` of the trainer's epoch with its counters unbatched.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

from smm_jax import config as config_lib


def raw_key(key):
    """The uint32 data of a typed PRNG key (a raw key as it is)."""
    return jax.random.key_data(key) if jnp.issubdtype(key.dtype, jax.dtypes.prng_key) else key


def tied(tree, *refs):
    """``tree`` with the same values, each leaf made to depend on ``refs``' traced leaves
    (``where(p, x, x)``; XLA folds it in an unbatched program, and with no traced ref it is not
    emitted at all). Under a ``vmap`` over a seed key or a swept config leaf among ``refs``,
    every leaf of ``tree`` is then batched from the start. ``lax.scan``'s batching rule finds the
    batched carries by a fixpoint instead, batching the body once per pass, and nested scans
    multiply the passes (the trainer's zero-initialised state took them there)."""
    traced = [r for r in jax.tree.leaves(refs) if not config_lib._concrete(r)]
    if not traced:
        return tree
    p = jnp.zeros((), bool)
    for r in traced:
        p = p | jnp.any(jnp.ravel(raw_key(r))[:1] == 0)
    return jax.tree.map(lambda x: jnp.where(p, x, x), tree)


def summed_scan(body, carry, zeros, xs=None, length=None, like=None):
    """``lax.scan`` of ``body(carry, x) -> (carry, metrics)``, returning ``(carry, the metrics summed
    over the steps)``; ``zeros`` is the metrics pytree at zero. The sum is kept in the scan's carry
    as one flat vector (``ravel_pytree``): one fused add per step, where a sum per metric leaf is
    one small kernel each on a GPU (the loop is kernel-bound there), and where stacked outputs
    would add a dynamic-update-slice per metric per step and the reductions after. Integer
    metrics (counts) ride along as float32: exact below 2**24. ``like`` (optional): an array that is
    batched under vmap where the sums will be (the state's key): the sums are ``tied`` to it."""
    flat0, unravel = ravel_pytree(zeros)
    if like is not None:
        flat0 = tied(flat0, like)

    def f(c, x):
        c, total = c
        c, m = body(c, x)
        return (c, total + ravel_pytree(m)[0]), None
    (carry, total), _ = jax.lax.scan(f, (carry, flat0), xs, length=length)
    return carry, unravel(total)


def counters(ts) -> dict:
    """The TrainState's counters: the same in every seed of a run (they count, they are never drawn)."""
    return {"env_steps": ts.env_steps, "epoch": ts.epoch, "history_count": ts.history_count,
            "ptr": ts.buffer.ptr, "size": ts.buffer.size}


def with_counters(ts, c: dict):
    return ts.replace(env_steps=c["env_steps"], epoch=c["epoch"], history_count=c["history_count"],
                      buffer=ts.buffer.replace(ptr=c["ptr"], size=c["size"]))


def tied_state(ts, *refs):
    """``ts`` with every leaf but its counters ``tied`` to ``refs`` (the key and the config): under
    vmap over seeds or swept config leaves, the state is batched from the start, as vmap_epoch's
    is, and the counters stay unbatched (they decide the learning cond)."""
    return with_counters(tied(ts, *refs), counters(ts))


def vmap_epoch(epoch):
    """``jax.vmap(epoch)`` over a leading seed axis of the TrainState, with its counters (env
    steps, epoch, history snapshots, replay ring position and size) read from seed 0 and passed in
    unbatched. Unbatched they keep the learning/no-learning ``lax.cond`` a cond: with a batched
    predicate vmap turns it into a ``select`` that runs the updates in warm-up too and selects
    every updated parameter at every step. ``jax.vmap(train)(keys)`` needs no such help (its
    counters start unbatched inside the vmap). Inputs and outputs keep the seed axis on every leaf."""
    def run(ts):
        shared = jax.tree.map(lambda x: x[0], counters(ts))
        return jax.vmap(lambda t, c: epoch(with_counters(t, c)), in_axes=(0, None))(ts, shared)
    return run
