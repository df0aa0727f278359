"""envs/star.py: the star maze's goals, bounds, free space, walls and layouts; drawing it."""
from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs.star import Star


# ---- geometry --------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [3, 5])
def test_star_goals_and_bounds(n):
    s = Star(num_halls=n)
    g = s.goals
    np.testing.assert_allclose(np.linalg.norm(g, axis=1), 11.5, atol=1e-9)
    np.testing.assert_allclose(np.arctan2(g[:, 1], g[:, 0]) % (2 * np.pi), 2 * np.pi * np.arange(n) / n,
                               atol=1e-9)
    assert len(s.walls()) == 4 * n
    xmin, xmax, ymin, ymax = s.bounds
    assert xmax == pytest.approx(12.0) and xmin < 0 and ymin < 0 < ymax
    assert bool(jnp.all(s.free(jnp.asarray(g), 0.4)))               # goals are in free space
    np.testing.assert_array_equal(np.asarray(s.goal_index(jnp.asarray(g))), np.arange(n))
    np.testing.assert_allclose(np.asarray(s.r_goal(jnp.asarray(g))), np.full(n, 1 / n), rtol=1e-6)


@pytest.mark.parametrize("n", [3, 5])
def test_star_free_and_hall_index(n):
    s = Star(num_halls=n)
    u = s.axes
    v = np.stack([-u[:, 1], u[:, 0]], 1)
    pts, free, hall = [], [], []
    for i in range(n):
        pts += [6 * u[i], 6 * u[i] + 0.45 * v[i], 6 * u[i] + 0.55 * v[i], 6 * u[i] - 0.7 * v[i],
                11.95 * u[i], 12.05 * u[i], 1.0 * u[i], 2.5 * u[i]]
        free += [True, True, False, False, True, False, True, True]
        hall += [i, i, i, i, i, i, -1, i]
    pts += [[0.0, 0.0]]
    free += [True]
    hall += [-1]
    xy = jnp.asarray(np.array(pts))
    np.testing.assert_array_equal(np.asarray(s.free(xy)), free)
    np.testing.assert_array_equal(np.asarray(s.hall_index(xy)), hall)
    # margins: a point 0.45 off axis is free with margin 0.04 but not 0.06
    assert bool(s.free(jnp.asarray(6 * u[0] + 0.45 * v[0]), 0.04))
    assert not bool(s.free(jnp.asarray(6 * u[0] + 0.45 * v[0]), 0.06))
    # between two halls, just inside the chord wall: outside free space
    mid = (u[0] + u[1]) / np.linalg.norm(u[0] + u[1])
    assert bool(s.free(jnp.asarray(0.5 * mid))) and not bool(s.free(jnp.asarray(3.0 * mid)))
    assert int(s.goal_index(jnp.asarray(6 * u[0]))) == -1 and float(s.r_goal(jnp.asarray(6 * u[0]))) == 0.0


@pytest.mark.parametrize("n", [3, 5, 8])
def test_star_wall_boxes_cover_no_free_space(n):
    s = Star(num_halls=n)
    rng = np.random.default_rng(0)
    for centre, half, ang in s.walls():
        p = rng.uniform(-1, 1, (500, 2)) * half * 0.999
        rot = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
        assert not bool(jnp.any(s.free(jnp.asarray(p @ rot.T + centre), 1e-4)))


@pytest.mark.parametrize("n", [3, 5])
def test_star_released_layout(n):
    """rlkit's StarEnv: side walls from 2 m along each axis, the end cap's face at 2 + L - 0.5, the
    goal centred on that face (half of its disc is inside the cap)."""
    s = Star(num_halls=n, layout="released")
    assert s.mouth == 2.0 and s.hall_end == pytest.approx(11.5)
    np.testing.assert_allclose(np.linalg.norm(s.goals, axis=1), 11.5, atol=1e-9)
    u = s.axes
    v = np.stack([-u[:, 1], u[:, 0]], 1)
    xy = jnp.asarray(np.stack([11.45 * u[0], 11.55 * u[0], 2.05 * u[0] + 0.45 * v[0],
                               3.0 * u[0] + 0.6 * v[0]]))
    np.testing.assert_array_equal(np.asarray(s.free(xy)), [True, False, True, False])
    assert (int(s.goal_index(jnp.asarray(11.05 * u[1]))) == 1
            and int(s.goal_index(jnp.asarray(10.95 * u[1]))) == -1)
    with pytest.raises(envs.EnvError, match="'layout' must be 'released' or 'inscribed'"):
        Star(layout="rlkit")


def test_star_one_goal_hallway():
    s = Star(goal_probs=(0.0, 1.0, 0.0))
    np.testing.assert_allclose(np.asarray(s.r_goal(jnp.asarray(s.goals))), [0.0, 1.0, 0.0])


def test_render(tmp_path):
    from envs.star import render
    p = render("point_star", tmp_path / "maze.png", num_halls=5)
    assert (tmp_path / "maze.png").stat().st_size > 1000 and p.endswith("maze.png")
