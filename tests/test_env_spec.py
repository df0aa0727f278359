"""smm_jax.env_spec and brax's envs in the trainer: what an env that knows nothing of smm-jax
needs from the config (a stock brax env's episode length: brax's default), the one-line errors
when it is missing, and SAC / SMM trained on a stock brax env from the API and from the CLI."""
import json
import logging

import jax
import numpy as np
import pytest
from brax import envs as brax_envs

import envs
from smm_jax import default_config, make_train, override
from smm_jax.cli import main
from smm_jax.config import ConfigError
from smm_jax import env_spec
from smm_jax.env_spec import spec_of

SMALL = {"train.total_env_steps": 512, "train.steps_per_epoch": 256, "train.num_envs": 4,
         "train.learning_starts": 128, "train.batch_size": 32, "train.updates_per_env_step": 0.25,
         "sac.hidden": (32, 32), "smm.disc_hidden": (32, 32)}
HIST = {"smm.num_skills": 2, "density.axes": (0,), "density.bounds": ((-1.0, 1.0),),
        "density.bin_width": 0.25}


@pytest.fixture(scope="module")
def pendulum():
    return brax_envs.get_environment("inverted_pendulum", backend="mjx")


def test_brax_registry_names_options_and_near_misses():
    assert "brax:inverted_pendulum" in envs.brax_names() and "brax:point_star" not in envs.brax_names()
    opts = envs.options("brax:ant")
    assert opts["backend"] == "mjx" and opts["episode_length"] == 1000 and "ctrl_cost_weight" in opts
    env = envs.make("brax:inverted_pendulum", episode_length=50)
    assert env.default_episode_length == 50 and env.observation_size == 4
    with pytest.raises(envs.EnvError, match="did you mean 'brax:inverted_pendulum'"):
        envs.env_class("inverted_pendulum")
    with pytest.raises(envs.EnvError, match="unknown option 'episode_lenght'.*did you mean 'episode_length'"):
        envs.make("brax:inverted_pendulum", episode_lenght=5)
    cfg = default_config("brax:hopper", method="sac")
    assert (override(cfg, {"env.terminate_when_unhealthy": False}).env.kwargs()
            == {"terminate_when_unhealthy": False})


def test_our_envs_declare_everything_and_stock_brax_envs_take_it_from_the_config(pendulum):
    spec = spec_of(default_config("point_star"), envs.make("point_star"))
    assert (spec.episode_length, spec.num_goals, spec.axes) == (100, 3, (0, 1)) and spec.grid is not None
    sac = override(default_config("point_star", method="sac"), {"env.episode_length": 200})
    spec = spec_of(sac, pendulum)
    assert (spec.episode_length, spec.num_goals, spec.axes, spec.grid) == (200, 0, (0, 1, 2, 3), None)
    spec = spec_of(override(sac, HIST), pendulum)
    assert spec.axes == (0,) and spec.grid.shape == (8,)
    vae = override(sac, {"smm.num_skills": 2, "method": "smm", "density.kind": "vae"})
    assert spec_of(vae, pendulum).grid is None   # the VAE needs no bounds


def test_a_vae_on_axes_without_bounds_keeps_the_envs_grid_for_the_visit_counts():
    """q on axes the env has no bounds for (Fetch: the whole observation) still counts visits, and the
    count bonus bins, on the env's own grid; a histogram q there has no grid and says so."""
    env = envs.make("point_star")
    env.density_axes, env.density_bounds = (0,), env.density_bounds[:1]
    vae = override(default_config("point_star", "smm"), {"density.kind": "vae", "density.axes": (0, 1)})
    spec = spec_of(vae, env)
    assert spec.axes == (0, 1) and spec.grid.axes == (0,)
    assert spec_of(override(vae, {"density.axes": (0,)}), env).grid.axes == (0,)
    with pytest.raises(ConfigError, match="density.kind=histogram needs density.bounds"):
        spec_of(override(vae, {"density.kind": "histogram"}), env)


def test_a_stock_brax_env_without_an_episode_length_runs_brax_default_and_says_so_once(
        pendulum, monkeypatch, caplog):
    """As ``--env brax:NAME`` does: an env of brax's registry that declares no episode length gets
    brax's training default, 1000 steps; the log says so once. The config's key still wins."""
    monkeypatch.setattr(env_spec, "_told_default_length", set())
    cfg = override(default_config("point_star", method="sac"), SMALL)
    with caplog.at_level(logging.WARNING, logger="smm_jax.env_spec"):
        train = make_train(cfg, pendulum)
        assert train.spec.episode_length == 1000 == envs.BRAX_EPISODE_LENGTH
        assert spec_of(cfg, pendulum).episode_length == spec_of(cfg, pendulum).episode_length == 1000
    said = [r.getMessage() for r in caplog.records if "declares no episode length" in r.getMessage()]
    assert said == ["InvertedPendulum declares no episode length: using brax's training default, 1000 steps "
                    "(set env.episode_length to change it)"]
    assert spec_of(override(cfg, {"env.episode_length": 30}), pendulum).episode_length == 30
    assert (envs.brax_episode_length(pendulum) == 1000
            and envs.brax_episode_length(envs.make("two_state")) is None)


def test_an_env_that_is_not_brax_and_declares_no_episode_length_is_one_line():
    env = envs.make("two_state")
    del env.default_episode_length
    cfg = override(default_config("two_state"), {"train.total_env_steps": 64, "train.steps_per_epoch": 32,
                                                 "train.learning_starts": 32, "train.batch_size": 8})
    with pytest.raises(ConfigError, match="^TwoState declares no episode length and is not one of brax's "
                                          "registered "
                                          "envs .*; set env.episode_length to an integer >= 1") as e:
        make_train(cfg, env)
    assert "\n" not in str(e.value)
    assert make_train(override(cfg, {"env.episode_length": 7}), env).spec.episode_length == 7


