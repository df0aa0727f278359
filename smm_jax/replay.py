"""A fixed-capacity ring replay buffer as a pytree: ``init / add / sample / can_sample``.

Why not ``brax.training.replay_buffers.UniformSamplingQueue``: it flattens transitions into one
2-D array and, once full, rolls the whole array on each insert (O(capacity) per add), and it keeps
its own key; a ring of per-field arrays writes only the new rows and composes with vmap directly.
"""
from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class Buffer:
    data: Any              # pytree of arrays with leading axis = capacity
    ptr: jax.Array         # next row to write
    size: jax.Array        # rows holding data (<= capacity)

    @property
    def capacity(self) -> int:
        return jax.tree.leaves(self.data)[0].shape[0]


def init(example: Any, capacity: int) -> Buffer:
    """An empty buffer for transitions shaped like ``example`` (one transition, no batch axis)."""
    data = jax.tree.map(lambda x: jnp.zeros((capacity,) + jnp.shape(x), jnp.asarray(x).dtype), example)
    return Buffer(data=data, ptr=jnp.zeros((), jnp.int32), size=jnp.zeros((), jnp.int32))


@jax.named_scope("smm.replay_add")
def add(buf: Buffer, batch: Any) -> Buffer:
    """Writes a batch (leading axis n <= capacity) at the ring position, overwriting the oldest."""
    n = jax.tree.leaves(batch)[0].shape[0]
    idx = (buf.ptr + jnp.arange(n)) % buf.capacity
    data = jax.tree.map(lambda d, x: d.at[idx].set(x.astype(d.dtype)), buf.data, batch)
    return Buffer(data=data, ptr=(buf.ptr + n) % buf.capacity,
                  size=jnp.minimum(buf.size + n, buf.capacity))


def sample(buf: Buffer, key: jax.Array, batch_size: int) -> Any:
    """``batch_size`` transitions drawn uniformly (with replacement) from the filled rows."""
    return take(buf, rows(buf, key, (batch_size,)))


@jax.named_scope("smm.replay_rows")
def rows(buf: Buffer, key: jax.Array, shape) -> jax.Array:
    """Row indices of the given shape, uniform (with replacement) over the filled rows: draw
    several batches' rows at once, then ``take`` each."""
    return jax.random.randint(key, shape, 0, jnp.maximum(buf.size, 1))


@jax.named_scope("smm.replay_sample")
def take(buf: Buffer, idx: jax.Array) -> Any:
    """The transitions at rows ``idx``."""
    return jax.tree.map(lambda d: d[idx], buf.data)


def can_sample(buf: Buffer, batch_size: int) -> jax.Array:
    return buf.size >= batch_size
