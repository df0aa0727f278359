"""A fixed-capacity ring replay buffer as a pytree: ``init / add / sample / can_sample``.

Every field of a transition is stored side by side in one ``(capacity, width)`` float32 array
(integer fields such as the skill z must stay below 2^24 in magnitude to round-trip exactly), so
an ``add`` is one scatter and a ``sample`` one gather, whatever the number of fields: on a GPU,
where a small update is bound by its number of kernels, that is one kernel instead of one per
field. ``sample_rows`` draws several batches at once still packed (the trainer draws all of a
step's updates in one gather, then ``unpack``s each batch inside its update); ``data`` gives the
fields back as a pytree of ``(capacity, ...)`` arrays.

Why not ``brax.training.replay_buffers.UniformSamplingQueue``: once full it rolls the whole array
on each insert (O(capacity) per add) and keeps its own key; this ring writes only the new rows and
composes with vmap directly.
"""
from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct


@struct.dataclass
class Buffer:
    rows: jax.Array        # (capacity, width) float32: each transition's fields, flattened side by side
    ptr: jax.Array         # next row to write
    size: jax.Array        # rows holding data (<= capacity)
    layout: Any = struct.field(pytree_node=False)   # (treedef, ((shape, dtype), ...)) of one transition

    @property
    def capacity(self) -> int:
        return self.rows.shape[-2]

    @property
    def data(self) -> Any:
        """The stored fields as a pytree of ``(capacity, ...)`` arrays (rows past ``size`` are zeros)."""
        return unpack(self, self.rows)


def init(example: Any, capacity: int) -> Buffer:
    """An empty buffer for transitions shaped like ``example`` (one transition, no batch axis)."""
    leaves, treedef = jax.tree.flatten(example)
    layout = (treedef, tuple((tuple(jnp.shape(x)), np.dtype(jnp.asarray(x).dtype)) for x in leaves))
    width = sum(math.prod(shape) for shape, _ in layout[1])
    return Buffer(rows=jnp.zeros((capacity, width), jnp.float32), ptr=jnp.zeros((), jnp.int32),
                  size=jnp.zeros((), jnp.int32), layout=layout)


def pack(buf: Buffer, batch: Any) -> jax.Array:
    """Transitions with leading axes ``lead`` -> their rows, ``(*lead, width)`` float32."""
    treedef, fields = buf.layout
    leaves = treedef.flatten_up_to(batch)
    lead = jnp.shape(leaves[0])[:jnp.ndim(leaves[0]) - len(fields[0][0])]
    return jnp.concatenate([jnp.reshape(x, lead + (-1,)).astype(jnp.float32) for x in leaves], -1)


def unpack(buf: Buffer, rows: jax.Array) -> Any:
    """Rows ``(*lead, width)`` -> the transitions, each field ``(*lead, *shape)`` in its own dtype."""
    treedef, fields = buf.layout
    lead, out, at = rows.shape[:-1], [], 0
    for shape, dtype in fields:
        size = math.prod(shape)
        out.append(rows[..., at:at + size].reshape(lead + shape).astype(dtype))
        at += size
    return treedef.unflatten(out)


@jax.named_scope("smm.replay_add")
def add(buf: Buffer, batch: Any) -> Buffer:
    """Writes a batch (leading axis n <= capacity) at the ring position, overwriting the oldest."""
    rows = pack(buf, batch)
    n = rows.shape[0]
    idx = (buf.ptr + jnp.arange(n)) % buf.capacity
    return buf.replace(rows=buf.rows.at[idx].set(rows), ptr=(buf.ptr + n) % buf.capacity,
                       size=jnp.minimum(buf.size + n, buf.capacity))


@jax.named_scope("smm.replay_sample")
def sample_rows(buf: Buffer, key: jax.Array, shape) -> jax.Array:
    """Rows ``(*shape, width)`` drawn uniformly (with replacement) from the filled ones, still packed."""
    shape = (shape,) if isinstance(shape, int) else tuple(shape)
    idx = jax.random.randint(key, shape, 0, jnp.maximum(buf.size, 1))
    return buf.rows[idx]


def sample(buf: Buffer, key: jax.Array, batch_size) -> Any:
    """``batch_size`` transitions (an int, or a shape of several batches) drawn uniformly with
    replacement from the filled rows."""
    return unpack(buf, sample_rows(buf, key, batch_size))


def can_sample(buf: Buffer, batch_size: int) -> jax.Array:
    return buf.size >= batch_size
