"""smm_jax/config.py and validate.py: dotted overrides, suggestions, checks, stacking."""
import pytest

import envs
from smm_jax import ConfigError, default_config, from_dict, override
from smm_jax.config import keys, stack, to_dict


def test_override_parses_checks_and_suggests():
    cfg = default_config("two_state")
    cfg = override(cfg, {"smm.num_skills": "3", "sac.learning_rate": "1e-3", "sac.hidden": "[16, 16]",
                         "sac.action_entropy": "false", "env.episode_length": 50})
    assert cfg.smm.num_skills == 3 and cfg.sac.learning_rate == 1e-3 and cfg.sac.hidden == (16, 16)
    assert cfg.sac.action_entropy is False and cfg.env.kwargs() == {"episode_length": 50}
    with pytest.raises(ConfigError, match="did you mean 'smm.num_skills'"):
        override(cfg, {"smm.num_skill": 2})
    with pytest.raises(ConfigError, match="smm.num_skills must be an integer >= 1"):
        override(cfg, {"smm.num_skills": 0})
    with pytest.raises(ConfigError, match="train.batch_size must be <= train.buffer_capacity"):
        override(cfg, {"train.batch_size": 512, "train.buffer_capacity": 100})
    with pytest.raises(ConfigError, match="smm.num_skills must be an integer"):
        override(cfg, {"smm.num_skills": "two"})
    with pytest.raises(ConfigError, match="method must be one of"):
        default_config("two_state", method="ppo")
    assert from_dict(to_dict(cfg)) == cfg
    assert ("train.updates_per_env_step" in keys(cfg)
            and "env.start_state" in keys(cfg, envs.options("two_state")))


def test_stack_rejects_static_fields():
    cfg = default_config("two_state")
    st = stack(cfg, {"sac.learning_rate": [1e-3, 3e-4]})
    assert st.sac.learning_rate.shape == (2,) and st.smm.reward_scale.shape == (2,)
    with pytest.raises(ConfigError, match="static"):
        stack(cfg, {"smm.num_skills": [1, 2]})


def test_evaluation_keys_are_checked():
    with pytest.raises(ConfigError, match="train.eval_actions must be one of sample, mean"):
        override(default_config("point_star"), {"train.eval_actions": "greedy"})
    with pytest.raises(ConfigError, match="train.eval_episodes must be an integer >= 0"):
        override(default_config("point_star"), {"train.eval_episodes": -1})


def test_env_options_are_checked_where_the_config_meets_the_env():
    cfg = override(default_config("point_star"), {"env.hall_length": "20", "env.num_halls": 5})
    assert cfg.env.kwargs() == {"hall_length": 20.0, "num_halls": 5}    # typed like the env's defaults
    with pytest.raises(ConfigError, match=r"^unknown config key 'env.hal_length'; did you mean "
                                          r"'env.hall_length'\? "
                                          r"point_star's options: num_halls, hall_length, "):
        override(cfg, {"env.hal_length": 3})
    with pytest.raises(envs.EnvError, match="unknown env 'point_sta'"):
        override(cfg, {"env.name": "point_sta"})


def _declared():
    import dataclasses

    from smm_jax import schema

    for section in ("method",) + schema.SECTIONS:
        sub = schema.Config() if section == "method" else getattr(schema.Config(), section)
        for f in dataclasses.fields(sub):
            if section != "method" or f.name == "method":
                yield (f.name if section == "method" else f"{section}.{f.name}"), f


@pytest.mark.parametrize("key,f", [kf for kf in _declared() if kf[1].metadata["choices"]],
                         ids=lambda x: str(x)[:40])
def test_every_declared_choice_is_checked(key, f):
    """A field's choices are declared with it, and validate takes them from there."""
    for value in f.metadata["choices"]:
        if key == "method":
            continue   # a method brings its presets: default_config(env, method) is its door
        override(default_config("two_state"), {key: value})
    with pytest.raises(ConfigError, match=f"^{key} must be one of "
                                          f"{', '.join(map(str, f.metadata['choices']))}$"):
        override(default_config("two_state"), {key: "nope"})


def test_config_and_validate_import_no_env(tmp_path):
    """config and validate are plain data: with envs, mujoco and brax unimportable they build,
    override (env.* keys too, typed like the value given) and validate a Config."""
    import pathlib
    import subprocess
    import sys

    root = pathlib.Path(__file__).resolve().parents[1]
    code = f"""
import importlib.abc, sys, types
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("envs", "mujoco", "brax"):
            raise ImportError("blocked: " + name)
sys.meta_path.insert(0, Block())
# the package's __init__ imports envs (and the trainer) for the API; its config modules do not
pkg = types.ModuleType("smm_jax"); pkg.__path__ = [{str(root / "smm_jax")!r}]; sys.modules["smm_jax"] = pkg
from smm_jax import config, validate
cfg = config.override(config.Config(),
                      {{"smm.num_skills": "3", "env.hall_length": "20", "env.name": "point_star"}})
# env.name starts the env's options afresh
assert cfg.smm.num_skills == 3 and cfg.env.kwargs() == {{}}, cfg.env
cfg = config.override(cfg, {{"env.hall_length": "20"}})
assert cfg.env.kwargs() == {{"hall_length": 20}}, cfg.env
validate.validate(cfg)
try:
    config.override(cfg, {{"density.kind": "kde"}})
except validate.ConfigError as e:
    assert str(e) == "density.kind must be one of histogram, vae", e
else:
    raise SystemExit("no ConfigError")
assert not [m for m in sys.modules if m.split(".")[0] in ("envs", "mujoco", "brax")]
print("plain")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path,
                         env={**__import__("os").environ, "PYTHONPATH": str(root)})
    assert out.returncode == 0 and out.stdout.strip() == "plain", out.stderr[-2000:]


def test_docs_config_md_is_current():
    """docs/config.md is generated from the declarations: `smm-jax keys --markdown > docs/config.md`."""
    import pathlib

    from smm_jax import config

    doc = pathlib.Path(__file__).resolve().parents[1] / "docs" / "config.md"
    assert doc.read_text() == config.markdown(), "regenerate: smm-jax keys --markdown > docs/config.md"
