"""Each paper-figure experiment at smoke scale: a well-formed table (header, a row per method and
setting, run details) and a non-empty PNG, written to a temporary folder.

The five scripts run as ``python -m experiments.NAME --scale smoke --out DIR ...`` subprocesses, two
at a time (their time is mostly single-threaded XLA compilation; the runs themselves are short),
and ``experiments.merge`` joins their tables. They train, so they are ``slow`` (``pytest -m slow``);
the command line and the statistics have fast tests in test_experiments_command_line.py and
test_experiments_stats.py. To keep the suite short, the point_star scripts run 4 epochs and a subset
of their groups, six programs in all: hall_length {SAC, SMM K=1} and ICM (the count and pseudocount
presets train in test_bonus.py; ICM is the one with its own nets), ablation without its "K=4,
action entropy" group (a mixture with action entropy trains in num_halls), num_halls at K=2 only
(its K=1 group is hall_length's but for goal_probs). They share a persistent compilation cache:
ablation's {SAC, SMM K=1} program is hall_length's, so it runs after hall_length in the same worker
and compiles from the cache. The XLA flags of conftest.py reach the subprocesses through the
environment (they make compiling faster).
"""
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
WORKERS = [["hall_length", "ablation"], ["ant", "two_state", "num_halls"]]
ARGS = {"hall_length": ["--groups", "K=1", "icm", "--epochs", "4"],
        "ablation": ["--groups", "K=4, no action entropy", "K=1", "--epochs", "4"],
        "num_halls": ["--groups", "K=2", "--epochs", "4", "--hall-length", "7"],
        "two_state": ["--epochs", "5"], "ant": []}

# name -> (table header start, [(method, setting) rows expected at smoke scale])
EXPECTED = {
    "two_state": ("| method | final P(A) [95% CI] |", [("SMM (K=1)", None), ("SAC", None)]),
    "hall_length": ("| method | hall length | reached |",
                    [(m, "5") for m in ("SAC", "SMM K=1", "ICM")]),
    "num_halls": ("| method | halls | fraction of goals visited",
                  [("SMM K=2", "3")]),
    "ablation": ("| method | hall length | reached |",
                 [(m, "5") for m in ("no action entropy", "neither", "SAC", "SMM K=1")]),
    "ant": ("| method | hall length | reached |", [("SAC, T=500", "3"), ("SMM K=1, T=500", "3")]),
}


@pytest.fixture(scope="module")
def smoke_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("experiments")
    env = dict(os.environ, JAX_PLATFORMS="cpu", JAX_COMPILATION_CACHE_DIR=str(out / "jax-cache"),
               JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0", JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0")

    def run(names):
        done = {}
        for name in names:
            p = subprocess.run([sys.executable, "-m", f"experiments.{name}", "--scale", "smoke", "--out",
                                str(out),
                                *ARGS[name]], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
            done[name] = p
        return done

    results = {}
    with ThreadPoolExecutor(len(WORKERS)) as pool:
        for done in pool.map(run, WORKERS):
            results.update(done)
    return out, results


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_smoke_run_writes_a_table_and_a_plot(smoke_runs, name):
    out, results = smoke_runs
    p = results[name]
    assert p.returncode == 0, p.stderr[-3000:]
    md = (out / f"{name}.md").read_text()
    header, rows = EXPECTED[name]
    lines = md.splitlines()
    assert any(line.startswith(header) for line in lines), md
    for method, setting in rows:
        prefix = f"| {method} |" + (f" {setting} |" if setting else "")
        assert sum(line.startswith(prefix) for line in lines) == 1, (prefix, md)
    assert "PARTIAL" not in md
    for field in ("smoke scale", "seeds per setting: 2", "env steps:", "wall time:", "machine:",
                  "- code: ", f"command: `python -m experiments.{name} --scale smoke --out"):
        assert field in md, field
    png = out / f"{name}.png"
    assert png.stat().st_size > 1000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_num_halls_runs_at_the_hall_length_asked(smoke_runs):
    """--hall-length sets every setting's hall length (a --set env.hall_length would be overridden)."""
    out, _ = smoke_runs
    assert "hall length 7, halls [3]" in (out / "num_halls.md").read_text()


def test_merge_recomputes_split_tables_and_refuses_a_cell_in_two_runs(smoke_runs, tmp_path):
    from experiments.merge import MergeError, merge
    out, _ = smoke_runs
    md = (out / "hall_length.md").read_text()
    lines = md.splitlines()
    rows = [i for i, line in enumerate(lines) if line.startswith("| ") and not line.startswith("| method")]
    halves = []
    for part in (rows[:2], rows[2:]):     # two "runs", each with some of the rows
        path = tmp_path / f"part{len(halves)}.md"
        path.write_text("\n".join(l for i, l in enumerate(lines) if i not in rows or i in part))
        halves.append(path)
    merged = merge(halves, tmp_path / "merged.md").read_text()
    assert [l for l in merged.splitlines() if l.startswith("| ")] == [lines[i] for i in [rows[0] - 2, *rows]]
    assert merged.count("command: `python -m experiments.hall_length --scale smoke") == 2
    assert (tmp_path / "merged.png").stat().st_size > 1000
    with pytest.raises(MergeError, match="'(SAC|SMM K=1)' at hall length 5: seeds 0-1 are in both"):
        merge([out / "hall_length.md", out / "ablation.md"], tmp_path / "dup.md")
    taken = merge([f"{out / 'hall_length.md'}::SAC,SMM K=1", f"{out / 'ablation.md'}::neither"],
                  tmp_path / "taken.md").read_text()
    assert [l.split(" | ")[0] for l in taken.splitlines() if l.startswith("| ") and "method" not in l] == \
        ["| SAC", "| SMM K=1", "| neither"]
    with pytest.raises(MergeError, match="no rows of 'SMM K=9'; its methods are 'SAC'"):
        merge([f"{out / 'hall_length.md'}::SMM K=9"], tmp_path / "bad.md")
