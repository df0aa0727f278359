"""fetch_table: physics (rest, push, pick), options, reward, goal mode, jit/vmap, trainer and Fig. 2c smoke.

The env tests share one jitted step, so the file compiles it once. The Fig. 2c smoke trains SMM
K=4 (VAE density) on fetch_table through make_train and fine-tunes it on 3 goals: one program, its
compile the file's largest cost (SAC's, the same size, is left out: SAC's K = 1 path trains in the
point_star experiments and fetch_coverage's smoke).
"""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs.fetch_table import BLOCK_REST_Z, TABLE_Z


@pytest.fixture(scope="module")
def sim():
    env = envs.make("fetch_table")
    reset, step = jax.jit(env.reset), jax.jit(env.step)

    def run(actions, state=None):
        s = reset(jax.random.key(0)) if state is None else state
        obs = []
        for a in actions:
            s = step(s, jnp.asarray(a, jnp.float32))
            obs.append(np.asarray(s.obs))
        return s, np.array(obs)

    return env, reset, step, run


def test_block_stays_on_the_table_at_rest(sim):
    env, reset, _, run = sim
    s0 = reset(jax.random.key(0))
    s, obs = run([[0, 0, 0, -1]] * 200)
    assert np.abs(obs[:, 3:6] - np.asarray(s0.obs[3:6])).max() < 0.002
    assert np.abs(obs[-1, 5] - BLOCK_REST_Z) < 0.002
    assert np.abs(obs[:, 0:3] - np.asarray(s0.obs[0:3])).max() < 0.002   # gripper holds its place
    assert float(s.metrics["block_on_table"]) == 1.0 and float(s.metrics["goal"]) == -1.0


def test_gripper_pushes_the_block(sim):
    _, _, _, run = sim
    # back off in -x, lower to the block's height with the fingers closed, push along +x
    _, obs = run([[-1, 0, 0, 1]] * 3 + [[0, 0, -1, 1]] * 6 + [[1, 0, 0, 1]] * 10 + [[0, 0, 0, 1]] * 6)
    # moved > 10 cm (measured 0.178; default XLA flags 0.181)
    assert obs[-1, 3] > 0.1
    assert abs(obs[-1, 5] - BLOCK_REST_Z) < 0.01             # still resting flat on the table


def test_gripper_picks_the_block(sim):
    _, _, _, run = sim
    # open fingers straddle the block: lower, close, lift
    _, obs = run([[0, 0, -1, -1]] * 6 + [[0, 0, 0, 1]] * 5 + [[0, 0, 1, 1]] * 6 + [[0, 0, 0, 1]] * 6)
    assert obs[-1, 5] > BLOCK_REST_Z + 0.08                  # lifted (measured +0.115)
    assert np.linalg.norm(obs[-1, 0:2] - obs[-1, 3:5]) < 0.01
    assert 0.04 < obs[-1, 6] < 0.06                          # fingers rest on the 5 cm block


@pytest.mark.parametrize("kwargs, field", [
    ({"task": "reach"}, "task"), ({"goal": (0.1,)}, "goal"), ({"goal": "x"}, "goal"),
    ({"goal_eps": 0}, "goal_eps"), ({"episode_length": 0}, "episode_length"), ({"speed": -1}, "speed"),
    ({"speed": 9.0}, "speed"), ({"block_noise": 0.5}, "block_noise"),
    ({"gripper_start": (0, 0, 2)}, "gripper_start"),
    ({"n_frames": 0}, "n_frames"), ({"iterations": 1.5}, "iterations"), ({"kv": -1}, "kv"),
    ({"friction": True}, "friction"), ({"colour": 1}, "colour")])
def test_bad_options_are_rejected(kwargs, field):
    with pytest.raises(envs.EnvError, match=field):
        envs.make("fetch_table", **kwargs)


