"""``smm-jax eval``, ``plot``, ``envs`` and ``keys``: read a run directory's config and checkpoints
(or an env's options, or the config's declarations) and report on them."""
from __future__ import annotations

import contextlib
import io
import re
import sys
from pathlib import Path

from smm_jax.cli import UsageError, _heavy

def _open_run(path):
    from smm_jax.configure import from_dict
    from smm_jax.runs import RunDir
    from smm_jax.env_spec import spec_of
    from smm_jax.train import make_env

    run = RunDir.open(path, flag="run directory")
    info = run.run_info()
    cfg = from_dict(run.config_dict())
    with contextlib.redirect_stdout(io.StringIO()):
        env = make_env(cfg)
    return run, info, cfg, env, spec_of(cfg, env).grid


def _restore_raw(run, say):
    """The newest readable checkpoint as saved (nested dicts of numpy arrays), and its path."""
    from smm_jax import checkpoint

    found = checkpoint.list_checkpoints(run.checkpoints)
    if not found:
        raise checkpoint.CheckpointError(f"{run} has no checkpoint (train it first)")
    tried = []
    for _, path in reversed(found):
        try:
            return path, checkpoint.restore(path, None)
        except Exception as e:
            why = checkpoint._one_line(e)
            tried.append(f"{path.name}: {why}")
            say(f"checkpoint {path} cannot be read ({why}); trying the previous one")
    raise checkpoint.CheckpointError(f"no readable checkpoint in {run.checkpoints} "
                                     f"(tried {'; '.join(tried)})")


def cmd_eval(args) -> int:
    _heavy()
    from smm_jax.evaluate import eval_table, evaluate_seeds
    from smm_jax.runs import atomic_write_json, plots

    if args.episodes < 1:
        raise UsageError(f"--episodes must be >= 1 (got {args.episodes})")
    say = lambda text: print(text, file=sys.stderr, flush=True)
    run, info, cfg, env, grid = _open_run(args.run)
    media = _media_options(args, cfg, env)          # checked before anything is rolled out
    seeds = info.get("seeds") or [cfg.train.seed]
    path, raw = _restore_raw(run, say)
    result, trajectories = evaluate_seeds(cfg, env, raw, seeds, args.episodes, args.seed)
    result = {"checkpoint": path.name, **result}
    atomic_write_json(run.path / "eval.json", result)
    print(eval_table(f"{cfg.env.name} / {cfg.method}", result))
    say(f"wrote {run.path / 'eval.json'}")
    if args.render:
        out = plots.plot_trajectories(trajectories, run.path / "trajectories.png", grid=grid,
                                      star=getattr(env, "star", None),
                                      title=f"{cfg.env.name} / {cfg.method}: trajectories (seed {seeds[0]})")
        say(f"trajectories: {out}")
    if media is not None:
        _write_media(args, run, cfg, env, raw, seeds, path.name, *media, say)
    return 0


def _media_options(args, cfg, env):
    """(frames, (width, height), skills) of --video / --html, checked; None without them."""
    from smm_jax import video, viewer

    given = [f for f, v in (("--frames", args.frames), ("--size", args.size), ("--skills", args.skills))
             if v is not None]
    if args.js_dir is not None and not args.html:
        raise UsageError("--js-dir: only with --html")
    if not (args.video or args.html):
        if given:
            raise UsageError(f"{', '.join(given)}: only with --video or --html")
        return None
    if args.frames is not None and args.frames < 1:
        raise UsageError(f"--frames must be >= 1 (got {args.frames})")
    size = video.DEFAULT_SIZE
    if args.size is not None:
        m = re.fullmatch(r"(\d+)x(\d+)", args.size)
        size = tuple(map(int, m.groups())) if m else (0, 0)
        if not all(16 <= v <= 4096 and v % 2 == 0 for v in size):
            raise UsageError(f"--size must be WIDTHxHEIGHT in pixels, each even and in 16..4096, e.g. "
                             f"320x240 (got {args.size!r})")
    K, skills = cfg.smm.num_skills, None
    if args.skills is not None:
        items = args.skills.split(",")
        skills = [int(k) for k in items if k.strip().isdigit()]
        if len(skills) != len(items) or not all(k < K for k in skills) or len(set(skills)) != len(skills):
            raise UsageError(f"--skills must be distinct skills in 0..{K - 1}, comma-separated, e.g. 0,2 "
                             f"(got {args.skills!r})")
    if args.html and not viewer.supported(env):
        raise UsageError(f"--html needs {viewer.NEEDS}; {cfg.env.name} is not one (--video draws it "
                         "top-down)")
    if args.js_dir is not None:
        try:
            viewer.check_js(args.js_dir)                 # a file missing: said now
        except viewer.JSError as e:
            raise UsageError(str(e)) from None
    if args.video and video.mj_model(env) is not None:
        video.open_renderer(video.mj_model(env), size).close()    # no OpenGL here: said now
    return args.frames, size, skills


