"""metrics.jsonl (one line per epoch per seed) and TensorBoard scalars (and videos)."""
from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from smm_jax.runs.rundir import atomic_write_text


def _plain(v):
    """A JSON value for a metric: NaN/inf -> None, arrays -> (nested) lists, numpy -> Python."""
    a = np.asarray(v)
    if a.ndim > 0:
        return [_plain(x) for x in a]
    x = a.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def jsonable(metrics: dict[str, Any]) -> dict[str, Any]:
    return {k: _plain(v) for k, v in metrics.items()}


def split_seeds(metrics: dict[str, Any], num_seeds: int) -> list[dict[str, np.ndarray]]:
    """Per-seed dicts from metrics whose leaves carry a leading seed axis."""
    host = {k: np.asarray(v) for k, v in metrics.items()}
    return [{k: v[i] for k, v in host.items()} for i in range(num_seeds)]


class MetricsLog:
    """Appends whole lines to metrics.jsonl (flushed and fsynced), so a killed run leaves at most a
    torn last line, which ``read_metrics`` skips and ``truncate`` removes."""

    def __init__(self, path):
        self.path = Path(path)

    def append(self, records: Iterable[dict]) -> None:
        text = "".join(json.dumps(r, allow_nan=False, sort_keys=False) + "\n" for r in records)
        if not text:
            return
        with open(self.path, "a") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())

    def truncate(self, last_epoch: int) -> int:
        """Atomically keeps only the lines of epochs <= ``last_epoch``; returns how many were kept."""
        keep = [r for r in read_metrics(self.path) if r.get("epoch", 0) <= last_epoch]
        atomic_write_text(self.path, "".join(json.dumps(r, allow_nan=False) + "\n" for r in keep))
        return len(keep)


def read_metrics(path) -> list[dict]:
    """The records of a metrics.jsonl; a torn or malformed line (a killed writer) is skipped."""
    path = Path(path)
    if not path.exists():
        return []
    out = []
    with open(path) as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(rec, dict):
                out.append(rec)
    return out


class TensorBoard:
    """One tensorboardX writer per seed (``tb/seed_<s>``), scalars stepped by env steps.

    ``purge_step`` (on resume: the checkpoint's env steps + 1) makes TensorBoard drop the events a
    killed run wrote after its last checkpoint, so a resumed run's curves have no duplicates."""

    def __init__(self, directory, seeds: list[int], purge_step: int | None = None):
        from tensorboardX import SummaryWriter

        self.writers = {s: SummaryWriter(logdir=str(Path(directory) / f"seed_{s}"), purge_step=purge_step,
                                         flush_secs=30) for s in seeds}

    def add(self, seed: int, record: dict) -> None:
        w = self.writers[seed]
        step = int(record.get("env_steps") or 0)
        for k, v in record.items():
            if k in ("seed", "epoch", "env_steps") or v is None:
                continue
            if isinstance(v, list):
                if k == "goal_hits":
                    for i, x in enumerate(v):
                        if x is not None:
                            w.add_scalar(f"goal_hits/{i}", x, step)
                continue
            if isinstance(v, bool):
                v = float(v)
            w.add_scalar(k, v, step)

    def add_video(self, seed: int, tag: str, frames, step: int, fps: int) -> None:
        """``frames`` ((T, H, W, 3) uint8) as an animated GIF image at env step ``step``: the summary
        tensorboardX's ``add_video`` writes, encoded with imageio and Pillow (add_video's own encoder,
        moviepy, is not a dependency: it pins an older Pillow)."""
        from tensorboardX.proto.summary_pb2 import Summary

        from smm_jax.video import gif

        t, h, w, c = np.shape(frames)
        image = Summary.Image(height=h, width=w, colorspace=c, encoded_image_string=gif(frames, fps))
        summary = Summary(value=[Summary.Value(tag=tag, image=image)])
        self.writers[seed]._get_file_writer().add_summary(summary, step)   # as add_video does

    def flush(self) -> None:
        for w in self.writers.values():
            w.flush()

    def close(self) -> None:
        for w in self.writers.values():
            w.close()
