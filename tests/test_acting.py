"""The trainer's acting half: transitions stored as collected, auto-reset with a new z, warm-up actions."""
import functools

import jax
import numpy as np
import pytest

import envs
from smm_jax import default_config, make_train, override
from smm_jax.acting import make_acting, where_done
from smm_jax.env_spec import spec_of
from smm_jax.sac import make_sac

N, K = 4, 3


@functools.lru_cache(maxsize=None)
def _setup(**sets):
    cfg = override(default_config("point_star"), {
        "train.num_envs": N, "train.batch_size": 8, "train.learning_starts": 8, "train.total_env_steps": 64,
        "train.steps_per_epoch": 32, "sac.hidden": (8, 8), "smm.disc_hidden": (8, 8), "smm.num_skills": K,
        **sets})
    env = envs.make("point_star", **cfg.env.kwargs())
    spec = spec_of(cfg, env)
    sac = make_sac(cfg.sac, spec.observation_size, env.action_size, K)
    env_step, no_env_metrics, _ = make_acting(cfg, env, spec, sac)
    ts = jax.jit(make_train(cfg, env).init)(jax.random.key(0))
    return ts, jax.jit(env_step), no_env_metrics


def test_a_step_stores_the_transition_it_took_and_counts_its_env_steps():
    ts, env_step, no_env_metrics = _setup()
    ts1, m = env_step(ts, True)
    assert int(ts1.buffer.size) == N and int(ts1.env_steps) == N
    np.testing.assert_array_equal(ts1.buffer.data["s"][:N], ts.env_state.obs)
    np.testing.assert_array_equal(ts1.buffer.data["z"][:N], ts.z)
    np.testing.assert_array_equal(ts1.buffer.data["s2"][:N], ts1.env_state.obs)   # no episode ended
    assert jax.tree.map(np.shape, m) == jax.tree.map(np.shape, no_env_metrics())


def test_a_finished_episode_restarts_from_a_reset_state_with_its_return_zeroed():
    ts, env_step, _ = _setup(**{"env.episode_length": 1})   # every step ends an episode
    ts1, m = env_step(ts, True)
    assert float(m["episodes"]) == N
    np.testing.assert_array_equal(ts1.ep_return, np.zeros(N))
    np.testing.assert_array_equal(ts1.env_state.info["steps"], np.zeros(N))
    # the stored s' is the true one (the agent moved), the state the next step starts from is a reset
    assert not np.allclose(ts1.buffer.data["s2"][:N], ts1.env_state.obs)
    np.testing.assert_allclose(ts1.env_state.obs[:, :2], ts.env_state.obs[:, :2], atol=1e-6)


def test_every_finished_episode_draws_a_new_z_from_p_z():
    ts, env_step, _ = _setup(**{"env.episode_length": 1})
    zs = []
    for _ in range(25):
        ts, _ = env_step(ts, True)
        zs.append(np.asarray(ts.z))
    assert set(np.concatenate(zs).tolist()) == set(range(K))   # 100 draws of 3 skills


@pytest.mark.parametrize("warmup, same", [("policy", True), ("uniform", False)])
def test_before_learning_starts_the_policy_acts_unless_warmup_actions_is_uniform(warmup, same):
    ts, env_step, _ = _setup() if warmup == "policy" else _setup(**{"train.warmup_actions": warmup})
    acting = env_step(ts, True)[0].buffer.data["a"][:N]
    warming = env_step(ts, False)[0].buffer.data["a"][:N]
    assert np.array_equal(acting, warming) == same
    assert np.all(np.abs(warming) <= 1.0)


def test_where_done_picks_per_env_along_the_leading_axis():
    done = np.array([True, False])
    x, y = np.ones((2, 3, 2)), np.zeros((2, 3, 2))
    out = np.asarray(where_done(done, x, y))
    assert out[0].min() == 1.0 and out[1].max() == 0.0
