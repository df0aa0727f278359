"""Orbax checkpoints of the whole TrainState (params, optimiser states, buffer, density, history, rng).

A run's checkpoints live in ``<run>/checkpoints/epoch_<NNNNNN>``, one directory per save, named by
the number of epochs done. Orbax writes each into a temporary directory and renames it when it is
complete, so a killed run never leaves a half checkpoint under a final name; ``latest`` skips any
directory orbax has not finalised. ``keep`` bounds how many are kept (oldest deleted first).

Restoring needs the abstract state (``jax.eval_shape(train.init, key)``), which fixes the tree
structure, the static fields (histogram grid) and the shapes; a checkpoint of another config fails
to restore and is reported like an unreadable one.
"""
from __future__ import annotations

import logging
import math
import os
import re
import shutil
from pathlib import Path
from typing import Any, Callable

import jax
import numpy as np

_NAME = re.compile(r"^epoch_(\d+)$")


class CheckpointError(RuntimeError):
    """No checkpoint could be restored; the message names each one tried and why it failed."""


def _quiet_orbax():
    # Orbax logs every save/restore at INFO through absl; keep the CLI's stderr for the user.
    for name in ("absl", "orbax", "orbax.checkpoint"):
        logging.getLogger(name).setLevel(logging.WARNING)


def _checkpointer():
    import orbax.checkpoint as ocp  # slow import; only when checkpointing

    _quiet_orbax()
    return ocp.StandardCheckpointer()


def name_of(epoch: int) -> str:
    return f"epoch_{int(epoch):06d}"


def _finalised(path: Path) -> bool:
    # Orbax renames the temporary directory on commit; on filesystems without atomic rename it
    # writes commit_success.txt instead. Either way an unfinished save has no final name or marker.
    return path.is_dir() and ((path / "_CHECKPOINT_METADATA").exists()
                              or (path / "commit_success.txt").exists())


def list_checkpoints(directory) -> list[tuple[int, Path]]:
    """(epoch, path) of every finalised checkpoint under ``directory``, oldest first."""
    d = Path(directory)
    if not d.is_dir():
        return []
    out = []
    for p in d.iterdir():
        m = _NAME.match(p.name)
        if m and _finalised(p):
            out.append((int(m.group(1)), p))
    return sorted(out)


def save(directory, epoch: int, state: Any, keep: int | None = 3) -> Path:
    """Saves ``state`` as ``directory/epoch_<epoch>`` (replacing one of that name) and keeps the
    newest ``keep`` checkpoints (None: all). Returns the checkpoint's path."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    path = d / name_of(epoch)
    state = _strip(jax.device_get(state))
    with _checkpointer() as ckpt:
        ckpt.save(path.absolute(), state, force=True)
        ckpt.wait_until_finished()
    if keep is not None:
        for _, old in list_checkpoints(d)[:-keep]:
            shutil.rmtree(old, ignore_errors=True)
    return path


def restore(path, abstract_state: Any) -> Any:
    """Restores the checkpoint at ``path`` into the structure of ``abstract_state``."""
    with _checkpointer() as ckpt:
        state = ckpt.restore(Path(path).absolute(),
                             None if abstract_state is None else _strip(abstract_state))
    if abstract_state is not None:
        state = _refill(state, abstract_state)
        _check_shapes(state, abstract_state)
    return state


def _empty(x) -> bool:
    return hasattr(x, "shape") and math.prod(x.shape) == 0


def _strip(tree):
    """Zero-size arrays (e.g. an MJX state's empty ``act`` for a body without actuator state) as
    None: orbax refuses to save them, and they carry nothing but a shape."""
    return jax.tree.map(lambda x: None if _empty(x) else x, tree)


def _refill(stripped, abstract):
    """Puts the zero-size arrays of ``abstract`` back into a tree restored from ``_strip``."""
    leaves, treedef = jax.tree.flatten(abstract)
    it = iter(jax.tree.leaves(stripped))
    out = [np.zeros(x.shape, x.dtype) if _empty(x) else next(it) for x in leaves]
    if next(it, None) is not None:
        raise CheckpointError("it holds more arrays than this config's state")
    return jax.tree.unflatten(treedef, out)


def _check_shapes(state, abstract) -> None:
    """Orbax restores an array of another shape as saved; a checkpoint of another config (other
    buffer capacity, network sizes, number of seeds) must fail instead."""
    got = jax.tree_util.tree_flatten_with_path(state)[0]
    want = jax.tree_util.tree_flatten_with_path(abstract)[0]
    if len(got) != len(want):
        raise CheckpointError(f"it holds {len(got)} arrays, this config's state has {len(want)}")
    for (p, a), (_, b) in zip(got, want):
        if tuple(a.shape) != tuple(b.shape):
            raise CheckpointError(f"{jax.tree_util.keystr(p)} has shape {tuple(a.shape)}, "
                                  f"this config's state needs {tuple(b.shape)} (a checkpoint of another "
                                  "config?)")


def restore_latest(directory, abstract_state: Any, warn: Callable[[str], None] | None = None,
                   ) -> tuple[int, Path, Any]:
    """(epoch, path, state) of the newest checkpoint that restores; each one that does not is
    reported through ``warn`` by name and the one before it is tried. Raises CheckpointError when
    none restores (or there are none)."""
    found = list_checkpoints(directory)
    if not found:
        raise CheckpointError(f"no checkpoint in {directory}")
    failures = []
    for epoch, path in reversed(found):
        try:
            return epoch, path, restore(path, abstract_state)
        except Exception as e:  # any reason a checkpoint cannot be read is reported
            why = _one_line(e)
            failures.append(f"{path.name}: {why}")
            if warn is not None:
                warn(f"checkpoint {path} cannot be read ({why}); trying the previous one")
    raise CheckpointError(f"no readable checkpoint in {directory} (tried {'; '.join(failures)})")


def _one_line(e: BaseException) -> str:
    msg = str(e).strip().splitlines()
    text = msg[0] if msg else ""
    return f"{type(e).__name__}: {text[:200]}" if text else type(e).__name__


def latest_path(directory) -> Path | None:
    found = list_checkpoints(directory)
    return found[-1][1] if found else None


def remove_all(directory) -> None:
    if os.path.isdir(directory):
        shutil.rmtree(directory)
