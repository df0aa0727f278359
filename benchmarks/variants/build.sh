#!/usr/bin/env bash
# Builds the variant trees of this folder's patches into the ignored .ab/ (run from the repo root):
# .ab/V for each V.patch, and .ab/lum_barrier = last_update_metrics + metrics_barrier.
set -euo pipefail
cd "$(dirname "$0")/../.."
build() {   # build NAME PATCH...
  local v=$1; shift
  rm -rf ".ab/$v" && mkdir -p ".ab/$v"
  git archive HEAD smm_jax envs | tar -x -C ".ab/$v"
  for p in "$@"; do patch -s -d ".ab/$v" -p1 < "benchmarks/variants/$p.patch"; done
  echo "$v" > ".ab/$v/COMMIT"
}
for v in last_update_metrics metrics_barrier update_unroll2; do build $v $v; done
build lum_barrier last_update_metrics metrics_barrier
ls .ab
