"""Flax networks: tanh-Gaussian policy pi(a|s,z), Q(s,z,a) heads, MLPs (V, discriminator d(z|s)).

The skill z enters as a one-hot vector concatenated to the state. The Q heads are one
``nn.vmap``-ed ensemble, so twin heads run as a single batched matmul per layer.
"""
from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0


class MLP(nn.Module):
    hidden: Sequence[int]
    out: int

    @nn.compact
    def __call__(self, x):
        for h in self.hidden:
            x = nn.relu(nn.Dense(h)(x))
        return nn.Dense(self.out)(x)


class Policy(nn.Module):
    """Returns (mean, log_std) of the pre-tanh Gaussian over actions."""
    hidden: Sequence[int]
    action_size: int

    @nn.compact
    def __call__(self, s, z):
        out = MLP(self.hidden, 2 * self.action_size)(jnp.concatenate([s, z], -1))
        mean, log_std = jnp.split(out, 2, axis=-1)
        return mean, jnp.clip(log_std, LOG_STD_MIN, LOG_STD_MAX)


class QEnsemble(nn.Module):
    """Q(s, z, a) for ``heads`` independent heads, returned stacked on a leading axis."""
    hidden: Sequence[int]
    heads: int = 2

    @nn.compact
    def __call__(self, s, z, a):
        ensemble = nn.vmap(MLP, variable_axes={"params": 0}, split_rngs={"params": True},
                           in_axes=None, out_axes=0, axis_size=self.heads)
        return ensemble(self.hidden, 1)(jnp.concatenate([s, z, a], -1))[..., 0]


def sample_action(mean, log_std, key):
    """a = tanh(u), u ~ N(mean, std); returns (a, log pi(a)) with the tanh change of variables."""
    std = jnp.exp(log_std)
    u = mean + std * jax.random.normal(key, mean.shape)
    logp = jnp.sum(-0.5 * ((u - mean) / std) ** 2 - log_std - 0.5 * jnp.log(2 * jnp.pi), -1)
    logp -= jnp.sum(2.0 * (jnp.log(2.0) - u - jax.nn.softplus(-2.0 * u)), -1)
    return jnp.tanh(u), logp
