"""Videos and the 3-D viewer of the skills (smm_jax.video, smm_jax.viewer, eval --video / --html,
train --video-every): frames that are drawn (not blank) and differ between skills, files that read
back with the frames and size asked for, a page that holds every skill and the system, bad flags
as one line, and a training run whose videos do not trace its epoch again."""
from __future__ import annotations

import base64
import json
import logging
import os
import re
import struct
import subprocess
import sys
import zlib

import imageio.v3 as iio
import jax
import numpy as np
import pytest

from smm_jax import cli, video, viewer

POINT = ["--env", "point_star", "--set", "train.total_env_steps=400", "--set", "train.steps_per_epoch=200",
         "--set", "train.learning_starts=100", "--set", "train.num_envs=2", "--set", "train.batch_size=16",
         "--set", "train.updates_per_env_step=0.5", "--set", "sac.hidden=[8]", "--set", "smm.disc_hidden=[8]",
         "--quiet", "--no-plot"]
FETCH = ["--env", "fetch", "--set", "env.episode_length=10", "--set", "sac.hidden=[8]", "--set",
         "smm.disc_hidden=[8]", "--set", "smm.num_skills=2", "--set", "train.num_envs=2", "--set",
         "train.total_env_steps=40", "--set", "train.steps_per_epoch=20", "--set", "train.learning_starts=10",
         "--set", "train.batch_size=4", "--quiet", "--no-plot"]
ANT = ["--env", "ant_star", "--set", "env.episode_length=20", "--set", "sac.hidden=[8]", "--set",
       "smm.disc_hidden=[8]", "--set", "train.num_envs=2", "--set", "train.total_env_steps=40", "--set",
       "train.steps_per_epoch=20", "--set", "train.learning_starts=10", "--set", "train.batch_size=4",
       "--quiet", "--no-plot"]


@pytest.fixture(scope="module", autouse=True)
def compile_cache(tmp_path_factory):
    d = tmp_path_factory.mktemp("xla")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SMM_JAX_COMPILE_CACHE", str(d))
        yield d


def _read(path) -> np.ndarray:
    return iio.imread(path, index=None, **({"plugin": "FFMPEG"} if path.suffix == ".mp4" else {}))


def _tiles(frame, rows, cols):
    h, w = frame.shape[0] // rows, frame.shape[1] // cols
    return [frame[r * h:(r + 1) * h, c * w:(c + 1) * w] for r in range(rows) for c in range(cols)]


def _drawn(tile) -> bool:
    """Not blank: more than a flat colour (and the label alone is not a picture)."""
    return float(np.std(tile.astype(np.float32))) > 10.0 and len(np.unique(tile.reshape(-1, 3), axis=0)) > 50


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("smm-jax: error: ") and "Traceback" not in err[0], err
    return err[0]


# --- pieces ----------------------------------------------------------------------------------------

def test_layout_and_the_step_an_ended_episode_holds():
    assert [video.layout(n) for n in (1, 2, 4, 5, 10)] == [(1, 1), (1, 2), (2, 2), (2, 3), (3, 4)]
    alive = np.array([[1, 1, 1, 1, 1], [1, 1, 0, 0, 0], [1, 0, 0, 0, 0]], np.float32)
    assert video.shown_step(alive).tolist() == [[0, 1, 2, 3, 4], [0, 1, 1, 1, 1], [0, 0, 0, 0, 0]]


@pytest.mark.parametrize("fmt", ["gif", "mp4"])
def test_written_video_reads_back_with_its_frames_and_size(tmp_path, fmt, monkeypatch):
    if fmt == "mp4":
        pytest.importorskip("imageio_ffmpeg")
    else:       # without imageio-ffmpeg the encoder is Pillow's GIF
        monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
        assert video.encoder() == "gif"
    frames = np.zeros((7, 48, 64, 3), np.uint8)
    for t in range(7):
        frames[t, 8:24, 4 + 8 * t:12 + 8 * t] = (255, 40, 40)        # a square moving right
    path, n = video.write(tmp_path / "v", iter(frames), fps=10, fmt=None if fmt == "gif" else "mp4")
    assert path.name == f"v.{fmt}" and n == 7 and [p.name for p in tmp_path.iterdir()] == [path.name]
    back = _read(path)[..., :3]
    assert back.shape == (7, 48, 64, 3)
    assert np.abs(back.astype(int) - frames).mean() < 8          # lossy (H.264) or palette (GIF), close


