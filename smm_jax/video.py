"""Videos of a trained mixture: the K skills side by side, each skill's episode from the same start.

    rollout = SkillRollout(cfg, env, frames=T, skills=(0, 1, 2, 3))   # jitted, compiled at its first call
    episodes = rollout(policy, key)                                   # one seed's policy params
    frames = draw(rollout, episodes, size=(320, 240))     # each step: a (rows * 240, cols * 320, 3) uint8
    path, n = write(run_dir / "video", frames, rollout.fps)   # video.mp4 with imageio-ffmpeg, else video.gif

A frame is drawn one of two ways:
* MuJoCo, for an env whose physics is a MuJoCo model (a brax ``PipelineEnv``: ant_star, fetch,
  brax:NAME): each step's joint positions (and mocap pose) go into an ``MjData``, ``mj_forward``
  places the bodies, and MuJoCo's offscreen ``Renderer`` draws them from the env's ``VIDEO_CAMERA``
  (``mujoco.MjvCamera`` fields: ant_star tracks the torso among the maze's walls, fetch looks at the
  table), else from a camera tracking body 1. Headless, MuJoCo renders through EGL (``envs`` sets
  MUJOCO_GL=egl unless it is set);
* top-down, for every other env (point_star, two_state, bandit): matplotlib draws the observation's
  first two grid axes (else density axes) over the maze as the heatmaps draw it
  (``plots.draw_background``): the trail so far and the current position, one panel per skill.

Tiles are laid out in a near-square grid, each labelled with its skill z and step; an episode that
ends (a terminating env) holds its last frame. The rollout is its own jitted program, apart from
training's: a ``SkillRollout`` compiles once and is reused for every video it makes.
"""
from __future__ import annotations

import copy
import math

import numpy as np

DEFAULT_SIZE = (320, 240)    # one skill's tile: width, height (pixels)
DEFAULT_CAMERA = {"trackbodyid": 1, "distance": 4.0, "elevation": -20.0, "azimuth": 90.0}
GL_HINT = ("MuJoCo picks it from MUJOCO_GL when first imported (smm-jax's default: egl); install EGL "
           "and Mesa (apt install libegl1 libgl1-mesa-dri), or OSMesa (apt install libosmesa6) with "
           "MUJOCO_GL=osmesa")


class VideoError(ValueError):
    """A video that cannot be made here (MuJoCo finds no OpenGL); one-line message."""


def mj_model(env):
    """The MuJoCo model of an env whose physics is one (a brax PipelineEnv), else None."""
    from brax.envs.base import PipelineEnv

    inner = getattr(env, "unwrapped", env)
    return getattr(inner.sys, "mj_model", None) if isinstance(inner, PipelineEnv) else None


def physics(state) -> dict:
    """What drawing a step needs of the env state: the pipeline's q, qd and the bodies' poses x, xd
    (brax's viewer reads x), and the mocap pose where the pipeline has one."""
    ps = state.pipeline_state
    out = {"q": ps.q, "qd": ps.qd, "x": ps.x, "xd": ps.xd}
    if getattr(ps, "mocap_pos", None) is not None:
        out.update(mocap_pos=ps.mocap_pos, mocap_quat=ps.mocap_quat)
    return out


class SkillRollout:
    """``rollout(policy, key) -> episodes``: skill z = each of ``skills`` for ``frames`` steps, all
    from the same reset, under one seed's policy params (actions sampled, as trained). ``episodes``
    holds numpy arrays with a leading skill axis: ``xy`` (n, T, 1 or 2), ``alive`` (n, T) and, for a
    MuJoCo env, ``physics`` (``physics()``'s fields)."""

    def __init__(self, cfg, env, frames: int | None = None, skills=None):
        import jax
        import jax.numpy as jnp

        from smm_jax.env_spec import spec_of
        from smm_jax.evaluate import make_rollout

        spec = spec_of(cfg, env)
        self.env, self.grid = env, spec.grid
        self.frames = int(frames or spec.episode_length)
        self.skills = tuple(range(cfg.smm.num_skills)) if skills is None else tuple(int(k) for k in skills)
        self.model = mj_model(env)
        xy_axes = jnp.asarray((spec.axes if spec.grid is None else spec.grid.axes)[:2])
        roll = make_rollout(cfg, env, self.frames, spec=spec, same_start=True,
                            record=physics if self.model is not None else None)
        z = jnp.asarray(self.skills, jnp.int32)

        def skill_rollout(policy, key):
            out = roll(jax.tree.map(lambda p: p[None], policy), jnp.zeros_like(z), z, key)
            extra = {"physics": out[4]} if len(out) > 4 else {}
            return {"xy": out[0][..., xy_axes], "alive": out[3], **extra}

        self._run = jax.jit(skill_rollout, compiler_options=spec.compiler_options)
        dt = getattr(env, "dt", None)
        self.fps = int(np.clip(round(1.0 / float(dt)), 5, 30)) if dt else 10   # near real time, watchable

    def __call__(self, policy, key) -> dict:
        import jax

        return jax.device_get(self._run(policy, key))


