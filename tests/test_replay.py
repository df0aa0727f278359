"""smm_jax/replay.py: the ring buffer."""
import jax
import jax.numpy as jnp
import numpy as np

from smm_jax import replay


def test_ring_buffer_wraps_around():
    buf = replay.init({"x": jnp.zeros(2), "i": jnp.zeros((), jnp.int32)}, capacity=5)
    add = jax.jit(replay.add)
    for step in range(4):  # 4 adds of 3 rows -> 12 rows written into 5 slots
        rows = jnp.arange(3 * step, 3 * step + 3)
        buf = add(buf, {"x": jnp.stack([rows, rows], -1).astype(jnp.float32), "i": rows})
    assert int(buf.size) == 5 and int(buf.ptr) == 12 % 5
    # the last 5 rows written were 7..11, at positions 7%5 .. 11%5
    np.testing.assert_array_equal(np.sort(np.asarray(buf.data["i"])), np.arange(7, 12))
    assert int(buf.data["i"][11 % 5]) == 11
    batch = replay.sample(buf, jax.random.key(0), 64)
    assert set(np.asarray(batch["i"]).tolist()) <= set(range(7, 12))
    assert bool(replay.can_sample(buf, 5)) and not bool(replay.can_sample(buf, 6))
