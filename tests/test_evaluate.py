"""smm_jax/evaluate.py: p* on the star grid, distances to it, hall fractions."""
import jax.numpy as jnp
import numpy as np
import pytest

from smm_jax import default_config, override


def test_target_distribution_and_distances_on_the_star_grid():
    import envs
    from smm_jax.evaluate import distances_to_target, hall_fractions, target_distribution
    from smm_jax.env_spec import spec_of

    # halls cut finely, so some cells lie wholly inside a goal's free half-disc
    cfg = override(default_config("point_star"), {"density.bin_width": 0.125})
    env = envs.make("point_star")
    grid = spec_of(cfg, env).grid
    p = np.asarray(target_distribution(cfg, env, grid))
    assert p.sum() == pytest.approx(1.0, rel=1e-5)
    # a goal's states are exp(reward_scale * 1/3) times likelier than other free states; walls get 0
    vals, counts = np.unique(p[p > 0], return_counts=True)
    full = vals[np.argmax(counts)]                # the commonest: a cell wholly in free space, off the goals
    assert p.max() / full == pytest.approx(np.exp(10.0 / 3), rel=1e-4)
    assert p.min() == 0.0 and float(np.sum(p > 0)) < p.size
    tv, kl = distances_to_target(jnp.asarray(p), jnp.asarray(p))
    assert float(tv) < 1e-6 and abs(float(kl)) < 1e-6
    one = np.zeros_like(p)
    one[np.argmax(p)] = 5.0                      # all visits in one goal cell
    tv, kl = distances_to_target(jnp.asarray(one), jnp.asarray(p))
    assert float(tv) == pytest.approx(1 - p.max(),
                                      rel=1e-5) and float(kl) == pytest.approx(-np.log(p.max()), rel=1e-5)
    fr = np.asarray(hall_fractions(jnp.asarray(p), env, grid))
    assert fr.shape == (4,) and fr.sum() == pytest.approx(1.0, rel=1e-5)
    np.testing.assert_allclose(fr[1:], fr[1], rtol=0.05)    # the three halls are alike
