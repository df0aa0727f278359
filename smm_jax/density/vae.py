"""A VAE on (s, one-hot z) as the density q(s|z), as in the released code (used for Fetch).

Encoder and decoder have one hidden layer (150), the code has 128 dims, the KL weight beta is 0.5
and Adam's step 1e-2. log q(s|z) is approximated by minus the reconstruction error of the mean
code, a deterministic score (the released code decodes a sampled code for SMM's reward, and mu +
std for its pseudocount: docs/protocol.md). States are scaled to [-1, 1] by the grid's extent first, when the
run has a grid (density bounds); without one they go in as they are.
"""
from __future__ import annotations

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct

from smm_jax import optim
from smm_jax.density.histogram import Grid


class VAE(nn.Module):
    hidden: int
    code: int
    out: int

    def setup(self):
        self.enc = nn.Dense(self.hidden)
        self.enc_out = nn.Dense(2 * self.code)
        self.dec = nn.Dense(self.hidden)
        self.dec_out = nn.Dense(self.out)

    def encode(self, x, z):
        mu, logvar = jnp.split(self.enc_out(nn.relu(self.enc(jnp.concatenate([x, z], -1)))), 2, -1)
        return mu, jnp.clip(logvar, -10.0, 10.0)

    def decode(self, c, z):
        return self.dec_out(nn.relu(self.dec(jnp.concatenate([c, z], -1))))

    def __call__(self, x, z, key):
        mu, logvar = self.encode(x, z)
        c = mu + jnp.exp(0.5 * logvar) * jax.random.normal(key, mu.shape)
        return self.decode(c, z), mu, logvar


@struct.dataclass
class VAEState:
    params: dict
    opt: optax.OptState


def _scale(axes, grid: Grid | None, s):
    x = s[..., jnp.asarray(axes)]
    if grid is None:
        return x
    lo = jnp.asarray(grid.low)
    span = jnp.asarray(grid.shape) * grid.bin_width
    return 2.0 * (x - lo) / span - 1.0


def make(axes, grid: Grid | None, num_skills: int, hidden: int, code: int, beta, learning_rate):
    """Returns (init, update, log_prob) for a VAE over observation ``axes`` (scaled by ``grid``)."""
    net = VAE(hidden, code, len(axes))
    opt = optax.adam(learning_rate)

    def init(key) -> VAEState:
        x = jnp.zeros((1, len(axes)))
        z = jnp.zeros((1, num_skills))
        params = net.init(key, x, z, key)
        return VAEState(params, opt.init(params))

    def loss(params, x, z1, key):
        recon, mu, logvar = net.apply(params, x, z1, key)
        mse = jnp.sum((recon - x) ** 2, -1)
        kl = -0.5 * jnp.sum(1 + logvar - mu ** 2 - jnp.exp(logvar), -1)
        return jnp.mean(mse + beta * kl), jnp.mean(mse)

    def update(st: VAEState, s, z, key):
        x, z1 = _scale(axes, grid, s), jax.nn.one_hot(z, num_skills)
        params, o, l, mse = optim.step(loss, opt, st.params, st.opt, x, z1, key)
        return VAEState(params, o), {"vae_loss": l, "vae_mse": mse}

    def log_prob(st: VAEState, s, z):
        x, z1 = _scale(axes, grid, s), jax.nn.one_hot(z, num_skills)
        mu, _ = net.apply(st.params, x, z1, method=VAE.encode)
        recon = net.apply(st.params, mu, z1, method=VAE.decode)
        return -jnp.sum((recon - x) ** 2, -1)

    return init, update, log_prob
