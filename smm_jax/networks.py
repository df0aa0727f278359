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
POLICY_LAST, CRITIC_LAST = 1e-3, 3e-3   # rlkit's init_w: TanhGaussianPolicy, Mlp (Q, V, d)


def _uniform(bound: float):
    def init(key, shape, dtype=jnp.float32):
        return jax.random.uniform(key, shape, dtype, -bound, bound)
    return init


class MLP(nn.Module):
    """ReLU MLP. ``init_scheme="rlkit"`` initialises as the released code's rlkit ``Mlp``: hidden
    weights U(+-1/sqrt(width)) (rlkit's ``fanin_init`` reads torch's (out, in) weight's first
    dimension, so the bound comes from the layer's output width), hidden biases 0.1, and the last
    layer's weights and biases U(+-last_bound); the policy's 1e-3 makes the untrained policy's
    pre-tanh mean about 0 and its std about 1 in every state. ``"flax"``: flax's defaults (LeCun
    normal weights, zero biases)."""
    hidden: Sequence[int]
    out: int
    init_scheme: str = "flax"
    last_bound: float = CRITIC_LAST

    @nn.compact
    def __call__(self, x):
        rlkit = self.init_scheme == "rlkit"
        for h in self.hidden:
            kw = {"kernel_init": _uniform(h ** -0.5),
                  "bias_init": nn.initializers.constant(0.1)} if rlkit else {}
            x = nn.relu(nn.Dense(h, **kw)(x))
        kw = {"kernel_init": _uniform(self.last_bound),
              "bias_init": _uniform(self.last_bound)} if rlkit else {}
        return nn.Dense(self.out, **kw)(x)


class Policy(nn.Module):
    """Returns (mean, log_std) of the pre-tanh Gaussian over actions."""
    hidden: Sequence[int]
    action_size: int
    init_scheme: str = "flax"

    @nn.compact
    def __call__(self, s, z):
        out = MLP(self.hidden, 2 * self.action_size, self.init_scheme,
                  POLICY_LAST)(jnp.concatenate([s, z], -1))
        mean, log_std = jnp.split(out, 2, axis=-1)
        return mean, jnp.clip(log_std, LOG_STD_MIN, LOG_STD_MAX)


class QEnsemble(nn.Module):
    """Q(s, z, a) for ``heads`` independent heads, returned stacked on a leading axis."""
    hidden: Sequence[int]
    heads: int = 2
    init_scheme: str = "flax"

    @nn.compact
    def __call__(self, s, z, a):
        ensemble = nn.vmap(MLP, variable_axes={"params": 0}, split_rngs={"params": True},
                           in_axes=None, out_axes=0, axis_size=self.heads)
        return ensemble(self.hidden, 1, self.init_scheme)(jnp.concatenate([s, z, a], -1))[..., 0]


def sample_action(mean, log_std, key):
    """a = tanh(u), u ~ N(mean, std); returns (a, log pi(a)) with the tanh change of variables."""
    std = jnp.exp(log_std)
    u = mean + std * jax.random.normal(key, mean.shape)
    logp = jnp.sum(-0.5 * ((u - mean) / std) ** 2 - log_std - 0.5 * jnp.log(2 * jnp.pi), -1)
    logp -= jnp.sum(2.0 * (jnp.log(2.0) - u - jax.nn.softplus(-2.0 * u)), -1)
    return jnp.tanh(u), logp
