"""envs/two_state.py and envs/bandit.py: Fig. 5's MDP and the bandit."""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

import envs
from envs import two_state


# ---- two_state and bandit --------------------------------------------------------------------
def test_two_state_transition_frequencies():
    env = envs.make("two_state")
    n = 20000
    for s0 in (0, 1):
        for a, act in ((0, -0.5), (1, 0.5)):
            st = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(10 * s0 + a), n))
            st = st.replace(pipeline_state=jnp.full((n,), s0, jnp.int32))
            nxt = jax.jit(jax.vmap(env.step))(st, jnp.full((n, 1), act)).pipeline_state
            p_b = float(jnp.mean(nxt == 1))
            expect = two_state.TRANSITIONS[s0, a, 1]
            assert abs(p_b - expect) < 4 * math.sqrt(max(expect * (1 - expect), 1e-4) / n), (s0, a, p_b)


def test_two_state_marginal():
    np.testing.assert_allclose(two_state.state_marginal(0.5), [0.4, 0.6], atol=1e-9)
    np.testing.assert_allclose(two_state.state_marginal(0.5, episode_length=10000), [0.4, 0.6], atol=1e-3)


def test_bandit_arm_and_reward():
    env = envs.make("bandit", probs=(0.75, 0.25))
    s = env.reset(jax.random.PRNGKey(0))
    s0 = env.step(s, jnp.array([-0.3]))
    s1 = env.step(s, jnp.array([0.3]))
    assert float(s0.metrics["arm"]) == 0 and float(s1.metrics["arm"]) == 1
    np.testing.assert_allclose([float(s0.reward), float(s1.reward)], np.log([0.75, 0.25]), rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(s1.obs), [0.0, 1.0])