def test_contract_attributes():
    env = envs.make("fetch_table")
    assert env.num_goals == 0 and env.default_episode_length == 50
    assert env.observation_size == 13 and env.action_size == 4
    assert tuple(env.density_axes) == (3, 4, 5) and len(env.density_bounds) == 3
    assert env.density_bounds[2][0] < BLOCK_REST_Z < env.density_bounds[2][1]
    assert envs.make("fetch_table", task="goal").num_goals == 1
    assert "fetch_table" in envs.names()


def test_reward_is_the_sum_of_the_three_terms():
    env = envs.make("fetch_table")
    obs = jnp.zeros(13).at[0:3].set(jnp.array([0.0, 0.0, 0.525])).at[3:6].set(jnp.array([0.1, 0.0, 0.425]))
    a = jnp.array([1.0, 0.0, 0.0, 0.5])
    r_goal, r_robot, r_action = env.reward_terms(obs, a)
    np.testing.assert_allclose([r_goal, r_robot, r_action], [1.0, -0.02, -1.25], rtol=1e-5)
    r, goal = env._reward_and_goal(obs, a)
    np.testing.assert_allclose(r, 1.0 - 0.02 - 1.25, rtol=1e-5)
    assert float(goal) == -1.0
    off = obs.at[3:6].set(jnp.array([0.4, 0.0, 0.025]))        # block on the floor, off the table
    assert float(env.reward_terms(off, a)[0]) == 0.0
    lifted_outside = obs.at[3:6].set(jnp.array([0.3, 0.0, 0.6]))
    assert float(env.reward_terms(lifted_outside, a)[0]) == 0.0
    assert float(env.reward_terms(obs.at[5].set(TABLE_Z + 0.2), a)[0]) == 1.0


def test_step_reward_matches_terms_and_goal_mode(sim):
    env, reset, step, _ = sim
    a = jnp.array([0.3, -0.2, 0.1, 0.0])
    s = step(reset(jax.random.key(0)), a)
    np.testing.assert_allclose(s.reward, sum(env.reward_terms(s.obs, a)), rtol=1e-5)
    g_env = envs.make("fetch_table", task="goal", goal=(0.0, 0.0))      # goal = the block's start
    r, goal = g_env._reward_and_goal(s.obs, a)
    assert float(r) == 1.0 and float(goal) == 0.0
    far = g_env.with_goal(jnp.array([0.2, 0.3, BLOCK_REST_Z]))
    r, goal = far._reward_and_goal(s.obs, a)
    assert float(r) == 0.0 and float(goal) == -1.0


def test_jit_vmap_and_traced_goals():
    env = envs.make("fetch_table", task="goal", episode_length=5)
    goals = jnp.array([[0.0, 0.0, BLOCK_REST_Z], [0.2, 0.2, BLOCK_REST_Z]])

    @jax.jit
    def rollout(goal, key):
        e = env.with_goal(goal)
        s = e.reset(key)
        s = jax.lax.fori_loop(0, 3, lambda i, s: e.step(s, jnp.zeros(4)), s)
        return s.reward, s.metrics["goal"], s.obs

    r, g, obs = jax.vmap(rollout)(goals, jax.random.split(jax.random.key(1), 2))
    np.testing.assert_array_equal(np.asarray(r), [1.0, 0.0])
    np.testing.assert_array_equal(np.asarray(g), [0.0, -1.0])
    assert obs.shape == (2, 13) and np.isfinite(np.asarray(obs)).all()


