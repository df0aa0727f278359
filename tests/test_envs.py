"""Tests for envs/: star geometry, point_star and ant_star physics, brax wrappers, two_state, bandit."""
from __future__ import annotations

import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs import training as brax_training

import envs
from envs import two_state
from envs.star import Star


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


@pytest.mark.parametrize("n", [3, 5])
def test_star_released_layout(n):
    """rlkit's StarEnv: side walls from 2 m along each axis, the end cap's face at 2 + L - 0.5, the
    goal centred on that face (half of its disc is inside the cap)."""
    s = Star(num_halls=n, layout="released")
    assert s.mouth == 2.0 and s.hall_end == pytest.approx(11.5)
    np.testing.assert_allclose(np.linalg.norm(s.goals, axis=1), 11.5, atol=1e-9)
    u = s.axes
    v = np.stack([-u[:, 1], u[:, 0]], 1)
    xy = jnp.asarray(np.stack([11.45 * u[0], 11.55 * u[0], 2.05 * u[0] + 0.45 * v[0], 3.0 * u[0] + 0.6 * v[0]]))
    np.testing.assert_array_equal(np.asarray(s.free(xy)), [True, False, True, False])
    assert int(s.goal_index(jnp.asarray(11.05 * u[1]))) == 1 and int(s.goal_index(jnp.asarray(10.95 * u[1]))) == -1
    with pytest.raises(envs.EnvError, match="'layout' must be 'released' or 'inscribed'"):
        Star(layout="rlkit")


def test_star_one_goal_hallway():
    s = Star(goal_probs=(0.0, 1.0, 0.0))
    np.testing.assert_allclose(np.asarray(s.r_goal(jnp.asarray(s.goals))), [0.0, 1.0, 0.0])


# ---- point_star (the released Box2D point) --------------------------------------------------
# One compiled rollout per env (64 envs x 300 steps), reused with different actions: compiling
# dominates the test time on CPU.
N_ENVS, STEPS = 64, 300
REFERENCE = Path(__file__).resolve().parents[1] / "benchmarks" / "box2d_reference" / "trajectories.npz"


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


def _keys(seed, n=N_ENVS):
    return jax.random.split(jax.random.PRNGKey(seed), n)


def _full_pushes(angles, steps=STEPS):
    """Constant pushes at full force (the larger axis at +-1) in the given directions."""
    d = np.stack([np.cos(angles), np.sin(angles)], 1)
    d = d / np.abs(d).max(1, keepdims=True)
    return jnp.asarray(np.broadcast_to(d, (steps, len(angles), 2)), jnp.float32)


def _push_actions(n_halls):
    """32 constant full pushes (every hall axis, every diagonal, directions between), then 32 random
    (i.i.d. for 150 steps, then held for 20 steps at a time, which is more adversarial)."""
    ang = np.concatenate([2 * np.pi * np.arange(n_halls) / n_halls, np.pi / 4 + np.pi / 2 * np.arange(4),
                          np.linspace(0, 2 * np.pi, 32 - n_halls - 4, endpoint=False) + 0.1])
    r = jax.random.uniform(jax.random.PRNGKey(1), (STEPS, 32, 2), minval=-1, maxval=1)
    r = jnp.concatenate([r[:150], jnp.repeat(r[150::20], 20, axis=0)[:STEPS - 150]])
    return jnp.concatenate([_full_pushes(ang), r], axis=1)


def test_point_walls_hold_and_push_reaches_goal(point):
    """Full pushes and adversarial random actions never bring the centre closer to a wall face than
    Box2D's time-of-impact separation (the point's radius 0.1 less 5 mm); a push along each hall's
    axis reaches that hall's goal, at hall length 10 in about 10 steps as in the released env."""
    env, roll = point
    nh = env.star.num_halls
    xy, reward, goal = roll(_keys(0), _push_actions(nh))
    sd = env.star.signed_distance(xy)
    assert float(sd.min()) >= 0.09, f"the centre came {float(sd.min()):.3f} from a wall face"
    for i in range(nh):
        assert bool(jnp.any(goal[:100, i] == i)), f"push along hall {i} did not reach goal {i}"
        t = int(jnp.argmax(goal[:, i] == i))
        # hall 0's push is 1 N; the others' are up to 2/sqrt(3) N (the larger axis at 1)
        assert t + 1 == 10 if i == 0 else 9 <= t + 1 <= 10, f"push along hall {i}: goal at step {t + 1}"
        assert float(reward[t, i]) == pytest.approx(1.0 / nh)


@pytest.mark.parametrize("point", [3], indirect=True)
def test_point_72_full_pushes_never_leave_the_maze(point):
    env, _ = point
    roll = _roller(env)
    xy, _, _ = roll(_keys(2, 72), _full_pushes(2 * np.pi * np.arange(72) / 72))
    assert float(env.star.signed_distance(xy).min()) >= 0.09


def test_point_random_walk_is_the_released_one():
    """Uniform random 100-step episodes at hall length 10 (3 halls): the released Box2D env's
    statistics (benchmarks/box2d_reference: 19.9% enter a goal, median move 0.277 m per step)."""
    env = envs.make("point_star")
    roll = _roller(env)
    n = 1000
    acts = jax.random.uniform(jax.random.PRNGKey(3), (100, n, 2), minval=-1, maxval=1)
    xy, reward, goal = roll(_keys(4, n), acts)
    share = float(jnp.mean(jnp.any(goal >= 0, axis=0)))
    assert 0.17 <= share <= 0.29, share
    xy = jnp.concatenate([jnp.zeros((1, n, 2)), xy])
    move = float(jnp.median(jnp.linalg.norm(jnp.diff(xy, axis=0), axis=-1)))
    assert 0.22 <= move <= 0.34, move