@pytest.fixture(scope="module")
def ant_scene():
    """ant_star with two skills' made-up episodes: each step the Ant moves 0.5 m in x, skill 1 3 m
    beside skill 0 (reset state, no trained policy: the drawing alone, quickly)."""
    import envs
    from smm_jax import default_config, override

    env = envs.make("ant_star")
    cfg = override(default_config("ant_star"), {"smm.num_skills": 2})
    start = jax.device_get(video.physics(jax.jit(env.reset)(jax.random.key(0))))
    T = 3

    def at(i, t):
        s = jax.tree.map(np.array, start)
        s["q"][0] += 3.0 * i + 0.5 * t
        s["x"].pos[:, 0] += 3.0 * i + 0.5 * t
        return s

    steps = [at(i, t) for i in range(2) for t in range(T)]
    physics = jax.tree.map(lambda *a: np.stack(a).reshape((2, T) + a[0].shape), *steps)
    episodes = {"physics": physics, "alive": np.array([[1, 1, 1], [1, 1, 0]], np.float32),
                "xy": np.zeros((2, T, 2))}
    return env, video.SkillRollout(cfg, env, frames=T), episodes


def test_mujoco_frames_of_ant_star_are_drawn_and_differ_between_skills(ant_scene):
    env, rollout, episodes = ant_scene
    frames = list(video.draw(rollout, episodes, size=(160, 120)))
    assert len(frames) == 3 and all(f.shape == (120, 320, 3) and f.dtype == np.uint8 for f in frames)
    for f in frames:
        a, b = _tiles(f, 1, 2)
        assert _drawn(a) and _drawn(b)
        assert np.abs(a.astype(int) - b).mean() > 5          # skill 1 stands elsewhere in the maze
    assert np.abs(frames[0].astype(int) - frames[1]).mean() > 1   # the Ant moved, the camera followed
    # skill 1's episode ended at step 2: its tile holds (only its label says "ended")
    assert np.abs(_tiles(frames[1], 1, 2)[1][30:].astype(int) - _tiles(frames[2], 1, 2)[1][30:]).max() == 0


def _page_skills(page: str) -> dict:
    """{skill: brax's decoded system json} from a viewer page."""
    docs = json.loads(re.search(r'<script type="application/json" id="skills">(.*?)</script>', page,
                                re.S).group(1))
    out = {}
    for name, doc in docs.items():
        b64 = re.search(r'var system = "([^"]+)"', doc).group(1)
        out[name] = json.loads(zlib.decompress(base64.b64decode(b64)))
    return out


def test_viewer_page_holds_every_skill_and_the_system(ant_scene):
    env, rollout, episodes = ant_scene
    page = viewer.page(env, episodes, rollout.skills, "ant_star test")
    assert page.count("<option ") == 2 and 'id="skill"' in page and "<iframe" in page
    skills = _page_skills(page)
    assert list(skills) == ["z = 0", "z = 1"]
    walls = len(env.star.walls())
    for system in skills.values():
        assert "torso" in system["geoms"] and len(system["geoms"]["world"]) == walls + 1   # walls, floor
    # each skill's own poses, up to its end (skill 1 ended at step 2)
    assert [len(s["states"]["x"]) for s in skills.values()] == [3, 2]
    x0 = skills["z = 0"]["states"]["x"][0]["pos"][0][0]
    assert skills["z = 1"]["states"]["x"][0]["pos"][0][0] == pytest.approx(x0 + 3.0, abs=1e-5)


# --- the command line: bad flags --------------------------------------------------------------------

def _untrained(root, env: str):
    """A run directory with its config and run file only: the flags, and OpenGL, are checked before
    a checkpoint is read."""
    from smm_jax import default_config, to_dict

    d = root / env
    d.mkdir()
    (d / "config.json").write_text(json.dumps(to_dict(default_config(env))))
    (d / "run.json").write_text(json.dumps({"seeds": [0], "env": env, "method": "smm"}))
    return d


