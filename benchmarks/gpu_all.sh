#!/usr/bin/env bash
# All issue-9 benchmarks at GPU sizes, in sequence, each under its own time limit; for one call on
# the GPU machine from the repo root:   bash benchmarks/gpu_all.sh [python]
# Each benchmark writes benchmarks/results/NAME-DATE.json and a line in benchmarks/RESULTS.md;
# a benchmark that fails or times out is reported and the next one still runs.
set -u
PY=${1:-python}
cd "$(dirname "$0")/.."
export XLA_PYTHON_CLIENT_PREALLOCATE=false   # so memory_stats' peak is what the trainer uses
status=0
run() {   # run LIMIT_SECONDS NAME ARGS...
  local limit=$1 name=$2; shift 2
  echo "=== $name (limit ${limit}s): $*"
  local t0=$SECONDS
  timeout "$limit" "$PY" -m "benchmarks.$name" "$@"
  local rc=$?
  echo "=== $name rc=$rc in $((SECONDS - t0))s"
  [ $rc -eq 0 ] || status=1
}
run 300 env_throughput --n 1 64 1024 4096 16384 --steps 100
# physics option A/B: MuJoCo's sparse jacobian (point_star's default since 2026-12-13; ant_star's is dense)
run 300 env_throughput --n 16 1024 16384 --envs point_star:jacobian=dense point_star ant_star ant_star:jacobian=sparse
run 400 overhead --n 1 64 1024 4096 16384 --envs point_star ant_star
# issue 9's 50% target: N = 4096 with a low update ratio (1 update per 4096 env steps)
run 300 overhead --n 4096 16384 --updates-per-step 1 --envs point_star ant_star
run 400 seed_scaling --seeds 1 8 64
run 400 seed_scaling --seeds 1 8 64 256 --set train.num_envs=16 train.updates_per_env_step=0.0625 train.steps_per_epoch=1024
# the 1M-step target: 8 seeds, 1 update per env step (N=8 envs, 8 updates per vector step), K=4 histogram
run 400 seed_scaling --seeds 1 8 --set train.updates_per_env_step=1
run 300 compile_time --envs point_star ant_star --whole
run 300 memory --run --seeds 1 8 64
run 400 vs_brax_sac --env point_star --steps-per-epoch 32768
run 500 vs_brax_sac --env ant --steps-per-epoch 32768
run 200 pieces --env point_star
run 200 pieces --env point_star --num-envs 4096 --batch-size 256
run 300 train_throughput --env point_star --num-envs 4096 --updates-per-step 1 --steps-per-epoch 409600
exit $status
