"""envs/point_star.py: the released Box2D point (envs/box2d_point.py) against real Box2D, and the
MJX point (envs/point_mjx.py); brax's wrappers and brax's own SAC on it."""
from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from brax.envs import training as brax_training

import envs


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


# ---- point_star, dynamics="mjx" (the MuJoCo point) --------------------------------------------
# Allowed crossing of a wall face by the MJX point's centre: soft contacts let it in a little at
# 28 m/s impacts (envs/point_mjx.py); the bound is about twice the worst crossing, off the noise.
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


# ---- brax's own SAC runs on point_star -------------------------------------------------------
@pytest.mark.slow
def test_brax_sac_runs_on_point_star(monkeypatch):
    from brax.training.agents.sac import train as sac

    # not in the installed jax; brax's SAC calls it
    def device_put_replicated(tree, devices):
        return jax.device_put(jax.tree.map(lambda x: jnp.stack([x] * len(devices)), tree), devices[0])
    monkeypatch.setattr(jax, "device_put_replicated", device_put_replicated, raising=False)

    env = envs.make("point_star")
    # num_evals=1: the same training (one epoch after the prefill) and one evaluation after it; 2
    # would add an evaluation before training, which brax compiles separately
    make_policy, params, metrics = sac.train(
        environment=env, num_timesteps=1000, episode_length=100, num_envs=8, num_eval_envs=4,
        batch_size=32, min_replay_size=200, max_replay_size=5000, grad_updates_per_step=1,
        num_evals=1, seed=0)
    assert "eval/episode_reward" in metrics and np.isfinite(float(metrics["eval/episode_reward"]))
    policy = make_policy(params, deterministic=True)
    a, _ = policy(jnp.zeros(2), jax.random.PRNGKey(0))
    assert a.shape == (2,)


def test_four_impacts_per_step_leave_random_episodes_as_with_boxes_eight():
    """Box2D sub-steps a body up to 8 times per step (b2_maxSubSteps); ours resolves 4 impacts and
    drops the rest of the step. Under uniform random actions (the most bouncing a policy does near
    the start) no step of 300 episodes at hall 10 meets a 5th impact: 8 give the same trajectories."""
    import functools

    from envs import box2d_point

    env = envs.make("point_star", hall_length=10.0)
    acts = jax.random.uniform(jax.random.key(0), (100, 300, 2), minval=-1, maxval=1)

    @functools.partial(jax.jit, static_argnums=0)
    def roll(m):
        step = jax.vmap(lambda x, v, a: box2d_point.step(env.walls, x, v, a, env.params, max_impacts=m))

        def body(c, a):
            x, v = step(*c, a)
            return (x, v), x
        zeros = jnp.zeros((300, 2))
        return jax.lax.scan(body, (zeros, zeros), acts)[1]
    xs4, xs8 = np.asarray(roll(4)), np.asarray(roll(8))
    assert np.abs(xs4).max() > 5.0                       # the episodes do reach the walls and halls
    np.testing.assert_array_equal(xs4, xs8)
