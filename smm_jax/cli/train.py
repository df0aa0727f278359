"""``smm-jax train``: the config of a new run (or a resumed one), its run directory, the epoch
loop (``smm_jax.runner``) with checkpoints, metrics, TensorBoard and the progress bar, and the
pictures at the end."""
from __future__ import annotations

import contextlib
import datetime
import io
import sys
from pathlib import Path

from smm_jax.cli import EXIT_INTERRUPTED, EXIT_NONFINITE, QUICK_STEPS, UsageError, _heavy



def build_config(args):
    """The resolved config of a new run: env/method defaults, then --config, --set, --steps, --seed."""
    from smm_jax.configure import default_config, override
    from smm_jax.config_file import load_config_file, parse_sets

    file_values = load_config_file(args.config) if args.config else {}
    sets = parse_sets(args.set)
    env = args.env or sets.pop("env.name", None) or file_values.pop("env.name", None) or "point_star"
    method = args.method or sets.pop("method", None) or file_values.pop("method", None) or "smm"
    file_values.pop("env.name", None), file_values.pop("method", None)
    if not isinstance(env, str) or not isinstance(method, str):
        raise UsageError("env.name and method must be strings")
    cfg = default_config(env, method)
    cfg = override(cfg, file_values, validate_now=False)
    cfg = override(cfg, sets, validate_now=False)
    budget_given = (args.steps is not None or "train.total_env_steps" in file_values
                    or "train.total_env_steps" in sets)
    if args.steps is not None:
        cfg = override(cfg, {"train.total_env_steps": args.steps}, validate_now=False)
    elif not budget_given and env in QUICK_STEPS:
        cfg = override(cfg, {"train.total_env_steps": min(cfg.train.total_env_steps, QUICK_STEPS[env])},
                       validate_now=False)
    if args.seed is not None:
        cfg = override(cfg, {"train.seed": args.seed}, validate_now=False)
    from smm_jax.config import validate

    return validate(cfg)


# ---------------------------------------------------------------------------------------------
# train

def _default_out(cfg) -> Path:
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{cfg.env.name.replace(':', '-')}-{cfg.method}-{stamp}"


