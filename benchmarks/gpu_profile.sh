#!/usr/bin/env bash
# The issue-9 GPU profile in one device call of under 10 minutes, from the repo root:
#   bash benchmarks/gpu_profile.sh OUT_DIR [python]
# With AB_TREES set, benchmarks.ab_trees of this tree against those first. The million-step run
# at N = 128 envs (1 update per env step: U = N per vector step, so the env step's fixed cost is
# shared by N updates), and with --xla_gpu_triton_gemm_any (mujoco_playground's GPU flag); the
# 1-vs-64-seed scaling, also with --per-leaf-metrics and --flat-opt; profile_step
# at the seed-scaling config (1 and 64 seeds, 1 update per vector step) and at the million-step
# config (8 seeds, 16 updates per vector step), for per-scope tables. The targets first; a run that does not fit
# GPU_PROFILE_BUDGET_S (seconds, default 560) is skipped, so a call on a short device budget
# still brings its archives back.
# Leaves in OUT_DIR only what a later CPU session needs, in 5 files (below).
# A step that fails or times out is reported and the next one still runs; exit 1 if any failed.
set -u
OUT=${1:?usage: bash benchmarks/gpu_profile.sh OUT_DIR [python]}
PY=${2:-python}
cd "$(dirname "$0")/.."
export XLA_PYTHON_CLIENT_PREALLOCATE=false PYTHONUNBUFFERED=1
mkdir -p "$OUT"
status=0
t0=$SECONDS
marker=$(mktemp)   # JSON written after this is this call's
BUDGET=${GPU_PROFILE_BUDGET_S:-560}   # seconds for all steps; a step that would not fit is skipped
step() {   # step LIMIT_SECONDS ARGS...
  local limit=$1; shift
  local left=$((BUDGET - (SECONDS - t0)))
  if [ "$left" -lt "$limit" ]; then
    echo "=== skipped (needs ${limit}s, ${left}s left of GPU_PROFILE_BUDGET_S=$BUDGET): $*"
    return
  fi
  echo "=== (limit ${limit}s, at $((SECONDS - t0))s): $*"
  timeout "$limit" "$@" 2>&1 | grep -v -i -E "warn|not actively maintained"
  local rc=${PIPESTATUS[0]}
  echo "=== rc=$rc"
  [ "$rc" -eq 0 ] || status=1
}
S="train.num_envs=16 train.steps_per_epoch=1024"
M="-m benchmarks.million_steps --seeds 8 --seconds 15"
# Most telling first (the targets, then the A/Bs): a step that does not fit the budget is skipped,
# the archives are still made.
X="-m benchmarks.seed_scaling --seeds 1 64 --set $S train.updates_per_env_step=0.0625"
# AB_TREES="DIR ..." (older trees exported as benchmarks/ab_trees.py says): this tree against
# them, interleaved, at the million-step config and at 64 seeds of the seed-scaling config.
AB_TREES=${AB_TREES:-}
# ~50 s per tree (compile ~30 s, init, first epoch, 4 timed epochs of ~3 s) and a margin
n_trees=$(( $(echo $AB_TREES | wc -w) + 1 ))
[ -n "$AB_TREES" ] && step $((60 + 50 * n_trees)) "$PY" -m benchmarks.ab_trees --trees . $AB_TREES --preset million --seeds 8 --rounds 4
step 75 "$PY" $M --num-envs 128  # the million-step target's best config (318 s in session 13)
step 70 "$PY" $X
[ -n "$AB_TREES" ] && step 120 "$PY" -m benchmarks.ab_trees --trees . ${AB_TREES##* } --preset scaling --seeds 64 --rounds 4
step 70 "$PY" -m benchmarks.profile_step --seeds 8 --top 12 --trace-dir /tmp/smm_prof_u16 --set $S train.updates_per_env_step=1
step 75 env XLA_FLAGS=--xla_gpu_triton_gemm_any=true "$PY" $M --num-envs 128   # mujoco_playground's flag
step 90 "$PY" -m benchmarks.profile_step --seeds 1 64 --top 12 --trace-dir /tmp/smm_prof_u1 --set $S train.updates_per_env_step=0.0625
step 70 "$PY" $X --per-leaf-metrics
step 70 "$PY" $X --flat-opt
# (Session 13 ran, and the package rejected: $M --num-envs 128 with --per-leaf-metrics 0.97x,
# --flat-opt 0.95x, --one-hot-log-d 1.00x, XLA_FLAGS=--xla_gpu_autotune_level=0 0.47x.)
# (XLA's exhaustive GEMM tiling search is not run: at N = 128 its autotuning did not finish
# compiling within 110 s, session 12.)
# What comes back from the device is at most 8 files of at most 16 MiB: RESULTS.md as it is, this
# run's JSON in results.tgz, the compiled programs + meta in programs.tgz, and the traces of each
# profiled config in their own archive. Unpack them all into one folder; then
# `python -m benchmarks.profile_step --from-trace FOLDER/prof_smm_prof_u16` (or _u1) re-reads one.
cp benchmarks/RESULTS.md "$OUT/"
new_json=$(find benchmarks/results -name '*.json' -newer "$marker" | sort)
[ -n "$new_json" ] && tar czf "$OUT/results.tgz" $new_json
stage=$(mktemp -d)
for run in /tmp/smm_prof_u16 /tmp/smm_prof_u1; do
  for d in "$run"/S*; do
    [ -f "$d/meta.json" ] || continue
    dest="$stage/prof_$(basename "$run")/$(basename "$d")"
    mkdir -p "$dest/trace"
    cp "$d/meta.json" "$d/epoch.hlo.txt.gz" "$dest/"
    x=$(find "$d" -name '*.xplane.pb' | sort | tail -1)
    [ -n "$x" ] && cp "$x" "$dest/trace/"
  done
done
if ls "$stage" | grep -q .; then
  (cd "$stage" && tar czf "$OUT/programs.tgz" --exclude=trace prof_* &&
   for r in prof_*; do tar czf "$OUT/traces_${r#prof_smm_prof_}.tgz" "$r"/*/trace; done)
fi
rm -rf "$stage"
echo "=== done in $((SECONDS - t0))s, status $status"
exit $status
