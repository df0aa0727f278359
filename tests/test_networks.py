"""smm_jax.networks: the released code's rlkit init (hidden weights U(+-1/sqrt(width)) with the
width the layer's *output* size, as rlkit's ``fanin_init`` reads torch's (out, in) weight; hidden
biases 0.1; last layer U(+-3e-3), U(+-1e-3) for the policy), flax's init, the policy's log-std
clip and the tanh-Gaussian's log-probability.

A bound is met when every value lies within it, and filled when the extremes reach 90% of it on
both sides and the values' std is a uniform's, bound / sqrt(3), within 5 standard errors (the
relative standard error of a uniform sample's std is sqrt(0.8 / 4n): 1.1% for 2,048 values, so a
truncated normal's 7% lower std fails)."""
import jax
import jax.numpy as jnp
import numpy as np

from smm_jax.networks import (CRITIC_LAST, LOG_STD_MAX, LOG_STD_MIN, MLP, POLICY_LAST, Policy, QEnsemble,
                              sample_action)

IN, HIDDEN = 32, (64, 256)     # first layer: fan-in 32 would give 1/sqrt(32), the output width 1/8


def _within(x, bound):
    x = np.asarray(x)
    assert np.all(np.abs(x) <= bound), (float(np.abs(x).max()), bound)


def _fills(x, bound):
    x = np.asarray(x).ravel()
    _within(x, bound)
    assert x.min() < -0.9 * bound and x.max() > 0.9 * bound, (x.min(), x.max(), bound)
    assert abs(x.std() / (bound / np.sqrt(3)) - 1) < 5 * np.sqrt(0.8 / (4 * x.size)), (x.std(), bound)


def _check_rlkit(layers, last):
    """``layers``: the Dense params in order; hidden ones from HIDDEN, the last one ``last``-bounded."""
    for d, width in zip(layers[:-1], HIDDEN, strict=True):
        assert d["kernel"].shape[-1] == width
        _fills(d["kernel"], width ** -0.5)          # from the output width (1/8, 1/16), not the input's
        assert np.all(np.asarray(d["bias"]) == np.float32(0.1))
    _fills(layers[-1]["kernel"], last)
    bias = np.abs(np.asarray(layers[-1]["bias"]))
    _within(bias, last)
    assert np.all(bias > 0) and (bias.size < 16 or bias.max() > 0.2 * last)   # uniform too, not zero


def _dense(p):
    return [p[f"Dense_{i}"] for i in range(len(HIDDEN) + 1)]


def test_rlkit_init_of_the_mlp():
    p = MLP(HIDDEN, 16, "rlkit").init(jax.random.key(0), jnp.zeros((1, IN)))["params"]
    _check_rlkit(_dense(p), CRITIC_LAST)


def test_rlkit_init_of_the_policy_has_the_smaller_last_layer():
    p = Policy(HIDDEN, 8, "rlkit").init(jax.random.key(1), jnp.zeros((1, IN)), jnp.zeros((1, 2)))["params"]
    _check_rlkit(_dense(p["MLP_0"]), POLICY_LAST)
    assert POLICY_LAST == 1e-3 and CRITIC_LAST == 3e-3


def test_rlkit_init_of_the_q_heads_each_head_its_own_draw():
    x = (jnp.zeros((1, 3)), jnp.zeros((1, 2)), jnp.zeros((1, 1)))
    p = QEnsemble(HIDDEN, 2, "rlkit").init(jax.random.key(2), *x)["params"]["VmapMLP_0"]
    for head in range(2):
        _check_rlkit([jax.tree.map(lambda a: a[head], d) for d in _dense(p)], CRITIC_LAST)
    assert not np.allclose(p["Dense_0"]["kernel"][0], p["Dense_0"]["kernel"][1])


def test_flax_init_is_lecun_normal_with_zero_biases():
    p = MLP(HIDDEN, 16, "flax").init(jax.random.key(3), jnp.zeros((1, IN)))["params"]
    for d, fan_in in zip(_dense(p), (IN,) + HIDDEN, strict=True):
        assert np.all(np.asarray(d["bias"]) == 0)
        assert abs(float(d["kernel"].std()) * np.sqrt(fan_in) - 1) < 0.1


def test_the_untrained_rlkit_policy_is_about_tanh_of_a_standard_normal():
    policy = Policy(HIDDEN, 4, "rlkit")
    s, z = jax.random.normal(jax.random.key(4), (64, IN)), jnp.zeros((64, 2))
    mean, log_std = policy.apply(policy.init(jax.random.key(5), s, z), s, z)
    assert float(jnp.abs(mean).max()) < 0.05 and float(jnp.abs(log_std).max()) < 0.05


def test_log_std_is_clipped():
    policy = Policy((8,), 16, "flax")
    s, z = jax.random.normal(jax.random.key(6), (64, IN)), jnp.zeros((64, 2))
    params = jax.tree.map(lambda a: a * 1e4, policy.init(jax.random.key(7), s, z))
    _, log_std = policy.apply(params, s, z)
    assert float(log_std.min()) == LOG_STD_MIN and float(log_std.max()) == LOG_STD_MAX


def test_sample_action_log_prob_is_the_gaussians_with_the_tanh_jacobian():
    key = jax.random.key(8)
    mean = jax.random.uniform(jax.random.key(9), (256, 3), minval=-1, maxval=1)
    log_std = jax.random.uniform(jax.random.key(10), (256, 3), minval=-1.5, maxval=0.5)
    a, logp = sample_action(mean, log_std, key)
    mean, log_std = np.float64(mean), np.float64(log_std)
    u = mean + np.exp(log_std) * np.float64(jax.random.normal(key, mean.shape))   # the same draw
    np.testing.assert_allclose(a, np.tanh(u), rtol=1e-5)
    gauss = -0.5 * ((u - mean) / np.exp(log_std)) ** 2 - log_std - 0.5 * np.log(2 * np.pi)
    # in float64, the naive Jacobian is exact enough
    expect = (gauss - np.log(1 - np.tanh(u) ** 2)).sum(-1)
    np.testing.assert_allclose(logp, expect, rtol=1e-4, atol=1e-4)


def test_the_scheme_reaches_the_layers():
    init = lambda s: MLP(HIDDEN, 1, s).init(jax.random.key(0), jnp.zeros((1, IN)))["params"]
    assert not np.allclose(init("rlkit")["Dense_0"]["bias"], init("flax")["Dense_0"]["bias"])
