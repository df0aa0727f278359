"""smm_jax.checkpoint: the whole TrainState round-trips; retention; unreadable checkpoints skipped."""
from __future__ import annotations

import jax
import numpy as np
import pytest

from smm_jax import checkpoint, default_config, make_train, override

TINY = {"train.total_env_steps": 1024, "train.steps_per_epoch": 256, "train.learning_starts": 256,
        "sac.hidden": (16, 16), "smm.disc_hidden": (16, 16), "smm.num_skills": 2,
        "train.updates_per_env_step": 0.125}


@pytest.fixture(scope="module")
def setup():
    train = make_train(override(default_config("two_state"), TINY))
    key = jax.random.key(0)
    state = jax.jit(train.init)(key)
    return train, state, jax.eval_shape(train.init, key)


def _equal(a, b) -> bool:
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    return jax.tree.structure(a) == jax.tree.structure(b) and all(
        np.array_equal(np.asarray(x), np.asarray(y), equal_nan=np.asarray(x).dtype.kind == "f")
        for x, y in zip(la, lb))


def test_round_trip_of_the_whole_train_state(setup, tmp_path):
    train, state, abstract = setup
    path = checkpoint.save(tmp_path, 3, state)
    assert path.name == "epoch_000003"
    restored = checkpoint.restore(path, abstract)
    assert type(restored) is type(state)
    assert _equal(restored, state)
    assert restored.visits.grid == state.visits.grid           # static field comes from the abstract
    assert restored.d is not None and restored.buffer is not None and restored.history is not None
    # and the restored state trains on like the original
    ep = jax.jit(train.epoch)
    (s1, m1), (s2, m2) = ep(state), ep(restored)
    assert _equal(m1, m2) and _equal(s1, s2)


def test_retention_keeps_the_newest(setup, tmp_path):
    _, state, _ = setup
    small = {"a": np.arange(3.0), "b": None}
    for e in (1, 2, 3, 4):
        checkpoint.save(tmp_path, e, small, keep=2)
    assert [e for e, _ in checkpoint.list_checkpoints(tmp_path)] == [3, 4]
    # an unfinished orbax save (temporary name) is not a checkpoint
    (tmp_path / "epoch_000009.orbax-checkpoint-tmp-17").mkdir()
    (tmp_path / "epoch_000010").mkdir()                          # no metadata: not finalised
    assert [e for e, _ in checkpoint.list_checkpoints(tmp_path)] == [3, 4]
    assert checkpoint.latest_path(tmp_path).name == "epoch_000004"


def test_restore_latest_skips_unreadable_ones(setup, tmp_path):
    _, state, abstract = setup
    checkpoint.save(tmp_path, 1, state)
    checkpoint.save(tmp_path, 2, state)
    for p in (tmp_path / "epoch_000002").rglob("*"):
        if p.is_file() and p.name != "_CHECKPOINT_METADATA":
            p.write_bytes(b"not a checkpoint")
    warnings = []
    epoch, path, restored = checkpoint.restore_latest(tmp_path, abstract, warn=warnings.append)
    assert epoch == 1 and path.name == "epoch_000001" and _equal(restored, state)
    assert len(warnings) == 1 and "epoch_000002" in warnings[0]


def test_restore_latest_of_another_config_or_nothing(setup, tmp_path):
    _, state, _ = setup
    with pytest.raises(checkpoint.CheckpointError, match="no checkpoint"):
        checkpoint.restore_latest(tmp_path / "none", None)
    checkpoint.save(tmp_path, 1, {"a": np.zeros(3)})
    other = jax.eval_shape(lambda: {"a": np.zeros(5)})
    with pytest.raises(checkpoint.CheckpointError, match="epoch_000001"):
        checkpoint.restore_latest(tmp_path, other)


def test_zero_size_arrays_round_trip(tmp_path):
    # MJX states hold empty arrays (a point mass has no actuator state), which orbax cannot save.
    tree = {"act": np.zeros((8, 0), np.float32), "q": np.arange(4.0, dtype=np.float32), "none": None}
    path = checkpoint.save(tmp_path, 1, tree)
    out = checkpoint.restore(path, jax.eval_shape(lambda: tree))
    assert out["act"].shape == (8, 0) and np.array_equal(out["q"], tree["q"]) and out["none"] is None
