"""smm_jax.config_file: TOML, YAML and JSON files with the same content give the same dotted keys
and the same config (nested sections and dotted keys alike); every mistake is a one-line
ConfigError naming the file, and a bad ``--set`` pair names the pair."""
import json

import pytest

from smm_jax import ConfigError, default_config, override, to_dict
from smm_jax.config_file import load_config_file, parse_sets

TOML = """\
method = "sac"
"train.num_envs" = 4
train.batch_size = 32
[sac]
hidden = [16, 16]
learning_rate = 1e-3
learn_alpha = true
[env]
episode_length = 50
"""
# YAML 1.1 reads 1e-3 (no dot) as a string; the config turns it into the float its field holds
YAML = """\
method: sac
train.num_envs: 4
train: {batch_size: 32}
sac:
  hidden: [16, 16]
  learning_rate: 1e-3
  learn_alpha: true
env.episode_length: 50
"""
JSON = json.dumps({"method": "sac", "train": {"num_envs": 4, "batch_size": 32},
                   "sac": {"hidden": [16, 16], "learning_rate": 1e-3, "learn_alpha": True},
                   "env.episode_length": 50})
FLAT = {"method": "sac", "train.num_envs": 4, "train.batch_size": 32, "sac.hidden": [16, 16],
        "sac.learning_rate": 1e-3, "sac.learn_alpha": True, "env.episode_length": 50}


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_bytes(text.encode() if isinstance(text, str) else text)
    return p


def test_the_three_formats_give_the_same_keys_and_config(tmp_path):
    flats = {name: load_config_file(_write(tmp_path, name, text))
             for name, text in (("c.toml", TOML), ("c.yaml", YAML), ("c.yml", YAML), ("c.JSON", JSON))}
    assert flats["c.toml"] == flats["c.JSON"] == FLAT
    assert flats["c.yaml"] == flats["c.yml"] == {**FLAT, "sac.learning_rate": "1e-3"}
    configs = [to_dict(override(default_config("two_state"), f)) for f in flats.values()]
    assert all(c == configs[0] for c in configs)
    c = configs[0]
    assert (c["method"], c["train.num_envs"], c["sac.hidden"], c["sac.learning_rate"],
            c["sac.learn_alpha"]) == \
        ("sac", 4, [16, 16], 1e-3, True)
    assert c["env.episode_length"] == 50


def test_an_empty_file_is_no_keys(tmp_path):
    for name, text in (("e.toml", ""), ("e.yaml", ""), ("n.yaml", "null\n"), ("e.json", "{}")):
        assert load_config_file(_write(tmp_path, name, text)) == {}


@pytest.mark.parametrize("name, text, expect", [
    ("bad.toml", "[smm\nnum_skills = 3", "malformed TOML"),
    ("bad.yaml", "smm: {num_skills: [1, 2\n", "malformed YAML"),
    ("bad.json", '{"smm.num_skills": 3,}', "malformed JSON"),
    ("list.yaml", "- 1\n- 2\n", "expected a table of config keys, got a list"),
    ("str.json", '"smm"', "expected a table of config keys, got a str"),
    ("latin1.toml", b'method = "s\xe9c"\n', "not UTF-8 text"),
    ("cfg.ini", "[smm]\nnum_skills=3\n", "unknown format '.ini'; use .toml, .yaml or .json"),
    ("noext", "{}", "unknown format '(no suffix)'"),
    ("unsafe.yaml", "x: !!python/object/apply:os.system ['true']\n", "malformed YAML"),   # safe loader only
])
def test_a_bad_file_is_one_line_naming_it(tmp_path, name, text, expect):
    p = _write(tmp_path, name, text)
    with pytest.raises(ConfigError) as e:
        load_config_file(p)
    msg = str(e.value)
    assert msg.startswith(f"--config {p}: ") and expect in msg and "\n" not in msg


def test_an_unreadable_file_names_it(tmp_path):
    for p in (tmp_path / "missing.toml", tmp_path / "dir.yaml"):
        if p.suffix == ".yaml":
            p.mkdir()
        with pytest.raises(ConfigError, match=f"^--config {p}: cannot read"):
            load_config_file(p)


def test_a_wrong_key_from_a_file_is_named_by_the_config(tmp_path):
    flat = load_config_file(_write(tmp_path, "typo.toml", "[smm]\nnum_skils = 3\n"))
    assert flat == {"smm.num_skils": 3}
    with pytest.raises(ConfigError, match="'smm.num_skils'; did you mean 'smm.num_skills'"):
        override(default_config("two_state"), flat)


def test_set_pairs():
    assert parse_sets(["smm.num_skills=8", " sac.hidden =[16, 16]", "env.name=a=b", "x="]) == \
        {"smm.num_skills": "8", "sac.hidden": "[16, 16]", "env.name": "a=b", "x": ""}
    assert parse_sets([]) == parse_sets(None) == {}
    for bad in ("train.seed", "=3", " =3"):
        with pytest.raises(ConfigError, match=f"^--set {bad!r}: expected key=value"):
            parse_sets(["smm.num_skills=2", bad])
