"""Flax networks: tanh-Gaussian policy pi(a|s,z), twin Q(s,z,a), discriminator d(z|s).

The skill z enters as a one-hot vector concatenated to the state. The two Q heads are one
``nn.vmap``-ed ensemble, so both run as a single batched matmul per layer.

``param_rows`` / ``input_rows`` (an MLP's, and so TwinQ's and Policy's) let one forward pass serve
two losses on stacked batches: every layer still runs as one matmul over all rows, but its backward
pass takes the parameters' gradient from the rows ``param_rows`` only and the input's from the rows
``input_rows`` only (zero elsewhere). SAC's update uses this to run its two policy passes and its
two Q passes (critic and actor) as one each.
"""
from __future__ import annotations

import functools
from typing import Optional, Sequence, Tuple

import flax.linen as nn
import jax
import jax.numpy as jnp

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0


Rows = Optional[Tuple[int, int]]   # rows [lo, hi) of a (rows, features) batch; None: all of them


def _take(x, rows: Rows):
    return x if rows is None else x[rows[0]:rows[1]]


@functools.partial(jax.custom_vjp, nondiff_argnums=(3, 4))
def rows_dense(x, kernel, bias, param_rows: Rows, input_rows: Rows):
    """``x @ kernel + bias`` for x of shape (rows, in), whose backward pass reads only some rows:
    the kernel's and bias's gradients come from rows ``param_rows``, x's gradient is computed on
    rows ``input_rows`` and is zero on the others (as if the other rows went through
    ``stop_gradient``)."""
    return x @ kernel + bias


def _rows_dense_fwd(x, kernel, bias, param_rows, input_rows):
    return x @ kernel + bias, (x, kernel)


def _rows_dense_bwd(param_rows, input_rows, res, g):
    x, kernel = res
    gp = _take(g, param_rows)
    dx = _take(g, input_rows) @ kernel.T
    if input_rows is not None:
        dx = jnp.pad(dx, ((input_rows[0], x.shape[0] - input_rows[1]), (0, 0)))
    return dx, _take(x, param_rows).T @ gp, jnp.sum(gp, 0)


rows_dense.defvjp(_rows_dense_fwd, _rows_dense_bwd)


class Dense(nn.Module):
    """``nn.Dense`` (same parameters and initialisation) with ``rows_dense``'s backward pass."""
    features: int
    param_rows: Rows = None
    input_rows: Rows = None

    @nn.compact
    def __call__(self, x):
        kernel = self.param("kernel", nn.initializers.lecun_normal(), (x.shape[-1], self.features))
        bias = self.param("bias", nn.initializers.zeros_init(), (self.features,))
        return rows_dense(x, kernel, bias, self.param_rows, self.input_rows)


class MLP(nn.Module):
    hidden: Sequence[int]
    out: int
    param_rows: Rows = None
    input_rows: Rows = None

    @nn.compact
    def __call__(self, x):
        def dense(i, features):
            if self.param_rows is None and self.input_rows is None:
                return nn.Dense(features, name=f"Dense_{i}")
            return Dense(features, self.param_rows, self.input_rows, name=f"Dense_{i}")
        for i, h in enumerate(self.hidden):
            x = nn.relu(dense(i, h)(x))
        return dense(len(self.hidden), self.out)(x)


class Policy(nn.Module):
    """Returns (mean, log_std) of the pre-tanh Gaussian over actions."""
    hidden: Sequence[int]
    action_size: int
    param_rows: Rows = None
    input_rows: Rows = None

    @nn.compact
    def __call__(self, s, z):
        out = MLP(self.hidden, 2 * self.action_size, self.param_rows, self.input_rows,
                  name="MLP_0")(jnp.concatenate([s, z], -1))
        mean, log_std = jnp.split(out, 2, axis=-1)
        return mean, jnp.clip(log_std, LOG_STD_MIN, LOG_STD_MAX)


class TwinQ(nn.Module):
    """Q(s, z, a) for two independent heads, returned stacked on a leading axis of size 2."""
    hidden: Sequence[int]
    param_rows: Rows = None
    input_rows: Rows = None

    @nn.compact
    def __call__(self, s, z, a):
        ensemble = nn.vmap(MLP, variable_axes={"params": 0}, split_rngs={"params": True},
                           in_axes=None, out_axes=0, axis_size=2)
        return ensemble(self.hidden, 1, self.param_rows, self.input_rows,
                        name="VmapMLP_0")(jnp.concatenate([s, z, a], -1))[..., 0]


def sample_action(mean, log_std, key):
    """a = tanh(u), u ~ N(mean, std); returns (a, log pi(a)) with the tanh change of variables."""
    std = jnp.exp(log_std)
    u = mean + std * jax.random.normal(key, mean.shape)
    logp = jnp.sum(-0.5 * ((u - mean) / std) ** 2 - log_std - 0.5 * jnp.log(2 * jnp.pi), -1)
    logp -= jnp.sum(2.0 * (jnp.log(2.0) - u - jax.nn.softplus(-2.0 * u)), -1)
    return jnp.tanh(u), logp


def after_all(grads):
    """``grads`` as they are, but each leaf made to depend on all of them (plus 0 x a scalar that
    reads every leaf). An optimizer step overwrites a parameter in place once its gradient is
    ready, and XLA orders that write after the parameter's *other* reads (the weights of a layer
    read again to backpropagate into the layer below; Q read by the actor's loss, the policy by
    the critic's target) only where a data path says so; where none does, it copies the
    parameter first, every update. Through this join every write follows every read. (A
    non-finite gradient anywhere makes all of them NaN: the run stops as diverged either way.)"""
    s = 0.0 * sum(x.reshape(-1)[0] for x in jax.tree.leaves(grads))
    return jax.tree.map(lambda x: x + s, grads)