def layout(n: int) -> tuple[int, int]:
    """(rows, cols) of the near-square grid of ``n`` tiles."""
    cols = math.ceil(math.sqrt(n))
    return math.ceil(n / cols), cols


def shown_step(alive: np.ndarray) -> np.ndarray:
    """(n, T) the step each frame shows: t, or the last step alive once an episode has ended."""
    T = alive.shape[1]
    ended = np.where(alive.min(axis=1) > 0, T - 1, np.argmin(alive, axis=1) - 1)
    return np.minimum(np.arange(T)[None], np.maximum(ended, 0)[:, None])


def _label(z: int, t: int, shown: int) -> str:
    return f"z = {z}   step {t + 1}" if shown == t else f"z = {z}   ended at step {shown + 1}"


def draw(rollout: SkillRollout, episodes: dict, size=DEFAULT_SIZE):
    """The frames of ``episodes`` (from ``rollout``), one (rows * H, cols * W, 3) uint8 array per step,
    a W x H tile per skill, yielded as they are drawn (a long episode's frames need not all be held)."""
    if rollout.model is not None:
        return _mujoco_frames(rollout, episodes, size)
    return _topdown_frames(rollout, episodes, size)


def open_renderer(model, size=DEFAULT_SIZE):
    """MuJoCo's offscreen renderer for W x H frames of ``model`` (a copy whose offscreen buffer
    fits them); VideoError, with what to install, where MuJoCo finds no OpenGL."""
    import mujoco

    w, h = size
    model = copy.deepcopy(model)
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, w)
    model.vis.global_.offheight = max(model.vis.global_.offheight, h)
    try:
        renderer = mujoco.Renderer(model, h, w)
    except Exception as e:     # no GL library, no device: mujoco's messages vary by backend
        backend = getattr(getattr(mujoco, "GLContext", None), "__module__", "none").rsplit(".", 1)[-1]
        raise VideoError(f"MuJoCo cannot render here (OpenGL backend {backend}: "
                         f"{' '.join(str(e).split())}); {GL_HINT}") from None
    # shadow maps and reflections are most of a frame's time in a software renderer (Mesa on a CPU)
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
    return renderer


def camera(model, settings: dict | None):
    """The ``MjvCamera`` of ``settings`` (MjvCamera fields; ``trackbodyid`` makes it track that body)."""
    import mujoco

    cam = mujoco.MjvCamera()
    mujoco.mjv_defaultFreeCamera(model, cam)
    settings = dict(DEFAULT_CAMERA if settings is None else settings)
    if "trackbodyid" in settings:
        cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    for k, v in settings.items():
        if k == "lookat":
            cam.lookat[:] = v
        else:
            setattr(cam, k, v)
    return cam


