"""Shared helpers for the benchmarks: machine description, JSON + RESULTS.md writing, timing."""
from __future__ import annotations

import contextlib
import datetime
import json
import os
import platform
import sys
import time
from pathlib import Path

import jax

HERE = Path(__file__).resolve().parent


def machine() -> str:
    dev = jax.devices()[0]
    kind = getattr(dev, "device_kind", dev.platform)
    return f"{platform.node() or 'host'}: {os.cpu_count()} cpu cores, jax {jax.__version__} on {dev.platform} ({kind})"


def timed(fn, *args, repeats: int = 3):
    """(compile_s, best_run_s, output): first call compiles, then the best of ``repeats`` runs."""
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    compile_s = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return compile_s, best, out


def add_plain_vmap_option(p) -> None:
    """``--plain-vmap``: time ``jax.vmap(train.epoch)`` (batched counters: the learning cond becomes
    a select) instead of ``smm_jax.vmap_epoch``, for an A/B."""
    p.add_argument("--plain-vmap", action="store_true",
                   help="jax.vmap(train.epoch) with batched counters (the learning cond becomes a select), "
                        "instead of smm_jax.train.vmap_epoch: for an A/B")


def seeds_epoch(train, plain_vmap: bool):
    """The epoch over a leading seed axis: ``vmap_epoch`` (default) or plain ``jax.vmap``."""
    from smm_jax.train import vmap_epoch  # noqa: PLC0415
    return (jax.vmap if plain_vmap else vmap_epoch)(train.epoch)


def unroll_substeps(env):
    """Benchmark-only A/B (not in the package until it is measured to pay): the env's physics
    substeps, brax ``PipelineEnv.pipeline_step``'s ``lax.scan`` over ``n_frames``, fully unrolled,
    so the step has no substep loop (on a GPU a loop iteration adds a condition and copies of the
    carried physics state). Same physics; patches this env object only."""
    def pipeline_step(pipeline_state, action):
        def f(state, _):
            return env._pipeline.step(env.sys, state, action, env._debug), None
        return jax.lax.scan(f, pipeline_state, (), env._n_frames, unroll=True)[0]
    env.pipeline_step = pipeline_step
    return env


def add_copy_params_option(p) -> None:
    """``--copy-params``: the A/B of smm_jax.networks.after_all (below)."""
    p.add_argument("--copy-params", action="store_true",
                   help="switch smm_jax's gradient join (networks.after_all) off in this process, so XLA "
                        "copies the parameters before their in-place optimizer steps again: for an A/B")


def add_copied_q_input_option(p) -> None:
    """``--copied-q-input``: the A/B of TwinQ's input copied to each head (below)."""
    p.add_argument("--copied-q-input", action="store_true",
                   help="TwinQ's input copied to each of its two heads (in_axes=0) instead of shared "
                        "(in_axes=None), so no Q pass transposes the first layer's output: for an A/B")


def copied_q_input(on: bool) -> None:
    """Benchmark-only A/B (not in the package: on 2 CPU cores full SMM ran at 0.94x / 0.96x with it,
    best / median epochs, SAC mode at 1.01x / 1.02x; ``python -m benchmarks.ab_variants``,
    2026-12-15): with ``on``, SAC's twin Q copies its input to each head
    instead of sharing it. A shared input makes the first layer's output (batch, head, hidden),
    transposed to (head, batch, hidden) in each Q pass (5 per update); copied, every layer is one
    batched matmul with the head axis in front. Same parameters and values. Call before
    ``make_train``."""
    if on:
        import flax.linen as nn  # noqa: PLC0415

        import smm_jax.networks  # noqa: PLC0415
        import smm_jax.sac  # noqa: PLC0415

        class CopiedInputTwinQ(smm_jax.networks.TwinQ):
            @nn.compact
            def __call__(self, s, z, a):
                x = jax.numpy.concatenate([s, z, a], -1)
                ensemble = nn.vmap(smm_jax.networks.MLP, variable_axes={"params": 0},
                                   split_rngs={"params": True}, in_axes=0, out_axes=0, axis_size=2)
                return ensemble(self.hidden, 1)(jax.numpy.broadcast_to(x, (2,) + x.shape))[..., 0]
        smm_jax.sac.TwinQ = CopiedInputTwinQ


