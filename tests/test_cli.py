"""The smm-jax CLI: train / eval / plot / envs on two_state with tiny budgets, resume equality, the
NaN stop, and every bad input (one line on stderr, exit 2, nothing on disk lost)."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from smm_jax import cli
from smm_jax.cli.train import build_config
from smm_jax.runner import Hooks, Runner
from smm_jax.runs import MetricsLog, read_metrics

TINY = ["--env", "two_state", "--set", "train.total_env_steps=2560", "--set", "train.steps_per_epoch=512",
        "--set", "train.learning_starts=512", "--set", "sac.hidden=[32,32]", "--set",
        "smm.disc_hidden=[32,32]",
        "--set", "train.updates_per_env_step=0.125", "--checkpoint-every", "2", "--quiet"]


@pytest.fixture(scope="session", autouse=True)
def compile_cache(tmp_path_factory):
    """One persistent XLA cache for the session: runs of the same config compile once."""
    d = tmp_path_factory.mktemp("xla")
    old = os.environ.get("SMM_JAX_COMPILE_CACHE")
    os.environ["SMM_JAX_COMPILE_CACHE"] = str(d)
    yield d
    if old is None:
        os.environ.pop("SMM_JAX_COMPILE_CACHE", None)
    else:
        os.environ["SMM_JAX_COMPILE_CACHE"] = old


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """An uninterrupted 4-epoch run, checkpoints every 2 epochs."""
    out = tmp_path_factory.mktemp("runs") / "full"
    assert cli.main(["train", *TINY, "--out", str(out)]) == 0
    return out


def _tiny_config(sets):
    from smm_jax import default_config, override

    return override(default_config("two_state"), sets)


def _epochs() -> int:
    """Epochs of the TINY run, as the trainer counts them."""
    from smm_jax import train as train_lib

    sets = dict(TINY[i + 1].split("=", 1) for i in range(len(TINY)) if TINY[i] == "--set")
    return train_lib.num_epochs(_tiny_config(sets))


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("smm-jax: error: "), err
    assert "Traceback" not in err[0]
    return err[0]


# --- train ---------------------------------------------------------------------------------------

def test_train_writes_run_dir(run):
    from smm_jax import default_config, from_dict, to_dict

    names = {p.name for p in run.iterdir()}
    assert {"run.json", "config.json", "metrics.jsonl", "tb", "checkpoints", "heatmap.png",
            "curves.png"} <= names
    cfg = from_dict(json.loads((run / "config.json").read_text()))
    assert cfg.env.name == "two_state" and cfg.train.steps_per_epoch == 512 and cfg.sac.hidden == (32, 32)
    assert to_dict(cfg) == json.loads((run / "config.json").read_text())
    assert to_dict(cfg) != to_dict(default_config("two_state"))
    recs = read_metrics(run / "metrics.jsonl")
    n = _epochs()
    assert n >= 4
    assert [(r["seed"], r["epoch"]) for r in recs] == [(0, e) for e in range(1, n + 1)]
    assert all(isinstance(r["obs_mean"], list) and len(r["obs_mean"]) == 2 for r in recs)
    steps = [r["env_steps"] for r in recs]
    assert all(b - a == 512 for a, b in zip(steps, steps[1:])) and steps[-1] <= 2560
    # NaN is written as null (no epoch-1 episode ends in two_state's 100-step episodes? either way valid JSON)
    for line in (run / "metrics.jsonl").read_text().splitlines():
        assert "NaN" not in line and "Infinity" not in line
    want = sorted({f"epoch_{e:06d}" for e in range(2, n + 1, 2)} | {f"epoch_{n:06d}"})[-3:]
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == want
    assert list((run / "tb" / "seed_0").glob("events.out.tfevents.*"))
    info = json.loads((run / "run.json").read_text())
    assert info["status"] == "done" and info["seeds"] == [0] and info["epochs_done"] == n


def _ctrl_c_after(epoch: int, times: int = 1) -> Hooks:
    """Ctrl-C (SIGINT to the main thread) after epoch k's metrics are recorded, ``times`` times."""
    def hook(e):
        for _ in range(times if e == epoch else 0):
            signal.pthread_kill(threading.main_thread().ident, signal.SIGINT)
    return Hooks(on_epoch_end=[hook])