def cmd_train(args, hooks=None) -> int:
    """``hooks``: a ``runner.Hooks`` for tests (a NaN, a Ctrl-C or a kill at a given epoch)."""
    _heavy()
    import numpy as np

    from smm_jax import checkpoint
    from smm_jax import runner as runner_lib
    from smm_jax.config import to_dict
    from smm_jax.configure import from_dict
    from smm_jax.runs import MetricsLog, RunDir, TensorBoard, jsonable
    from smm_jax.runs import progress as progress_lib
    from smm_jax.train import make_train

    if args.checkpoint_every < 1:
        raise UsageError(f"--checkpoint-every must be >= 1 (got {args.checkpoint_every})")
    if args.keep < 1:
        raise UsageError(f"--keep must be >= 1 (got {args.keep})")
    if args.video_every is not None and args.video_every < 1:
        raise UsageError(f"--video-every must be >= 1 (got {args.video_every})")
    if args.resume:
        given = [f for f, v in (("--env", args.env), ("--method", args.method), ("--config", args.config),
                                ("--set", args.set), ("--steps", args.steps), ("--seeds", args.seeds),
                                ("--seed", args.seed), ("--out", args.out), ("--overwrite", args.overwrite))
                 if v]
        if given:
            raise UsageError(f"--resume continues a run with its saved config; drop {', '.join(given)}")
        run = RunDir.open(args.resume)
        info = run.run_info()
        seeds = info.get("seeds")
        if not (isinstance(seeds, list) and seeds and all(isinstance(s, int) for s in seeds)):
            raise UsageError(f"--resume {run}: {run.run_file.name} has no valid 'seeds' list")
        cfg = from_dict(run.config_dict())
    else:
        cfg = build_config(args)
        if args.seeds is not None and args.seeds < 1:
            raise UsageError(f"--seeds must be >= 1 (got {args.seeds})")
        seeds = [cfg.train.seed + i for i in range(args.seeds or 1)]
        run = RunDir.check_new(args.out or _default_out(cfg), args.overwrite)

    with contextlib.redirect_stdout(io.StringIO()):
        train = make_train(cfg)           # validates and builds the env: errors before any write
    runner = runner_lib.Runner(train, seeds, args.devices)
    videos = EpochVideos(args.video_every, cfg, train.env, run, seeds) if args.video_every else None
    num_epochs = train.num_epochs
    say = lambda text: print(text, file=sys.stderr, flush=True)

    log = MetricsLog(run.metrics_file)
    start_epoch, ts, purge = 0, None, None
    if args.resume:
        found = checkpoint.list_checkpoints(run.checkpoints)
        if found:
            start_epoch, path, ts = checkpoint.restore_latest(run.checkpoints, runner.abstract(), warn=say)
            purge = int(np.max(np.asarray(ts.env_steps))) + 1
            say(f"resuming {run} from {path.name} (epoch {start_epoch}/{num_epochs})")
        else:
            say(f"{run} has no checkpoint yet; starting it again from epoch 0")
            purge = 0
        log.truncate(start_epoch)
        run.update_run_info(status="running", resumed_at=_now())
    else:
        run.create(args.overwrite)
        run.write_config(to_dict(cfg))
        run.write_run_info({"seeds": seeds, "env": cfg.env.name, "method": cfg.method,
                            "num_epochs": num_epochs,
                            "steps_per_epoch": cfg.train.steps_per_epoch, "status": "running",
                            "created": _now(), "command": ["smm-jax"] + list(args.argv)})
        say(f"run directory: {run}")
    say(f"{cfg.env.name} / {cfg.method}: {num_epochs} epochs of {cfg.train.steps_per_epoch} env steps "
        f"({cfg.train.total_env_steps:,} env steps with warm-up), {len(seeds)} seed(s) {seeds}")

    tb = TensorBoard(run.tb, seeds, purge_step=purge)
    last_ckpt = checkpoint.latest_path(run.checkpoints) if args.resume else None

    def save(epoch, state):
        nonlocal last_ckpt
        tb.flush()
        try:
            last_ckpt = checkpoint.save(run.checkpoints, epoch, state, keep=args.keep)
        except Exception as e:  # disk full, ...: say so and keep training
            say(f"smm-jax: warning: checkpoint of epoch {epoch} failed ({checkpoint._one_line(e)}); "
                f"last good checkpoint: {last_ckpt or 'none'}")

    bar = progress_lib.make(num_epochs, start_epoch, cfg.train.steps_per_epoch, quiet=args.quiet)
    done_epoch = start_epoch

    def record(epoch, host):
        nonlocal done_epoch
        done_epoch = epoch     # what a second Ctrl-C, raised in the loop, reports as done
        records = [{"seed": s, "epoch": epoch, **jsonable({k: v[i] for k, v in host.items()})}
                   for i, s in enumerate(seeds)]
        log.append(records)
        for rec in records:
            tb.add(rec["seed"], rec)
        bar.update(epoch, int(np.max(host["env_steps"])), _progress_values(host, records))
        if videos is not None:
            videos.write(epoch, int(np.max(host["env_steps"])), tb, say)

    if ts is None:
        ts = runner.init(runner.keys)
    code = 0
    try:
        with bar, runner_lib.GracefulStop(say) as stop:
            ts, done_epoch, status, bad = runner_lib.run_epochs(
                runner, ts, start_epoch, num_epochs, save=save, save_every=args.checkpoint_every,
                record=record, stop=stop, hooks=hooks, peek=videos and videos.peek)
            if status == "nonfinite":
                where = (f"Last good checkpoint: {last_ckpt} (smm-jax train --resume {run})." if last_ckpt
                         else "No checkpoint was saved before it.")
                bar.close()
                print(f"smm-jax: error: non-finite loss at epoch {done_epoch}/{num_epochs} "
                      f"({'; '.join(bad)}); the run stopped. {where}", file=sys.stderr, flush=True)
                code = EXIT_NONFINITE
            elif status == "interrupted":
                bar.close()
                say(f"interrupted: stopped after epoch {done_epoch} (checkpoint "
                    f"{last_ckpt.name if last_ckpt else 'none'}); resume with: smm-jax train --resume {run}")
                code = EXIT_INTERRUPTED
    except KeyboardInterrupt:      # a second Ctrl-C: the state in flight is not saved
        bar.close()
        say(f"interrupted again: quit without saving epoch {done_epoch + 1}; last good checkpoint: "
            f"{last_ckpt or 'none'} (smm-jax train --resume {run})")
        status, code = "interrupted", EXIT_INTERRUPTED
    finally:
        tb.close()
    run.update_run_info(status=status, epochs_done=done_epoch, finished=_now(),
                        last_checkpoint=str(last_ckpt.name) if last_ckpt else None)
    if code:
        return code
    if status == "stopped":
        say(f"stopped after epoch {done_epoch}; resume with: smm-jax train --resume {run}")
    if not args.no_plot and done_epoch > 0:
        try:
            pictures = make_plots(run, cfg, train.env, train.grid, runner.visits(ts), seeds)
            say("pictures: " + ", ".join(str(p) for p in pictures))
            print(pictures[0])
        except Exception as e:  # a failed plot must not fail a finished run
            say(f"smm-jax: warning: plotting failed ({type(e).__name__}: {e}); metrics are in "
                f"{run.metrics_file}")
    return code


