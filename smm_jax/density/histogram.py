"""Per-skill visitation counts on a static grid: the paper's density q(s|z) for StarEnv.

Counts are over floor((s[axes] - low) / bin_width) and include every state ever collected, so q is
the historical average over past policies that fictitious play asks for (App. A, Eq. 6). The grid's
low corner sits on a whole multiple of bin_width, so a bin is the released code's floor(s / bin_width)
from the origin; the grid is bounded (the env's bounds), and a state off it counts in the edge bin.
log q(s|z) = log(max(count_z(bin), floor) / total_z).
"""
from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
from flax import struct


@dataclasses.dataclass(frozen=True)
class Grid:
    """Static grid over observation axes ``axes``: ``shape[i]`` bins of ``bin_width`` from ``low[i]``."""
    axes: tuple
    low: tuple
    bin_width: float
    shape: tuple

    @property
    def num_bins(self) -> int:
        return math.prod(self.shape)

    @property
    def extent(self) -> tuple:
        """(low, high) per axis, for drawing."""
        return tuple((lo, lo + n * self.bin_width) for lo, n in zip(self.low, self.shape))


def make_grid(axes, bounds, bin_width: float) -> Grid:
    """The bins of ``bin_width`` that cover ``bounds``, aligned to the origin (the release's bins)."""
    low = tuple(math.floor(lo / bin_width + 1e-9) * bin_width for lo, _ in bounds)
    shape = tuple(max(1, math.ceil((hi - lo) / bin_width - 1e-9)) for lo, (_, hi) in zip(low, bounds))
    return Grid(tuple(int(a) for a in axes), tuple(float(lo) for lo in low), float(bin_width), shape)


def bin_index(grid: Grid, s: jax.Array) -> jax.Array:
    """Flat bin index of each state (leading axes kept); states off the grid go to the edge bin."""
    x = s[..., jnp.asarray(grid.axes)]
    cell = jnp.floor((x - jnp.asarray(grid.low)) / grid.bin_width).astype(jnp.int32)
    cell = jnp.clip(cell, 0, jnp.asarray(grid.shape) - 1)
    return jnp.ravel_multi_index(tuple(jnp.moveaxis(cell, -1, 0)), grid.shape, mode="clip")


@struct.dataclass
class Histogram:
    counts: jax.Array      # (K, num_bins)
    grid: Grid = struct.field(pytree_node=False)


def init(num_skills: int, grid: Grid) -> Histogram:
    return Histogram(jnp.zeros((num_skills, grid.num_bins), jnp.float32), grid)


@jax.named_scope("smm.q_observe")
def observe(h: Histogram, s: jax.Array, z: jax.Array, weight=1.0) -> Histogram:
    """Counts states ``s`` (n, obs) visited under skills ``z`` (n,)."""
    idx = bin_index(h.grid, s)
    w = jnp.broadcast_to(jnp.asarray(weight, jnp.float32), idx.shape)
    return h.replace(counts=h.counts.at[z, idx].add(w))


@jax.named_scope("smm.q_log_prob")
def log_prob(h: Histogram, s: jax.Array, z: jax.Array, floor=1.0) -> jax.Array:
    """log q(s|z) from the counts of skill z; an unseen bin counts as ``floor`` visits."""
    idx = bin_index(h.grid, s)
    count = h.counts[z, idx]
    total = jnp.sum(h.counts, axis=-1)[z]
    return jnp.log(jnp.maximum(count, floor)) - jnp.log(jnp.maximum(total, floor))


@jax.named_scope("smm.q_count")
def marginal_count(h: Histogram, s: jax.Array) -> jax.Array:
    """N(s): visits of the bin of s summed over all skills (the count baseline's N)."""
    return jnp.sum(h.counts, axis=0)[bin_index(h.grid, s)]


def visits(h: Histogram) -> jax.Array:
    """Counts as (K, *grid.shape), for heatmaps."""
    return h.counts.reshape((h.counts.shape[0],) + h.grid.shape)
