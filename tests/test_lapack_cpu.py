"""envs.lapack_cpu: batched Cholesky and triangular solves on the CPU neither hang an old jaxlib's
thread pool nor change a bit of their results."""
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs  # noqa: F401  (installs the piecewise lowering where jaxlib needs it)
from envs import lapack_cpu

pytestmark = pytest.mark.skipif(not lapack_cpu.needed(), reason="jaxlib runs batched LAPACK inline")


def _spd(key, shape, n):
    x = jax.random.normal(key, shape + (n, n))
    return x @ jnp.swapaxes(x, -1, -2) + jnp.eye(n)


def test_a_large_batch_is_bitwise_the_matrices_factored_and_solved_one_by_one():
    k1, k2 = jax.random.split(jax.random.key(3))
    a, y = _spd(k1, (2, 350), 15), jax.random.normal(k2, (2, 350, 15, 3))   # 700 x 1125 flops: pieces
    solve = lambda a, y: (lambda c: (c[0], jax.scipy.linalg.cho_solve(c, y)))(jax.scipy.linalg.cho_factor(a))
    program = jax.jit(solve).lower(a, y).compile().as_text()
    assert "while" in program                                     # lowered as a loop over pieces
    batched = jax.device_get(jax.jit(solve)(a, y))
    one = jax.jit(solve)                                          # batch 1: LAPACK's own lowering
    for i, j in [(0, 0), (0, 349), (1, 117), (1, 349)]:
        alone = jax.device_get(one(a[i, j][None], y[i, j][None]))
        assert all(np.array_equal(b[i, j], s[0]) for b, s in zip(batched, alone))


def test_a_small_batch_lowers_as_before():
    a = _spd(jax.random.key(0), (8,), 6)                          # 8 x 72 flops: one LAPACK call
    assert "while" not in jax.jit(jnp.linalg.cholesky).lower(a).compile().as_text()


def test_two_large_batched_factorisations_at_once_do_not_hang_the_pool():
    # Without the piecewise lowering, this hangs on a jaxlib <= 0.11.0 with two or more CPU threads:
    # both pool threads wait in their factorisation for pieces no thread is left to run.
    script = textwrap.dedent("""
        import jax, jax.numpy as jnp
        import envs
        k1, k2 = jax.random.split(jax.random.key(0))
        spd = lambda k: (lambda x: x @ jnp.swapaxes(x, -1, -2) + 15 * jnp.eye(15))(
            jax.random.normal(k, (4096, 15, 15)))
        a, b = spd(k1), spd(k2)
        f = jax.jit(lambda a, b: jnp.linalg.cholesky(a).sum() + jnp.linalg.cholesky(b).sum())
        for _ in range(100):
            f(a, b).block_until_ready()
        print("done")
    """)
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = {**os.environ, "PYTHONPATH": root, "JAX_PLATFORMS": "cpu"}
    try:
        out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True,
                             timeout=120)
    except subprocess.TimeoutExpired:
        pytest.fail("two concurrent batched Cholesky factorisations hung the CPU thread pool")
    assert out.returncode == 0 and "done" in out.stdout, out.stderr[-2000:]
