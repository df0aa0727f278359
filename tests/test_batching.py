"""smm_jax/batching.py: summed_scan."""
import jax
import jax.numpy as jnp
import numpy as np



def test_summed_scan_equals_per_leaf_sums_and_keeps_dtypes():
    """train.summed_scan sums a step's metrics as one flat vector: the same totals as a per-leaf
    sum, integer counts back as integers, and the carry threaded through as lax.scan does."""
    from smm_jax.train import summed_scan

    def body(c, x):
        m = {"loss": x * 0.5, "count": (x > 1.0).astype(jnp.int32), "vec": jnp.stack([x, -x, x * x])}
        return c + 1, m
    xs = jnp.asarray([0.5, 1.5, 2.25, 3.0])
    zeros = {"loss": jnp.zeros(()), "count": jnp.zeros((), jnp.int32), "vec": jnp.zeros(3)}
    carry, total = jax.jit(lambda xs: summed_scan(body, jnp.zeros((), jnp.int32), zeros, xs))(xs)
    assert int(carry) == 4
    assert total["count"].dtype == jnp.int32 and int(total["count"]) == 3
    np.testing.assert_allclose(total["loss"], 0.5 * xs.sum(), rtol=1e-6)
    np.testing.assert_allclose(total["vec"], [xs.sum(), -xs.sum(), (xs * xs).sum()], rtol=1e-6)
    # xs=None, length
    _, total = summed_scan(lambda c, _: body(c, jnp.asarray(2.0)), 0, zeros, None, length=3)
    assert int(total["count"]) == 3 and float(total["loss"]) == 3.0
