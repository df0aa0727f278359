"""envs/ant_star.py: the Ant in the star maze, its termination and options."""
from __future__ import annotations


import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs import training as brax_training

import envs


# ---- ant_star --------------------------------------------------------------------------------
def test_ant_star_builds_steps_and_stays_inside():
    """Random actions with terminate=False (time limit only): done stays 0 although the torso leaves
    the healthy z range in this rollout."""
    env = envs.make("ant_star", terminate=False)
    assert env.num_goals == 3 and env.default_episode_length == 500 and env.density_axes == (0, 1)
    assert env.observation_size == 29 and env.action_size == 8
    n, steps = 8, 60
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    acts = jax.random.uniform(jax.random.PRNGKey(1), (steps, n, 8), minval=-1, maxval=1)

    @jax.jit
    def roll(keys, acts):
        s = jax.vmap(env.reset)(keys)

        def body(s, a):
            s = jax.vmap(env.step)(s, a)
            return s, (s.obs[:, :2], s.pipeline_state.q[:, :2], s.metrics["x"], s.done,
                       jax.vmap(env.unhealthy)(s.pipeline_state))
        return jax.lax.scan(body, s, acts)[1]
    xy, q_xy, mx, done, unhealthy = roll(keys, acts)
    np.testing.assert_array_equal(np.asarray(xy), np.asarray(q_xy))    # obs[:2] is torso xy
    np.testing.assert_array_equal(np.asarray(xy[..., 0]), np.asarray(mx))
    assert bool(jnp.all(jnp.isfinite(xy))) and float(done.max()) == 0.0
    assert float(unhealthy.max()) == 1.0                                # terminate=True would have ended some
    assert float(env.star.signed_distance(xy).min()) >= 0.0


def test_ant_star_terminates_out_of_the_healthy_z_range():
    """gym's Ant's termination: done = 1 (a termination, not a time-limit truncation) once the torso
    z leaves healthy_z_range; an upright Ant at rest keeps going until the time limit; below the
    range and a non-finite state are unhealthy too. One compiled program."""
    env = envs.make("ant_star")
    assert env.healthy_z_range == (0.2, 1.0)
    w = brax_training.EpisodeWrapper(env, 6, 1)

    @jax.jit
    def run(keys):
        s = jax.vmap(w.reset)(keys)
        q, qd = s.pipeline_state.q, jnp.zeros_like(s.pipeline_state.qd)
        q = q.at[0, 2].set(1.5)                                            # env 0 starts high
        ps = jax.vmap(env.pipeline_init)(q, qd)
        s = s.replace(pipeline_state=ps, obs=jax.vmap(env._obs)(ps))

        def body(s, _):
            s = jax.vmap(w.step)(s, jnp.zeros((2, 8)))
            return s, (s.done, s.info["truncation"], s.pipeline_state.q[:, 2])
        out = jax.lax.scan(body, s, None, length=6)[1]
        low = env.pipeline_init(q[1].at[2].set(0.1), qd[1])
        nan = env.pipeline_init(q[1], qd[1].at[3].set(jnp.nan))
        return out, jnp.stack([env.unhealthy(jax.tree.map(lambda x: x[1], ps)), env.unhealthy(low),
                               env.unhealthy(nan)])
    (done, trunc, z), unhealthy = jax.tree.map(np.asarray, run(jax.random.split(jax.random.PRNGKey(0), 2)))
    assert z[0, 0] > 1.0 and done[0, 0] == 1.0 and trunc[0, 0] == 0.0     # terminated at once
    assert np.all((z[:, 1] > 0.2) & (z[:, 1] < 1.0))
    np.testing.assert_array_equal(done[:, 1], [0, 0, 0, 0, 0, 1])          # upright: time limit only
    np.testing.assert_array_equal(trunc[:, 1], [0, 0, 0, 0, 0, 1])
    np.testing.assert_array_equal(unhealthy, [0.0, 1.0, 1.0])


def test_ant_star_options():
    import mujoco

    from envs.ant_star import ITERATIONS, LS_ITERATIONS
    env = envs.make("ant_star", healthy_z_range=[0.3, 0.9], solver="cg", iterations=3, ls_iterations=5)
    assert env.healthy_z_range == (0.3, 0.9)
    assert (int(env.sys.opt.iterations), int(env.sys.opt.ls_iterations)) == (3, 5)
    assert env.sys.opt.solver == mujoco.mjtSolver.mjSOL_CG
    d = envs.make("ant_star").sys.opt
    assert d.solver == mujoco.mjtSolver.mjSOL_NEWTON
    assert (int(d.iterations), int(d.ls_iterations)) == (ITERATIONS, LS_ITERATIONS) == (4, 4)
    for kw, field in [(dict(terminate=1), "terminate"), (dict(healthy_z_range=(1.0, 0.2)), "healthy_z_range"),
                      (dict(healthy_z_range=0.2), "healthy_z_range"), (dict(solver="pgs"), "solver"),
                      (dict(iterations=0), "iterations"), (dict(ls_iterations=2.0), "ls_iterations")]:
        with pytest.raises(envs.EnvError) as e:
            envs.make("ant_star", **kw)
        msg = str(e.value)
        assert "\n" not in msg and msg.startswith(f"ant_star: option '{field}' must be "), msg


@pytest.mark.slow
def test_ant_episodes_start_from_new_reset_noise_within_a_run():
    """gym's Ant draws new reset noise at every reset; so does the trainer (train.reset = "fresh"):
    within one run, each env's episode starts all differ, in joint angles as well as in xy."""
    from smm_jax import default_config, make_train, override

    cfg = override(default_config("ant_star"), {
        "env.episode_length": 3, "sac.hidden": (8,), "smm.disc_hidden": (8,), "train.num_envs": 2,
        "train.total_env_steps": 30, "train.steps_per_epoch": 30, "train.learning_starts": 10,
        "train.batch_size": 4, "train.updates_per_env_step": 0.0})
    ts, _ = jax.jit(make_train(cfg))(jax.random.key(0))
    s = np.asarray(ts.buffer.data["s"]).reshape(15, 2, -1)     # (step, env, obs)
    starts = s[::3]                                            # 5 episode starts per env
    for i in range(2):
        assert len({tuple(np.round(x, 6)) for x in starts[:, i]}) == 5, starts[:, i, :4]
        assert np.all(np.std(starts[:, i, 7:15], axis=0) > 1e-3)   # the joints' reset noise is redrawn
