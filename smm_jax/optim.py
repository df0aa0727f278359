"""One gradient step, written once: every learner (SAC's actor and critic, d(z|s), the VAE, ICM,
alpha) takes ``loss -> gradient -> optimizer update -> new parameters`` through here."""
from __future__ import annotations

import jax
import optax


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


def apply(opt: optax.GradientTransformation, params, opt_state, grads):
    """The optimizer's step on ``params`` with ``grads``: (new params, new optimizer state)."""
    with jax.named_scope("smm.adam"):
        updates, opt_state = opt.update(grads, opt_state, params)
        return optax.apply_updates(params, updates), opt_state


def step(loss, opt: optax.GradientTransformation, params, opt_state, *args):
    """One step down ``loss(params, *args) -> (value, aux)``: (params, opt_state, value, aux)."""
    (value, aux), grads = jax.value_and_grad(loss, has_aux=True)(params, *args)
    params, opt_state = apply(opt, params, opt_state, after_all(grads))
    return params, opt_state, value, aux
