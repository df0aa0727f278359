"""Tests for envs/: star geometry, point_star and ant_star physics, brax wrappers, two_state, bandit."""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs import training as brax_training

import envs
from envs import two_state
from envs.star import Star

# Allowed crossing of a wall face by the point's centre (measured worst case 0.026; see point_star).
WALL_TOL = 0.05


# ---- geometry --------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [3, 5])
def test_star_goals_and_bounds(n):
    s = Star(num_halls=n)
    g = s.goals
    np.testing.assert_allclose(np.linalg.norm(g, axis=1), 11.5, atol=1e-9)
    np.testing.assert_allclose(np.arctan2(g[:, 1], g[:, 0]) % (2 * np.pi), 2 * np.pi * np.arange(n) / n, atol=1e-9)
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


def test_star_one_goal_hallway():
    s = Star(goal_probs=(0.0, 1.0, 0.0))
    np.testing.assert_allclose(np.asarray(s.r_goal(jnp.asarray(s.goals))), [0.0, 1.0, 0.0])


# ---- point_star ------------------------------------------------------------------------------
# One compiled rollout per env (64 envs x 300 steps), reused with different actions: compiling
# dominates the test time on CPU.
N_ENVS, STEPS = 64, 300


def _roller(env):
    @jax.jit
    def roll(keys, actions):
        s = jax.vmap(env.reset)(keys)

        def body(s, a):
            s = jax.vmap(env.step)(s, a)
            return s, (s.obs[:, :2], s.reward, s.metrics["goal"])
        return jax.lax.scan(body, s, actions)[1]
    return roll


@pytest.fixture(scope="module", params=[3, 5])
def point(request):
    env = envs.make("point_star", num_halls=request.param)
    return env, _roller(env)


def _keys(seed):
    return jax.random.split(jax.random.PRNGKey(seed), N_ENVS)


def _push_actions(n_halls):
    """32 constant full pushes (every hall axis, every diagonal, directions between), then 32 random
    (i.i.d. for 150 steps, then held for 20 steps at a time, which is more adversarial)."""
    ang = np.concatenate([2 * np.pi * np.arange(n_halls) / n_halls, np.pi / 4 + np.pi / 2 * np.arange(4),
                          np.linspace(0, 2 * np.pi, 32 - n_halls - 4, endpoint=False) + 0.1])
    d = np.stack([np.cos(ang), np.sin(ang)], 1)
    d = d / np.abs(d).max(1, keepdims=True)                         # full push on the larger axis
    push = jnp.asarray(np.broadcast_to(d, (STEPS, 32, 2)), jnp.float32)
    r = jax.random.uniform(jax.random.PRNGKey(1), (STEPS, 32, 2), minval=-1, maxval=1)
    r = jnp.concatenate([r[:150], jnp.repeat(r[150::20], 20, axis=0)[:STEPS - 150]])
    return jnp.concatenate([push, r], axis=1)


def test_point_walls_hold_and_push_reaches_goal(point):
    env, roll = point
    nh = env.star.num_halls
    xy, reward, goal = roll(_keys(0), _push_actions(nh))
    sd = env.star.signed_distance(xy)
    assert float(sd[:, :32].min()) >= -WALL_TOL, f"push crossed a wall face by {-float(sd.min()):.3f}"
    assert float(sd[:, 32:].min()) >= -WALL_TOL, f"random crossed a wall face by {-float(sd.min()):.3f}"
    for i in range(nh):        # a push along hall i's axis reaches goal i within one 100-step episode
        assert bool(jnp.any(goal[:100, i] == i)), f"push along hall {i} did not reach goal {i}"
        t = int(jnp.argmax(goal[:, i] == i))
        assert float(reward[t, i]) == pytest.approx(1.0 / nh)


def test_point_random_stays_near_centre(point):
    env, roll = point
    acts = jax.random.uniform(jax.random.PRNGKey(3), (STEPS, N_ENVS, 2), minval=-1, maxval=1)
    xy, reward, goal = roll(_keys(4), acts)
    in_centre = env.star.hall_index(xy[99]) == -1
    assert float(in_centre.mean()) > 0.8
    assert float(jnp.linalg.norm(xy[99], axis=-1).mean()) < 2.0
    assert float((goal[:100] >= 0).mean()) == 0.0 and float(reward[:100].sum()) == 0.0


def test_point_determinism(point):
    env, roll = point
    acts = jax.random.uniform(jax.random.PRNGKey(5), (STEPS, N_ENVS, 2), minval=-1, maxval=1)
    a, b, c = (np.asarray(roll(_keys(k), acts)[0]) for k in (7, 7, 8))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


