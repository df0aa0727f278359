"""smm_jax/sac.py: the critic's targets, alpha, and the bootstrap per variant."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from smm_jax.config import SACConfig
from smm_jax.sac import Batch, make_sac


def _tiny_batch(n, r, done):
    return Batch(s=jnp.zeros((n, 1)), z=jnp.ones((n, 1)), a=jnp.zeros((n, 1)), r=jnp.full((n,), r),
                 s2=jnp.zeros((n, 1)), done=jnp.full((n,), done))


def test_sac_critic_learns_the_terminal_reward_and_alpha_follows_entropy():
    c = SACConfig(hidden=(32, 32), learning_rate=3e-3, alpha_learning_rate=3e-2, target_entropy=-5.0,
                  learn_alpha=True)
    sac = make_sac(c, obs_size=1, action_size=1, num_skills=1)
    st = sac.init(jax.random.key(0))
    upd = jax.jit(sac.update)
    b = _tiny_batch(64, r=2.0, done=1.0)       # terminal transitions: Q* = r exactly
    for i in range(400):
        st, m = upd(st, b, jax.random.key(i))
    q = sac.critic_values(st.critic, b.s, b.z, b.a)
    np.testing.assert_allclose(np.asarray(q), 2.0, atol=0.1)
    # entropy (about 1) is above the target (-5): alpha must have gone down from 1
    assert float(m["alpha"]) < 0.5
    # the default (the paper's entropy scale) keeps alpha at init_alpha whatever the entropy
    fixed = make_sac(c.replace(learn_alpha=False), obs_size=1, action_size=1, num_skills=1)
    st = fixed.init(jax.random.key(0))
    for i in range(20):
        st, m = jax.jit(fixed.update)(st, b, jax.random.key(i))
    assert float(m["alpha"]) == 1.0 and float(m["alpha_loss"]) == 0.0


@pytest.mark.parametrize("variant", ["v1", "twin_q"])
def test_sac_bootstraps_when_not_done_and_no_entropy_mode(variant):
    """Never-terminal transitions of reward 1 at discount 0.5: Q(s, a) tends to about 2 (exactly 2
    where the policy's actions share a's value; the replayed action is the only one fitted), far
    from the 1 of a cut bootstrap."""
    c = SACConfig(hidden=(32, 32), learning_rate=3e-3, discount=0.5, action_entropy=False, tau=0.05,
                  variant=variant)
    sac = make_sac(c, obs_size=1, action_size=1, num_skills=1)
    st = sac.init(jax.random.key(1))
    upd = jax.jit(sac.update)
    b = _tiny_batch(64, r=1.0, done=0.0)       # never terminal: Q* = r / (1 - gamma) = 2
    for i in range(1500):
        st, m = upd(st, b, jax.random.key(i))
    assert float(m["alpha"]) == 0.0
    np.testing.assert_allclose(np.asarray(sac.critic_values(st.critic, b.s, b.z, b.a)), 2.0, atol=0.25)