def _mujoco_frames(rollout, episodes, size):
    import mujoco
    from PIL import Image, ImageDraw, ImageFont

    w, h = size
    renderer = open_renderer(rollout.model, size)
    model = renderer.model
    data = mujoco.MjData(model)
    cam = camera(model, getattr(rollout.env, "VIDEO_CAMERA", None))
    font = ImageFont.load_default(size=max(10, h // 16))
    ph, steps = episodes["physics"], shown_step(episodes["alive"])
    n, T = steps.shape
    rows, cols = layout(n)
    try:
        for t in range(T):
            frame = np.zeros((rows * h, cols * w, 3), np.uint8)
            for i, z in enumerate(rollout.skills):
                r, c, s = i // cols, i % cols, steps[i, t]
                data.qpos[:] = ph["q"][i, s]
                if "mocap_pos" in ph and model.nmocap:
                    data.mocap_pos[:], data.mocap_quat[:] = ph["mocap_pos"][i, s], ph["mocap_quat"][i, s]
                mujoco.mj_forward(model, data)
                renderer.update_scene(data, cam)
                tile = Image.fromarray(renderer.render())
                ImageDraw.Draw(tile).text((6, 4), _label(z, t, s), font=font, fill=(255, 255, 255),
                                          stroke_width=2, stroke_fill=(0, 0, 0))
                frame[r * h:(r + 1) * h, c * w:(c + 1) * w] = np.asarray(tile)
            yield frame
    finally:
        renderer.close()


def _topdown_frames(rollout, episodes, size):
    from smm_jax.runs import plots

    plt = plots.pyplot()
    w, h = size
    xy, steps = np.asarray(episodes["xy"], np.float64), shown_step(episodes["alive"])
    if xy.shape[-1] == 1:
        xy = np.concatenate([xy, np.zeros_like(xy)], -1)
    n, T = steps.shape
    rows, cols = layout(n)
    dpi, pad, head = 100, 4, 16       # pixels: around each panel, and above it for its title
    fig = plt.figure(figsize=(cols * w / dpi, rows * h / dpi), dpi=dpi)
    star = getattr(rollout.env, "star", None)
    artists = []
    for i in range(n):      # each panel at the same place in its tile, as the MuJoCo tiles
        r, c = divmod(i, cols)
        ax = fig.add_axes(((c * w + pad) / (cols * w), ((rows - 1 - r) * h + pad) / (rows * h),
                           (w - 2 * pad) / (cols * w), (h - 2 * pad - head) / (rows * h)))
        ax.set_xticks([])
        ax.set_yticks([])
        plots.draw_background(ax, star, rollout.grid)
        if star is None and rollout.grid is None:   # no bounds: the episodes' own extent
            lo, hi = np.nanmin(xy, axis=(0, 1)), np.nanmax(xy, axis=(0, 1))
            pad = 0.05 * np.maximum(hi - lo, 1e-3)
            ax.set_xlim(lo[0] - pad[0], hi[0] + pad[0])
            ax.set_ylim(lo[1] - pad[1], hi[1] + pad[1])
        trail, = ax.plot([], [], lw=1.2, color="tab:blue", alpha=0.8)
        dot, = ax.plot([], [], "o", ms=5, color="tab:red")
        artists.append((trail, dot, ax.set_title("", fontsize=8)))
    try:
        for t in range(T):
            for i, (trail, dot, title) in enumerate(artists):
                s = steps[i, t]
                trail.set_data(xy[i, :s + 1, 0], xy[i, :s + 1, 1])
                dot.set_data(xy[i, s:s + 1, 0], xy[i, s:s + 1, 1])
                title.set_text(_label(rollout.skills[i], t, s))
            fig.canvas.draw()
            img = np.asarray(fig.canvas.buffer_rgba())[..., :3]
            frame = np.full((rows * h, cols * w, 3), 255, np.uint8)
            hh, ww = min(img.shape[0], rows * h), min(img.shape[1], cols * w)   # the canvas rounds to pixels
            frame[:hh, :ww] = img[:hh, :ww]
            yield frame
    finally:
        plt.close(fig)


def encoder() -> str:
    """The video format written here: "mp4" where imageio-ffmpeg is installed, else "gif"."""
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return "gif"
    return "mp4"


def write(stem, frames, fps: int, fmt: str | None = None):
    """Writes the ``frames`` (an iterable of (H, W, 3) uint8 arrays) to ``stem``.mp4 (H.264 through
    imageio-ffmpeg; H and W even, for its 4:2:0 chroma) or ``stem``.gif (looping, through Pillow), as
    ``fmt`` (default ``encoder()``) says, frame by frame and atomically. Returns (path, frames written)."""
    import warnings
    from pathlib import Path

    import imageio.v2 as iio2
    import imageio.v3 as iio

    from smm_jax.runs import atomic_path

    fmt = fmt or encoder()
    path, count = Path(f"{stem}.{fmt}"), 0
    with atomic_path(path) as tmp, warnings.catch_warnings():
        # ffmpeg runs as a subprocess, forked and exec'd in C with no Python in the child: JAX's
        # warning about fork() in a multithreaded process does not apply
        warnings.filterwarnings("ignore", message="os.fork", category=RuntimeWarning)
        if fmt == "mp4":
            out = iio2.get_writer(tmp, format="FFMPEG", fps=fps, codec="libx264", macro_block_size=2,
                                  ffmpeg_log_level="error")
            add = out.append_data
        else:
            out = iio.imopen(tmp, "w", plugin="pillow")
            add = lambda frame: out.write(frame, duration=1000.0 / fps, loop=0)
        with out:
            for frame in frames:
                add(frame)
                count += 1
    return path, count


def gif(frames, fps: int) -> bytes:
    """``frames`` ((T, H, W, 3) uint8) as a looping GIF, in memory (TensorBoard's animated images)."""
    import imageio.v3 as iio

    return iio.imwrite("<bytes>", np.asarray(frames), extension=".gif", plugin="pillow",
                       duration=1000.0 / fps, loop=0)