@pytest.fixture(scope="module")
def point_dir(tmp_path_factory):
    return _untrained(tmp_path_factory.mktemp("runs"), "point_star")


@pytest.mark.parametrize("flags, says", [
    (["--video", "--skills", "4"], "--skills must be distinct skills in 0..3"),
    (["--video", "--skills", "0,0"], "--skills must be distinct skills in 0..3"),
    (["--video", "--skills", "a"], "--skills must be distinct skills in 0..3"),
    (["--video", "--size", "321x240"], "--size must be WIDTHxHEIGHT in pixels, each even and in 16..4096"),
    (["--video", "--size", "big"], "--size must be WIDTHxHEIGHT"),
    (["--video", "--frames", "0"], "--frames must be >= 1"),
    (["--frames", "5"], "--frames: only with --video or --html"),
    (["--html"], "--html needs an env with a brax System"),
])
def test_bad_video_flags_are_one_line_errors_before_any_rollout(point_dir, flags, says, capsys):
    assert cli.main(["eval", str(point_dir), *flags]) == cli.EXIT_USAGE
    assert says in _error_line(capsys)
    assert sorted(p.name for p in point_dir.iterdir()) == ["config.json", "run.json"]


def test_no_opengl_for_mujoco_is_one_line_saying_what_to_install(tmp_path):
    """MuJoCo with its OpenGL off (as where EGL is missing): `eval --video` of an Ant run says so in
    one line, exit 2, before anything rolls out."""
    run = _untrained(tmp_path, "ant_star")
    env = dict(os.environ, MUJOCO_GL="disable", PYTHONPATH=os.pathsep.join(sys.path))
    p = subprocess.run([sys.executable, "-m", "smm_jax.cli", "eval", str(run), "--video"], env=env,
                       capture_output=True, text=True, timeout=300)
    err = p.stderr.strip().splitlines()
    assert p.returncode == cli.EXIT_USAGE and len(err) == 1, p.stderr
    assert err[0].startswith("smm-jax: error: MuJoCo cannot render here") and "apt install libegl1" in err[0]
    assert sorted(x.name for x in run.iterdir()) == ["config.json", "run.json"]


def test_video_every_below_one_is_a_one_line_error(tmp_path, capsys):
    assert cli.main(["train", *POINT, "--out", str(tmp_path / "r"), "--video-every", "0"]) == cli.EXIT_USAGE
    assert "--video-every must be >= 1 (got 0)" in _error_line(capsys)
    assert not (tmp_path / "r").exists()


# --- from tiny trained runs ---------------------------------------------------------------------------

class _Traces(logging.Handler):
    """Counts JAX's "Finished tracing NAME for jit" lines (jax_log_compiles) per function name."""

    def __init__(self):
        super().__init__()
        self.names = []

    def emit(self, record):
        m = re.match(r"Finished tracing (\S+) for jit", record.getMessage())
        if m:
            self.names.append(m.group(1))


@pytest.fixture(scope="module")
def point_run(tmp_path_factory):
    """A 2-epoch point_star run with a video after each epoch, and the functions JAX traced."""
    out = tmp_path_factory.mktemp("runs") / "point"
    traces, log = _Traces(), logging.getLogger("jax")
    log.addHandler(traces)
    try:
        with jax.log_compiles(True):
            assert cli.main(["train", *POINT, "--out", str(out), "--video-every", "1"]) == 0
    finally:
        log.removeHandler(traces)
    return out, traces.names


def _events(path):
    """The Events of a TensorBoard event file (TFRecord: length, its CRC, the record, its CRC)."""
    from tensorboardX.proto.event_pb2 import Event

    data, i = path.read_bytes(), 0
    while i < len(data):
        (n,) = struct.unpack("<Q", data[i:i + 8])
        yield Event.FromString(data[i + 12:i + 12 + n])
        i += 12 + n + 4


