"""The discriminator d(z|s): a classifier of the skill z from the state s, trained by
cross-entropy on replay batches. log d(z|s) is the SMM reward's c_lc term (paper Eq. 5, term (b));
its loss, the cross-entropy, estimates H[z|s]. It sees the observation ``axes`` (``smm.disc_axes``,
by default the density's)."""
from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import struct

from smm_jax import optim
from smm_jax.networks import MLP


@struct.dataclass
class DState:
    params: Any
    opt: Any


class Discriminator(NamedTuple):
    init: Any      # init(key) -> DState
    fit: Any       # fit(state, s, z) -> (state, log d(z|s), metrics)


def log_d_of(logits, z):
    """log d(z|s) from d's logits, for integer skills z."""
    return jnp.take_along_axis(jax.nn.log_softmax(logits), z[..., None], -1)[..., 0]


def make_discriminator(hidden, num_skills: int, learning_rate, axes,
                       init_scheme: str = "flax") -> Discriminator:
    net = MLP(tuple(hidden), num_skills, init_scheme)
    opt = optax.adam(learning_rate)
    axes = jnp.asarray(tuple(axes))

    def init(key) -> DState:
        params = net.init(key, jnp.zeros((1, axes.shape[0])))
        return DState(params, opt.init(params))

    @jax.named_scope("smm.d")
    def fit(st: DState, s, z):
        """One step on the batch (s, z). log d(z|s) comes from d *before* its step, as the released
        code does: it reuses the loss's forward pass, and the d step and the SAC step then do not
        depend on each other."""
        x = s[..., axes]

        def loss(p):
            logits = net.apply(p, x)
            return -jnp.mean(log_d_of(logits, z)), logits
        params, opt_state, value, logits = optim.step(loss, opt, st.params, st.opt)
        log_d = log_d_of(logits, z)          # the aux output: already outside the gradient
        return DState(params, opt_state), log_d, {"disc_loss": value,
                                                   "disc_accuracy": jnp.mean(jnp.argmax(logits, -1) == z)}

    return Discriminator(init, fit)


def discriminator_of(cfg, spec) -> Discriminator:
    """The d(z|s) of a config: ``smm.disc_hidden`` layers, ``smm.disc_learning_rate``, on
    ``smm.disc_axes`` (default: the axes q sees, ``spec.axes``), initialised as ``sac.net_init``."""
    c = cfg.smm
    return make_discriminator(c.disc_hidden, c.num_skills, c.disc_learning_rate,
                              spec.axes if c.disc_axes is None else c.disc_axes, cfg.sac.net_init)
