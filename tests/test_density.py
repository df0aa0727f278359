"""smm_jax/density: the histogram's log q(s|z) against numpy counts."""
import jax.numpy as jnp
import numpy as np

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
    assert int(histogram.bin_index(grid, jnp.array([5.0, -3.0]))) == int(histogram.bin_index(grid, jnp.array([0.9, 0.1])))
