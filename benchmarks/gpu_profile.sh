#!/usr/bin/env bash
# The issue-9 GPU profile in one device call of under 10 minutes, from the repo root:
#   bash benchmarks/gpu_profile.sh OUT_DIR [python]
# 1. profile_step at the million-step config (8 seeds, 16 updates per vector step) and at the
#    seed-scaling config (1 and 64 seeds, 1 update per vector step): per-scope tables;
# 2. million_steps with XLA's default GEMM tilings and with the exhaustive tiling search.
# Copies back into OUT_DIR only what a later CPU session needs, in at most 7 files: RESULTS.md, this
# run's JSON, and two archives of what `python -m benchmarks.profile_step --from-trace` reads.
# A step that fails or times out is reported and the next one still runs; exit 1 if any failed.
set -u
OUT=${1:?usage: bash benchmarks/gpu_profile.sh OUT_DIR [python]}
PY=${2:-python}
cd "$(dirname "$0")/.."
export XLA_PYTHON_CLIENT_PREALLOCATE=false PYTHONUNBUFFERED=1
mkdir -p "$OUT"
status=0
t0=$SECONDS
step() {   # step LIMIT_SECONDS ARGS...
  local limit=$1; shift
  echo "=== (limit ${limit}s, at $((SECONDS - t0))s): $*"
  timeout "$limit" "$@" 2>&1 | grep -v -i -E "warn|not actively maintained"
  local rc=${PIPESTATUS[0]}
  echo "=== rc=$rc"
  [ "$rc" -eq 0 ] || status=1
}
S="train.num_envs=16 train.steps_per_epoch=1024"
step 110 "$PY" -m benchmarks.profile_step --seeds 8 --top 12 --trace-dir /tmp/smm_prof_u16 --set $S train.updates_per_step=16
step 130 "$PY" -m benchmarks.profile_step --seeds 1 64 --top 12 --trace-dir /tmp/smm_prof_u1 --set $S train.updates_per_step=1
step 90 "$PY" -m benchmarks.million_steps --seeds 8 --num-envs 16 --seconds 20
XLA_FLAGS="--xla_gpu_exhaustive_tiling_search=true${XLA_FLAGS:+ $XLA_FLAGS}" \
  step 150 "$PY" -m benchmarks.million_steps --seeds 8 --num-envs 16 --seconds 20
cp benchmarks/RESULTS.md "$OUT/"
for f in $(git ls-files --others --exclude-standard benchmarks/results 2>/dev/null); do cp "$f" "$OUT/"; done
# Two archives, not a file per trace: the device tool returns only a few files per call.
# programs.tgz (meta.json + epoch.hlo.txt.gz, small) and traces.tgz (the *.xplane.pb, large);
# unpack both into one folder and run profile_step --from-trace on its prof_* folders.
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
  (cd "$stage" && tar czf "$OUT/programs.tgz" --exclude=trace prof_* && tar czf "$OUT/traces.tgz" prof_*/*/trace)
fi
rm -rf "$stage"
echo "=== done in $((SECONDS - t0))s, status $status"
exit $status
