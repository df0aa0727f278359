#!/usr/bin/env bash
# The paper-figure experiments at paper scale on one GPU, one after another, each under a time limit.
# Some figures take longer than one limit at the paper's budget: cut a figure with --at / --groups
# and join the tables with `python -m experiments.merge` (Fig. 2a, 6a, 6b); docs/results.md lists
# the runs behind each figure and their times.
#
#   bash experiments/run_all_gpu.sh [OUT_DIR]      (default: $OUT if set, else experiments/results)
#   NAMES="two_state ant" bash experiments/run_all_gpu.sh    (a subset)
#   NAMES=fetch_goals ARGS="--groups 'SMM K=4'" bash experiments/run_all_gpu.sh   (options for every script)
#
# They run one after another, each alone on the GPU: processes sharing one GPU take turns on it, so
# runs started together finish no sooner than in a row. Each has a time limit (LIMIT, default 540 s:
# at paper scale, one script per call of a 10-minute limit); every script rewrites its table after
# each program, so a figure cut off by its limit keeps what it measured, marked PARTIAL. Logs go
# next to the tables. Python: $PYTHON (default: python).
set -u
cd "$(dirname "$0")/.."
OUT_DIR="${1:-${OUT:-experiments/results}}"
LIMIT="${LIMIT:-540}"
PY="${PYTHON:-python}"
mkdir -p "$OUT_DIR"
export XLA_PYTHON_CLIENT_PREALLOCATE=false   # GPU memory as used, not most of it up front
"$PY" -c 'import jax; print("devices:", jax.devices())'
read -r -a NAMES <<< "${NAMES:-two_state hall_length num_halls ablation ant fetch_goals}"
eval "EXTRA=(${ARGS:-})"   # ARGS: more options for every script, with shell quoting ("--groups 'SMM K=4'")
status=0
for name in "${NAMES[@]}"; do
  timeout --kill-after=10 "$LIMIT" "$PY" -m "experiments.$name" --scale paper --compile-workers 3 \
    --out "$OUT_DIR" "${EXTRA[@]}" >"$OUT_DIR/$name.log" 2>&1
  rc=$?
  case $rc in
    0) echo "$name: done" ;;
    124|137) echo "$name: stopped by the $LIMIT s limit (exit $rc); its table is PARTIAL" ;;
    *) echo "$name: failed (exit $rc); see $OUT_DIR/$name.log" ;;
  esac
  [ "$rc" -ne 0 ] && status=1
done
for name in "${NAMES[@]}"; do
  echo "== $name"; grep -E "^  |compile|Error|error" "$OUT_DIR/$name.log" | tail -20
done
exit $status
