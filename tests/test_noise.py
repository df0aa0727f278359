"""smm_jax.noise: jax's threefry hash bit for bit, and standard normals from it."""
import jax
import jax.numpy as jnp
import numpy as np
from jax.extend.random import threefry_2x32

from smm_jax import noise


def test_threefry_is_jaxs_hash_bit_for_bit():
    key = jax.random.key(3)
    k = jax.random.key_data(key)
    count = jnp.arange(2 * 1000, dtype=jnp.uint32)
    want = threefry_2x32((k[0], k[1]), count)           # jax's: the first half against the second
    np.testing.assert_array_equal(noise.bits(key, 2000), want)
    assert noise.bits(key, 7).shape == (7,)


def test_normal_is_standard_normal_and_batches():
    x = np.asarray(jax.jit(lambda k: noise.normal(k, (200, 500)))(jax.random.key(0)))
    assert x.dtype == np.float32 and np.all(np.isfinite(x))
    assert abs(x.mean()) < 0.01 and abs(x.std() - 1.0) < 0.01
    assert abs(np.mean(np.abs(x) > 1.96) - 0.05) < 0.005
    keys = jax.random.split(jax.random.key(1), 3)
    batched = jax.vmap(lambda k: noise.normal(k, (4, 5)))(keys)
    np.testing.assert_array_equal(batched[1], noise.normal(keys[1], (4, 5)))
    assert not np.array_equal(batched[0], batched[1])