def _nan_at(epoch: int) -> Hooks:
    """Seed 0's critic loss turns NaN at epoch k (as the device's metrics would say)."""
    def hook(e, host):
        if e == epoch:
            host["critic_loss"][0], host["nonfinite"][0] = np.nan, True
    return Hooks(on_metrics=[hook])


def test_resume_matches_uninterrupted_run(run, tmp_path, capsys):
    out = tmp_path / "resumed"
    # Stop after epoch 3 (the last checkpoint is epoch 2): resume must redo epoch 3 from it.
    assert cli.main(["train", *TINY, "--out", str(out), "--no-plot"], hooks=Hooks(stop_after=3)) == 0
    assert len(read_metrics(out / "metrics.jsonl")) == 3
    assert json.loads((out / "run.json").read_text())["status"] == "stopped"
    capsys.readouterr()
    assert cli.main(["train", "--resume", str(out), "--quiet", "--no-plot"]) == 0
    assert "epoch_000002" in capsys.readouterr().err
    assert (out / "metrics.jsonl").read_text() == (run / "metrics.jsonl").read_text()


def test_ctrl_c_checkpoints_the_epoch_in_flight_and_resumes(run, tmp_path, capsys):
    out = tmp_path / "ctrl_c"
    # Ctrl-C while epoch 3 runs (epoch 2's state is already donated to it): epoch 3 finishes, is
    # logged and checkpointed, and the run stops; resuming from it reproduces the whole run.
    rc = cli.main(["train", *TINY, "--out", str(out), "--no-plot"], hooks=_ctrl_c_after(2))
    err = capsys.readouterr().err
    assert rc == cli.EXIT_INTERRUPTED
    assert "stopped after epoch 3 (checkpoint epoch_000003)" in err and f"--resume {out}" in err
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["epoch_000002", "epoch_000003"]
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "interrupted" and info["epochs_done"] == 3
    assert len(read_metrics(out / "metrics.jsonl")) == 3
    assert cli.main(["train", "--resume", str(out), "--quiet", "--no-plot"]) == 0
    assert "from epoch_000003" in capsys.readouterr().err
    assert (out / "metrics.jsonl").read_text() == (run / "metrics.jsonl").read_text()


def test_second_ctrl_c_quits_without_saving(tmp_path, capsys):
    out = tmp_path / "ctrl_c2"
    rc = cli.main(["train", *TINY, "--out", str(out), "--no-plot"], hooks=_ctrl_c_after(3, times=2))
    err = capsys.readouterr().err
    assert rc == cli.EXIT_INTERRUPTED
    assert "quit without saving epoch 4" in err and str(out / "checkpoints" / "epoch_000002") in err
    assert [p.name for p in (out / "checkpoints").iterdir()] == ["epoch_000002"]
    assert json.loads((out / "run.json").read_text())["status"] == "interrupted"
    assert len(read_metrics(out / "metrics.jsonl")) == 3


def test_epoch_donates_its_input_state():
    import jax

    from smm_jax.train import make_train

    for seeds in ([0], [0, 1]):
        runner = Runner(make_train(_tiny_config({"train.total_env_steps": 2560, "train.steps_per_epoch": 512,
                                                     "train.learning_starts": 512})), seeds)
        ts = runner.init(runner.keys)
        new, _ = runner.epoch(ts)
        assert all(x.is_deleted() for x in jax.tree.leaves(ts.buffer)), seeds   # reused, not copied
        assert not any(x.is_deleted() for x in jax.tree.leaves(new))


def test_resume_skips_an_unreadable_checkpoint(run, tmp_path, capsys):
    out = tmp_path / "copy"
    shutil.copytree(run, out)
    bad = sorted((out / "checkpoints").iterdir())[-1]
    for p in bad.rglob("*"):
        if p.is_file() and p.name != "_CHECKPOINT_METADATA":
            p.write_bytes(b"garbage")
    capsys.readouterr()
    assert cli.main(["train", "--resume", str(out), "--quiet", "--no-plot"]) == 0
    err = capsys.readouterr().err
    prev = sorted((out / "checkpoints").iterdir())[-2].name
    assert bad.name in err and "cannot be read" in err and f"from {prev}" in err
    assert (out / "metrics.jsonl").read_text() == (run / "metrics.jsonl").read_text()