class EpochVideos:
    """--video-every N: after every N-th epoch, a video of the first seed's skills (as ``eval --video``,
    from one start and with the same action noise each time, so videos of epochs compare) to
    videos/epoch_<N>.mp4 and, at half size (every other pixel, to keep the event file small), to
    TensorBoard. The rollout is its own program, compiled at the first video and reused: the
    training epoch is not traced again. A video that fails to write is a warning, not a failed run."""

    def __init__(self, every: int, cfg, env, run, seeds):
        from smm_jax import video

        self.every, self.run, self.seeds, self.video = every, run, seeds, video
        self.rollout = video.SkillRollout(cfg, env)
        if self.rollout.model is not None:
            video.open_renderer(self.rollout.model).close()    # no OpenGL here: said before training
        self.policies = {}

    def peek(self, epoch, ts):
        """Copies the first seed's policy out of an N-th epoch's state before it is donated."""
        import jax
        import jax.numpy as jnp

        if epoch % self.every == 0:
            first = jnp.copy if len(self.seeds) == 1 else (lambda x: x[0])
            self.policies[epoch] = jax.tree.map(first, ts.sac.policy)

    def write(self, epoch, env_steps, tb, say):
        import jax
        import numpy as np

        policy = self.policies.pop(epoch, None)
        if policy is None:
            return
        small = []

        def keep_small(frames):
            for f in frames:
                small.append(f[::2, ::2])
                yield f

        try:
            self.run.videos.mkdir(exist_ok=True)
            episodes = self.rollout(policy, jax.random.key(self.seeds[0]))
            frames = keep_small(self.video.draw(self.rollout, episodes))
            self.video.write(self.run.videos / f"epoch_{epoch:06d}", frames, self.rollout.fps)
            tb.add_video(self.seeds[0], "skills", np.stack(small), env_steps, self.rollout.fps)
        except Exception as e:
            say(f"smm-jax: warning: the video of epoch {epoch} failed ({type(e).__name__}: {e})")


def _progress_values(host: dict, records: list[dict]) -> dict:
    import numpy as np

    out = {}
    for k in ("episode_return", "reward", "disc_loss", "alpha"):
        if k in host:
            with np.errstate(all="ignore"):
                v = host[k].astype(np.float64)
                out[k] = float(np.nanmean(v)) if np.any(np.isfinite(v)) else float("nan")
    return out


def _now() -> str:
    return datetime.datetime.now().isoformat(timespec="seconds")


def make_plots(run, cfg, env, grid, visits, seeds, fmt: str = "png") -> list[Path]:
    """heatmap.<fmt> (per-skill visits, maze drawn when the env has one; none without a density
    grid) and curves.<fmt>."""
    from smm_jax.runs import plots, read_metrics

    curves = plots.plot_curves([(run.path.name, read_metrics(run.metrics_file))], run.path / f"curves.{fmt}")
    if grid is None:
        return [Path(curves)]
    star = getattr(env, "star", None)
    title = f"{cfg.env.name} / {cfg.method}: visits per skill (log 1+count)"
    heat = plots.plot_heatmaps(visits, grid, run.path / f"heatmap.{fmt}", star=star, title=title, seeds=seeds)
    return [Path(heat), Path(curves)]


