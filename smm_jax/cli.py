"""The ``smm-jax`` command: train, eval, plot, envs.

    smm-jax train [--env point_star] [--method smm|sac] [--config FILE] [--set key=value ...]
                  [--seeds N | --seed S] [--steps N] [--out DIR] [--overwrite] [--resume DIR]
                  [--checkpoint-every K] [--keep K] [--quiet] [--no-plot]
    smm-jax eval RUN_DIR [--episodes N] [--render] [--seed S]
    smm-jax plot RUN_DIR [RUN_DIR ...] [--format png|svg|pdf] [--out FILE]
    smm-jax envs [--render NAME] [--out FILE] [--set env.option=value ...]

A user mistake (unknown env or config key, bad value, unreadable config file, a run directory that
cannot be used) is one line ``smm-jax: error: ...`` on stderr and exit code 2, and leaves files on
disk as they were. A non-finite loss stops training after that epoch with exit code 3.
"""
from __future__ import annotations

import argparse
import contextlib
import datetime
import io
import json
import os
import signal
import sys
import threading
import time
from pathlib import Path

# = smm_jax.config.METHODS, spelled out so that `smm-jax --help` need not import jax (tested)
METHODS = ("smm", "sac", "count", "pseudocount", "icm")

EXIT_USAGE = 2
EXIT_NONFINITE = 3
EXIT_INTERRUPTED = 130
LOSSES = ("critic_loss", "actor_loss", "alpha_loss", "disc_loss", "vae_loss")
QUICK_STEPS = {"point_star": 20_000}   # the plain `smm-jax train` budget, unless one is given


