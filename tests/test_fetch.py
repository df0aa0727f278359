"""fetch: gym's Fetch pick-and-place model in MJX (envs/fetch.py); skipped without gymnasium-robotics.

Fast tests: the model edits, the missing-extra error, options, reward terms, off-table test, goals.
Physics tests (slow: one vmapped 50-step rollout of 8 episodes shares a single compile, which
dominates their time): the block rests, a scripted push moves it, the off-table termination
fires, random episodes mostly keep the block on the table.
"""
import builtins

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("gymnasium_robotics")

import envs
from envs import fetch as F
from envs import fetch_model

T = 50


@pytest.fixture(scope="module")
def env():
    return envs.make("fetch")


def test_a_plain_jit_gets_the_cpu_flag_when_the_env_is_built_before_jax_starts(monkeypatch):
    """Before the backends start, building the env adds the flag to XLA_FLAGS (brax code's plain
    jax.jit then compiles with it); a flag the user set stays; after they started, a warning."""
    from jax._src import lib, xla_bridge
    monkeypatch.setattr(lib, "version", (0, 10, 2))   # an XLA with CPU_FLAG, whichever jaxlib runs this
    monkeypatch.setattr(xla_bridge, "backends_are_initialized", lambda: False)
    monkeypatch.setenv("XLA_FLAGS", "--xla_dump_to=/tmp/x")
    assert fetch_model.cpu_flag_for_plain_jit()
    assert fetch_model.os.environ["XLA_FLAGS"] == "--xla_dump_to=/tmp/x " + fetch_model.CPU_FLAG
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=true")
    assert not fetch_model.cpu_flag_for_plain_jit()
    assert fetch_model.os.environ["XLA_FLAGS"] == "--xla_cpu_use_fusion_emitters=true"
    monkeypatch.setattr(xla_bridge, "backends_are_initialized", lambda: True)
    monkeypatch.delenv("XLA_FLAGS")
    with pytest.warns(UserWarning, match="build the env first or set XLA_FLAGS"):
        assert not fetch_model.cpu_flag_for_plain_jit()
    assert "XLA_FLAGS" not in fetch_model.os.environ


def test_a_jaxlib_without_the_flag_gets_the_extra_option_and_no_compiler_options(monkeypatch):
    """jaxlib 0.11.1 on has no xla_cpu_use_fusion_emitters (XLA aborts on it in XLA_FLAGS, a compile
    fails on it as an option): the env puts the backend extra option in XLA_FLAGS instead, and no
    compiler options; a jaxlib up to 0.11.0 gets CPU_FLAG and COMPILER_OPTIONS."""
    from jax._src import lib, xla_bridge
    monkeypatch.setattr(xla_bridge, "backends_are_initialized", lambda: False)
    for version, flag, options in (((0, 11, 0), fetch_model.CPU_FLAG, fetch_model.COMPILER_OPTIONS),
                                   ((0, 11, 2), fetch_model.CPU_FLAG_NEW, None)):
        monkeypatch.setattr(lib, "version", version)
        monkeypatch.setenv("XLA_FLAGS", "")
        assert fetch_model.cpu_flag_for_plain_jit() and fetch_model.os.environ["XLA_FLAGS"] == flag
        assert fetch_model.cpu_compiler_options() == options               # the tests run on the CPU
    monkeypatch.setenv("XLA_FLAGS", "--xla_backend_extra_options=xla_cpu_disable_new_fusion_emitters=false")
    assert not fetch_model.cpu_flag_for_plain_jit()                        # the user's stays
    assert "xla_cpu_use_fusion_emitters" not in fetch_model.os.environ["XLA_FLAGS"]


def test_no_flag_where_jax_will_not_run_on_the_cpu_and_xla_takes_the_flag_it_gets(tmp_path):
    """A fresh process (backends not started): JAX_PLATFORMS naming another platform first, or an
    accelerator plugin installed (a module under jax_plugins), gets no flag; on the CPU the flag the
    env adds is one that the installed XLA takes (a jax op after it runs: XLA aborts on an unknown one)."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    (tmp_path / "jax_plugins" / "fake_gpu").mkdir(parents=True)
    (tmp_path / "jax_plugins" / "fake_gpu" / "__init__.py").write_text("")
    code = f"""