@pytest.mark.slow
def test_train_video_every_writes_videos_and_tensorboard_without_tracing_the_epoch_again(point_run):
    out, traced = point_run
    assert traced.count("epoch") == 1                 # the training epoch: traced (and compiled) once
    assert traced.count("skill_rollout") == 1         # the videos' rollout: its own program, once
    videos = sorted((out / "videos").iterdir())
    assert [p.stem for p in videos] == ["epoch_000001", "epoch_000002"]
    for p in videos:
        assert p.suffix == "." + video.encoder()
        assert _read(p).shape == (100, 480, 640, 3)   # point_star's 100 steps; 4 skills as 2 x 2 tiles
    images = [(e.step, v.image) for e in _events(next((out / "tb" / "seed_0").glob("events.*")))
              for v in e.summary.value if v.tag == "skills"]
    assert [s for s, _ in images] == [200, 400]       # at each video's env steps
    for _, image in images:
        assert image.encoded_image_string[:6] == b"GIF89a" and (image.height, image.width) == (240, 320)
        assert iio.imread(image.encoded_image_string, index=None).shape[:3] == (100, 240, 320)


@pytest.mark.slow
def test_eval_video_of_a_trained_point_star_run(point_run, capsys):
    out, _ = point_run
    assert cli.main(["eval", str(out), "--episodes", "1", "--video"]) == 0
    assert "video: " in capsys.readouterr().err
    frames = _read(out / f"video.{video.encoder()}")
    assert frames.shape == (100, 480, 640, 3)
    tiles = _tiles(frames[-1], 2, 2)
    assert all(map(_drawn, tiles))                    # the maze is drawn in every skill's panel
    # the skills' trails part: their panels differ (beyond the label)
    body = [t[30:] for t in tiles]
    assert min(np.abs(a.astype(int) - b).mean() for i, a in enumerate(body) for b in body[i + 1:]) > 0.1
    assert cli.main(["eval", str(out), "--episodes", "1", "--video", "--skills", "1,3", "--frames", "10",
                     "--size", "160x120"]) == 0
    assert _read(out / f"video.{video.encoder()}").shape == (10, 120, 320, 3)


@pytest.mark.slow
def test_eval_video_and_html_of_a_trained_ant_star_run(tmp_path, capsys):
    out = tmp_path / "ant"
    assert cli.main(["train", *ANT, "--out", str(out)]) == 0
    assert cli.main(["eval", str(out), "--episodes", "1", "--video", "--html"]) == 0
    err = capsys.readouterr().err
    assert "video: " in err and "viewer: " in err and "network connection" in err
    frames = _read(out / f"video.{video.encoder()}")
    assert frames.shape == (20, 480, 640, 3)
    for f in frames[::5]:
        assert all(map(_drawn, _tiles(f, 2, 2)))      # MuJoCo drew the Ant and the maze in each tile
    skills = _page_skills((out / "viewer.html").read_text())
    assert list(skills) == [f"z = {k}" for k in range(4)]
    for system in skills.values():
        assert "torso" in system["geoms"] and 1 <= len(system["states"]["x"]) <= 20
    last = [np.array(s["states"]["x"][-1]["pos"]) for s in skills.values()]
    assert all(np.abs(a - b).max() > 1e-3 for i, a in enumerate(last) for b in last[i + 1:])


@pytest.mark.slow
def test_eval_video_and_html_of_a_trained_fetch_run(tmp_path, capsys):
    pytest.importorskip("gymnasium_robotics")
    out = tmp_path / "fetch"
    assert cli.main(["train", *FETCH, "--out", str(out)]) == 0
    assert cli.main(["eval", str(out), "--episodes", "1", "--video", "--html", "--frames", "6",
                     "--size", "160x120"]) == 0
    assert "video: " in capsys.readouterr().err
    frames = _read(out / f"video.{video.encoder()}")
    assert frames.shape == (6, 120, 320, 3)                       # two skills side by side
    for f in frames[::2]:
        assert all(map(_drawn, _tiles(f, 1, 2)))      # MuJoCo drew the arm, the table and the block
    skills = _page_skills((out / "viewer.html").read_text())
    assert list(skills) == ["z = 0", "z = 1"]
    for system in skills.values():        # 6 steps cannot push the block off the table: no episode ends
        assert len(system["states"]["x"]) == 6
    a, b = (np.array(s["states"]["x"][-1]["pos"]) for s in skills.values())
    assert np.abs(a - b).max() > 1e-3                 # the two skills moved the arm differently