@pytest.mark.parametrize("updates, expect", [
    ({"env.episode_length": 100}, "density.kind=histogram needs density.bounds.*set density.axes"),
    ({"env.episode_length": 100, "density.axes": (7,)}, "density.axes must be indices < InvertedPendulum's "
                                                        "observation size 4"),
    ({"env.episode_length": 100, "density.axes": (0, 1), "density.bounds": ((-1, 1),)},
     "density.bounds must"),
    ({"env.episode_length": 100, "bonus.kind": "count", "density.kind": "vae"},
     "bonus.kind=count needs density.bounds"),
])
def test_a_missing_value_is_one_line_before_anything_compiles(pendulum, updates, expect):
    cfg = override(default_config("point_star"), {**SMALL, "smm.num_skills": 2}, validate_now=False)
    with pytest.raises(ConfigError, match=expect) as e:
        make_train(override(cfg, updates, validate_now=False), pendulum)
    assert "\n" not in str(e.value)


def test_bounds_are_checked_as_config():
    with pytest.raises(ConfigError, match=r"density.bounds must be a list of \[lo, hi\] pairs with lo < hi"):
        override(default_config("point_star"), {"density.bounds": [[1, -1], [0, 1]]})
    with pytest.raises(ConfigError, match="one \\[lo, hi\\] per axis of density.axes"):
        override(default_config("point_star"), {"density.axes": [0, 1], "density.bounds": [[0, 1]]})


def test_sac_and_smm_train_on_a_stock_brax_env(pendulum):
    base = override(default_config("point_star", method="sac"), {**SMALL, "env.episode_length": 100})
    for cfg in (base, override(base, {"method": "smm", **HIST, "smm.state_entropy_coeff": 1.0,
                                      "smm.latent_conditional_entropy_coeff": 1.0,
                                      "smm.latent_entropy_coeff": 1.0})):
        ts, m = jax.jit(make_train(cfg, pendulum))(jax.random.key(0))
        assert m["updates"].tolist() == [32, 64] and m["goal_hits"].shape == (2, 0)
        for k in ("critic_loss", "actor_loss", "episode_return", "reward", "disc_loss"):
            assert np.all(np.isfinite(np.asarray(m[k]))), k
        assert float(m["episodes"].sum()) > 0          # the pendulum falls: episodes end early
        if cfg.smm.num_skills == 2:
            assert float(ts.visits.counts.sum()) == 512 and float(m["disc_loss"][-1]) > 0
            assert float(m["reward_state_entropy"][-1]) > 0      # -log q(s|z) of the histogram
        else:
            assert ts.visits is None


def test_cli_trains_a_brax_env(tmp_path, capsys):
    out = tmp_path / "run"
    sets = [f"{k}={json.dumps(list(v) if isinstance(v, tuple) else v)}" for k, v in SMALL.items()
            if k != "train.total_env_steps"]
    argv = ["train", "--env", "brax:inverted_pendulum", "--set", "density.axes=[0]", "--set",
            "density.bounds=[[-1,1]]",
            "--set", "smm.num_skills=2", "--set", "density.bin_width=0.25", "--steps", "512", "--out",
            str(out)]
    assert main(argv + sum((["--set", s] for s in sets), [])) == 0
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and all(np.isfinite(r["critic_loss"]) for r in rows)
    assert (out / "heatmap.png").exists() and json.loads((out / "config.json").read_text())["env.name"] == \
        "brax:inverted_pendulum"
    assert main(["train", "--env", "brax:inverted_pendulum", "--set", "smm.num_skills=2", "--steps", "2000",
                 "--out", str(tmp_path / "bad")]) == 2
    assert "needs density.bounds" in capsys.readouterr().err


def test_an_envs_compiler_options_reach_every_program_that_holds_it(monkeypatch):
    """An env's ``compiler_options`` go to XLA for the trainer's programs (the CLI's Runner, the
    experiments' engine): an option XLA does not know fails the compile, naming it."""
    from experiments import engine
    from smm_jax.runner import Runner

    cfg = override(default_config("two_state", "smm"),
                   {"train.total_env_steps": 64, "train.steps_per_epoch": 32,
                                                             "train.learning_starts": 32,
                    "train.batch_size": 8})
    env = envs.make("two_state")
    assert spec_of(cfg, env).compiler_options is None and make_train(cfg, env).compiler_options is None
    env.compiler_options = {"xla_no_such_option_here": True}
    train = make_train(cfg, env)
    assert train.compiler_options == {"xla_no_such_option_here": True}
    for seeds in ([0], [0, 1]):
        runner = Runner(train, seeds)
        with pytest.raises(Exception, match="xla_no_such_option_here"):
            runner.init(runner.keys)
    monkeypatch.setattr(engine, "make_env", lambda cfg: env)
    with pytest.raises(Exception, match="xla_no_such_option_here"):
        engine.prepare(cfg, {"SMM": {}}, seeds=1)


def test_fetch_compiles_with_the_cpu_fusion_emitters_off_and_d_sees_the_whole_observation():
    pytest.importorskip("gymnasium_robotics")
    from envs import fetch

    cfg = default_config("fetch", "smm")
    train = make_train(cfg)
    assert train.compiler_options == fetch.COMPILER_OPTIONS == {"xla_cpu_use_fusion_emitters": False}
    # q(s|z) and d(z|s) on the whole observation (the release's), the visit counts on the block xyz
    assert train.spec.axes == cfg.smm.disc_axes == tuple(range(25)) and train.spec.grid.axes == (3, 4, 5)
