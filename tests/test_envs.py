"""envs/__init__.py: the registry's errors for bad options, and every MJX env's reset as brax's init."""
from __future__ import annotations


import jax
import numpy as np
import pytest

import envs
from envs.star import Star


def test_bad_kwargs_name_the_field():
    cases = {
        "num_halls": dict(num_halls=2),
        "hall_length": dict(hall_length=-1.0),
        "goal_probs": dict(goal_probs=(0.5, 0.5)),
        "episode_length": dict(episode_length=0),
        "force": dict(force=-1.0),
        "dynamics": dict(dynamics="bullet"),
        "n_frames": dict(n_frames=2),                       # an MJX option, with the Box2D point
        "restitution": dict(dynamics="mjx", restitution=0.5),   # a Box2D option, with the MJX point
        "jacobian": dict(dynamics="mjx", jacobian="auto"),
    }
    for field, kw in cases.items():
        with pytest.raises(envs.EnvError) as e:
            envs.make("point_star", **kw)
        msg = str(e.value)
        assert "\n" not in msg and f"'{field}'" in msg and msg.startswith("point_star:"), msg
    with pytest.raises(envs.EnvError, match="point_star: option 'num_halls' must be an integer >= 3"):
        envs.make("point_star", num_halls=2)
    with pytest.raises(envs.EnvError, match="unknown option 'num_hals'.*did you mean 'num_halls'"):
        envs.make("point_star", num_hals=3)
    with pytest.raises(envs.EnvError, match="ant_star: option 'num_halls'"):
        envs.make("ant_star", num_halls=2.5)
    with pytest.raises(envs.EnvError, match="ant_star: option 'jacobian' must be 'dense' or 'sparse'"):
        envs.make("ant_star", jacobian="auto")
    assert 'jacobian="sparse"' in envs.make("ant_star", jacobian="sparse").xml
    with pytest.raises(envs.EnvError, match="'goal_probs'"):
        Star(goal_probs=(1.0, -0.5, 0.5))


@pytest.mark.parametrize("name", ["point_star", pytest.param("ant_star", marks=pytest.mark.slow),
                                  "fetch_table"])
def test_reset_without_forward_steps_as_brax_init(name):     # point_star: its MJX physics
    """envs.mjx_init.kinematic_init skips mjx.forward's dynamics and collision passes: the reset
    state has brax's structure, positions and observations, and two steps later every leaf of the
    state is bitwise what brax's own init (full mjx.forward) leads to (fetch_table's reset also
    passes act and ctrl)."""
    from brax.envs.base import PipelineEnv

    from envs.point_mjx import PointStarMJX
    env = PointStarMJX() if name == "point_star" else envs.make(name)
    keys = jax.random.split(jax.random.PRNGKey(3), 4)
    acts = jax.random.uniform(jax.random.PRNGKey(4), (2, 4, env.action_size), minval=-1, maxval=1)

    def reset_with(init):
        env.pipeline_init = init
        try:
            return jax.jit(jax.vmap(env.reset))(keys)
        finally:
            del env.pipeline_init

    # one compiled step program for both starts (the two resets' states have one structure)
    steps = jax.jit(lambda s0, acts: jax.lax.scan(lambda s, a: (jax.vmap(env.step)(s, a), None), s0, acts)[0])
    ours0, brax0 = (reset_with(env.pipeline_init),
                    reset_with(lambda *a, **k: PipelineEnv.pipeline_init(env, *a, **k)))
    ours, brax = steps(ours0, acts), steps(brax0, acts)
    assert jax.tree.structure(ours0) == jax.tree.structure(brax0)
    for a, b in [(ours0.obs, brax0.obs), (ours0.pipeline_state.x.pos, brax0.pipeline_state.x.pos),
                 (ours0.pipeline_state.xd.vel, brax0.pipeline_state.xd.vel)]:
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    leaves = zip(jax.tree.leaves(ours), jax.tree.leaves(brax))
    assert all(np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True) for a, b in leaves)
