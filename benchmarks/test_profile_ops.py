"""benchmarks.profile_ops: each op's time lands in the named scope it was traced under, a gradient
in its forward's scope, and an op that XLA stripped of its metadata in its operand's scope."""
from __future__ import annotations

import re

import jax
import jax.numpy as jnp

from benchmarks import profile_ops


def test_scope_of_takes_the_innermost_scope_and_a_gradient_counts_with_its_forward():
    rx = re.compile(profile_ops.SCOPES)
    path = "jit(epoch)/while/body/smm.update/smm.sac/transpose(jvp(smm.critic))/QEnsemble/Dense_1/dot_general"
    assert profile_ops.scope_of(path, rx, 2) == "smm.sac/smm.critic"
    assert profile_ops.scope_of(path, rx, 1) == "smm.critic"
    assert profile_ops.scope_of("jit(f)/while/body/add", rx, 2) == "(no scope)"
    assert profile_ops.scope_of("jit(step)/forward/fwd_acceleration/solve/while", rx, 1) == "fwd_acceleration"


def test_hlo_index_gives_an_op_without_metadata_its_operands_scope():
    hlo = "\n".join([
        "ENTRY %main (p: f32[4,4]) -> f32[4,4] {",
        '  %a = f32[4,4]{1,0} add(%p, %p), metadata={op_name="jit(f)/smm.d/add"}',
        "  %b = f32[4,4]{1,0} copy(%a)",
        "  ROOT %c = f32[4,4]{1,0} fusion(%b), kind=kLoop, calls=%fc",
        "}"])
    ops = profile_ops.hlo_index(hlo)
    assert ops["a"] == ("add", "jit(f)/smm.d/add")
    assert ops["b"] == ("copy", "jit(f)/smm.d/add") and ops["c"][1] == "jit(f)/smm.d/add"


def test_profile_puts_each_scopes_work_in_that_scope():
    def f(x, w):
        with jax.named_scope("smm.big"):
            y = jnp.tanh(x @ w) @ w.T
        with jax.named_scope("smm.small"):
            z = jnp.sum(jnp.sin(x[:8, :8] @ w[:8, :8]))
        return jnp.sum(y) + z
    x, w = jnp.ones((256, 256)), jnp.ones((256, 256)) / 256
    g = jax.jit(jax.grad(f, argnums=1))
    compiled = g.lower(x, w).compile()
    run = lambda: [compiled(x, w).block_until_ready() for _ in range(20)]
    table, wall = profile_ops.profile(compiled, run, profile_ops.SCOPES, 1)
    assert wall > 0
    assert table["smm.big"][0] > 0 and table["smm.big"][1] >= 20 * 3   # forward and backward matmuls
    assert 0 < table["smm.small"][0] < table["smm.big"][0]
