"""The baselines' bonuses (count, pseudocount, ICM) and their configs on the shared trainer."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from smm_jax import default_config, make_train, override
from smm_jax.density import histogram
from smm_jax.icm import make_icm
from smm_jax.bonus import count_bonus, pseudocount, pseudocount_bonus


def _hist(states):
    grid = histogram.make_grid((0, 1), ((0.0, 4.0), (0.0, 4.0)), 1.0)
    s = jnp.asarray(states, jnp.float32)
    return histogram.observe(histogram.init(1, grid), s, jnp.zeros(len(states), jnp.int32))


def test_count_bonus_is_one_over_sqrt_of_the_true_count():
    visited = [[0.5, 0.5]] * 9 + [[1.5, 0.5]] * 4 + [[3.5, 3.5]]
    h = _hist(visited)
    batch = jnp.array([[0.2, 0.7], [1.9, 0.1], [3.1, 3.9], [2.5, 2.5]])   # counts 9, 4, 1, 0
    b = count_bonus(histogram.marginal_count(h, batch))
    np.testing.assert_allclose(np.asarray(b), [1 / 3, 1 / 2, 1.0, 1.0], rtol=1e-6)   # unseen: N floored at 1


def test_pseudocount_of_the_histogram_is_the_empirical_count():
    rng = np.random.default_rng(0)
    visited = rng.uniform(0, 4, size=(2000, 2))
    h = _hist(visited)
    s = jnp.asarray(visited[:50], jnp.float32)
    count = np.asarray(histogram.marginal_count(h, s))
    n = float(len(visited))
    # the histogram's density before and after one more visit to s
    before, after = jnp.log(count / n), jnp.log((count + 1) / (n + 1))
    n_hat = np.asarray(pseudocount(before, after, 1.0))
    # 1/(exp(PG) - 1) = N (n + 1) / (n - N): the empirical count up to O(N / n)
    np.testing.assert_allclose(n_hat, count * (n + 1) / (n - count), rtol=1e-3)
    np.testing.assert_allclose(n_hat, count, rtol=0.1)
    np.testing.assert_allclose(np.asarray(pseudocount_bonus(before, after, 1.0)), 1 / np.sqrt(n_hat),
                               rtol=1e-3)
    assert float(pseudocount_bonus(jnp.zeros(()), jnp.zeros(()), 1.0)) == 0.0    # no gain, no bonus


def _transitions():
    k1, k2 = jax.random.split(jax.random.key(1))
    s = jax.random.normal(k1, (64, 3))
    a = jax.random.uniform(k2, (64, 2), minval=-1, maxval=1)
    return s, a, s + 0.1 * jnp.concatenate([a, a[:, :1]], -1)


@pytest.mark.parametrize("variant", ["released", "pathak"])
def test_icm_bonus_decreases_on_repeated_transitions(variant):
    icm = make_icm(obs_size=3, action_size=2, hidden=(32, 32), embed=8, learning_rate=1e-3,
                   forward_weight=0.2,
                   variant=variant)
    st = icm.init(jax.random.key(0))
    s, a, s2 = _transitions()
    first = float(jnp.mean(icm.bonus(st, s, a, s2)))
    upd = jax.jit(icm.update)
    for _ in range(300):
        st, m = upd(st, s, a, s2)
    last = float(jnp.mean(icm.bonus(st, s, a, s2)))
    assert last < 0.5 * first, (first, last)
    assert np.isfinite(float(m["icm_inverse_loss"]))


@pytest.mark.parametrize("variant", ["released", "pathak"])
def test_icm_variants_differ_where_the_release_does(variant):
    """The release's ICM: a linear inverse model, and the forward loss trains phi; pathak's: an MLP
    inverse model, and phi sees the forward loss through a stop-gradient."""
    icm = make_icm(obs_size=3, action_size=2, hidden=(32, 32), embed=8, learning_rate=1e-3,
                   forward_weight=0.2,
                   variant=variant, init_scheme="rlkit")
    params = icm.init(jax.random.key(0)).params
    inverse_layers = params["params"]["inverse_model"]
    assert len(inverse_layers) == (1 if variant == "released" else 3), list(inverse_layers)
    grads = jax.grad(lambda p: icm.loss(p, *_transitions())[1][0])(params)   # the forward loss alone
    phi_grad = max(float(jnp.max(jnp.abs(g))) for g in jax.tree.leaves(grads["params"]["phi"]))
    assert (phi_grad > 1e-6) if variant == "released" else (phi_grad == 0.0), phi_grad


def test_icm_variant_rejects_an_unknown_name():
    from smm_jax.config import ConfigError
    with pytest.raises(ConfigError, match="bonus.icm_variant must be one of released, pathak"):
        override(default_config("point_star", "icm"), {"bonus.icm_variant": "rnd"})


def test_baseline_presets_are_the_released_codes():
    count, pseudo, icm = (default_config("point_star", m).bonus for m in ("count", "pseudocount", "icm"))
    assert (count.kind, count.coeff) == ("count", 10.0)
    assert (pseudo.coeff, pseudo.pg_scale, pseudo.pg_decay) == (1.0, 1.0, True)
    assert (icm.coeff, icm.icm_variant, icm.icm_hidden, icm.icm_embed, icm.icm_learning_rate) == \
        (1.0, "released", (300, 300), 300, 1e-3)


@pytest.mark.parametrize("method", ["count", "pseudocount", "icm"])
def test_each_baseline_trains_on_the_shared_trainer(method):
    cfg = override(default_config("two_state", method), {
        "train.total_env_steps": 2000, "train.steps_per_epoch": 500, "train.learning_starts": 500,
        "train.num_envs": 4, "train.batch_size": 32, "train.updates_per_env_step": 0.25,
        "sac.hidden": (16, 16),
        "bonus.icm_hidden": (16, 16), "density.vae_hidden": 16, "density.vae_code": 8})
    assert cfg.smm.num_skills == 1 and cfg.smm.state_entropy_coeff == 0.0 and cfg.bonus.kind == method
    ts, m = jax.jit(make_train(cfg, envs.make("two_state")))(jax.random.key(0))
    assert not bool(np.any(m["nonfinite"]))
    bonus = np.asarray(m["reward_bonus"])
    assert bonus[0] == 0.0 and np.all(bonus[1:] > 0), bonus            # no updates in warm-up epoch 0
    np.testing.assert_allclose(np.asarray(m["reward_state_entropy"]), 0.0)  # SAC backbone: no -log q
