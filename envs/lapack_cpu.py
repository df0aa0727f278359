"""A batched LAPACK call on the CPU that cannot hang the program, for jaxlib up to 0.11.0.

In those jaxlib builds a batched Cholesky factorisation or triangular solve whose batch holds at
least ``MIN_WORK`` flops (LAPACK's own estimate) splits its batch over XLA's intra-op thread pool and
blocks the pool thread it runs on until the pieces finish. When as many such calls run at once as
the pool has threads (two on a 2-core machine), every thread waits for pieces that no thread is left
to run, and the program hangs with all threads idle. MuJoCo MJX calls both routines in every physics
step (the mass matrix's factor and the Newton solver's), so a vmapped MJX env on a small CPU can hang
once its batch is large enough (Fetch's 21x21 mass matrix: more than 64 envs). jaxlib 0.11.1 runs
the batch inline in open-source builds (jax commit 859992407d), which is this module's fix too.

``install()`` (called by ``envs`` when it imports MJX) gives the two primitives a CPU lowering that,
for a batch at or above ``MIN_WORK``, runs the call as a loop over pieces below it (``jax.lax.map``
with ``batch_size``): each piece is one inline LAPACK call, the same routine on the same matrices as
before, so results are bitwise unchanged. Smaller batches lower as before. Nothing is changed on
newer jaxlib or on other platforms.
"""
from __future__ import annotations

import math

import jax
import jaxlib
from jax.interpreters import mlir

MIN_WORK = 200_000    # flops of a batch from which jaxlib's LAPACK kernels use the thread pool
FIXED_IN = (0, 11, 1)


def _version(text: str) -> tuple[int, ...]:
    return tuple(int(p) for p in text.split(".")[:3] if p.isdigit())


def needed() -> bool:
    """Whether the installed jaxlib fans batched LAPACK calls out over the pool (<= 0.11.0)."""
    return _version(jaxlib.__version__) < FIXED_IN


def _cholesky_cost(avals, params) -> int:
    n = avals[0].shape[-1]
    return n * n * n // 3                       # jaxlib's potrf estimate


def _triangular_solve_cost(avals, params) -> int:
    rows, cols = avals[1].shape[-2:]            # b: jaxlib's trsm estimate
    return rows * cols * (rows if params["left_side"] else cols)


def _in_pieces(prim, original, cost):
    def rule(ctx, *args, **params):
        avals = ctx.avals_in
        batch_shape = avals[0].shape[:-2]
        batch = math.prod(batch_shape)
        per = max(1, cost(avals, params))
        if batch * per < MIN_WORK or any(a.shape[:-2] != batch_shape for a in avals):
            return original(ctx, *args, **params)
        size = max(1, (MIN_WORK - 1) // per)

        def pieces(*xs):
            flat = tuple(x.reshape((batch,) + x.shape[-2:]) for x in xs)
            out = jax.lax.map(lambda ys: prim.bind(*ys, **params), flat, batch_size=size)
            return out.reshape(batch_shape + out.shape[-2:])

        return mlir.lower_fun(pieces, multiple_results=False)(ctx, *args)
    return rule


def install() -> bool:
    """Registers the piecewise CPU lowering on an affected jaxlib; True when it did (idempotent)."""
    if not needed():
        return False
    from jax._src.interpreters import mlir as mlir_internal
    cpu = mlir_internal._platform_specific_lowerings["cpu"]
    for prim, cost in ((jax.lax.linalg.cholesky_p, _cholesky_cost),
                       (jax.lax.linalg.triangular_solve_p, _triangular_solve_cost)):
        entry = cpu[prim]
        if getattr(entry.rule, "smm_in_pieces", False):
            continue
        rule = _in_pieces(prim, entry.rule, cost)
        rule.smm_in_pieces = True
        mlir.register_lowering(prim, rule, platform="cpu")
    return True