import json, os, sys
import jax
from envs import fetch_model as fm
out = {{}}
for platforms in ("cuda", "tpu,cpu", "cpu,cuda", "plugin"):
    os.environ["XLA_FLAGS"] = ""
    if platforms == "plugin":
        sys.path.insert(0, {str(tmp_path)!r})
    jax.config.update("jax_platforms", None if platforms == "plugin" else platforms)
    out[platforms] = [fm.cpu_flag_for_plain_jit(), os.environ["XLA_FLAGS"]]
    sys.path[:] = [p for p in sys.path if p != {str(tmp_path)!r}]
jax.config.update("jax_platforms", "cpu")
os.environ["XLA_FLAGS"] = ""
out["ran"] = [fm.cpu_flag_for_plain_jit(), os.environ["XLA_FLAGS"]]
out["sum"] = float(jax.numpy.ones(3).sum())
print(json.dumps(out))
"""
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_PLATFORMS")}
    root = str(Path(__file__).resolve().parent.parent)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [root, env.get("PYTHONPATH")]))
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    flag = fetch_model.CPU_FLAG if fetch_model.xla_has_flag() else fetch_model.CPU_FLAG_NEW
    assert out == {"cuda": [False, ""], "tpu,cpu": [False, ""], "cpu,cuda": [True, flag],
                   "plugin": [False, ""], "ran": [True, flag], "sum": 3.0}


def test_model_edits_leave_only_fingers_block_table_floor_colliding():
    import mujoco
    from mujoco import mjx

    m = fetch_model.fetch_spec().compile()
    colliding = {m.geom(i).name for i in range(m.ngeom) if m.geom_contype[i] or m.geom_conaffinity[i]}
    assert colliding == {"robot0:r_gripper_finger_link", "robot0:l_gripper_finger_link", "object0", "table0",
                         "floor0"}
    assert m.nmesh == 18 and m.nmocap == 1 and m.neq == 1 and m.opt.timestep == 0.002   # arm kept as shipped
    mjx.put_model(m)                                                # MJX takes it
    with pytest.raises(NotImplementedError):                        # ... and would not take the shipped one
        mjx.put_model(mujoco.MjModel.from_xml_path(fetch_model.model_path()))


def test_missing_package_names_the_extra(monkeypatch):
    real = builtins.__import__

    def fake(name, *a, **k):
        if name.startswith("gymnasium_robotics"):
            raise ImportError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", fake)
    with pytest.raises(envs.EnvError, match=r"pip install -e '\.\[fetch\]'") as e:
        envs.make("fetch")
    assert "\n" not in str(e.value)


def test_options_are_checked():
    for bad in ({"task": "pick"}, {"reward": "x"}, {"distance_threshold": 0}, {"init_object_pos": "left"},
                {"terminate_upon_failure": 1}, {"timestep": 0}):
        with pytest.raises(envs.EnvError, match=next(iter(bad))):
            envs.make("fetch", **bad)


def test_timestep_option_sets_the_physics_step_and_keeps_the_env_step():
    env = envs.make("fetch", timestep=0.004, n_frames=10)
    assert env.sys.mj_model.opt.timestep == pytest.approx(0.004) and env.dt == pytest.approx(0.04)
    from benchmarks.fetch_solver import parse_variant
    assert parse_variant("dt4=10,10,1e-8,4,timestep=0.004,n_frames=10") == ("dt4", {
        "iterations": 10, "ls_iterations": 10, "tolerance": 1e-8, "max_contact_points": 4,
        "timestep": 0.004, "n_frames": 10})
    assert parse_variant("b=20,20,1e-6") == ("b", {"iterations": 20, "ls_iterations": 20, "tolerance": 1e-6})


def test_contract_and_reset(env):
    assert "fetch" in envs.names() and env.observation_size == 25 and env.action_size == 4
    assert env.num_goals == 0 and env.default_episode_length == 50 and env.density_axes == (3, 4, 5)
    assert abs(float(env.dt) - 0.04) < 1e-6
    s = env.reset(jax.random.key(0))
    assert s.obs.shape == (25,)
    np.testing.assert_allclose(s.obs[0:3], [1.342, 0.749, 0.535], atol=2e-3)    # gym's initial grip position
    np.testing.assert_allclose(s.obs[3:6], [1.3, 0.73, 0.425], atol=2e-3)       # block at the table centre
    assert float(s.metrics["goal"]) == -1.0 and float(s.metrics["block_on_table"]) == 1.0


def test_released_reward_terms(env):
    obs = jnp.zeros(25).at[0:3].set(jnp.array([1.3, 0.73, 0.48])).at[3:6].set(jnp.array([1.3, 0.73, 0.425]))
    a = jnp.array([1.0, 0.0, 0.0, 1.0])
    t = env.reward_terms(obs, a)
    assert float(t["object_gripper_indicator"]) == pytest.approx(0.1)
    assert float(t["action_penalty"]) == pytest.approx(-0.2)
    assert float(t["object_off_table"]) == 0.0
    far = obs.at[3:6].set(jnp.array([1.3, 0.73, 0.1]))          # on the floor
    assert float(env.reward_terms(far, a)["object_off_table"]) == -20.0
    assert float(env.reward_terms(far, a)["object_gripper_indicator"]) == 0.0
    paper = envs.make("fetch", reward="paper").reward_terms(obs, a)
    assert float(paper["r_goal"]) == 1.0 and float(paper["r_action"]) == pytest.approx(-2.0)
    assert float(paper["r_robot"]) == pytest.approx(-0.055 ** 2, rel=1e-4)


def test_off_table_region():
    on = np.array([[1.3, 0.73, 0.425], [1.01, 0.35, 0.421]])
    off = np.array([[1.3, 0.73, 0.41], [0.99, 0.73, 0.43], [1.61, 0.73, 0.43], [1.3, 0.33, 0.43],
                    [1.3, 1.13, 0.43]])
    assert (np.asarray(F.Fetch.off_table(jnp.asarray(on))) == 0).all()
    assert (np.asarray(F.Fetch.off_table(jnp.asarray(off))) == 1).all()


def test_goals_uniform_on_table_and_goal_fires_within_threshold(env):
    g = jax.vmap(env.sample_goal)(jax.random.split(jax.random.key(1), 2000))
    assert ((g[:, 0] >= 1.1).all() and (g[:, 0] <= 1.5).all()
            and (g[:, 1] >= 0.44).all() and (g[:, 1] <= 1.02).all())
    assert (g[:, 2] == F.TABLE_HEIGHT).all() and float(g[:, 0].std()) > 0.1
    genv = envs.make("fetch", task="goal")
    assert genv.num_goals == 1 and not genv.terminate and env.terminate
    np.testing.assert_allclose(genv.goal, F.TEST_GOAL)
    block = jnp.array([1.3, 0.73, 0.425])
    obs = jnp.zeros(25).at[3:6].set(block)
    for shift, inside in ((0.09, True), (0.11, False)):
        e = genv.with_goal(block + jnp.array([shift, 0.0, 0.0]))
        assert bool(e.in_goal(block)) == inside
        assert float(e.reward_terms(obs, jnp.zeros(4))["object_goal_indicator"]) == float(inside)
        assert float(e._metrics(obs)["goal"]) == (0.0 if inside else -1.0)


def test_fig2c_goals_the_block_holds_at_its_start_are_drawn_again():
    """The release's goal sampler draws again while the block at reset is within the threshold; the
    first n draws are the goals without the redraw, and a fair share of them hold at the start."""
    from experiments import fetch_goals

    genv = envs.make("fetch", task="goal")
    kept, kept_rejected = fetch_goals.goals_of(genv, 200, redraw=False)
    goals, rejected = fetch_goals.goals_of(genv, 200)
    held = fetch_goals.solved_at_start(genv, kept)
    assert kept_rejected == 0 and 0.05 < held.mean() < 0.4, held.mean()
    assert goals.shape == (200, 3) and not fetch_goals.solved_at_start(genv, goals).any()
    np.testing.assert_array_equal(goals[:200 - int(held.sum())], kept[~held])   # same draws, in order
    assert rejected >= held.sum()


# ---- physics: one compiled rollout ---------------------------------------------------------------

def _push_actions():
    """Open loop: close the fingers, go to the block's +y side, down to its height, push along -y."""
    a = [[-0.8, 1, 0, -1], [-0.2, 0.4, 0, -1]] + [[0, 0, 0, -1]] * 4 + [[0, 0, -1, -1]] * 3
    a += [[0, 0, -0.4, -1]] + [[0, 0, 0, -1]] * 2 + [[0, -1, 0, -1]] * 6
    return np.array(a + [[0, 0, 0, -1]] * (T - len(a)), np.float32)