class UsageError(Exception):
    """A mistake on the command line; printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UsageError(f"{message} (see `{self.prog} --help`)")


# ---------------------------------------------------------------------------------------------
# Imports of the heavy stack (jax, brax, mujoco), kept out of `--help`. mujoco's MJX prints
# "Failed to import warp" to stdout when warp is absent; keep stdout for our own output.

def _heavy():
    import warnings  # noqa: PLC0415

    warnings.filterwarnings("ignore", message="Brax System, piplines", category=UserWarning)
    with contextlib.redirect_stdout(io.StringIO()):
        import jax  # noqa: F401, PLC0415

        import envs  # noqa: F401, PLC0415
        from smm_jax import config  # noqa: F401, PLC0415
        from smm_jax import train  # noqa: F401, PLC0415


def _user_errors() -> tuple:
    _heavy()
    import envs  # noqa: PLC0415

    from smm_jax.checkpoint import CheckpointError  # noqa: PLC0415
    from smm_jax.config import ConfigError  # noqa: PLC0415
    from smm_jax.runs import RunDirError  # noqa: PLC0415

    return (UsageError, ConfigError, envs.EnvError, RunDirError, CheckpointError)


def _setup_compile_cache():
    """A persistent XLA cache (re-running a config skips compiling); SMM_JAX_COMPILE_CACHE=DIR
    moves it, =0 turns it off; JAX_COMPILATION_CACHE_DIR, when set, wins."""
    import jax  # noqa: PLC0415

    where = os.environ.get("SMM_JAX_COMPILE_CACHE")
    if where == "0" or os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        return
    if where is None:
        where = os.path.join(os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "smm-jax", "xla")
    try:
        os.makedirs(where, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", where)
    except OSError:
        pass


# ---------------------------------------------------------------------------------------------
# Config files and --set

def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def load_config_file(path) -> dict:
    """Flat {dotted key: value} from a TOML, YAML or JSON file (safe loaders only; nested sections
    and dotted keys both work)."""
    p = Path(path)
    suffix = p.suffix.lower()
    kinds = {".toml": "TOML", ".yaml": "YAML", ".yml": "YAML", ".json": "JSON"}
    if suffix not in kinds:
        raise UsageError(f"--config {p}: unknown format {suffix or '(no suffix)'!r}; use .toml, .yaml or .json")
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise UsageError(f"--config {p}: cannot read ({e.strerror})") from None
    kind = kinds[suffix]
    try:
        text = raw.decode("utf-8")
        if kind == "TOML":
            import tomllib  # noqa: PLC0415

            data = tomllib.loads(text)
        elif kind == "YAML":
            import yaml  # noqa: PLC0415

            data = yaml.safe_load(text)
        else:
            data = json.loads(text)
    except UnicodeDecodeError:
        raise UsageError(f"--config {p}: not UTF-8 text") from None
    except Exception as e:  # noqa: BLE001 (each loader has its own error type)
        msg = " ".join(str(e).split())
        raise UsageError(f"--config {p}: malformed {kind}: {msg[:200]}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise UsageError(f"--config {p}: expected a table of config keys, got a {type(data).__name__}")
    return _flatten(data)


def parse_sets(items: list[str]) -> dict:
    out = {}
    for item in items or []:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise UsageError(f"--set {item!r}: expected key=value, e.g. --set smm.num_skills=8")
        out[key.strip()] = value
    return out


def build_config(args):
    """The resolved config of a new run: env/method defaults, then --config, --set, --steps, --seed."""
    from smm_jax.config import default_config, override  # noqa: PLC0415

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
    budget_given = args.steps is not None or "train.total_env_steps" in file_values or "train.total_env_steps" in sets
    if args.steps is not None:
        cfg = override(cfg, {"train.total_env_steps": args.steps}, validate_now=False)
    elif not budget_given and env in QUICK_STEPS:
        cfg = override(cfg, {"train.total_env_steps": min(cfg.train.total_env_steps, QUICK_STEPS[env])},
                       validate_now=False)
    if args.seed is not None:
        cfg = override(cfg, {"train.seed": args.seed}, validate_now=False)
    from smm_jax.config import validate  # noqa: PLC0415

    return validate(cfg)


# ---------------------------------------------------------------------------------------------
# train

class Runner:
    """init / epoch for ``seeds``: one seed runs unbatched, N seeds as one vmapped program. States
    and metrics of a single seed get a leading axis of 1 on the host side only (``per_seed``).
    ``epoch`` donates its input state (XLA updates the replay and the rest in place instead of
    holding two copies), so a state passed to it must not be read afterwards."""

    def __init__(self, train, seeds: list[int], devices=None):
        import jax  # noqa: PLC0415
        import jax.numpy as jnp  # noqa: PLC0415

        from smm_jax import parallel  # noqa: PLC0415
        from smm_jax.train import vmap_epoch  # noqa: PLC0415

        self.train, self.seeds, self.n = train, list(seeds), len(seeds)
        if self.n == 1:
            self.keys = jax.random.key(self.seeds[0])
            self.init = jax.jit(train.init)
            self.epoch = jax.jit(train.epoch, donate_argnums=0)
        elif devices is not None:       # the seed axis sharded over a device mesh
            mesh = parallel.seed_mesh(parallel.resolve_devices(devices))
            parallel.check_seeds(self.n, mesh)
            self.keys = jax.vmap(jax.random.key)(jnp.asarray(self.seeds, jnp.uint32))
            self.init = parallel.sharded(train.init, mesh)
            self.epoch = parallel.sharded(train.epoch, mesh, batch=vmap_epoch, donate=True)
        else:
            self.keys = jax.vmap(jax.random.key)(jnp.asarray(self.seeds, jnp.uint32))
            self.init = jax.jit(jax.vmap(train.init))
            self.epoch = jax.jit(vmap_epoch(train.epoch), donate_argnums=0)

    def abstract(self):
        import jax  # noqa: PLC0415

        init = self.train.init if self.n == 1 else jax.vmap(self.train.init)
        return jax.eval_shape(init, self.keys)

    def per_seed(self, tree):
        import numpy as np  # noqa: PLC0415

        host = {k: np.asarray(v) for k, v in tree.items()}
        if self.n == 1:
            host = {k: v[None] for k, v in host.items()}
        host = {k: np.array(v, copy=True) for k, v in host.items()}
        return host

    def visits(self, ts):
        """(S, K, *grid.shape) visit counts of ``ts``; None when the run has no grid."""
        import numpy as np  # noqa: PLC0415

        if ts.visits is None:
            return None
        counts = np.asarray(ts.visits.counts)
        if self.n == 1:
            counts = counts[None]
        return counts.reshape(counts.shape[:2] + tuple(self.train.grid.shape))


def _default_out(cfg) -> Path:
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{cfg.env.name.replace(':', '-')}-{cfg.method}-{stamp}"


class _GracefulStop:
    """Ctrl-C while training: the first one lets the epoch in flight finish, checkpoints it and
    stops (``requested``); a second one raises KeyboardInterrupt at once. Outside the main thread
    (no signals there) it does nothing."""

    def __init__(self, say):
        self.say, self.requested, self._old = say, False, None

    def _handle(self, signum, frame):
        self.requested = True
        signal.signal(signal.SIGINT, signal.default_int_handler)
        self.say("smm-jax: Ctrl-C: stopping after the epoch in flight and checkpointing it "
                 "(Ctrl-C again quits without saving it)")

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        return False


def _nonfinite_losses(host: dict, seeds: list[int]) -> list[str]:
    import numpy as np  # noqa: PLC0415

    bad = []
    for i, s in enumerate(seeds):
        if not bool(host["nonfinite"][i]):
            continue
        names = [k for k in LOSSES if k in host and not np.isfinite(host[k][i])]
        bad.append(f"seed {s}: {', '.join(names) or 'a loss'}")
    return bad


def cmd_train(args) -> int:
    _heavy()
    import jax  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    from smm_jax import checkpoint  # noqa: PLC0415
    from smm_jax.config import from_dict, to_dict  # noqa: PLC0415
    from smm_jax.runs import MetricsLog, RunDir, TensorBoard, jsonable  # noqa: PLC0415
    from smm_jax.runs import progress as progress_lib  # noqa: PLC0415
    from smm_jax.train import make_train  # noqa: PLC0415

    if args.checkpoint_every < 1:
        raise UsageError(f"--checkpoint-every must be >= 1 (got {args.checkpoint_every})")
    if args.keep < 1:
        raise UsageError(f"--keep must be >= 1 (got {args.keep})")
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
    runner = Runner(train, seeds, args.devices)
    num_epochs = train.num_epochs
    say = lambda text: print(text, file=sys.stderr, flush=True)  # noqa: E731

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
        run.write_run_info({"seeds": seeds, "env": cfg.env.name, "method": cfg.method, "num_epochs": num_epochs,
                            "steps_per_epoch": cfg.train.steps_per_epoch, "status": "running",
                            "created": _now(), "command": ["smm-jax"] + list(args.argv)})
        say(f"run directory: {run}")
    say(f"{cfg.env.name} / {cfg.method}: {num_epochs} epochs of {cfg.train.steps_per_epoch} env steps "
        f"({cfg.train.total_env_steps:,} env steps with warm-up), {len(seeds)} seed(s) {seeds}")

    tb = TensorBoard(run.tb, seeds, purge_step=purge)
    stop_at = num_epochs if args.stop_after_epochs is None else min(num_epochs, args.stop_after_epochs)
    last_ckpt = checkpoint.latest_path(run.checkpoints) if args.resume else None
    status, code = "done", 0

    def save(epoch, state):
        nonlocal last_ckpt
        tb.flush()
        try:
            last_ckpt = checkpoint.save(run.checkpoints, epoch, state, keep=args.keep)
        except Exception as e:  # noqa: BLE001 (disk full, ...: say so and keep training)
            say(f"smm-jax: warning: checkpoint of epoch {epoch} failed ({checkpoint._one_line(e)}); "
                f"last good checkpoint: {last_ckpt or 'none'}")

    if ts is None:
        ts = runner.init(runner.keys)
    done_epoch = start_epoch
    stop = _GracefulStop(say)
    bar = progress_lib.make(num_epochs, start_epoch, cfg.train.steps_per_epoch, quiet=args.quiet)
    try:
        with bar, stop:
            # The epoch donates its input state: ``ts`` is only valid until the next epoch is
            # dispatched, so everything that reads it (the NaN check, the checkpoint) comes first.
            pending = runner.epoch(ts) if start_epoch < stop_at else None
            for epoch in range(start_epoch + 1, stop_at + 1):
                ts, metrics = pending
                host = runner.per_seed(jax.device_get(metrics))       # waits for the epoch
                if args.debug_nan_at_epoch == epoch:      # tests: a loss that went NaN
                    host["critic_loss"][0], host["nonfinite"][0] = np.nan, True
                bad = _nonfinite_losses(host, seeds)
                stopping = stop.requested and epoch < stop_at    # a later Ctrl-C: next epoch
                if not bad and (epoch % args.checkpoint_every == 0 or epoch == num_epochs or stopping):
                    save(epoch, ts)
                # Dispatch the next epoch before writing this one's metrics: the host writes while
                # the device computes.
                pending = None if bad or stopping or epoch == stop_at else runner.epoch(ts)
                done_epoch = epoch
                records = []
                for i, s in enumerate(seeds):
                    rec = {"seed": s, "epoch": epoch}
                    rec.update(jsonable({k: v[i] for k, v in host.items()}))
                    records.append(rec)
                log.append(records)
                for rec in records:
                    tb.add(rec["seed"], rec)
                bar.update(epoch, int(np.max(host["env_steps"])), _progress_values(host, records))
                for _ in range((args.debug_interrupt_at_epoch or []).count(epoch)):   # tests: Ctrl-C
                    signal.pthread_kill(threading.main_thread().ident, signal.SIGINT)
                if bad:
                    where = (f"Last good checkpoint: {last_ckpt} (smm-jax train --resume {run})." if last_ckpt
                             else "No checkpoint was saved before it.")
                    bar.close()
                    print(f"smm-jax: error: non-finite loss at epoch {epoch}/{num_epochs} "
                          f"({'; '.join(bad)}); the run stopped. {where}", file=sys.stderr, flush=True)
                    status, code = "nonfinite", EXIT_NONFINITE
                    break
                if stopping:
                    bar.close()
                    say(f"interrupted: stopped after epoch {epoch} (checkpoint {last_ckpt.name if last_ckpt else 'none'}); "
                        f"resume with: smm-jax train --resume {run}")
                    status, code = "interrupted", EXIT_INTERRUPTED
                    break
        if status == "done" and done_epoch < num_epochs:
            status = "stopped"     # --stop-after-epochs acts like a kill: no extra checkpoint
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
        say(f"stopped after epoch {done_epoch} (--stop-after-epochs); resume with: smm-jax train --resume {run}")
    if not args.no_plot and done_epoch > 0:
        try:
            pictures = make_plots(run, cfg, train.env, train.grid, runner.visits(ts), seeds)
            say("pictures: " + ", ".join(str(p) for p in pictures))
            print(pictures[0])
        except Exception as e:  # noqa: BLE001 (a failed plot must not fail a finished run)
            say(f"smm-jax: warning: plotting failed ({type(e).__name__}: {e}); metrics are in {run.metrics_file}")
    return code


def _progress_values(host: dict, records: list[dict]) -> dict:
    import numpy as np  # noqa: PLC0415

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
    from smm_jax.runs import plots, read_metrics  # noqa: PLC0415

    curves = plots.plot_curves([(run.path.name, read_metrics(run.metrics_file))], run.path / f"curves.{fmt}")
    if grid is None:
        return [Path(curves)]
    star = getattr(env, "star", None)
    title = f"{cfg.env.name} / {cfg.method}: visits per skill (log 1+count)"
    heat = plots.plot_heatmaps(visits, grid, run.path / f"heatmap.{fmt}", star=star, title=title, seeds=seeds)
    return [Path(heat), Path(curves)]


# ---------------------------------------------------------------------------------------------
# eval and plot: restore from a run directory

def _open_run(path):
    from smm_jax.config import from_dict  # noqa: PLC0415
    from smm_jax.runs import RunDir  # noqa: PLC0415
    from smm_jax.env_spec import spec_of  # noqa: PLC0415
    from smm_jax.train import make_env  # noqa: PLC0415

    run = RunDir.open(path, flag="run directory")
    info = run.run_info()
    cfg = from_dict(run.config_dict())
    with contextlib.redirect_stdout(io.StringIO()):
        env = make_env(cfg)
    return run, info, cfg, env, spec_of(cfg, env).grid


def _restore_raw(run, say):
    """The newest readable checkpoint as saved (nested dicts of numpy arrays), and its path."""
    from smm_jax import checkpoint  # noqa: PLC0415

    found = checkpoint.list_checkpoints(run.checkpoints)
    if not found:
        raise checkpoint.CheckpointError(f"{run} has no checkpoint (train it first)")
    tried = []
    for _, path in reversed(found):
        try:
            return path, checkpoint.restore(path, None)
        except Exception as e:  # noqa: BLE001
            why = checkpoint._one_line(e)
            tried.append(f"{path.name}: {why}")
            say(f"checkpoint {path} cannot be read ({why}); trying the previous one")
    raise checkpoint.CheckpointError(f"no readable checkpoint in {run.checkpoints} (tried {'; '.join(tried)})")


def cmd_eval(args) -> int:
    _heavy()
    import jax  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415

    from smm_jax.evaluate import make_evaluate  # noqa: PLC0415
    from smm_jax.runs import atomic_write_json, plots  # noqa: PLC0415

    if args.episodes < 1:
        raise UsageError(f"--episodes must be >= 1 (got {args.episodes})")
    say = lambda text: print(text, file=sys.stderr, flush=True)  # noqa: E731
    run, info, cfg, env, grid = _open_run(args.run)
    seeds = info.get("seeds") or [cfg.train.seed]
    path, raw = _restore_raw(run, say)
    policy, history, count = raw["sac"]["policy"], raw.get("history"), raw["history_count"]
    ev = make_evaluate(cfg, env, episodes=args.episodes)
    evaluate = jax.jit(ev)
    key = jax.random.key(args.seed)
    per_seed, trajectories = {}, None
    for i, s in enumerate(seeds):
        pick = (lambda x: x) if len(seeds) == 1 else (lambda x, i=i: x[i])
        out = jax.device_get(evaluate(jax.tree.map(pick, policy), None if history is None else jax.tree.map(pick, history),
                                      pick(np.asarray(count)), jax.random.fold_in(key, i)))
        per_seed[s] = {g: {"coverage": np.asarray(v["coverage"]).tolist(), "goals_reached": int(v["goals_reached"]),
                           "entropy": float(v["entropy"]), "episode_return": float(v["episode_return"]),
                           "visits": np.asarray(v["visits"]).tolist()}
                       for g, v in out.items()}
        if trajectories is None:
            trajectories = {g: np.asarray(v["xy"]) for g, v in out.items()}
    groups = list(ev.groups)
    per_seed = {s: {g: v[g] for g in groups} for s, v in per_seed.items()}
    trajectories = {g: trajectories[g] for g in groups}
    mean = {}
    for g in groups:
        rows = [per_seed[s][g] for s in seeds]
        mean[g] = {"coverage": np.mean([r["coverage"] for r in rows], axis=0).tolist() if ev.num_goals else [],
                   "goals_reached": float(np.mean([r["goals_reached"] for r in rows])),
                   "entropy": float(np.mean([r["entropy"] for r in rows])),
                   "episode_return": float(np.mean([r["episode_return"] for r in rows]))}
    max_entropy = float(np.log(grid.num_bins)) if grid is not None else float("nan")
    grid_info = None if grid is None else {"axes": list(grid.axes), "low": list(grid.low),
                                           "bin_width": grid.bin_width, "shape": list(grid.shape)}
    result = {"checkpoint": path.name, "epoch": int(np.max(np.asarray(raw["epoch"]))), "episodes": args.episodes,
              "seed": args.seed, "grid": grid_info,
              "max_entropy": max_entropy, "num_goals": ev.num_goals, "mean": mean,
              "seeds": {str(s): v for s, v in per_seed.items()}}
    atomic_write_json(run.path / "eval.json", result)
    print(_eval_table(cfg, result, seeds))
    say(f"wrote {run.path / 'eval.json'}")
    if args.render:
        out = plots.plot_trajectories(trajectories, run.path / "trajectories.png", grid=grid,
                                      star=getattr(env, "star", None),
                                      title=f"{cfg.env.name} / {cfg.method}: trajectories (seed {seeds[0]})")
        say(f"trajectories: {out}")
    return 0


def _eval_table(cfg, result, seeds) -> str:
    goals = result["num_goals"]
    head = f"{'group':<12} {'return':>8} {'entropy':>8} {'goals':>6}"
    if goals:
        head += "  coverage per goal (" + " ".join(f"g{i}" for i in range(goals)) + ")"
    lines = [f"{cfg.env.name} / {cfg.method}, checkpoint {result['checkpoint']}, {result['episodes']} episodes "
             f"per group, mean over {len(seeds)} seed(s); entropy in nats (max {result['max_entropy']:.2f})", head]
    for g, r in result["mean"].items():
        line = f"{g:<12} {r['episode_return']:>8.3f} {r['entropy']:>8.3f} {r['goals_reached']:>6.2f}"
        if goals:
            line += "  " + " ".join(f"{c:.2f}" for c in r["coverage"])
        lines.append(line)
    return "\n".join(lines)


def cmd_plot(args) -> int:
    _heavy()
    import numpy as np  # noqa: PLC0415

    from smm_jax.runs import plots, read_metrics  # noqa: PLC0415

    say = lambda text: print(text, file=sys.stderr, flush=True)  # noqa: E731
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
        except Exception as e:  # noqa: BLE001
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
        written.append(plots.plot_curves([(r.path.name, read_metrics(r.metrics_file)) for r, *_ in opened], out))
    for w in written:
        print(w)
    return 0


# ---------------------------------------------------------------------------------------------
# envs

def cmd_envs(args) -> int:
    _heavy()
    import envs  # noqa: PLC0415

    if not args.render:
        for name in envs.names() + [None] + envs.brax_names():
            if name is None:
                print("\nbrax's envs, as brax:NAME. They declare no density axes or bounds: SMM's histogram q "
                      "needs --set 'density.axes=[...]' --set 'density.bounds=[[lo,hi],...]'")
                continue
            opts, notes = envs.options(name), envs.option_notes(name)
            print(name)
            for k, v in opts.items():
                print(f"    {k} = {v!r}" + (f"    # {notes[k]}" if k in notes else ""))
        return 0
    sets = parse_sets(args.set)
    kwargs = {}
    if sets:
        from smm_jax.config import EnvConfig, default_config, override  # noqa: PLC0415

        cfg = default_config(args.render)
        cfg = override(cfg.replace(env=EnvConfig(name=args.render)),
                       {k if k.startswith("env.") else f"env.{k}": v for k, v in sets.items()}, validate_now=False)
        kwargs = cfg.env.kwargs()
    with contextlib.redirect_stdout(io.StringIO()):
        env = envs.make(args.render, **kwargs)
    star = getattr(env, "star", None)
    if star is None:
        print(f"{args.render} has no maze to draw (nothing rendered)")
        return 0
    out = Path(args.out or f"{args.render}.png")
    from smm_jax.runs import plots  # noqa: PLC0415

    plt = plots.pyplot()
    fig, ax = plt.subplots(figsize=(5, 5))
    star.draw(ax)
    ax.set_title(f"{args.render}: {star.num_halls} halls, length {star.hall_length:g}")
    plots.save_figure(fig, out)
    print(out)
    return 0


# ---------------------------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="smm-jax", description="State Marginal Matching in JAX: train, evaluate and plot runs.")
    sub = p.add_subparsers(dest="command", metavar="{train,eval,plot,envs}", parser_class=_Parser)
    sub.required = True

    t = sub.add_parser("train", help="train a run (or --resume one)",
                       description="Train SMM (or SAC) and write a run directory: config.json, metrics.jsonl, "
                                   "TensorBoard events (tb/), checkpoints/, heatmap.png, curves.png.")
    t.add_argument("--env", help="environment (default point_star; `smm-jax envs` lists them)")
    t.add_argument("--method", choices=METHODS, help="smm (default), sac, or a baseline: count, pseudocount, icm")
    t.add_argument("--config", metavar="FILE", help="config file (.toml, .yaml, .json): dotted keys or sections")
    t.add_argument("--set", action="append", metavar="KEY=VALUE", default=[],
                   help="override a config key, e.g. --set smm.num_skills=8 (repeatable)")
    seeds = t.add_mutually_exclusive_group()
    seeds.add_argument("--seeds", type=int, metavar="N", help="N seeds (train.seed, +1, ...) as one vmapped program")
    seeds.add_argument("--seed", type=int, metavar="S", help="the seed (train.seed)")
    t.add_argument("--devices", metavar="all|N", help="shard the seeds over all (or N) local devices "
                   "(--seeds must be a multiple); default: one device")
    t.add_argument("--steps", type=int, metavar="N", help="total env steps (train.total_env_steps; point_star "
                   f"defaults to {QUICK_STEPS['point_star']:,} here)")
    t.add_argument("--out", metavar="DIR", help="run directory (default runs/<env>-<method>-<time>)")
    t.add_argument("--overwrite", action="store_true", help="replace an existing run directory at --out")
    t.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its latest good checkpoint")
    t.add_argument("--checkpoint-every", type=int, default=10, metavar="K", help="checkpoint every K epochs (10)")
    t.add_argument("--keep", type=int, default=3, metavar="K", help="checkpoints kept (3)")
    t.add_argument("--quiet", action="store_true", help="no live bar: a line every few epochs")
    t.add_argument("--no-plot", action="store_true", help="skip heatmap.png / curves.png at the end")
    t.add_argument("--stop-after-epochs", type=int, help=argparse.SUPPRESS)   # tests: a kill after epoch k
    t.add_argument("--debug-nan-at-epoch", type=int, help=argparse.SUPPRESS)  # tests: NaN loss at epoch k
    t.add_argument("--debug-interrupt-at-epoch", type=int, action="append",   # tests: Ctrl-C after epoch k's
                   help=argparse.SUPPRESS)                                    # dispatch (repeat: twice)
    t.set_defaults(func=cmd_train)

    e = sub.add_parser("eval", help="roll out a trained run's skills and mixtures",
                       description="Restore a run's latest checkpoint, roll out each skill, the current and "
                                   "the historical mixture; print coverage and entropy; write eval.json.")
    e.add_argument("run", metavar="RUN_DIR")
    e.add_argument("--episodes", type=int, default=16, help="episodes per skill / mixture (16)")
    e.add_argument("--render", action="store_true", help="write trajectories.png (top-down)")
    e.add_argument("--seed", type=int, default=0, help="rollout seed (0)")
    e.set_defaults(func=cmd_eval)

    pl = sub.add_parser("plot", help="learning curves and visitation heatmaps of runs")
    pl.add_argument("runs", nargs="+", metavar="RUN_DIR")
    pl.add_argument("--format", choices=("png", "svg", "pdf"), default="png")
    pl.add_argument("--out", metavar="FILE", help="comparison curves of several runs (default curves-compare.FMT)")
    pl.set_defaults(func=cmd_plot)

    v = sub.add_parser("envs", help="list environments and options, or draw one")
    v.add_argument("--render", metavar="NAME", help="draw env NAME's maze (star envs)")
    v.add_argument("--out", metavar="FILE", help="picture file for --render (default NAME.png)")
    v.add_argument("--set", action="append", metavar="OPTION=VALUE", default=[], help="env option for --render")
    v.set_defaults(func=cmd_envs)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as e:
        print(f"smm-jax: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except SystemExit as e:     # --help
        return int(e.code or 0)
    args.argv = argv
    try:
        errors = _user_errors() + (OSError,)
        _setup_compile_cache()
        return args.func(args)
    except KeyboardInterrupt:
        print("smm-jax: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as e:  # noqa: BLE001
        if isinstance(e, errors if "errors" in locals() else (UsageError, OSError)):
            print(f"smm-jax: error: {_one_line(e)}", file=sys.stderr)
            return EXIT_USAGE
        raise


def _one_line(e: BaseException) -> str:
    if isinstance(e, OSError) and e.filename:
        return f"{e.filename}: {e.strerror or e}"
    return " ".join(str(e).split())


if __name__ == "__main__":
    sys.exit(main())