def test_seeds_run_as_one_program(tmp_path):
    out = tmp_path / "seeds"
    assert cli.main(["train", *TINY, "--seeds", "2", "--seed", "5", "--out", str(out)]) == 2  # exclusive
    assert cli.main(["train", *TINY, "--seeds", "2", "--set", "train.seed=5", "--set", "smm.num_skills=2",
                     "--out", str(out)]) == 0
    recs = read_metrics(out / "metrics.jsonl")
    n = _epochs()
    assert sorted({r["seed"] for r in recs}) == [5, 6] and len(recs) == 2 * n
    by = {(r["seed"], r["epoch"]): r for r in recs}
    assert by[(5, n)]["critic_loss"] != by[(6, n)]["critic_loss"]
    assert {p.name for p in (out / "tb").iterdir()} == {"seed_5", "seed_6"}
    assert json.loads((out / "run.json").read_text())["seeds"] == [5, 6]
    assert (out / "heatmap.png").exists()


def test_nonfinite_loss_stops_with_exit_3(tmp_path, capsys):
    out = tmp_path / "nan"
    rc = cli.main(["train", *TINY, "--out", str(out), "--set", "sac.learning_rate=1e30", "--no-plot"])
    err = capsys.readouterr().err
    assert rc == cli.EXIT_NONFINITE
    import re

    m = re.search(r"non-finite loss at epoch (\d+)/(\d+)", err)
    assert m and "critic_loss" in err and "No checkpoint" in err and int(m.group(1)) <= 2   # the first update
    assert json.loads((out / "run.json").read_text())["status"] == "nonfinite"
    assert len(read_metrics(out / "metrics.jsonl")) == int(m.group(1))


def test_nonfinite_loss_names_last_good_checkpoint(tmp_path, capsys):
    out = tmp_path / "nan3"
    rc = cli.main(["train", *TINY, "--out", str(out), "--no-plot"], hooks=_nan_at(3))
    err = capsys.readouterr().err
    assert rc == cli.EXIT_NONFINITE
    assert (f"epoch 3/{_epochs()}" in err and "critic_loss" in err
            and str(out / "checkpoints" / "epoch_000002") in err)
    assert [p.name for p in (out / "checkpoints").iterdir()] == ["epoch_000002"]


# --- eval, plot, envs ----------------------------------------------------------------------------

def test_eval_writes_eval_json_and_trajectories(run, capsys):
    assert cli.main(["eval", str(run), "--episodes", "3", "--render"]) == 0
    out = capsys.readouterr().out
    assert "skill_0" in out and "mixture" in out and "historical" in out
    ev = json.loads((run / "eval.json").read_text())
    assert ev["checkpoint"] == f"epoch_{_epochs():06d}" and ev["episodes"] == 3
    g = ev["mean"]["mixture"]
    assert 0.0 <= g["entropy"] <= ev["max_entropy"] + 1e-6
    visits = ev["seeds"]["0"]["skill_0"]["visits"]
    assert sum(map(sum, visits)) == 3 * 100          # 3 episodes of 100 steps on the 2x2 grid
    assert (run / "trajectories.png").stat().st_size > 0


def test_plot_formats_and_comparison(run, tmp_path, capsys):
    assert cli.main(["plot", str(run), "--format", "svg"]) == 0
    assert (run / "curves.svg").exists() and (run / "heatmap.svg").exists()
    cmp = tmp_path / "cmp.pdf"
    assert cli.main(["plot", str(run), str(run), "--format", "pdf", "--out", str(cmp)]) == 0
    assert cmp.read_bytes()[:4] == b"%PDF"
    assert cli.main(["plot", str(tmp_path / "nope")]) == 2
    assert "no such directory" in _error_line(capsys)


def test_keys_lists_the_declarations(capsys):
    """`smm-jax keys`: every key with its default, allowed values and help, from the declarations;
    with --env, that env's defaults and options; --markdown is docs/config.md."""
    from smm_jax import config

    assert cli.main(["keys"]) == 0
    out = capsys.readouterr().out
    line = next(x for x in out.splitlines() if x.startswith("density.kind "))
    assert " histogram " in line and "the density model q(s|z)" in line and "one of histogram, vae" in line
    assert len(out.splitlines()) == len(config.rows())
    assert cli.main(["keys", "--env", "two_state", "--method", "sac"]) == 0
    out = capsys.readouterr().out
    assert any(x.startswith("env.start_state ") for x in out.splitlines())
    assert next(x for x in out.splitlines() if x.startswith("smm.num_skills ")).split()[1] == "1"
    assert cli.main(["keys", "--markdown"]) == 0
    assert capsys.readouterr().out == config.markdown()
    assert "smm-jax keys" in cli.build_parser()._subparsers._group_actions[0].choices["train"].format_help()


