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


def test_the_release_init_makes_the_untrained_policy_state_independent_noise():
    """rlkit's init (the default): pre-tanh mean about 0 and std about 1 at every state, even far
    from the origin (the star maze's raw positions); flax's default init instead gives a saturated,
    nearly deterministic, state-dependent push there (what let untrained policies drift down a hall)."""
    s = jax.random.uniform(jax.random.key(1), (1000, 2), minval=-40.0, maxval=40.0)
    z = jnp.ones((1000, 1))
    stats = {}
    for init in ("rlkit", "flax"):
        sac = make_sac(SACConfig(net_init=init), obs_size=2, action_size=2, num_skills=1)
        st = sac.init(jax.random.key(0))
        mean, log_std = sac.policy.apply(st.policy, s, z)
        q = sac.critic_values(st.critic, s, z, jnp.zeros((1000, 2)))
        stats[init] = (float(jnp.abs(mean).max()), float(jnp.abs(log_std).max()), float(jnp.abs(q).max()))
    assert stats["rlkit"][0] < 0.05 and stats["rlkit"][1] < 0.05 and stats["rlkit"][2] < 0.5, stats
    assert stats["flax"][0] > 1.0, stats
    leaves = jax.tree.leaves(make_sac(SACConfig(), 2, 2, 1).init(jax.random.key(0)).policy)
    assert any(np.allclose(np.asarray(x), 0.1) for x in leaves)      # hidden biases 0.1, as rlkit


def test_net_init_rejects_an_unknown_scheme():
    from smm_jax import default_config, override
    from smm_jax.config import ConfigError

    with pytest.raises(ConfigError, match="sac.net_init must be one of rlkit, flax"):
        override(default_config("point_star"), {"sac.net_init": "xavier"})
