"""smm_jax/config.py and validate.py: dotted overrides, suggestions, checks, stacking."""
import pytest

from smm_jax import ConfigError, default_config, override
from smm_jax.config import from_dict, keys, stack, to_dict


def test_override_parses_checks_and_suggests():
    cfg = default_config("two_state")
    cfg = override(cfg, {"smm.num_skills": "3", "sac.learning_rate": "1e-3", "sac.hidden": "[16, 16]",
                         "sac.action_entropy": "false", "env.episode_length": 50})
    assert cfg.smm.num_skills == 3 and cfg.sac.learning_rate == 1e-3 and cfg.sac.hidden == (16, 16)
    assert cfg.sac.action_entropy is False and cfg.env.kwargs() == {"episode_length": 50}
    with pytest.raises(ConfigError, match="did you mean 'smm.num_skills'"):
        override(cfg, {"smm.num_skill": 2})
    with pytest.raises(ConfigError, match="smm.num_skills must be an integer >= 1"):
        override(cfg, {"smm.num_skills": 0})
    with pytest.raises(ConfigError, match="train.batch_size must be <= train.buffer_capacity"):
        override(cfg, {"train.batch_size": 512, "train.buffer_capacity": 100})
    with pytest.raises(ConfigError, match="smm.num_skills must be an integer"):
        override(cfg, {"smm.num_skills": "two"})
    with pytest.raises(ConfigError, match="method must be one of"):
        default_config("two_state", method="ppo")
    assert from_dict(to_dict(cfg)) == cfg
    assert "train.updates_per_env_step" in keys(cfg) and "env.start_state" in keys(cfg)


def test_stack_rejects_static_fields():
    cfg = default_config("two_state")
    st = stack(cfg, {"sac.learning_rate": [1e-3, 3e-4]})
    assert st.sac.learning_rate.shape == (2,) and st.smm.reward_scale.shape == (2,)
    with pytest.raises(ConfigError, match="static"):
        stack(cfg, {"smm.num_skills": [1, 2]})


def test_evaluation_keys_are_checked():
    with pytest.raises(ConfigError, match="train.eval_actions must be one of sample, mean"):
        override(default_config("point_star"), {"train.eval_actions": "greedy"})
    with pytest.raises(ConfigError, match="train.eval_episodes must be an integer >= 0"):
        override(default_config("point_star"), {"train.eval_episodes": -1})
