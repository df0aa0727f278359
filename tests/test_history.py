"""smm_jax.history: snapshots land in the ring's slots in order and wrap, and the slot draws
(uniform, exponential by age, last) and the acting policy's draw follow their distributions.

Frequencies are counted over KEYS x N draws (20,000); a count's standard error is at most
sqrt(0.25 / 20000) = 0.0035, and every frequency must be within MARGIN = 0.02 (over 5 of them)."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from smm_jax import history

KEYS, N, MARGIN = 2000, 10, 0.02


def _policy(v):
    return {"w": jnp.full((2,), float(v)), "b": {"c": jnp.full((), float(v))}}


def test_init_stacked_and_no_history():
    assert history.init(_policy(0), 0) is None
    h = history.init(_policy(7), 3)
    assert h["w"].shape == (3, 2) and h["b"]["c"].shape == (3,) and np.all(h["w"] == 7)
    s = history.stacked(h, _policy(9))
    assert s["w"].shape == (4, 2) and s["b"]["c"].tolist() == [7, 7, 7, 9]   # the current one at slot H


def test_snapshots_land_in_order_and_wrap():
    h, count = history.init(_policy(0), 3), jnp.zeros((), jnp.int32)
    take = jax.jit(history.take)
    seen = []
    for v in range(1, 6):
        h, count = take(h, count, _policy(v), jnp.array(True))
        seen.append(h["b"]["c"].tolist())
    assert seen == [[1, 0, 0], [1, 2, 0], [1, 2, 3], [4, 2, 3], [4, 5, 3]]   # slot = count % H
    assert int(count) == 5 and h["w"][:, 0].tolist() == [4, 5, 3]
    h2, count2 = take(h, count, _policy(6), jnp.array(False))
    assert int(count2) == 5 and jax.tree.all(jax.tree.map(lambda a, b: bool(jnp.all(a == b)), h, h2))


def _freq(sampling, count, size):
    keys = jax.random.split(jax.random.key(0), KEYS)
    slots = jax.jit(jax.vmap(lambda k: history.draw_slots(k, count, size, N, sampling)))(keys)
    return np.bincount(np.asarray(slots).ravel(), minlength=size) / slots.size


@pytest.mark.parametrize("sampling, count, size, expect", [
    ("uniform", 2, 4, [0.5, 0.5, 0, 0]),                    # only the filled slots
    ("uniform", 6, 4, [0.25] * 4),                          # full (and wrapped): all of them
    ("uniform", 0, 4, [1, 0, 0, 0]),                        # none filled: a valid slot that callers ignore
    ("exponential", 2, 4, [1 / 3, 2 / 3, 0, 0]),            # newest (slot 1) weight 1, slot 0 weight 1/2
    # full, newest in slot (6 - 1) % 4 = 1: ages 0..3 are slots 1, 0, 3, 2 with weights 1, 1/2, 1/4, 1/8
    ("exponential", 6, 4, np.array([4, 8, 1, 2]) / 15),
    ("last", 6, 4, [0, 1, 0, 0]),
    ("last", 3, 4, [0, 0, 1, 0]),
])
def test_slot_draws_follow_their_distribution(sampling, count, size, expect):
    freq = _freq(sampling, jnp.array(count), size)
    np.testing.assert_allclose(freq, expect, atol=MARGIN)
    assert np.all(freq[np.asarray(expect) == 0] == 0)        # never a slot of probability 0


def _actors(count, prob, sampling="uniform", size=4):
    keys = jax.random.split(jax.random.key(1), KEYS)
    return np.asarray(
        jax.jit(jax.vmap(lambda k: history.draw_actor(k, count, size, N, prob, sampling)))(keys))


def test_the_acting_policy_is_a_snapshot_with_probability_prob_once_one_is_filled():
    a = _actors(jnp.array(2), 0.3)
    assert a.dtype == np.int32 and set(np.unique(a)) == {0, 1, 4}
    assert abs(np.mean(a < 4) - 0.3) < MARGIN                          # a snapshot in 30% of episodes
    assert abs(np.mean(a == 0) - 0.15) < MARGIN and abs(np.mean(a == 1) - 0.15) < MARGIN
    assert np.all(_actors(jnp.array(0), 0.9) == 4)                      # none filled: the current policy
    assert np.all(_actors(jnp.array(5), 0.0) == 4)
    assert np.all(np.isin(_actors(jnp.array(5), 1.0, "last"), [0]))     # newest: slot (5 - 1) % 4