def _write_media(args, run, cfg, env, raw, seeds, checkpoint, frames, size, skills, say):
    """--video / --html of the first seed's skills, each from the same start."""
    import jax

    from smm_jax import video, viewer

    rollout = video.SkillRollout(cfg, env, frames, skills)
    policy = raw["sac"]["policy"]
    if len(seeds) > 1:
        policy = jax.tree.map(lambda x: x[0], policy)
    episodes = rollout(policy, jax.random.key(args.seed))
    title = f"{cfg.env.name} / {cfg.method}, seed {seeds[0]}, {checkpoint}"
    if args.video:
        out, n = video.write(run.path / "video", video.draw(rollout, episodes, size), rollout.fps)
        say(f"video: {out} ({n} frames at {rollout.fps} fps, skills {list(rollout.skills)})")
    if args.html:
        out = viewer.write(run.path / "viewer.html", env, episodes, rollout.skills, title, args.js_dir)
        say(f"viewer: {out} ({viewer.OFFLINE if args.js_dir is None else viewer.LOCAL})")


def cmd_plot(args) -> int:
    _heavy()
    import numpy as np

    from smm_jax.runs import plots, read_metrics

    say = lambda text: print(text, file=sys.stderr, flush=True)
    fmt = args.format
    opened = [_open_run(p) for p in args.runs]      # all checked before anything is drawn
    written = []
    for run, info, cfg, env, grid in opened:
        seeds = info.get("seeds") or [cfg.train.seed]
        records = read_metrics(run.metrics_file)
        if records:
            written.append(plots.plot_curves([(run.path.name, records)], run.path / f"curves.{fmt}"))
        else:
            say(f"{run}: no metrics yet; no curves")
        try:
            path, raw = _restore_raw(run, say)
        except Exception as e:
            say(f"{run}: no heatmap ({e})")
            continue
        if grid is None:
            say(f"{run}: no heatmap (no density bounds, so no visit counts)")
            continue
        counts = np.asarray(raw["visits"]["counts"])
        if len(seeds) == 1:
            counts = counts[None]
        visits = counts.reshape(counts.shape[:2] + tuple(grid.shape))
        written.append(plots.plot_heatmaps(
            visits, grid, run.path / f"heatmap.{fmt}", star=getattr(env, "star", None), seeds=seeds,
            title=f"{cfg.env.name} / {cfg.method}: visits per skill at {path.name} (log 1+count)"))
    if len(opened) > 1:
        out = Path(args.out or f"curves-compare.{fmt}")
        written.append(plots.plot_curves([(r.path.name, read_metrics(r.metrics_file)) for r, *_ in opened],
                                         out))
    for w in written:
        print(w)
    return 0


# ---------------------------------------------------------------------------------------------
# envs

def cmd_envs(args) -> int:
    _heavy()
    import envs

    if not args.render:
        for name in envs.names() + [None] + envs.brax_names():
            if name is None:
                print("\nbrax's envs, as brax:NAME. They declare no density axes or bounds: SMM's histogram "
                      "q "
                      "needs --set 'density.axes=[...]' --set 'density.bounds=[[lo,hi],...]'")
                continue
            opts, notes = envs.options(name), envs.option_notes(name)
            print(name)
            for k, v in opts.items():
                print(f"    {k} = {v!r}" + (f"    # {notes[k]}" if k in notes else ""))
        return 0
    from smm_jax.config_file import parse_sets

    sets = parse_sets(args.set)
    kwargs = {}
    if sets:
        from smm_jax.config import EnvConfig
        from smm_jax.configure import default_config, override

        cfg = default_config(args.render)
        cfg = override(cfg.replace(env=EnvConfig(name=args.render)),
                       {k if k.startswith("env.") else f"env.{k}": v for k, v in sets.items()},
                       validate_now=False)
        kwargs = cfg.env.kwargs()
    with contextlib.redirect_stdout(io.StringIO()):
        env = envs.make(args.render, **kwargs)
    star = getattr(env, "star", None)
    if star is None:
        print(f"{args.render} has no maze to draw (nothing rendered)")
        return 0
    out = Path(args.out or f"{args.render}.png")
    from smm_jax.runs import plots

    plt = plots.pyplot()
    fig, ax = plt.subplots(figsize=(5, 5))
    star.draw(ax)
    ax.set_title(f"{args.render}: {star.num_halls} halls, length {star.hall_length:g}")
    plots.save_figure(fig, out)
    print(out)
    return 0


# ---------------------------------------------------------------------------------------------



# ---------------------------------------------------------------------------------------------
# keys

def cmd_keys(args) -> int:
    from smm_jax import config

    if args.markdown:
        if args.env or args.method:
            raise UsageError("--markdown lists the declarations' defaults; drop --env / --method")
        print(config.markdown(), end="")
        return 0
    cfg = opts = None
    if args.env or args.method:
        import envs

        from smm_jax.configure import default_config

        cfg = default_config(args.env or "point_star", args.method or "smm")
        opts = envs.options(cfg.env.name)
    rows = config.rows(cfg, opts)
    width = max(len(r[0]) for r in rows)
    for key, default, allow, leaf, help_ in rows:
        notes = "; ".join(x for x in (allow, "sweep" if leaf else "") if x)
        print(f"{key:<{width}}  {default or '-':<12}  {help_}" + (f" [{notes}]" if notes else ""))
    return 0
