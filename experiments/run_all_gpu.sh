#!/usr/bin/env bash
# All six paper-figure experiments at paper scale on one GPU, started at once under one time limit.
# Some figures take longer than one limit at the paper's budget: cut a figure with --at / --groups
# and join the tables with `python -m experiments.merge` (Fig. 2a, 6a, 6b); docs/results.md lists
# the runs behind each figure and their times.
#
#   bash experiments/run_all_gpu.sh [OUT_DIR]      (default: $OUT if set, else experiments/results)
#   NAMES="two_state ant" bash experiments/run_all_gpu.sh    (a subset)
#   NAMES=fetch_goals ARGS="--groups 'SMM K=4'" bash experiments/run_all_gpu.sh   (options for every script)
#
# They run at the same time: their cost is mostly XLA compilation (CPU, single-threaded per
# program; 3 compile threads each on a 16-core host) and latency-bound small kernels (8-50 envs x
# 20 seeds), so they share the GPU well. Each has a time limit (LIMIT, default 540 s); every script
# rewrites its table after each program, so a figure cut off by its limit keeps what it measured,
# marked PARTIAL. Logs go next to the tables. Python: $PYTHON (default: python).
set -u
cd "$(dirname "$0")/.."
OUT_DIR="${1:-${OUT:-experiments/results}}"
LIMIT="${LIMIT:-540}"
PY="${PYTHON:-python}"
mkdir -p "$OUT_DIR"
export XLA_PYTHON_CLIENT_PREALLOCATE=false   # the processes share one GPU's memory
"$PY" -c 'import jax; print("devices:", jax.devices())'
read -r -a NAMES <<< "${NAMES:-two_state hall_length num_halls ablation ant fetch_goals}"
eval "EXTRA=(${ARGS:-})"   # ARGS: more options for every script, with shell quoting ("--groups 'SMM K=4'")
pids=()
for name in "${NAMES[@]}"; do
  timeout --kill-after=10 "$LIMIT" "$PY" -m "experiments.$name" --scale paper --compile-workers 3 \
    --out "$OUT_DIR" "${EXTRA[@]}" >"$OUT_DIR/$name.log" 2>&1 &
  pids+=($!)
done
status=0
for i in "${!pids[@]}"; do
  wait "${pids[$i]}"; rc=$?
  echo "${NAMES[$i]}: exit $rc (124: stopped by the $LIMIT s limit; its table is PARTIAL)"
  [ "$rc" -ne 0 ] && status=1
done
for name in "${NAMES[@]}"; do
  echo "== $name"; grep -E "^  |compile|Error|error" "$OUT_DIR/$name.log" | tail -20
done
exit $status
