"""smm_jax/rewards.py: the SMM pseudo-reward's terms and the released code's sign."""
import jax.numpy as jnp
import numpy as np
import pytest

from smm_jax.config import SMMConfig
from smm_jax.rewards import smm_reward


def test_reward_terms_and_sign():
    c = SMMConfig(state_entropy_coeff=2.0, latent_conditional_entropy_coeff=3.0, latent_entropy_coeff=5.0,
                  rl_coeff=0.5, reward_scale=10.0)
    r_env, log_q, log_d, log_pz = jnp.array([1.0]), jnp.array([-2.0]), jnp.array([-0.5]), jnp.log(0.25)
    r, t = smm_reward(r_env, log_q, log_d, log_pz, c)
    assert t["reward_env"] == pytest.approx(5.0)                  # c_rl * scale * r_env
    assert t["reward_state_entropy"] == pytest.approx(4.0)        # -c_state * log q
    assert t["reward_latent_conditional"] == pytest.approx(-1.5)  # +c_lc * log d  (paper's sign)
    assert t["reward_latent_entropy"] == pytest.approx(-5.0 * np.log(0.25))
    assert r[0] == pytest.approx(5.0 + 4.0 - 1.5 - 5.0 * np.log(0.25))
    _, t2 = smm_reward(r_env, log_q, log_d, log_pz, c.replace(released_code_sign=True))
    assert t2["reward_latent_conditional"] == pytest.approx(1.5)  # released code: -log d
