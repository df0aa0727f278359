"""Several devices: the vmapped seed axis laid over a ``jax.sharding.Mesh`` of local devices.

Seeds are independent, so sharding the leading (seed) axis of every input and output with
``NamedSharding(mesh, P("seed"))`` lets XLA's SPMD partitioner run each device's seeds with no
communication at all: each device runs its own seeds. No pmap.

    mesh = seed_mesh()                                  # all local devices
    init, epoch = sharded(train.init, mesh), sharded(train.epoch, mesh, batch=vmap_epoch)
    ts = init(keys)                                     # keys: (S,) with S % len(devices) == 0
    ts, metrics = epoch(ts)
"""
from __future__ import annotations

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from smm_jax.config import ConfigError


def seed_mesh(devices=None) -> Mesh:
    """A 1-D mesh named "seed" over ``devices`` (default: all local devices)."""
    devices = jax.local_devices() if devices is None else list(devices)
    return Mesh(np.array(devices), ("seed",))


def resolve_devices(spec) -> list:
    """``"all"`` or a count -> that many local devices; errors name the field and the range."""
    local = jax.local_devices()
    if spec in (None, "all"):
        return local
    try:
        n = int(spec)
    except (TypeError, ValueError):
        raise ConfigError(f"--devices must be 'all' or a number in 1..{len(local)}; got {spec!r}") from None
    if not 1 <= n <= len(local):
        raise ConfigError(f"--devices must be 'all' or a number in 1..{len(local)}; got {n}")
    return local[:n]


def check_seeds(num_seeds: int, mesh: Mesh) -> None:
    n = mesh.devices.size
    if num_seeds % n:
        raise ConfigError(f"--seeds must be a multiple of the {n} devices to shard over; got {num_seeds}")


def sharded(fn, mesh: Mesh, batch=jax.vmap, donate: bool = False, compiler_options=None):
    """``jax.jit(batch(fn))`` with inputs and outputs split along the seed axis over ``mesh``
    (``batch``: ``jax.vmap``, or ``smm_jax.train.vmap_epoch`` for the epoch; ``donate``: the
    input's buffers are reused for the output; ``compiler_options``: XLA's, as ``jax.jit``'s)."""
    spec = NamedSharding(mesh, P("seed"))
    return jax.jit(batch(fn), in_shardings=spec, out_shardings=spec, donate_argnums=0 if donate else (),
                   compiler_options=compiler_options)
