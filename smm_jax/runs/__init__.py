"""Run directories: what a training run leaves on disk, and how to read it back.

    <run>/run.json          what ran: seeds, env, method, epochs, status, command line (marks a run dir)
    <run>/config.json       the resolved config (``config.to_dict``), for ``smm_jax.from_dict``
    <run>/metrics.jsonl     one JSON object per epoch per seed ("seed", "epoch", metrics; NaN -> null)
    <run>/tb/               TensorBoard event files (scalars per seed; videos with --video-every)
    <run>/videos/           epoch_<NNNNNN>.mp4 (or .gif): the skills every N epochs (train --video-every N)
    <run>/checkpoints/      orbax checkpoints epoch_<NNNNNN> of the whole TrainState (smm_jax.checkpoint)
    <run>/curves.png, heatmap.png   plots (smm_jax.runs.plots); eval.json, trajectories.png from eval
    <run>/video.mp4 (or .gif), viewer.html   eval --video (smm_jax.video), eval --html (smm_jax.viewer)

Everything here is I/O on top of the pure core; the core never imports it.
"""
from smm_jax.runs.rundir import (RunDir, RunDirError, atomic_path, atomic_write_json,  # noqa: F401
                                 atomic_write_text)
from smm_jax.runs.metrics import MetricsLog, TensorBoard, jsonable, read_metrics  # noqa: F401