def test_envs_lists_and_renders(tmp_path, capsys):
    import envs

    assert cli.main(["envs"]) == 0
    out = capsys.readouterr().out
    for name in envs.names():
        assert name in out
    assert "episode_length" in out
    assert cli.main(["envs", "--render", "two_state"]) == 0
    assert "no maze" in capsys.readouterr().out
    pic = tmp_path / "star.png"
    assert cli.main(["envs", "--render", "point_star", "--set", "num_halls=5", "--out", str(pic)]) == 0
    assert pic.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_metrics_log_truncates_and_skips_torn_lines(tmp_path):
    log = MetricsLog(tmp_path / "m.jsonl")
    log.append([{"seed": 0, "epoch": e, "x": float(e)} for e in (1, 2, 3)])
    with open(log.path, "a") as f:
        f.write('{"seed": 0, "epoch": 4, "x"')       # a writer killed mid-line
    assert [r["epoch"] for r in read_metrics(log.path)] == [1, 2, 3]
    assert log.truncate(2) == 2
    assert [r["epoch"] for r in read_metrics(log.path)] == [1, 2]


# --- bad input -----------------------------------------------------------------------------------

BASE = ["train", "--env", "two_state", "--quiet"]


@pytest.mark.parametrize("argv, expect", [
    (["train", "--env", "nope"], "known envs: "),
    (BASE + ["--set", "smm.num_skils=3"], "did you mean 'smm.num_skills'"),
    (BASE + ["--set", "sac.learningrate=1e-3"], "did you mean 'sac.learning_rate'"),
    (BASE + ["--set", "smm.num_skills=0"], "smm.num_skills must be an integer >= 1"),
    (BASE + ["--set", "smm.num_skills=abc"], "smm.num_skills must be an integer"),
    (["train", "--env", "point_star", "--set", "env.num_halls=2"], "num_halls"),
    (BASE + ["--set", "train.steps_per_epoch=-8"], "train.steps_per_epoch must be an integer >= 1"),
    (BASE + ["--steps", "-5"], "train.total_env_steps"),
    (BASE + ["--set", "train.batch_size=2048", "--set", "train.buffer_capacity=1024"], "train.batch_size"),
    (BASE + ["--set", "train.seed"], "expected key=value"),
    (BASE + ["--seeds", "0"], "--seeds must be >= 1"),
    (BASE + ["--frobnicate"], "unrecognized arguments"),
    (["fly"], "invalid choice"),
    (["eval", "/nonexistent/run"], "no such directory"),
])
def test_bad_input_is_one_line_exit_2(argv, expect, capsys):
    assert cli.main(argv) == 2
    assert expect in _error_line(capsys)


@pytest.mark.parametrize("name, text, expect", [
    ("bad.toml", "[smm\nnum_skills = 3", "malformed TOML"),
    ("bad.yaml", "smm: {num_skills: [1, 2\n", "malformed YAML"),
    ("bad.json", '{"smm.num_skills": 3,}', "malformed JSON"),
    ("list.yaml", "- 1\n- 2\n", "expected a table"),
    ("cfg.ini", "[smm]\nnum_skills=3\n", "unknown format"),
    ("typo.toml", "[smm]\nnum_skils = 3\n", "did you mean 'smm.num_skills'"),
    ("range.json", '{"smm": {"num_skills": 0}}', "smm.num_skills must be"),
])
def test_bad_config_file(tmp_path, capsys, name, text, expect):
    p = tmp_path / name
    p.write_text(text)
    assert cli.main(BASE + ["--config", str(p), "--out", str(tmp_path / "run")]) == 2
    assert expect in _error_line(capsys)
    assert not (tmp_path / "run").exists()


