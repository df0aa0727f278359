"""Intrinsic Curiosity Module (Pathak et al. 2017), the ICM baseline.

An embedding phi(s), a forward model f(phi(s), a) -> phi(s') and an inverse model
g(phi(s), phi(s')) -> a; the bonus is the forward model's error ||phi(s') - f(phi(s), a)||, Adam.
Two variants (``bonus.icm_variant``):

* ``released`` (the released code's ``ICMHook``): a linear inverse model, loss = forward MSE +
  inverse MSE (each averaged over batch and dims), and both losses train phi;
* ``pathak``: an MLP inverse model with a tanh output, loss = (1 - beta) * inverse + beta * forward
  (squared errors summed over dims, beta = ``forward_weight``), and phi learns from the inverse
  loss only (the forward loss sees phi through a stop-gradient), which keeps the embedding from
  collapsing to make the forward error trivially small.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct

from smm_jax import optim
from smm_jax.networks import MLP


class ICMNet(nn.Module):
    hidden: tuple
    embed: int
    action_size: int
    variant: str
    init_scheme: str

    def setup(self):
        self.released = self.variant == "released"
        self.phi = MLP(self.hidden, self.embed, self.init_scheme)
        self.forward_model = MLP(self.hidden, self.embed, self.init_scheme)
        self.inverse_model = MLP(() if self.released else self.hidden, self.action_size, self.init_scheme)

    def __call__(self, s, a, s2):
        released = self.released
        e, e2 = self.phi(s), self.phi(s2)
        e2_pred = self.forward_model(jnp.concatenate([e if released else jax.lax.stop_gradient(e), a], -1))
        a_pred = self.inverse_model(jnp.concatenate([e, e2], -1))
        return e2, e2_pred, (a_pred if released else jnp.tanh(a_pred))


@struct.dataclass
class ICMState:
    params: Any
    opt: Any


class ICM(NamedTuple):
    init: Any
    bonus: Any
    loss: Any
    update: Any


def make_icm(obs_size: int, action_size: int, hidden, embed: int, learning_rate, forward_weight,
             variant: str = "released", init_scheme: str = "flax") -> ICM:
    net = ICMNet(tuple(hidden), embed, action_size, variant, init_scheme)
    opt = optax.adam(learning_rate)

    def init(key) -> ICMState:
        s, a = jnp.zeros((1, obs_size)), jnp.zeros((1, action_size))
        params = net.init(key, s, a, s)
        return ICMState(params, opt.init(params))

    def bonus(st: ICMState, s, a, s2):
        e2, e2_pred, _ = net.apply(st.params, s, a, s2)
        return jnp.linalg.norm(e2 - e2_pred, axis=-1)

    def loss(params, s, a, s2):
        e2, e2_pred, a_pred = net.apply(params, s, a, s2)
        if variant == "released":
            forward, inverse = jnp.mean((e2 - e2_pred) ** 2), jnp.mean((a_pred - a) ** 2)
            return forward + inverse, (forward, inverse)
        forward = jnp.mean(jnp.sum((jax.lax.stop_gradient(e2) - e2_pred) ** 2, -1))
        inverse = jnp.mean(jnp.sum((a_pred - a) ** 2, -1))
        return (1.0 - forward_weight) * inverse + forward_weight * forward, (forward, inverse)

    def update(st: ICMState, s, a, s2):
        params, o, l, (fwd, inv) = optim.step(loss, opt, st.params, st.opt, s, a, s2)
        return ICMState(params, o), {"icm_loss": l, "icm_forward_loss": fwd, "icm_inverse_loss": inv}

    return ICM(init, bonus, loss, update)
