"""smm_jax/density: the histogram's log q(s|z) against numpy counts; the VAE's against its skills' states."""
import jax.numpy as jnp
import numpy as np
import pytest

from smm_jax.density import histogram


def test_histogram_log_prob_matches_numpy_counts():
    grid = histogram.make_grid((0, 1), ((-1.0, 1.0), (0.0, 2.0)), 0.5)
    assert grid.shape == (4, 4)
    rng = np.random.default_rng(0)
    s = rng.uniform([-1, 0], [1, 2], size=(500, 2)).astype(np.float32)
    z = rng.integers(0, 3, 500)
    h = histogram.observe(histogram.init(3, grid), jnp.asarray(s), jnp.asarray(z))
    cells = np.floor((s - np.array([-1.0, 0.0])) / 0.5).astype(int)
    counts = np.zeros((3, 4, 4))
    np.add.at(counts, (z, cells[:, 0], cells[:, 1]), 1)
    np.testing.assert_array_equal(np.asarray(histogram.visits(h)), counts)
    lp = histogram.log_prob(h, jnp.asarray(s), jnp.asarray(z))
    expect = np.log(counts[z, cells[:, 0], cells[:, 1]] / counts.sum((1, 2))[z])
    np.testing.assert_allclose(np.asarray(lp), expect, rtol=1e-5)
    # unseen bin -> floor count; off-grid states land in the edge bin
    empty = histogram.init(1, grid)
    assert float(histogram.log_prob(empty, jnp.zeros((1, 2)), jnp.zeros(1, jnp.int32), 1.0)[0]) == 0.0
    assert (int(histogram.bin_index(grid, jnp.array([5.0, -3.0])))
            == int(histogram.bin_index(grid, jnp.array([0.9, 0.1]))))


def test_histogram_bins_are_the_released_floor_of_s_over_the_width():
    """Bounds off the bin lattice (the star maze's corner at (-6.18, -10.21)): the grid starts at
    the multiple of the width below them, so a state's bin is floor(s / w) from the origin."""
    grid = histogram.make_grid((0, 1), ((-6.183, 6.2), (-10.209, 10.3)), 1.0)
    assert grid.low == (-7.0, -11.0) and grid.shape == (14, 22)
    rng = np.random.default_rng(1)
    s = rng.uniform([-6.1, -10.1], [6.1, 10.2], size=(300, 2))
    cells = np.floor(s) - np.array([-7.0, -11.0])
    want = cells[:, 0] * 22 + cells[:, 1]
    np.testing.assert_array_equal(np.asarray(histogram.bin_index(grid, jnp.asarray(s, jnp.float32))), want)
    assert histogram.make_grid((0,), ((-2.0, 2.0),), 0.05).low == (-2.0,)    # on the lattice: kept


def _fit_vae(z_mode, steps=300):
    """A VAE fit to two skills that visit different points: (its log q, init, log_prob, state)."""
    import jax

    from smm_jax.density import vae

    init, update, log_prob, _ = vae.make((0, 1), None, 2, 32, 4, 0.5, 1e-2, layers=2, z_mode=z_mode)
    s = jnp.array([[3.0, 0.0], [0.0, 3.0]] * 32)
    z = jnp.array([0, 1] * 32)
    st = init(jax.random.key(0))
    step = jax.jit(update)
    for k in jax.random.split(jax.random.key(1), steps):
        st, m = step(st, s, z, k)
    return log_prob, st, m


@pytest.mark.parametrize("z_mode", ["reconstruct", "condition"])
def test_vae_log_q_is_higher_for_the_state_its_skill_visits(z_mode):
    import jax

    log_prob, st, m = _fit_vae(z_mode)
    own = log_prob(st, jnp.array([[3.0, 0.0], [0.0, 3.0]]), jnp.array([0, 1]))
    other = log_prob(st, jnp.array([[0.0, 3.0], [3.0, 0.0]]), jnp.array([0, 1]))
    assert np.all(np.asarray(own) > np.asarray(other) + 0.3), (own, other)
    # the mean code is deterministic, a sampled code is not (and scores no better on average)
    np.testing.assert_array_equal(own, log_prob(st, jnp.array([[3.0, 0.0], [0.0, 3.0]]), jnp.array([0, 1])))
    sampled = log_prob(st, jnp.array([[3.0, 0.0]] * 64), jnp.zeros(64, jnp.int32), jax.random.key(2))
    assert np.std(np.asarray(sampled)) > 0 and float(jnp.mean(sampled)) <= float(own[0]) + 1e-3
    assert np.isfinite(float(m["vae_loss"]))


@pytest.mark.parametrize("key, value, message", [
    ("density.vae_z", "x", "density.vae_z must be one of reconstruct, condition"),
    ("density.vae_layers", 0, r"density.vae_layers must be an integer >= 1 \(got 0\)"),
])
def test_vae_options_are_checked_early(key, value, message):
    from smm_jax import default_config, override
    from smm_jax.config import ConfigError

    with pytest.raises(ConfigError, match=message):
        override(default_config("point_star"), {key: value})
