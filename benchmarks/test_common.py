"""benchmarks.common.record: RESULTS.md and results/ are a log, so a run must never overwrite an
earlier run's JSON, and each run adds exactly one line that names its command and machine."""
from __future__ import annotations

import json

from benchmarks import common


def test_record_never_overwrites_and_appends_one_line(tmp_path, monkeypatch):
    monkeypatch.setattr(common, "HERE", tmp_path)
    monkeypatch.setattr(common, "machine", lambda: "test machine")
    first = common.record("bench", {"x": 1}, "x 1")
    second = common.record("bench", {"x": 2}, "x 2")
    quiet = common.record("bench", {"x": 3}, "x 3", line=False)
    assert len({first, second,
                quiet}) == 3 and second.name.endswith("-2.json") and quiet.name.endswith("-3.json")
    assert [json.loads(p.read_text())["results"]["x"] for p in (first, second, quiet)] == [1, 2, 3]
    lines = [x for x in (tmp_path / "RESULTS.md").read_text().splitlines() if x.startswith("- ")]
    assert len(lines) == 2 and lines[0].endswith("| x 1") and "| bench | test machine |" in lines[1]


def test_record_names_the_script_from_the_repository_root(tmp_path, monkeypatch):
    here = tmp_path.resolve() / "benchmarks"
    here.mkdir()
    monkeypatch.setattr(common, "HERE", here)
    monkeypatch.setattr(common, "machine", lambda: "test machine")
    monkeypatch.setattr(common.sys, "argv", [str(here / "." / "memory.py"), "--run"])
    out = common.record("bench", {}, "s")
    assert json.loads(out.read_text())["command"].endswith(" benchmarks/memory.py --run")
    assert common.script_path("/elsewhere/x.py") == "/elsewhere/x.py"


def test_parse_sets_reads_key_value_pairs():
    assert common.parse_sets(["train.num_envs=16", "sac.hidden=[32,32]"]) == {
        "train.num_envs": "16", "sac.hidden": "[32,32]"}