@pytest.mark.parametrize("point", [3], indirect=True)   # the option is the same at any hall count
def test_point_dense_jacobian_same_physics(point):
    """jacobian="dense" (MuJoCo's default; ours is "sparse"): the same trajectories in free space;
    at the walls the one-iteration contact solve takes a different float path (differences ~1e-3
    at impact, which sliding along a wall then grows), so there we check what matters: walls hold
    and pushes reach the goals."""
    env, roll = point
    nh = env.star.num_halls
    dense = envs.make("point_star", num_halls=nh, jacobian="dense")
    assert 'jacobian="dense"' in dense.xml and 'jacobian="sparse"' in env.xml
    roll_d = _roller(dense)
    acts = jax.random.uniform(jax.random.PRNGKey(3), (100, N_ENVS, 2), minval=-1, maxval=1)
    xy_s, xy_d = np.asarray(roll(_keys(4), acts)[0]), np.asarray(roll_d(_keys(4), acts)[0])
    free = np.all(np.asarray(env.star.signed_distance(jnp.asarray(xy_s))) > 0.05, axis=0)  # (envs,)
    assert free.mean() > 0.5
    np.testing.assert_allclose(xy_d[:, free], xy_s[:, free], atol=1e-4)
    xy, _, goal = roll_d(_keys(0), _push_actions(nh))
    assert float(env.star.signed_distance(xy).min()) >= -WALL_TOL
    for i in range(nh):
        assert bool(jnp.any(goal[:100, i] == i)), f"push along hall {i} did not reach goal {i}"


def test_point_attributes():
    env = envs.make("point_star", num_halls=4, hall_length=5.0, obs_velocity=True)
    assert env.num_goals == 4 and env.default_episode_length == 100 and env.density_axes == (0, 1)
    (xmin, xmax), (ymin, ymax) = env.density_bounds
    assert xmax == pytest.approx(7.0) and ymax == pytest.approx(7.0) and xmin == pytest.approx(-7.0)
    assert env.observation_size == 4 and env.action_size == 2
    assert env.dt == pytest.approx(0.01)
    s = jax.jit(env.reset)(jax.random.PRNGKey(0))
    assert s.obs.shape == (4,) and float(jnp.abs(s.obs[:2]).max()) <= 0.05
    assert set(s.metrics) >= {"goal", "x", "y", "hall"} and all(v.shape == () for v in s.metrics.values())


def test_point_brax_wrappers_episode_and_autoreset():
    env = envs.make("point_star")
    w = brax_training.wrap(env, episode_length=10)
    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    s = jax.jit(w.reset)(keys)
    step = jax.jit(w.step)
    push = jnp.tile(jnp.array([[1.0, 0.0]]), (4, 1))
    dones, xs = [], []
    for _ in range(25):
        s = step(s, push)
        dones.append(np.asarray(s.done))
        xs.append(np.asarray(s.obs[:, 0]))
    dones, xs = np.stack(dones), np.stack(xs)
    np.testing.assert_array_equal(dones[:, 0], [1.0 if (t + 1) % 10 == 0 else 0.0 for t in range(25)])
    assert xs[9, 0] < 0.1 and xs[8, 0] > 0.5                        # auto-reset back to the centre
    assert set(s.metrics) >= {"goal", "x", "y", "hall"}
    em = s.info["episode_metrics"]
    assert set(em) >= {"sum_reward", "length", "goal", "x", "y", "hall"}
    assert s.info["steps"].shape == (4,) and "truncation" in s.info