@pytest.mark.slow
def test_fig2c_smoke_experiment(tmp_path):
    from experiments import fetch_goals

    md = fetch_goals.main(["--scale", "smoke", "--env", "fetch_table", "--adaptation", "finetune",
                           "--groups", "SMM K=4", "--out", str(tmp_path)]).read_text()
    assert "PARTIAL" not in md
    assert "| SMM K=4 |" in md and "| SAC |" not in md
    assert "found ≤ 4 ep" in md
    for png in ("fetch_goals.png", "fetch_goals_scatter.png"):
        assert (tmp_path / png).stat().st_size > 1000
    raw = fetch_goals.load_raw(tmp_path / fetch_goals.RAW)     # per-seed arrays: tables merge from them
    assert list(raw) == ["SMM K=4"] and raw["SMM K=4"]["first"].shape == (1, 3)
    np.testing.assert_allclose(raw["SMM K=4"]["pz_max"], 0.25, rtol=1e-6)   # p(z) stays uniform: 1/K
    for row in fetch_goals.table_rows(raw, [4]):
        assert "| " + " | ".join(map(str, row[:2])) + " |" in md


def test_fig2c_finetuning_has_its_own_reward_scale_and_updates(capsys):
    from experiments import fetch_goals
    from smm_jax import override

    cfg = override(fetch_goals.base_config(fetch_goals.SCALES["smoke"], 1, "fetch_table"),
                   {"smm.reward_scale": 0.1})
    ft = fetch_goals.finetune_config(cfg, episodes=2)
    assert cfg.smm.reward_scale == 0.1 and ft.smm.reward_scale == fetch_goals.FINETUNE_REWARD_SCALE == 1.0
    assert ft.env.kwargs()["task"] == "goal" and ft.smm.state_entropy_coeff == 0.0
    assert fetch_goals.finetune_config(cfg, episodes=2, reward_scale=3.0).smm.reward_scale == 3.0
    assert (ft.train.updates_per_env_step == 1
            and fetch_goals.finetune_config(cfg, 2, updates=0).train.updates_per_env_step == 0)
    with pytest.raises(SystemExit):
        fetch_goals.main(["--scale", "smoke", "--finetune-reward-scale", "0"])
    assert "--finetune-reward-scale must be > 0; got 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        fetch_goals.main(["--scale", "smoke", "--finetune-updates", "-1"])
    assert "--finetune-updates must be >= 0; got -1" in capsys.readouterr().err


def test_fig2c_coverage_numbers_from_block_positions():
    from experiments import fetch_coverage

    z = 0.425
    goals = np.array([[0.1, 0.0, z], [0.0, -0.2, z]], np.float32)
    still = np.zeros((1, 4, 3)) + [0.0, 0.0, z]                      # never moves
    pushed = np.array([[[0.0, 0.0, z], [0.06, 0.0, z], [0.11, 0.0, z], [0.3, 0.3, z]]])  # 4th: off the table
    table = fetch_coverage.Table((0.0, 0.0), (-0.25, 0.25), (-0.35, 0.35), 0.05)   # fetch_table's
    c = fetch_coverage.coverage(np.concatenate([still, pushed]), goals, table)
    np.testing.assert_allclose(c["moved"][0.05], [0.0, 0.75])
    np.testing.assert_allclose(c["moved"][0.10], [0.0, 0.5])
    np.testing.assert_allclose(c["moved"][0.20], [0.0, 0.25])
    np.testing.assert_allclose(c["max"], [0.0, np.hypot(0.3, 0.3)], rtol=1e-6)
    cells = 10 * 14                                                  # the 0.5 x 0.7 m top in 5 cm cells
    np.testing.assert_allclose(c["cells"], [1 / cells, 3 / cells])  # (0, 0.06, 0.11) fall in 3 cells
    np.testing.assert_allclose(c["goals"], [0.0, 0.5])               # pushed passed 1 cm from goal 0


@pytest.mark.slow
def test_fig2c_coverage_smoke_experiment(tmp_path):
    from experiments import fetch_coverage

    md = fetch_coverage.main(["--scale", "smoke", "--env", "fetch_table", "--groups", "SAC",
                              "--out", str(tmp_path)]).read_text()
    assert "PARTIAL" not in md and "| SAC |" in md and "goals reached in training" in md
    assert "steps: the 320 transitions per seed" in md          # 2 epochs x 160 env steps, all kept
    assert (tmp_path / "fetch_coverage.png").stat().st_size > 1000