@pytest.fixture(scope="module")
def rollouts(env):
    """8 episodes of T steps: 0 still, 1 push, 2 block placed over the table's corner, 3-7 random."""
    off_env = envs.make("fetch", init_object_pos="off_table")
    center, corner = env.reset(jax.random.key(0)), off_env.reset(jax.random.key(0))
    starts = [center, center, corner] + [center] * 5
    starts = jax.tree.map(lambda *x: jnp.stack(x), *starts)
    acts = np.zeros((8, T, 4), np.float32)
    acts[1] = _push_actions()
    acts[3:] = np.random.default_rng(0).uniform(-1, 1, (5, T, 4))

    def episode(s, actions):
        def f(s, a):
            s = env.step(s, a)
            return s, (s.obs, s.reward, s.done)
        return jax.lax.scan(f, s, actions)[1]

    obs, rew, done = jax.jit(jax.vmap(episode))(starts, jnp.asarray(acts))
    return np.asarray(obs), np.asarray(rew), np.asarray(done)


@pytest.mark.slow
def test_block_rests_on_the_table(rollouts):
    obs, rew, done = rollouts
    # batched (vmap) float32 MJX lets the resting block creep a few mm in 50 steps (envs/fetch.py)
    assert np.abs(obs[0, :, 3:5] - [1.3, 0.73]).max() < 0.01 and np.abs(obs[0, :, 5] - 0.425).max() < 2e-3
    assert np.abs(obs[0, :, 0:3] - obs[0, 0, 0:3]).max() < 0.01      # the arm holds its place (sags ~6 mm)
    assert (done[0] == 0).all() and np.allclose(rew[0], 0.0)          # no off-table, gripper 11 cm away