def test_bad_kwargs_name_the_field():
    cases = {
        "num_halls": dict(num_halls=2),
        "hall_length": dict(hall_length=-1.0),
        "goal_probs": dict(goal_probs=(0.5, 0.5)),
        "episode_length": dict(episode_length=0),
        "force": dict(force=5000.0),
        "jacobian": dict(jacobian="auto"),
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


def test_render(tmp_path):
    from envs.star import render
    p = render("point_star", tmp_path / "maze.png", num_halls=5)
    assert (tmp_path / "maze.png").stat().st_size > 1000 and p.endswith("maze.png")


# ---- ant_star --------------------------------------------------------------------------------
def test_ant_star_builds_steps_and_stays_inside():
    env = envs.make("ant_star")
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
            return s, (s.obs[:, :2], s.pipeline_state.q[:, :2], s.metrics["x"], s.done)
        return jax.lax.scan(body, s, acts)[1]
    xy, q_xy, mx, done = roll(keys, acts)
    np.testing.assert_array_equal(np.asarray(xy), np.asarray(q_xy))    # obs[:2] is torso xy
    np.testing.assert_array_equal(np.asarray(xy[..., 0]), np.asarray(mx))
    assert bool(jnp.all(jnp.isfinite(xy))) and float(done.max()) == 0.0
    assert float(env.star.signed_distance(xy).min()) >= 0.0


@pytest.mark.parametrize("name", ["point_star", "ant_star", "fetch_table"])
def test_reset_without_forward_steps_as_brax_init(name):
    """envs.mjx_init.kinematic_init skips mjx.forward's dynamics and collision passes: the reset
    state has brax's structure, positions and observations, and two steps later every leaf of the
    state is bitwise what brax's own init (full mjx.forward) leads to (fetch_table's reset also
    passes act and ctrl)."""
    from brax.envs.base import PipelineEnv
    env = envs.make(name)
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
    ours0, brax0 = reset_with(env.pipeline_init), reset_with(lambda *a, **k: PipelineEnv.pipeline_init(env, *a, **k))
    ours, brax = steps(ours0, acts), steps(brax0, acts)
    assert jax.tree.structure(ours0) == jax.tree.structure(brax0)
    for a, b in [(ours0.obs, brax0.obs), (ours0.pipeline_state.x.pos, brax0.pipeline_state.x.pos),
                 (ours0.pipeline_state.xd.vel, brax0.pipeline_state.xd.vel)]:
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    leaves = zip(jax.tree.leaves(ours), jax.tree.leaves(brax))
    assert all(np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True) for a, b in leaves)


# ---- two_state and bandit --------------------------------------------------------------------
def test_two_state_transition_frequencies():
    env = envs.make("two_state")
    n = 20000
    for s0 in (0, 1):
        for a, act in ((0, -0.5), (1, 0.5)):
            st = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(10 * s0 + a), n))
            st = st.replace(pipeline_state=jnp.full((n,), s0, jnp.int32))
            nxt = jax.jit(jax.vmap(env.step))(st, jnp.full((n, 1), act)).pipeline_state
            p_b = float(jnp.mean(nxt == 1))
            expect = two_state.TRANSITIONS[s0, a, 1]
            assert abs(p_b - expect) < 4 * math.sqrt(max(expect * (1 - expect), 1e-4) / n), (s0, a, p_b)


def test_two_state_marginal():
    np.testing.assert_allclose(two_state.state_marginal(0.5), [0.4, 0.6], atol=1e-9)
    np.testing.assert_allclose(two_state.state_marginal(0.5, episode_length=10000), [0.4, 0.6], atol=1e-3)


def test_bandit_arm_and_reward():
    env = envs.make("bandit", probs=(0.75, 0.25))
    s = env.reset(jax.random.PRNGKey(0))
    s0 = env.step(s, jnp.array([-0.3]))
    s1 = env.step(s, jnp.array([0.3]))
    assert float(s0.metrics["arm"]) == 0 and float(s1.metrics["arm"]) == 1
    np.testing.assert_allclose([float(s0.reward), float(s1.reward)], np.log([0.75, 0.25]), rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(s1.obs), [0.0, 1.0])


# ---- brax's own SAC runs on point_star -------------------------------------------------------
@pytest.mark.slow
def test_brax_sac_runs_on_point_star(monkeypatch):
    from brax.training.agents.sac import train as sac

    def device_put_replicated(tree, devices):                     # removed from current jax
        return jax.device_put(jax.tree.map(lambda x: jnp.stack([x] * len(devices)), tree), devices[0])
    monkeypatch.setattr(jax, "device_put_replicated", device_put_replicated, raising=False)

    env = envs.make("point_star")
    # num_evals=1: the same training (one epoch after the prefill) and one evaluation after it; 2
    # added an evaluation before training, which brax compiles separately (~7 s)
    make_policy, params, metrics = sac.train(
        environment=env, num_timesteps=1000, episode_length=100, num_envs=8, num_eval_envs=4,
        batch_size=32, min_replay_size=200, max_replay_size=5000, grad_updates_per_step=1,
        num_evals=1, seed=0)
    assert "eval/episode_reward" in metrics and np.isfinite(float(metrics["eval/episode_reward"]))
    policy = make_policy(params, deterministic=True)
    a, _ = policy(jnp.zeros(2), jax.random.PRNGKey(0))
    assert a.shape == (2,)