def copy_params(on: bool) -> None:
    """Benchmark-only A/B: with ``on``, ``networks.after_all`` (every optimizer write after every
    read of the old parameters, so XLA need not copy them per update) becomes the identity for
    every optimizer step of this process, i.e. the trainer as it was before it. Call before
    ``make_train``."""
    if on:
        import smm_jax.networks  # noqa: PLC0415
        smm_jax.networks.after_all = lambda grads: grads


def add_flat_opt_option(p) -> None:
    """``--flat-opt``: the A/B of flat optimizer vectors (below)."""
    p.add_argument("--flat-opt", action="store_true",
                   help="every Adam of the trainer wrapped in optax.flatten (one update of one flat vector "
                        "per optimizer instead of one per parameter leaf): for an A/B")


def flat_opt(on: bool) -> None:
    """Benchmark-only A/B (on 2 CPU cores SAC mode ran at 0.89x with it, session 10): with ``on``,
    every ``optax.adam`` the trainer builds in this process is ``optax.flatten(optax.adam(...))``:
    the gradients concatenated into one vector, one Adam step on it, the update split back. On a
    GPU that is fewer, larger optimizer kernels. Call before ``make_train``."""
    if on:
        import optax  # noqa: PLC0415
        adam = optax.adam
        optax.adam = lambda *a, **k: optax.flatten(adam(*a, **k))


def add_one_hot_log_d_option(p) -> None:
    """``--one-hot-log-d``: the A/B of log d(z|s) through a one-hot product (below)."""
    p.add_argument("--one-hot-log-d", action="store_true",
                   help="log d(z|s) as sum(one_hot(z) * log_softmax(logits)) instead of take_along_axis "
                        "(no scatter in d's backward pass): for an A/B")


def one_hot_log_d(on: bool) -> None:
    """Benchmark-only A/B: with ``on``, ``smm_jax.train.log_d_of`` picks log d(z|s) by a one-hot
    product, whose gradient is elementwise, instead of ``take_along_axis``, whose gradient is a
    scatter-add into zeros (two kernels on a GPU). On 2 CPU cores: 668 vs 672 us per d update
    (session 12, by hand). Same values up to rounding. Call before ``make_train``."""
    if on:
        import jax.numpy as jnp  # noqa: PLC0415

        import smm_jax.train  # noqa: PLC0415

        def log_d_of(logits, z):
            return jnp.sum(jax.nn.one_hot(z, logits.shape[-1]) * jax.nn.log_softmax(logits), -1)
        smm_jax.train.log_d_of = log_d_of


@contextlib.contextmanager
def switched(copy_params_on: bool = False, copied_q_input_on: bool = False):
    """The two benchmark-only variants above, applied for the ``with`` block only (trace and compile
    inside it), so one process can time the trainer with and without them, interleaved."""
    import smm_jax.networks  # noqa: PLC0415
    import smm_jax.sac  # noqa: PLC0415
    saved = smm_jax.sac.TwinQ, smm_jax.networks.after_all
    copy_params(copy_params_on)
    copied_q_input(copied_q_input_on)
    try:
        yield
    finally:
        smm_jax.sac.TwinQ, smm_jax.networks.after_all = saved


def record(name: str, results: dict, summary: str) -> Path:
    """Writes results/NAME-<date>.json (NAME-<date>-<n>.json for the n-th run of a day, so an
    earlier run is never overwritten) and appends one line to RESULTS.md."""
    today = datetime.date.today().isoformat()
    command = " ".join([Path(sys.executable).name] + sys.argv)
    if os.environ.get("XLA_FLAGS"):      # part of what was measured (e.g. a command-buffer A/B)
        command = f"XLA_FLAGS='{os.environ['XLA_FLAGS']}' {command}"
    payload = {"benchmark": name, "date": today, "machine": machine(), "command": command,
               "results": results}
    out = HERE / "results" / f"{name}-{today}.json"
    n = 2
    while out.exists():
        out, n = HERE / "results" / f"{name}-{today}-{n}.json", n + 1
    out.parent.mkdir(exist_ok=True)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(payload, indent=2))
    os.replace(tmp, out)
    md = HERE / "RESULTS.md"
    if not md.exists():
        md.write_text("# Benchmark results\n\nOne line per run: date | benchmark | machine | command | numbers.\n"
                      "Ratios are measured side by side in the same process.\n\n")
    with md.open("a") as f:
        f.write(f"- {today} | {name} | {payload['machine']} | `{payload['command']}` | {summary}\n")
    return out
