"""Running a trainer epoch by epoch, for one seed or a vmapped group: what the CLI's ``train``
does between building the config and writing the pictures.

* ``Runner``: the compiled init / epoch for ``seeds`` (one seed unbatched, several vmapped,
  optionally sharded over devices) and the host-side views of its metrics and visits;
* ``run_epochs``: the loop. It dispatches epoch k+1 before writing epoch k's metrics (the host
  writes while the device computes), checkpoints through ``save`` every ``save_every`` epochs,
  stops at a non-finite loss (keeping the last good checkpoint) or after a Ctrl-C (``GracefulStop``);
* ``Hooks``: callbacks into the loop, for tests and tools (a loss that goes NaN, a Ctrl-C at a
  given epoch, a kill after epoch k).
"""
from __future__ import annotations

import dataclasses
import signal
import threading
from typing import Callable

LOSSES = ("critic_loss", "actor_loss", "alpha_loss", "disc_loss", "vae_loss", "icm_loss")


class Runner:
    """init / epoch for ``seeds``: one seed runs unbatched, N seeds as one vmapped program. States
    and metrics of a single seed get a leading axis of 1 on the host side only (``per_seed``).
    ``epoch`` donates its input state (XLA updates the replay and the rest in place instead of
    holding two copies), so a state passed to it must not be read afterwards."""

    def __init__(self, train, seeds: list[int], devices=None):
        import jax
        import jax.numpy as jnp

        from smm_jax import parallel
        from smm_jax.train import vmap_epoch

        self.train, self.seeds, self.n = train, list(seeds), len(seeds)
        opts = {"compiler_options": train.compiler_options}     # the env's XLA options, if any
        if self.n == 1:
            self.keys = jax.random.key(self.seeds[0])
            self.init = jax.jit(train.init, **opts)
            self.epoch = jax.jit(train.epoch, donate_argnums=0, **opts)
        elif devices is not None:       # the seed axis sharded over a device mesh
            mesh = parallel.seed_mesh(parallel.resolve_devices(devices))
            parallel.check_seeds(self.n, mesh)
            self.keys = jax.vmap(jax.random.key)(jnp.asarray(self.seeds, jnp.uint32))
            self.init = parallel.sharded(train.init, mesh, **opts)
            self.epoch = parallel.sharded(train.epoch, mesh, batch=vmap_epoch, donate=True, **opts)
        else:
            self.keys = jax.vmap(jax.random.key)(jnp.asarray(self.seeds, jnp.uint32))
            self.init = jax.jit(jax.vmap(train.init), **opts)
            self.epoch = jax.jit(vmap_epoch(train.epoch), donate_argnums=0, **opts)

    def abstract(self):
        import jax

        init = self.train.init if self.n == 1 else jax.vmap(self.train.init)
        return jax.eval_shape(init, self.keys)

    def per_seed(self, tree):
        import numpy as np

        host = {k: np.asarray(v) for k, v in tree.items()}
        if self.n == 1:
            host = {k: v[None] for k, v in host.items()}
        host = {k: np.array(v, copy=True) for k, v in host.items()}
        return host

    def visits(self, ts):
        """(S, K, *grid.shape) visit counts of ``ts``; None when the run has no grid."""
        import numpy as np

        if ts.visits is None:
            return None
        counts = np.asarray(ts.visits.counts)
        if self.n == 1:
            counts = counts[None]
        return counts.reshape(counts.shape[:2] + tuple(self.train.grid.shape))


class GracefulStop:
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


def nonfinite_losses(host: dict, seeds: list[int]) -> list[str]:
    import numpy as np

    bad = []
    for i, s in enumerate(seeds):
        if not bool(host["nonfinite"][i]):
            continue
        names = [k for k in LOSSES if k in host and not np.isfinite(host[k][i])]
        bad.append(f"seed {s}: {', '.join(names) or 'a loss'}")
    return bad


@dataclasses.dataclass
class Hooks:
    """Callbacks into ``run_epochs``. ``on_metrics(epoch, host)`` may change an epoch's host-side
    metrics before they are checked (a test's NaN); ``on_epoch_end(epoch)`` runs after they are
    recorded (a test's Ctrl-C); ``stop_after`` ends the loop after that epoch as a kill would: no
    extra checkpoint."""
    on_metrics: list[Callable] = dataclasses.field(default_factory=list)
    on_epoch_end: list[Callable] = dataclasses.field(default_factory=list)
    stop_after: int | None = None


def run_epochs(runner: Runner, ts, start: int, num_epochs: int, *, save: Callable, save_every: int,
               record: Callable, stop: GracefulStop, hooks: Hooks | None = None,
               peek: Callable | None = None):
    """Epochs start+1 .. num_epochs (or ``hooks.stop_after``) of ``runner`` from state ``ts``.
    ``save(epoch, ts)`` checkpoints; ``record(epoch, host)`` writes an epoch's per-seed metrics;
    ``peek(epoch, ts)``, when given, sees each good epoch's state before it is donated to the next
    epoch (to copy out what is read later, as a video's policy; it should not wait on the device).
    Returns (ts, last epoch done, status, the seeds' non-finite losses): status is "done",
    "stopped" (``stop_after``), "nonfinite" or "interrupted". ``ts`` is donated to each epoch:
    the returned one is the last epoch's, and valid."""
    import jax

    hooks = hooks or Hooks()
    stop_at = num_epochs if hooks.stop_after is None else min(num_epochs, hooks.stop_after)
    # The epoch donates its input state: ``ts`` is only valid until the next epoch is dispatched,
    # so everything that reads it (the NaN check, the checkpoint) comes first.
    pending = runner.epoch(ts) if start < stop_at else None
    done = start
    for epoch in range(start + 1, stop_at + 1):
        ts, metrics = pending
        host = runner.per_seed(jax.device_get(metrics))       # waits for the epoch
        for hook in hooks.on_metrics:
            hook(epoch, host)
        bad = nonfinite_losses(host, runner.seeds)
        stopping = stop.requested and epoch < stop_at    # a later Ctrl-C: the next epoch
        if not bad and (epoch % save_every == 0 or epoch == num_epochs or stopping):
            save(epoch, ts)
        if not bad and peek is not None:
            peek(epoch, ts)
        pending = None if bad or stopping or epoch == stop_at else runner.epoch(ts)
        done = epoch
        record(epoch, host)
        for hook in hooks.on_epoch_end:
            hook(epoch)
        if bad:
            return ts, done, "nonfinite", bad
        if stopping:
            return ts, done, "interrupted", []
    return ts, done, "done" if done == num_epochs else "stopped", []
