#!/usr/bin/env bash
# The benchmarks at GPU sizes in one call of under 10 minutes, from the repo root:
#   bash benchmarks/gpu_all.sh [python] [OUT_DIR]
# Each benchmark writes benchmarks/results/NAME-DATE.json and a line in benchmarks/RESULTS.md; with
# OUT_DIR, the JSON this call wrote also goes to OUT_DIR/results.tgz and its RESULTS.md lines to
# OUT_DIR/RESULTS.new.md (for a machine whose copy of the tree is thrown away: append the lines to
# RESULTS.md and untar the JSON into benchmarks/ there). A benchmark that fails or times out is
# reported and the next one still runs (exit status 1 at the end); one that would not fit in what is
# left of GPU_ALL_BUDGET_S (seconds, default 570) is skipped. The targets come first.
# The times in the comments are estimates for one H100, compile included, from each benchmark's own
# lines in benchmarks/RESULTS.md; each line's limit leaves room over its estimate.
set -u
PY=${1:-python}
OUT=${2:-}
cd "$(dirname "$0")/.."
export XLA_PYTHON_CLIENT_PREALLOCATE=false PYTHONUNBUFFERED=1   # so memory's peak is what the trainer uses
BUDGET=${GPU_ALL_BUDGET_S:-570}
status=0
t0=$SECONDS
lines0=$(wc -l < benchmarks/RESULTS.md)
marker=$(mktemp)   # JSON written after this is this call's
run() {   # run LIMIT_SECONDS NAME ARGS...
  local limit=$1 name=$2; shift 2
  local left=$((BUDGET - (SECONDS - t0)))
  if [ "$left" -lt "$limit" ]; then
    echo "=== $name skipped (needs ${limit}s, ${left}s left of GPU_ALL_BUDGET_S=$BUDGET): $*"
    return
  fi
  echo "=== $name (limit ${limit}s): $*"
  local t=$SECONDS
  timeout "$limit" "$PY" -m "benchmarks.$name" "$@"
  local rc=$?
  echo "=== $name rc=$rc in $((SECONDS - t))s"
  [ $rc -eq 0 ] || status=1
}
# 8 seeds x 1M env steps at 1 update per env step, target <= 300 s: ~30 s fixed cost + 30 s timed
run 120 million_steps --seeds 8 --num-envs 128 --seconds 30
# 64 vmapped seeds vs 1 at 1 update per vector step of 16 envs, target >= 40x: ~60 s
run 150 seed_scaling --seeds 1 64 --set train.num_envs=16 train.updates_per_env_step=0.0625 train.steps_per_epoch=1024
# the trainer at N = 4096 with 1 update per vector step vs the raw env, target >= 0.5x: ~30 s
run 90 overhead --n 4096 --updates-per-step 1 --envs point_star
# vs brax's SAC at its own settings (N = 16, batch 128, 256x256): ~150 s (brax's set-up is most of it)
run 240 vs_brax_sac --env point_star --steps-per-epoch 32768
# raw env steps/s: ~60 s (ant_star compiles ~20 s per N)
run 120 env_throughput --n 16 1024 16384 --envs point_star ant_star
# compile time of init and epoch, and the no-retrace check: ~40 s
run 90 compile_time --envs point_star
# TrainState sizes and measured device peaks, 8 seeds (a fresh process per config): ~70 s
run 120 memory --run --seeds 8
# vs brax's SAC on brax's own MJX ant: ~250 s, so only where a budget over 600 s is set
run 300 vs_brax_sac --env ant --steps-per-epoch 32768
if [ -n "$OUT" ]; then
  mkdir -p "$OUT"
  tail -n +"$((lines0 + 1))" benchmarks/RESULTS.md > "$OUT/RESULTS.new.md"
  (cd benchmarks && find results -name '*.json' -newer "$marker" -print0 | tar -czf "$OUT/results.tgz" --null -T -)
  echo "=== wrote $OUT/RESULTS.new.md ($(wc -l < "$OUT/RESULTS.new.md") lines) and $OUT/results.tgz"
fi
rm -f "$marker"
echo "=== all done in $((SECONDS - t0))s, exit $status"
exit $status