def test_unreadable_config_file(tmp_path, capsys):
    assert cli.main(BASE + ["--config", str(tmp_path / "missing.toml")]) == 2
    assert "cannot read" in _error_line(capsys)
    d = tmp_path / "dir.yaml"
    d.mkdir()
    assert cli.main(BASE + ["--config", str(d)]) == 2
    assert "cannot read" in _error_line(capsys)


def test_config_file_nested_and_dotted(tmp_path):
    from smm_jax import default_config

    cfg_args = cli.build_parser().parse_args(["train", "--config", str(tmp_path / "c.toml"),
                                              "--set", "smm.rl_coeff=0.5", "--steps", "4096"])
    (tmp_path / "c.toml").write_text('method = "sac"\n"train.num_envs" = 4\n[env]\nname = "two_state"\n'
                                     'episode_length = 50\n[sac]\nhidden = [16, 16]\n')
    cfg = build_config(cfg_args)
    assert cfg.env.name == "two_state" and cfg.method == "sac" and cfg.train.num_envs == 4
    assert cfg.env.kwargs() == {"episode_length": 50} and cfg.sac.hidden == (16, 16)
    assert cfg.smm.rl_coeff == 0.5 and cfg.train.total_env_steps == 4096
    assert cfg.smm.num_skills == default_config("two_state", "sac").smm.num_skills
    (tmp_path / "c.yaml").write_text("env.name: two_state\nsmm:\n  num_skills: 3\n")
    cfg_args.config, cfg_args.set, cfg_args.steps = str(tmp_path / "c.yaml"), [], None
    assert build_config(cfg_args).smm.num_skills == 3


def test_point_star_default_budget_is_small():
    args = cli.build_parser().parse_args(["train"])
    cfg = build_config(args)
    assert cfg.env.name == "point_star" and cfg.train.total_env_steps <= cli.QUICK_STEPS["point_star"]
    args = cli.build_parser().parse_args(["train", "--steps", "50000"])
    assert build_config(args).train.total_env_steps == 50000


def test_existing_out_is_never_clobbered(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("precious")
    assert cli.main(BASE + ["--out", str(out)]) == 2
    assert "--overwrite" in _error_line(capsys)
    assert cli.main(BASE + ["--out", str(out), "--overwrite"]) == 2      # not a run dir: refused
    assert "refusing" in _error_line(capsys)
    assert (out / "notes.txt").read_text() == "precious"
    f = tmp_path / "file"
    f.write_text("x")
    assert cli.main(BASE + ["--out", str(f)]) == 2
    assert "not a directory" in _error_line(capsys)


def test_overwrite_with_bad_config_keeps_the_old_run(run, tmp_path, capsys):
    out = tmp_path / "old"
    shutil.copytree(run, out)
    before = sorted(str(p.relative_to(out)) for p in out.rglob("*"))
    assert cli.main(BASE + ["--out", str(out), "--overwrite", "--set", "smm.num_skills=0"]) == 2
    _error_line(capsys)
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*")) == before


def test_resume_missing_or_foreign(tmp_path, capsys):
    assert cli.main(["train", "--resume", str(tmp_path / "missing")]) == 2
    assert "no such directory" in _error_line(capsys)
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "data.csv").write_text("a,b\n")
    assert cli.main(["train", "--resume", str(foreign)]) == 2
    assert "not an smm-jax run directory" in _error_line(capsys)
    assert (foreign / "data.csv").read_text() == "a,b\n"
    assert cli.main(["train", "--resume", str(foreign), "--set", "smm.num_skills=2"]) == 2
    assert "drop --set" in _error_line(capsys)


def test_resume_with_corrupt_run_json(run, tmp_path, capsys):
    out = tmp_path / "broken"
    shutil.copytree(run, out)
    (out / "run.json").write_text("{not json")
    assert cli.main(["train", "--resume", str(out)]) == 2
    assert "not valid JSON" in _error_line(capsys)
    assert (out / "metrics.jsonl").read_text() == (run / "metrics.jsonl").read_text()


def test_console_script_bad_env_no_traceback():
    exe = Path(sys.executable).parent / "smm-jax"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "smm_jax.cli"]
    p = subprocess.run(cmd + ["train", "--env", "nope"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert lines == [lines[-1]] and lines[-1].startswith("smm-jax: error: unknown env 'nope'")
    assert "Traceback" not in p.stderr
