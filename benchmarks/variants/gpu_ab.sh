#!/usr/bin/env bash
# One device call (carry [".whl", ".ab"], after build.sh and ../shared/gpu/fetch-wheels.sh):
#   bash benchmarks/variants/gpu_ab.sh [SECONDS]
# The four variant trees against main at the million-step config (8 seeds), then, as time allows
# within SECONDS (default 560), million_steps at N = 128 and the 1- vs 64-seed scaling on main.
# Logs, RESULTS.md and the new JSON (json.tgz) go to $OUT.
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade --target "$HOME/.smm-site" .whl/*.whl || exit 1
export PYTHONPATH="$HOME/.smm-site:$PWD" PYTHONUNBUFFERED=1 XLA_PYTHON_CLIENT_PREALLOCATE=false
OUT=${OUT:-/tmp/gpu_ab}; mkdir -p "$OUT"
nvidia-smi -L
T=${1:-560}; marker=$(mktemp); t0=$(date +%s)
left() { echo $(( T - ($(date +%s) - t0) )); }
timeout $(( T < 350 ? T - 20 : 330 )) python3 -m benchmarks.ab_trees --trees . .ab/metrics_barrier \
  .ab/last_update_metrics .ab/lum_barrier .ab/update_unroll2 --preset million --seeds 8 --rounds 4 2>&1 |
  grep -v Warning | tee "$OUT/ab.log"
echo "ab_trees done at $(( $(date +%s) - t0 )) s"
if [ "$(left)" -gt 100 ]; then
  timeout $(( $(left) < 130 ? $(left) - 10 : 120 )) python3 -m benchmarks.million_steps --seeds 8 --num-envs 128 \
    --seconds 30 2>&1 | grep -v Warning | tee "$OUT/million.log"
fi
if [ "$(left)" -gt 80 ]; then
  timeout $(( $(left) - 10 )) python3 -m benchmarks.seed_scaling --seeds 1 64 --set train.num_envs=16 \
    train.updates_per_env_step=0.0625 train.steps_per_epoch=1024 2>&1 | grep -v Warning | tee "$OUT/scaling.log"
fi
cp benchmarks/RESULTS.md "$OUT/"
find benchmarks/results -name "*.json" -newer "$marker" -print0 | tar czf "$OUT/json.tgz" --null -T -
ls "$OUT"