def test_point_follows_box2d_trajectories():
    """The pure-JAX step against trajectories of the real Box2D env (benchmarks/box2d_reference):
    16 random episodes, and a push into a side wall then along it (the bounce, the hover off the
    wall, Coulomb friction, the end cap's corner)."""
    from envs import box2d_point

    ref = np.load(REFERENCE)
    env = envs.make("point_star", num_halls=int(ref["num_halls"]), hall_length=float(ref["hall_length"]))

    @jax.jit
    def run(x0, actions):
        def body(xv, a):
            xv = box2d_point.step(env.walls, *xv, a, env.params)
            return xv, xv
        x0 = jnp.asarray(x0, jnp.float32)
        return jax.lax.scan(body, (x0, jnp.zeros(2)), actions)[1]

    x, v = jax.vmap(run)(ref["positions"][:, 0], jnp.asarray(ref["actions"]))
    err = np.linalg.norm(np.asarray(x) - ref["positions"][:, 1:], axis=-1)       # (16, 100)
    assert err[:, :3].max() < 1e-4                        # free flight: the same integration
    assert np.median(err[:, -1]) < 0.01 and err[:, -1].max() < 0.1
    x, v = run(ref["wall_start"], jnp.asarray(ref["wall_actions"]))
    np.testing.assert_allclose(np.asarray(x), ref["wall_positions"][1:], atol=3e-3)
    np.testing.assert_allclose(np.asarray(v), ref["wall_velocities"][1:], atol=0.05)


def test_point_determinism(point):
    env, roll = point
    acts = jax.random.uniform(jax.random.PRNGKey(5), (STEPS, N_ENVS, 2), minval=-1, maxval=1)
    a, b = (np.asarray(roll(_keys(7), acts)[0]) for _ in range(2))
    c = np.asarray(roll(_keys(7), acts[:, ::-1])[0])
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_point_attributes():
    env = envs.make("point_star", num_halls=4, hall_length=5.0, obs_velocity=True)
    assert env.num_goals == 4 and env.default_episode_length == 100 and env.density_axes == (0, 1)
    (xmin, xmax), (ymin, ymax) = env.density_bounds
    assert xmax == pytest.approx(6.5) and ymax == pytest.approx(6.5) and xmin == pytest.approx(-6.5)
    assert env.observation_size == 4 and env.action_size == 2 and env.dynamics == "box2d"
    assert env.dt == pytest.approx(0.01) and env.top_speed == pytest.approx(200.0)
    np.testing.assert_allclose(env.star.goals[0], [6.5, 0.0])         # centred on the end cap's face
    s = jax.jit(env.reset)(jax.random.PRNGKey(0))
    assert s.obs.shape == (4,) and float(jnp.abs(s.obs).max()) == 0.0   # at rest at the origin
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


# ---- point_star, dynamics="mjx" (the earlier MuJoCo point) -----------------------------------
# Allowed crossing of a wall face by the MJX point's centre (measured worst case 0.026; see
# envs/point_mjx.py).
WALL_TOL = 0.05


@pytest.fixture(scope="module")
def mjx_point():
    env = envs.make("point_star", dynamics="mjx")
    return env, _roller(env)


def test_mjx_point_walls_hold_and_push_reaches_goal(mjx_point):
    env, roll = mjx_point
    nh = env.star.num_halls
    assert env.star.layout == "inscribed" and env.backend == "mjx"
    xy, reward, goal = roll(_keys(0), _push_actions(nh))
    sd = env.star.signed_distance(xy)
    assert float(sd[:, :32].min()) >= -WALL_TOL, f"push crossed a wall face by {-float(sd.min()):.3f}"
    assert float(sd[:, 32:].min()) >= -WALL_TOL, f"random crossed a wall face by {-float(sd.min()):.3f}"
    for i in range(nh):        # a push along hall i's axis reaches goal i within one 100-step episode
        assert bool(jnp.any(goal[:100, i] == i)), f"push along hall {i} did not reach goal {i}"


def test_mjx_point_random_stays_near_centre(mjx_point):
    env, roll = mjx_point
    acts = jax.random.uniform(jax.random.PRNGKey(3), (STEPS, N_ENVS, 2), minval=-1, maxval=1)
    xy, reward, goal = roll(_keys(4), acts)
    in_centre = env.star.hall_index(xy[99]) == -1
    assert float(in_centre.mean()) > 0.8
    assert float(jnp.linalg.norm(xy[99], axis=-1).mean()) < 2.0
    assert float((goal[:100] >= 0).mean()) == 0.0 and float(reward[:100].sum()) == 0.0


def test_mjx_point_dense_jacobian_same_physics(mjx_point):
    """jacobian="dense" (MuJoCo's default; ours is "sparse"): the same trajectories in free space;
    at the walls the one-iteration contact solve takes a different float path (differences ~1e-3
    at impact, which sliding along a wall then grows), so there we check what matters: walls hold
    and pushes reach the goals."""
    env, roll = mjx_point
    nh = env.star.num_halls
    dense = envs.make("point_star", dynamics="mjx", jacobian="dense")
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


def test_render(tmp_path):
    from envs.star import render
    p = render("point_star", tmp_path / "maze.png", num_halls=5)
    assert (tmp_path / "maze.png").stat().st_size > 1000 and p.endswith("maze.png")


# ---- ant_star --------------------------------------------------------------------------------
def test_ant_star_builds_steps_and_stays_inside():
    """Random actions with terminate=False (the old behaviour): done stays 0 although the torso leaves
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


@pytest.mark.parametrize("name", ["point_star", "ant_star", "fetch_table"])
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
