"""Progress of a training run on stderr: a live rich bar on a terminal, else a line every few epochs.

Both show epoch, env steps, steps/s (measured after the first epoch, which includes compiling),
ETA and a few metrics (mean over seeds). ``update`` is called once per epoch on the host.
"""
from __future__ import annotations

import math
import sys
import time

SHOW = (("return", "episode_return"), ("reward", "reward"), ("H[z|s]", "disc_loss"), ("alpha", "alpha"),
        ("goals", "goals_reached"))


def _fmt(v) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "nan"
    a = abs(v)
    return f"{v:.3g}" if (a >= 1e-2 and a < 1e4) or a == 0 else f"{v:.2e}"


def summary(values: dict) -> str:
    return "  ".join(f"{name} {_fmt(values[k])}" for name, k in SHOW if k in values)


def _eta(seconds: float | None) -> str:
    if seconds is None or not math.isfinite(seconds):
        return "--:--"
    seconds = int(round(seconds))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class _Clock:
    def __init__(self, total_epochs: int, start_epoch: int, steps_per_epoch: int):
        self.total, self.start, self.spe = total_epochs, start_epoch, steps_per_epoch
        self.t0 = time.perf_counter()
        self.t_first = None        # end of the first epoch of this process (compile included)
        self.first_epoch = None

    def tick(self, epoch: int):
        now = time.perf_counter()
        if self.t_first is None:
            self.t_first, self.first_epoch = now, epoch
            return None, None
        rate = (epoch - self.first_epoch) * self.spe / max(now - self.t_first, 1e-9)
        eta = (self.total - epoch) * self.spe / rate if rate > 0 else None
        return rate, eta


class LineProgress:
    """A line to ``stream`` every ``every`` epochs (and the first and the last)."""

    def __init__(self, total_epochs: int, start_epoch: int, steps_per_epoch: int, stream=None, every=None):
        self.clock = _Clock(total_epochs, start_epoch, steps_per_epoch)
        self.stream = sys.stderr if stream is None else stream
        self.every = every or max(1, round((total_epochs - start_epoch) / 25))
        self.total = total_epochs

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def message(self, text: str):
        print(text, file=self.stream, flush=True)

    def update(self, epoch: int, env_steps: int, values: dict):
        rate, eta = self.clock.tick(epoch)
        if epoch == self.clock.first_epoch or epoch == self.total or epoch % self.every == 0:
            speed = "compiled" if rate is None else f"{rate:,.0f} steps/s"
            self.message(f"epoch {epoch}/{self.total}  steps {env_steps:,}  {speed}  eta {_eta(eta)}  "
                         f"{summary(values)}")

    def close(self):
        pass


class RichProgress:
    """A live rich progress bar on stderr."""

    def __init__(self, total_epochs: int, start_epoch: int, steps_per_epoch: int, stream=None):
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

        self.clock = _Clock(total_epochs, start_epoch, steps_per_epoch)
        self.console = Console(file=sys.stderr if stream is None else stream)
        self.progress = Progress(
            TextColumn("epoch"), MofNCompleteColumn(), BarColumn(bar_width=24),
            TextColumn("{task.fields[steps]} steps  {task.fields[speed]}  eta {task.fields[eta]}  "
                       "{task.fields[metrics]}"),
            console=self.console, transient=False, refresh_per_second=4)
        self.task = self.progress.add_task("train", total=total_epochs, completed=start_epoch,
                                           steps="0", speed="compiling...", eta="--:--", metrics="")

    def __enter__(self):
        self.progress.start()
        return self

    def __exit__(self, *exc):
        self.close()

    def message(self, text: str):
        self.progress.console.print(text, markup=False, highlight=False)

    def update(self, epoch: int, env_steps: int, values: dict):
        rate, eta = self.clock.tick(epoch)
        self.progress.update(self.task, completed=epoch, steps=f"{env_steps:,}",
                             speed="compiled" if rate is None else f"{rate:,.0f} steps/s",
                             eta=_eta(eta), metrics=summary(values))

    def close(self):
        self.progress.stop()


def make(total_epochs: int, start_epoch: int, steps_per_epoch: int, quiet: bool = False, stream=None):
    stream = sys.stderr if stream is None else stream
    if not quiet and hasattr(stream, "isatty") and stream.isatty():
        return RichProgress(total_epochs, start_epoch, steps_per_epoch, stream)
    return LineProgress(total_epochs, start_epoch, steps_per_epoch, stream)
