"""Standard normal noise from the threefry-2x32 hash written out round by round.

On a CPU jax lowers its threefry as a rolled loop (5 iterations of a few small kernels each, to
keep compile time down), which for a large draw costs several times the hash's arithmetic; as
plain integer ops here XLA fuses the 20 rounds into one elementwise kernel. The hash is jax's
(``jax.extend.random.threefry_2x32``; tests check it bit for bit), in counter mode over 0..n-1
with the draw's key; the normals come from uniforms in (-1, 1) through the inverse error function,
as ``jax.random.normal`` makes them. A different stream from ``jax.random.normal`` of the same key,
with the same distribution.
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

_ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))


def _rotate_left(x, r: int):
    return (x << np.uint32(r)) | (x >> np.uint32(32 - r))


def threefry2x32(k0, k1, x0, x1):
    """Threefry-2x32 (20 rounds) of the counter pairs (x0, x1) under the key (k0, k1): uint32."""
    ks = (k0, k1, k0 ^ k1 ^ np.uint32(0x1BD11BDA))
    x0, x1 = x0 + ks[0], x1 + ks[1]
    for i in range(5):
        for r in _ROTATIONS[i % 2]:
            x0 = x0 + x1
            x1 = x0 ^ _rotate_left(x1, r)
        x0 = x0 + ks[(i + 1) % 3]
        x1 = x1 + ks[(i + 2) % 3] + np.uint32(i + 1)
    return x0, x1


def bits(key, n: int):
    """n uint32 words: the hash of the counters 0..n-1 (the first half against the second)."""
    k = jax.random.key_data(key)
    half = -(-n // 2)
    count = lax.iota(jnp.uint32, 2 * half)
    y0, y1 = threefry2x32(k[0], k[1], count[:half], count[half:])
    return jnp.concatenate([y0, y1])[:n]


def normal(key, shape) -> jax.Array:
    """float32 standard normals of ``shape``."""
    shape = tuple(shape)
    b = bits(key, math.prod(shape)).reshape(shape)
    u = lax.bitcast_convert_type((b >> np.uint32(9)) | np.uint32(0x3F800000), jnp.float32) - 1.0  # [0, 1)
    lo = np.nextafter(np.float32(-1.0), np.float32(1.0))
    u = jnp.maximum(lo, u * (np.float32(1.0) - lo) + lo)                                           # (-1, 1)
    return np.float32(np.sqrt(2.0)) * lax.erf_inv(u)
