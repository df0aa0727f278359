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


# --- Benchmark-only variants of the trainer, for A/Bs --------------------------------------------
# Each is a change tried and not (or not yet) in the package, or the package as it was before a
# change that is, written as a patch of one module attribute: ``patch()`` returns (module,
# attribute name, new value). ``--NAME`` (dashes) switches it on for a whole process
# (million_steps, seed_scaling); ``switched(*names)`` for a ``with`` block only (ab_variants:
# trace and compile inside it). A change to the package itself is A/B'd as a whole tree instead
# (``ab_trees``).


def _copy_params():
    """networks.after_all (every optimizer write after every read of the old parameters, so XLA
    need not copy them per update) made the identity: the trainer as it was before it, to measure
    what the join buys (benchmarks/RESULTS.md has the runs)."""
    import smm_jax.networks  # noqa: PLC0415
    return smm_jax.networks, "after_all", lambda grads: grads


def _copied_q_input():
    """SAC's twin Q copies its input to each head instead of sharing it. A shared input makes the
    first layer's output (batch, head, hidden), transposed to (head, batch, hidden) in each Q pass
    (5 per update); copied, every layer is one batched matmul with the head axis in front. Same
    parameters and values. Not in the package: it did not pay on a CPU or a GPU (the ``ab_variants``
    runs in benchmarks/RESULTS.md)."""
    import flax.linen as nn  # noqa: PLC0415

    import smm_jax.networks  # noqa: PLC0415
    import smm_jax.sac  # noqa: PLC0415

    class CopiedInputQEnsemble(smm_jax.networks.QEnsemble):
        @nn.compact
        def __call__(self, s, z, a):
            x = jax.numpy.concatenate([s, z, a], -1)
            ensemble = nn.vmap(smm_jax.networks.MLP, variable_axes={"params": 0},
                               split_rngs={"params": True}, in_axes=0, out_axes=0, axis_size=self.heads)
            return ensemble(self.hidden, 1)(jax.numpy.broadcast_to(x, (self.heads,) + x.shape))[..., 0]
    return smm_jax.sac, "QEnsemble", CopiedInputQEnsemble


def _flat_opt():
    """Every ``optax.adam`` the trainer builds is ``optax.flatten(optax.adam(...))``: the gradients
    concatenated into one vector, one Adam step on it, the update split back; on a GPU fewer,
    larger optimizer kernels. Not in the package: concatenating and splitting cost more than the
    kernels saved, on a CPU and on a GPU (benchmarks/RESULTS.md)."""
    import optax  # noqa: PLC0415
    adam = optax.adam
    return optax, "adam", lambda *a, **k: optax.flatten(adam(*a, **k))


def _one_hot_log_d():
    """log d(z|s) picked from log_softmax by a one-hot product, whose gradient is elementwise,
    instead of ``take_along_axis``, whose gradient is a scatter-add into zeros (two kernels on a
    GPU). Same values up to rounding. Not in the package: no measurable difference on a CPU or a
    GPU (benchmarks/RESULTS.md)."""
    import jax.numpy as jnp  # noqa: PLC0415

    import smm_jax.train  # noqa: PLC0415

    def log_d_of(logits, z):
        return jnp.sum(jax.nn.one_hot(z, logits.shape[-1]) * jax.nn.log_softmax(logits), -1)
    return smm_jax.train, "log_d_of", log_d_of


def _per_leaf_metrics():
    """The scans' metric sums kept per metric leaf (``tree.map(add)``, one small kernel per leaf on
    a GPU) instead of one flat vector (``smm_jax.train.summed_scan``): the trainer as it was
    before ``summed_scan``, to measure what that buys (benchmarks/RESULTS.md). Same values."""
    import smm_jax.train  # noqa: PLC0415

    def summed_scan(body, carry, zeros, xs=None, length=None):
        def f(c, x):
            c, total = c
            c, m = body(c, x)
            return (c, jax.tree.map(jax.numpy.add, total, m)), None
        (carry, total), _ = jax.lax.scan(f, (carry, zeros), xs, length=length)
        return carry, total
    return smm_jax.train, "summed_scan", summed_scan


# name: (patch, --flag help, tag in a RESULTS.md line)
VARIANTS = {
    "copy_params": (_copy_params, "networks.after_all off: parameters copied before their in-place "
                    "optimizer steps again", "params copied per update (after_all off)"),
    "copied_q_input": (_copied_q_input, "QEnsemble's input copied to each of its heads (in_axes=0) "
                       "instead of shared (in_axes=None)", "twin Q input copied to each head"),
    "flat_opt": (_flat_opt, "every Adam of the trainer through optax.flatten (one flat vector per "
                 "optimizer instead of one update per parameter leaf)", "flat Adam vectors (optax.flatten)"),
    "one_hot_log_d": (_one_hot_log_d, "log d(z|s) as sum(one_hot(z) * log_softmax(logits)) instead of "
                      "take_along_axis (no scatter in d's backward pass)", "log d by one-hot"),
    "per_leaf_metrics": (_per_leaf_metrics, "the scans' metric sums kept per leaf instead of as one flat "
                         "vector (the trainer before summed_scan)", "metrics summed per leaf"),
}


def add_variant_options(p) -> None:
    """``--copy-params``, ``--copied-q-input``, ... (one flag per entry of VARIANTS), for an A/B."""
    for name, (_, help_, _tag) in VARIANTS.items():
        p.add_argument("--" + name.replace("_", "-"), action="store_true", help=help_ + ": for an A/B")


def apply_variants(args) -> dict:
    """Switches on, for this whole process, the variants whose flags are set in ``args``; returns
    {name: on} for the results JSON. Call before ``make_train``."""
    on = {name: bool(getattr(args, name)) for name in VARIANTS}
    for name in VARIANTS:
        if on[name]:
            module, attr, value = VARIANTS[name][0]()
            setattr(module, attr, value)
    return on


def variant_tags(on: dict) -> str:
    """', tag, tag' for the variants on, for a RESULTS.md line."""
    return "".join(", " + VARIANTS[name][2] for name, v in on.items() if v)


@contextlib.contextmanager
def switched(*names):
    """The named variants applied for the ``with`` block only (trace and compile inside it), so one
    process can time the trainer with and without them, interleaved."""
    saved = []
    try:
        for name in names:
            module, attr, value = VARIANTS[name][0]()
            saved.append((module, attr, getattr(module, attr)))
            setattr(module, attr, value)
        yield
    finally:
        for module, attr, old in reversed(saved):
            setattr(module, attr, old)


def record(name: str, results: dict, summary: str, line: bool = True) -> Path:
    """Writes results/NAME-<date>.json (NAME-<date>-<n>.json for the n-th run of a day, so an
    earlier run is never overwritten) and, unless ``line`` is False, appends one line to RESULTS.md."""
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
    if not line:
        return out
    md = HERE / "RESULTS.md"
    if not md.exists():
        md.write_text("# Benchmark results\n\nOne line per run: date | benchmark | machine | command | numbers.\n"
                      "Ratios are measured side by side in the same process.\n\n")
    with md.open("a") as f:
        f.write(f"- {today} | {name} | {payload['machine']} | `{payload['command']}` | {summary}\n")
    return out
