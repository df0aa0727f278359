"""benchmarks.ab_trees.run_interleaved: a worker of another program (the released code's) joins the
rounds through the same protocol, and every worker gets exactly one timed epoch per round."""
from __future__ import annotations

import sys

from benchmarks.ab_trees import run_interleaved

FAKE = r"""
import json, sys, time
print(json.dumps({"init_s": 0.0, "compile_s": 0.0, "first_epoch_s": 0.0, "package": sys.argv[1]}), flush=True)
n = 0
for line in sys.stdin:
    if line.strip() != "epoch":
        break
    n += 1
    time.sleep(0.001 * float(sys.argv[1]))
    print(json.dumps({"epoch_s": float(sys.argv[1]) + n / 100}), flush=True)
"""


def test_foreign_workers_join_the_rounds_with_their_own_replies():
    jobs = [(".", "{}", f"fake {k}", [sys.executable, "-c", FAKE, str(k)]) for k in (1, 2)]
    ready, times, load = run_interleaved(jobs, rounds=3)
    assert [r["package"] for r in ready] == ["1", "2"]
    assert times == [[1.01, 1.02, 1.03], [2.01, 2.02, 2.03]]   # each worker's own epochs, in order
    assert load >= 0