@pytest.mark.slow
def test_scripted_push_moves_the_block(rollouts):
    obs, _, done = rollouts
    moved = np.linalg.norm(obs[1, -1, 3:5] - [1.3, 0.73])
    assert moved > 0.05, moved
    assert obs[1, -1, 4] < 0.73 - 0.05 and abs(obs[1, -1, 5] - 0.425) < 5e-3 and (done[1] == 0).all()


@pytest.mark.slow
def test_off_table_termination_fires(rollouts):
    obs, rew, done = rollouts
    assert done[2, 0] == 0 and done[2].any()                     # starts on, falls off
    k = int(np.argmax(done[2]))
    assert obs[2, k, 5] < F.TABLE_HEIGHT and rew[2, k] <= -20.0 + 1e-6


@pytest.mark.slow
def test_random_episodes_mostly_keep_the_block_on_the_table(rollouts):
    obs, _, done = rollouts
    kept = (done[3:] == 0).all(1)
    assert kept.mean() >= 0.8, kept


@pytest.mark.slow
def test_fig2c_smoke_on_fetch_with_the_released_test_protocol(tmp_path):
    """experiments.fetch_goals' defaults: the fetch env, trained, then the posterior search (no
    updates) on goals from the release's prior; the table, plots and per-seed arrays are written."""
    from experiments import fetch_goals

    md = fetch_goals.main(["--scale", "smoke", "--groups", "SMM K=4", "--out", str(tmp_path)]).read_text()
    assert "PARTIAL" not in md and "| SMM K=4 |" in md and "the released test protocol" in md
    assert "| SMM K=4 + HA |" in md and "drawn again" in md   # both test policies, from the same agents
    raw, goals = fetch_goals.load_raw(tmp_path / fetch_goals.RAW, with_goals=True)
    assert list(raw) == ["SMM K=4", "SMM K=4 + HA"]
    assert goals.shape == (fetch_goals.SCALES["smoke"]["goals"], 3)     # so runs made apart merge
    np.testing.assert_array_equal(raw["SMM K=4"]["r_env"], raw["SMM K=4 + HA"]["r_env"])
    first, pz = raw["SMM K=4"]["first"], raw["SMM K=4"]["pz_max"]
    E = fetch_goals.SCALES["smoke"]["episodes"]
    assert first.shape == pz.shape == (1, fetch_goals.SCALES["smoke"]["goals"])
    assert ((first >= 1) & (first <= E + 1)).all()
    assert ((pz >= 0.25 - 1e-6) & (pz <= 1.0)).all()      # a distribution over K = 4 skills
    for png in ("fetch_goals.png", "fetch_goals_scatter.png"):
        assert (tmp_path / png).stat().st_size > 1000
