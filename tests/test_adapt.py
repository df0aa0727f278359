"""smm_jax.adapt: the released code's p(z) posterior and its test protocol (``make_goal_search``),
on a one-step env where only skill 1's policy enters the goal."""
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs.base import Env, State

from smm_jax import default_config, override
from smm_jax.adapt import make_goal_search, pz_posterior
from smm_jax.sac import make_sac

K = 3


class PushRight(Env):
    """obs (1,) = 0; the goal is entered (metrics["goal"] = 0) on a step whose action[0] > 0."""
    num_goals = 1
    default_episode_length = 2

    def reset(self, rng):
        zero = jnp.zeros(())
        return State(pipeline_state=None, obs=jnp.zeros(1), reward=zero, done=zero,
                     metrics={"goal": -jnp.ones(())})

    def step(self, state, action):
        goal = jnp.where(action[0] > 0, 0.0, -1.0)
        return state.replace(metrics={"goal": goal}, reward=goal + 1.0)

    @property
    def observation_size(self):
        return 1

    @property
    def action_size(self):
        return 1

    @property
    def backend(self):
        return "none"


def _cfg():
    return override(default_config("point_star", "smm"), {"smm.num_skills": K, "sac.hidden": [2],
                                                          "density.kind": "vae"})


def _policy(push_skill):
    """Policy params whose action is ~ +1 for skill ``push_skill`` (None: for none) and ~ -1 otherwise."""
    cfg = _cfg()
    params = make_sac(cfg.sac, 1, 1, K).init(jax.random.key(0)).policy
    params = jax.tree.map(jnp.zeros_like, params)
    p = params["params"]["MLP_0"]
    if push_skill is not None:      # hidden unit 0 = relu(one_hot(z)[push_skill]); input = [obs, z]
        p["Dense_0"]["kernel"] = p["Dense_0"]["kernel"].at[1 + push_skill, 0].set(1.0)
    p["Dense_1"]["kernel"] = p["Dense_1"]["kernel"].at[0, 0].set(20.0)
    p["Dense_1"]["bias"] = p["Dense_1"]["bias"].at[0].set(-10.0).at[1].set(-10.0)   # mean -10, log std -10
    return params


def _trained(push_skill, snapshots=None, count=None):
    """A trained state's stand-in; ``snapshots`` in ring slot order, ``count`` taken so far (default:
    one each)."""
    policy = _policy(push_skill)
    if snapshots is None:
        return SimpleNamespace(sac=SimpleNamespace(policy=policy), history=None,
                               history_count=jnp.zeros((), jnp.int32))
    hist = jax.tree.map(lambda *xs: jnp.stack(xs), *snapshots)
    return SimpleNamespace(sac=SimpleNamespace(policy=policy), history=hist,
                           history_count=jnp.asarray(len(snapshots) if count is None else count, jnp.int32))


def test_posterior_is_the_released_formula():
    s, n = jnp.array([0.0, 3.0, 1.0]), jnp.array([2.0, 4.0, 5.0])
    for coeff in (1.0, 5.0):
        want = (1 + np.asarray(s)) / (coeff + np.asarray(n))
        np.testing.assert_allclose(np.exp(np.asarray(pz_posterior(s, n, coeff=coeff))), want / want.sum(),
                                   rtol=1e-6)


def test_goal_search_moves_p_z_to_the_skill_that_reaches_the_goal():
    E = 40
    search = make_goal_search(_cfg(), PushRight(), E, on_policy_prob=1.0)
    first, hits, p_z = jax.jit(lambda k: search(_trained(push_skill=1), k))(jax.random.key(3))
    hits, p_z = np.asarray(hits), np.asarray(p_z)
    np.testing.assert_allclose(p_z[0], 1 / K, rtol=1e-6)            # no evidence yet: uniform
    np.testing.assert_allclose(p_z.sum(-1), 1.0, rtol=1e-5)
    assert int(first) == int(np.argmax(hits)) + 1 and hits.any()
    assert np.argmax(p_z[-1]) == 1 and p_z[-1, 1] > 0.6, p_z[-1]
    assert hits[E // 2:].mean() > hits[:E // 2].mean() - 0.05 and hits.mean() > 0.5   # drawn more often
    # no skill reaches it: p(z) stays uniform, nothing found
    first, hits, p_z = jax.jit(lambda k: search(_trained(push_skill=None), k))(jax.random.key(3))
    assert int(first) == E + 1 and not np.asarray(hits).any()
    np.testing.assert_allclose(np.asarray(p_z)[-1], 1 / K, rtol=0.35)


@pytest.mark.parametrize("on_policy_prob, want", [(1.0, 1.0), (0.0, 1 / 3)])
def test_goal_search_acts_with_snapshots_or_the_trained_policy(on_policy_prob, want):
    """Two snapshots that never reach the goal beside a trained policy whose every skill does: with
    on_policy_prob 1 only the trained policy acts; with 0, one of the 3 drawn uniformly."""
    trained = _trained(push_skill=None, snapshots=[_policy(None), _policy(None)])
    good = jax.tree.map(lambda p: p, trained.sac.policy)
    good["params"]["MLP_0"]["Dense_1"]["bias"] = good["params"]["MLP_0"]["Dense_1"]["bias"].at[0].set(10.0)
    trained.sac.policy = good
    E = 300
    search = make_goal_search(_cfg(), PushRight(), E, on_policy_prob=on_policy_prob)
    _, hits, _ = jax.jit(lambda k: search(trained, k))(jax.random.key(0))
    assert abs(float(np.mean(hits)) - want) < 0.08


def _pushes_always():
    """A policy every skill of which enters PushRight's goal."""
    p = _policy(None)
    p["params"]["MLP_0"]["Dense_1"]["bias"] = p["params"]["MLP_0"]["Dense_1"]["bias"].at[0].set(10.0)
    return p


@pytest.mark.parametrize("num_policies, want", [(4, 1.0), (5, 0.8)])
def test_goal_search_draws_the_newest_snapshots_and_the_trained_policy(num_policies, want):
    """A ring of 4 slots after 5 snapshots: slot 0 is the newest, slot 1 the oldest, and only the oldest
    misses the goal. ``num_policies`` 4 draws the trained policy and the 3 newest snapshots (the
    released code's 10 = 9 checkpoints + the final policy, scaled down): every episode hits; 5 adds
    the oldest, so 1 in 5 misses."""
    good, bad = _pushes_always(), _policy(None)
    trained = _trained(push_skill=None, snapshots=[good, bad, good, good], count=5)
    trained.sac.policy = good
    E = 400
    search = make_goal_search(_cfg(), PushRight(), E, on_policy_prob=0.0, num_policies=num_policies)
    _, hits, _ = jax.jit(lambda k: search(trained, k))(jax.random.key(1))
    assert abs(float(np.mean(hits)) - want) < 0.06
