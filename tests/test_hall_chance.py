"""experiments/hall_chance.py at a tiny size: the table it writes, and what the physics allows."""
from __future__ import annotations

import math

import pytest

from experiments import hall_chance

EPISODES = 64


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    """hall length -> (entered, episodes, share, interval low, high, push step) from the written file."""
    out = tmp_path_factory.mktemp("hall_chance")
    md = hall_chance.main(["--at", "5", "40", "--episodes", str(EPISODES), "--out", str(out)])
    text = md.read_text()
    assert (out / "hall_chance.png").stat().st_size > 0
    assert "- command: `python -m experiments.hall_chance --at 5 40" in text and "- code: " in text
    rows = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) == 4 and cells[0].replace(".", "").isdigit():
            k, n = map(int, cells[1].split("/"))
            share, ci = cells[2].split(" ", 1)
            lo, hi = map(float, ci.strip("[]").split(","))
            rows[float(cells[0])] = (k, n, float(share), lo, hi, int(cells[3]))
    return rows


def test_wilson_interval():
    for n in (64, 1000):   # at 1000 the two terms of the low end differ by a rounding error
        lo, hi = hall_chance.wilson(0, n)
        assert lo == 0 and hi == pytest.approx(hall_chance.Z95 ** 2 / (n + hall_chance.Z95 ** 2))
    assert hall_chance.wilson(1000, 1000)[1] == 1
    lo, hi = hall_chance.wilson(50, 100)
    assert lo == pytest.approx(1 - hi) and 0.40 < lo < 0.41


def test_shares_fall_with_hall_length(table):
    assert sorted(table) == [5.0, 40.0]
    for k, n, share, lo, hi, _ in table.values():
        assert n == EPISODES and 0 <= lo <= share <= hi <= 1 and share == pytest.approx(k / n, abs=1e-3)
    # About half of the episodes enter a goal at 5 m (far from 0.25 at 64 episodes), none at 40 m:
    # the point moves ~0.28 m per random step and must go 40 m out.
    assert table[5.0][2] > 0.25 and table[40.0][0] == 0
    assert table[5.0][3] > table[40.0][4]          # the intervals do not overlap


def test_push_step_grows_with_hall_length(table):
    for length, (*_, step) in table.items():
        # The point moves at most 2 m per step (Box2D's max translation); the goal's near edge lies
        # half a metre before the cap face at 2 + L - 0.5 (the released layout).
        assert math.ceil((2 + length - 1.0) / 2.0) <= step <= 100, (length, step)
    assert table[5.0][5] < table[40.0][5]
