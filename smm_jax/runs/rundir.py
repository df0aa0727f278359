"""The run directory: creating one safely, recognising one, atomic writes of its small files."""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

RUN_FILE = "run.json"
CONFIG_FILE = "config.json"
METRICS_FILE = "metrics.jsonl"
CHECKPOINTS = "checkpoints"
TB = "tb"
VIDEOS = "videos"


class RunDirError(ValueError):
    """A directory that cannot be used as asked (exists, missing, not a run); one-line message."""


def atomic_write_text(path, text: str) -> None:
    """Writes ``text`` to ``path`` through a temporary file in the same directory and a rename, so
    readers (and a crash) see the old file or the new one, never a half-written one."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(tmp, 0o666 & ~_umask())
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


@contextlib.contextmanager
def atomic_path(path):
    """A temporary path beside ``path``, with its suffix (writers that go by the suffix pick the
    format from it), that becomes ``path`` by a rename when the block ends, or is removed if the
    block raises: for files written by a library (a figure, a video) rather than as text."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        os.chmod(tmp, 0o666 & ~_umask())
        yield tmp
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_json(path, obj: Any) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n")


class RunDir:
    """Paths of one run directory; ``create`` / ``open`` check it first."""

    def __init__(self, path):
        self.path = Path(path)

    # -- paths ----------------------------------------------------------------------------------
    @property
    def run_file(self) -> Path:
        return self.path / RUN_FILE

    @property
    def config_file(self) -> Path:
        return self.path / CONFIG_FILE

    @property
    def metrics_file(self) -> Path:
        return self.path / METRICS_FILE

    @property
    def checkpoints(self) -> Path:
        return self.path / CHECKPOINTS

    @property
    def tb(self) -> Path:
        return self.path / TB

    @property
    def videos(self) -> Path:
        return self.path / VIDEOS

    def __str__(self) -> str:
        return str(self.path)

    # -- checks ---------------------------------------------------------------------------------
    @staticmethod
    def is_run(path) -> bool:
        p = Path(path)
        return (p / RUN_FILE).is_file() and (p / CONFIG_FILE).is_file()

    @classmethod
    def check_new(cls, path, overwrite: bool = False) -> "RunDir":
        """Checks that ``path`` may become a new run directory, without touching it: it is missing,
        empty, or (with ``overwrite``) an existing smm-jax run directory."""
        p = Path(path)
        if p.exists() and not p.is_dir():
            raise RunDirError(f"--out {p} exists and is not a directory")
        if p.is_dir() and any(p.iterdir()):
            if not overwrite:
                raise RunDirError(f"--out {p} exists and is not empty; pass --resume {p} to continue it "
                                  "or --overwrite to replace it")
            if not cls.is_run(p):
                raise RunDirError(f"--out {p} is not empty and is not an smm-jax run directory "
                                  f"(no {RUN_FILE}); refusing to --overwrite it")
        return cls(p)

    def create(self, overwrite: bool = False) -> "RunDir":
        """Makes the directory (clearing an old run there when ``overwrite``; check_new first)."""
        self.check_new(self.path, overwrite)
        if self.path.is_dir() and any(self.path.iterdir()):
            shutil.rmtree(self.path)
        self.path.mkdir(parents=True, exist_ok=True)
        return self

    @classmethod
    def open(cls, path, flag: str = "--resume") -> "RunDir":
        """An existing run directory, or RunDirError saying why ``path`` is not one."""
        p = Path(path)
        if not p.exists():
            raise RunDirError(f"{flag} {p}: no such directory")
        if not p.is_dir():
            raise RunDirError(f"{flag} {p}: not a directory")
        if not cls.is_run(p):
            raise RunDirError(f"{flag} {p}: not an smm-jax run directory (no {RUN_FILE} and {CONFIG_FILE})")
        return cls(p)

    # -- small files ----------------------------------------------------------------------------
    def read_json(self, name: str) -> dict:
        path = self.path / name
        try:
            with open(path) as f:
                obj = json.load(f)
        except json.JSONDecodeError as e:
            raise RunDirError(f"{path}: not valid JSON ({e.msg} at line {e.lineno})") from None
        except OSError as e:
            raise RunDirError(f"{path}: cannot read ({e.strerror})") from None
        if not isinstance(obj, dict):
            raise RunDirError(f"{path}: expected a JSON object")
        return obj

    def run_info(self) -> dict:
        return self.read_json(RUN_FILE)

    def write_run_info(self, info: dict) -> None:
        atomic_write_json(self.run_file, info)

    def update_run_info(self, **changes) -> dict:
        info = self.run_info()
        info.update(changes)
        self.write_run_info(info)
        return info

    def config_dict(self) -> dict:
        return self.read_json(CONFIG_FILE)

    def write_config(self, d: dict) -> None:
        atomic_write_json(self.config_file, d)
