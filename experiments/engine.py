"""Running an experiment's groups of configs, each group as one compiled program.

An experiment is a list of *groups*. A group is one static config (env options, K, network sizes,
step counts: what changes the compiled program) and a few *variants* that differ only in config
leaves (coefficients, learning rates), e.g. SAC and SMM K=1 differ only in the three SMM
coefficients. ``run_group`` runs all variants x all seeds of a group as ONE jit-compiled program
(``config.stack`` + nested ``vmap``), so a figure costs one compilation per group, not per method
and seed. Every variant of a group sees the same seed keys (common random numbers: paired
comparisons).

``sweep`` runs groups at every setting of an x axis and has the experiment rewrite its table after
every group (marked partial until the last one), so a run killed by a time limit still leaves the
numbers it measured.
"""
from __future__ import annotations

import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING, Callable, Mapping, Sequence

import jax
import numpy as np

from smm_jax import config as config_lib
from smm_jax.train import make_env, make_train

if TYPE_CHECKING:
    from experiments.report import Report

TRACING = threading.Lock()   # one program traced at a time; their compiles run in parallel


def _get(cfg, key):
    section, field = key.split(".", 1)
    return getattr(getattr(cfg, section), field)


def seed_keys(seeds: int, first_seed: int = 0) -> jax.Array:
    """The keys of seeds ``first_seed`` .. ``first_seed + seeds - 1`` of every experiment's one list
    (``jax.random.split`` is partitionable: seed i has the same key whatever the list's length), so a
    figure's seeds can run in parts (``--first-seed``) and merge as if run together."""
    return jax.random.split(jax.random.key(0), first_seed + seeds)[first_seed:]


def prepare(cfg: config_lib.Config, variants: Mapping[str, Mapping[str, float]], seeds: int,
            first_seed: int = 0) -> dict:
    """Traces and compiles one group: every variant x seed of one static ``cfg`` as one program.

    ``variants``: label -> {dotted key: value} of config *leaves*; a static field raises ConfigError
    (it needs its own group). Thread-safe, so ``sweep`` can compile several groups at once.
    """
    labels = list(variants)
    env = make_env(cfg)
    keys = seed_keys(seeds, first_seed)
    swept = sorted(set().union(*[set(v) for v in variants.values()]))
    # each variant as a concrete config first: clear messages, static checks
    trains = [make_train(config_lib.override(cfg, dict(variants[lab])), env) for lab in labels]
    opts = {"compiler_options": trains[0].compiler_options}   # the env's XLA options, if any
    if len(labels) == 1:
        train = trains[0]
        fn = jax.jit(lambda k: jax.tree.map(lambda x: x[None], jax.vmap(lambda kk: train(kk)[1])(k)), **opts)
        arg = keys
    else:
        stacked = config_lib.stack(cfg, {k: [variants[lab].get(k, _get(cfg, k)) for lab in labels]
                                         for k in swept})

        def per_variant(c):
            return jax.vmap(lambda k: make_train(c, env)(k)[1])(keys)

        fn = jax.jit(jax.vmap(per_variant), **opts)
        arg = stacked
    t0 = time.perf_counter()
    with TRACING:     # tracing is not thread-safe (flax modules); XLA's compile, the long part, is
        lowered = fn.lower(arg)
    compiled = lowered.compile()
    return {"compiled": compiled, "arg": arg, "labels": labels, "seeds": seeds, "cfg": cfg,
            "compile_s": time.perf_counter() - t0}


def execute(p: dict, log: Callable[[str], None] | None = None) -> dict:
    """Runs a prepared group. Returns {"metrics": {label: {metric: array (seeds, epochs, ...)}},
    "compile_s", "run_s", "env_steps" (per run), "epochs"}."""
    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    t0 = time.perf_counter()
    out = jax.block_until_ready(p["compiled"](p["arg"]))
    run_s = time.perf_counter() - t0
    out = jax.tree.map(np.asarray, out)
    labels = p["labels"]
    metrics = {lab: {k: v[i] for k, v in out.items()} for i, lab in enumerate(labels)}
    epochs = int(out["env_steps"].shape[-1])
    log(f"  {', '.join(labels)}: {len(labels)} x {p['seeds']} runs of {p['cfg'].train.total_env_steps} "
        f"env steps, compile {p['compile_s']:.1f} s, run {run_s:.1f} s")
    return {"metrics": metrics, "compile_s": p["compile_s"], "run_s": run_s,
            "env_steps": int(out["env_steps"].reshape(-1, epochs)[0, -1]), "epochs": epochs}


def run_group(cfg: config_lib.Config, variants: Mapping[str, Mapping[str, float]], seeds: int,
              first_seed: int = 0, log: Callable[[str], None] | None = None) -> dict:
    """``prepare`` then ``execute``: all variants x seeds of one static config as one program."""
    return execute(prepare(cfg, variants, seeds, first_seed), log)


def sweep(rep: Report, xs: Sequence, groups: Mapping[str, tuple[Mapping, Mapping[str, Mapping]]],
          build: Callable, summarize: Callable, write: Callable, seeds: int, workers: int = 1) -> dict:
    """For each setting x and each group (static overrides, {label: leaf overrides}): builds the
    config ``build(x, static)``, runs the group (one program), stores ``summarize(metrics, cfg)``
    in results[label][x], and calls ``write(results, partial=True)`` so a killed run keeps what it
    measured; finally ``write(results, partial=False)``. A group whose static overrides hold
    ``"only": [...]`` runs only at those settings (``--groups`` is the caller's:
    ``command_line.select_groups``). ``workers`` > 1 compiles that many groups at once in threads
    (compilation is mostly single-threaded; the runs stay one at a time, in order)."""
    jobs = []
    for x in xs:
        for gname, (static, variants) in groups.items():
            static = dict(static)
            only = static.pop("only", None)
            if only is None or x in only:
                jobs.append((x, gname, build(x, static), variants))
    results: dict = {}
    first = getattr(rep.args, "first_seed", 0)
    compiled = compiled_in_order(jobs, lambda job: prepare(job[2], job[3], seeds, first), workers)
    for (x, gname, cfg, variants), p in compiled:
        print(f"{rep.args.name}: x={x} group {gname}", file=sys.stderr, flush=True)
        g = rep.add(execute(p))
        del p
        for label, m in g["metrics"].items():
            results.setdefault(label, {})[x] = summarize(m, cfg)
        write(results, partial=True)
    write(results, partial=False)
    return results


def compiled_in_order(jobs: Sequence, prepare: Callable, workers: int = 1):
    """Yields (job, prepare(job)) in the order of ``jobs``; with ``workers`` > 1 that many jobs
    compile at once in threads (XLA compilation is mostly single-threaded), ahead of the one the
    caller is running. Unstarted compilations are cancelled if the caller stops early."""
    if workers <= 1:
        for job in jobs:
            yield job, prepare(job)
        return
    pool = ThreadPoolExecutor(workers)
    try:
        futures = [pool.submit(prepare, job) for job in jobs]
        for job, fut in zip(jobs, futures):
            yield job, fut.result()
    finally:
        pool.shutdown(wait=False, cancel_futures=True)
