"""experiments.stats: time-to-goal statistics over seeds, "never" censored at the budget."""
import pytest


def test_paired_censored_counts_never_as_the_budget_and_pairs_seed_by_seed():
    from experiments.stats import paired_censored
    p = paired_censored([3, 0, 5], [4, 2, 0], budget=10)     # differences -1, 10-2, 5-10
    assert (p["sooner"], p["later"], p["ties"], p["n"]) == (2, 1, 0, 3)
    assert p["mean"] == pytest.approx((-1 + 8 - 5) / 3)
    assert p["lo"] <= p["mean"] <= p["hi"]
    assert paired_censored([0, 0], [0, 0], budget=10)["ties"] == 2
    with pytest.raises(ValueError, match="same seeds"):
        paired_censored([1, 2], [1, 2, 3], budget=10)


def _time_to_goal_table(tmp_path, name, first_seed, per_seed, budget=10):
    """A Fig. 2a table as ``hall_length`` writes it, for seeds first_seed.. with these epochs."""
    from types import SimpleNamespace

    import numpy as np

    from experiments import report, stats
    from experiments.hall_length import time_to_goal_table

    args = SimpleNamespace(scale="paper", sets={}, seeds=len(per_seed), first_seed=first_seed, out=tmp_path,
                           name=name, command=f"python -m experiments.hall_length --first-seed {first_seed}")
    results = {"SAC": {20.0: stats.censored_summary(np.array(per_seed), budget)}}
    header, rows = time_to_goal_table(results, [20.0], "hall length", budget)
    return report.Report(args, "Fig. 2a: a test", "claim", "setup").write(
        header, rows, notes=[stats.budget_note(budget)])


def test_seed_keys_are_one_list_whatever_its_length():
    import jax
    import numpy as np

    from experiments.engine import seed_keys
    np.testing.assert_array_equal(jax.random.key_data(seed_keys(3, first_seed=2)),
                                  jax.random.key_data(seed_keys(5))[2:])


def test_merge_joins_a_cells_disjoint_seeds_in_seed_order_and_refuses_a_seed_twice(tmp_path):
    from experiments.merge import MergeError, merge

    late = _time_to_goal_table(tmp_path, "late", 2, [5, 7])
    early = _time_to_goal_table(tmp_path, "early", 0, [3, 0])
    assert "seeds per setting: 2 (seeds 2-3;" in late.read_text()
    merged = merge([late, early], tmp_path / "merged.md").read_text()
    row = next(line for line in merged.splitlines() if line.startswith("| SAC | 20 |"))
    assert "| 3 0 5 7 |" in row and "| 3/4 |" in row, row
    assert "seeds per cell: 4" in merged
    overlap = _time_to_goal_table(tmp_path, "overlap", 1, [4, 4])
    with pytest.raises(MergeError, match="'SAC' at hall length 20: seeds 1-1 are in both"):
        merge([early, overlap], tmp_path / "bad.md")


def _goals_table(tmp_path, name, first_seed, halls, per_seed):
    """A Fig. 2b table as ``num_halls`` writes it: goals visited per seed at ``halls`` halls."""
    from types import SimpleNamespace

    from experiments import report
    from experiments.num_halls import SAME_STEPS, fraction_summary, fraction_table

    args = SimpleNamespace(scale="paper", sets={}, seeds=len(per_seed), first_seed=first_seed, out=tmp_path,
                           name=name, command=f"python -m experiments.num_halls --at {halls}")
    results = {"SMM K=2": {halls: fraction_summary(per_seed, halls)}}
    header, rows = fraction_table(results, [halls])
    return report.Report(args, "Fig. 2b: a test", "claim", f"halls [{halls}]").write(
        header, rows, notes=[SAME_STEPS])


def test_merge_joins_goals_visited_tables_by_setting_and_seed(tmp_path):
    from experiments.merge import MergeError, merge

    three = _goals_table(tmp_path, "three", 0, 3, [3, 1])
    five = _goals_table(tmp_path, "five", 0, 5, [5, 4])
    five_late = _goals_table(tmp_path, "five_late", 2, 5, [0, 1])
    merged = merge([three, five, five_late], tmp_path / "merged.md").read_text()
    rows = [line for line in merged.splitlines() if line.startswith("| SMM K=2 |")]
    assert rows[0].startswith("| SMM K=2 | 3 | 0.67 [") and rows[0].endswith("| 3 1 |"), rows
    assert rows[1].startswith("| SMM K=2 | 5 | 0.50 [") and rows[1].endswith("| 5 4 0 1 |"), rows
    assert "halls [3, 5]" in merged and "every method gets the same env steps" in merged
    assert (tmp_path / "merged.png").stat().st_size > 1000
    with pytest.raises(MergeError, match="seeds 0-1 are in both"):
        merge([five, five], tmp_path / "bad.md")
    with pytest.raises(MergeError, match="kind"):
        merge([three, _time_to_goal_table(tmp_path, "time", 0, [1, 2])], tmp_path / "bad.md")
    with pytest.raises(MergeError, match="--paired"):
        merge([three], tmp_path / "bad.md", pairs=[("SMM K=2", "SMM K=2")])


def _found_table(tmp_path, name, first_seed, first, goals=None, setup="fetch, 16 goals"):
    """A Fig. 2c table as ``fetch_goals`` writes it, with its per-seed file: ``first`` is SAC's
    (seeds, goals) episode of first success."""
    from types import SimpleNamespace

    import numpy as np

    from experiments import fetch_report, report

    first = np.asarray(first)
    args = SimpleNamespace(scale="smoke", sets={}, seeds=first.shape[0], first_seed=first_seed, out=tmp_path,
                           name=name, command=f"python -m experiments.fetch_goals --first-seed {first_seed}")
    results = {"SAC": {"first": first, "pz_max": np.ones(first.shape), "r_env": np.zeros((len(first), 2))}}
    md = report.Report(args, "Fig. 2c: fetch, a test", "claim", setup).write(
        fetch_report.table_header([2, 4]), fetch_report.table_rows(results, [2, 4]),
        notes=["found = within the goal's radius", "intervals: bootstrap over seeds"])
    fetch_report.save_raw(results, md.with_name(md.stem + "_raw.npz"), goals)
    return md


def test_merge_joins_fig2c_tables_from_their_per_seed_files_and_refuses_other_setups(tmp_path):
    import numpy as np

    from experiments.fetch_report import load_raw
    from experiments.merge import MergeError, merge

    goals = np.zeros((2, 3))
    late = _found_table(tmp_path, "late", 2, [[1, 5], [5, 5]], goals)      # found <= 2: 1/2, 0
    early = _found_table(tmp_path, "early", 0, [[1, 2], [3, 5]], goals)    # 1, 0
    merged = merge([late, early], tmp_path / "merged.md", pairs=[("SAC", "SAC")])
    row = next(line for line in merged.read_text().splitlines() if line.startswith("| SAC |"))
    assert row.startswith("| SAC | 0.38 [") and row.endswith("| 4 |"), row      # (1 + 0 + 0.5 + 0) / 4
    assert "| SAC − SAC | +0.00 [+0.00, +0.00] | 0 / 0 / 4 of 4 |" in merged.read_text()
    raw, kept = load_raw(tmp_path / "merged_raw.npz", with_goals=True)
    np.testing.assert_array_equal(raw["SAC"]["first"], [[1, 2], [3, 5], [1, 5], [5, 5]])
    np.testing.assert_array_equal(kept, goals)
    assert (tmp_path / "merged.png").stat().st_size > 1000 and (tmp_path / "merged_scatter.png").is_file()
    with pytest.raises(MergeError, match="seeds from 0 are in both"):
        merge([early, early], tmp_path / "bad.md")
    with pytest.raises(MergeError, match="differ in their setup"):
        merge([early, _found_table(tmp_path, "other", 4, [[1, 1]], goals, setup="fetch, 8 goals")],
              tmp_path / "bad.md")
    with pytest.raises(MergeError, match="test goals differ"):
        merge([early, _found_table(tmp_path, "moved", 4, [[1, 1]], goals + 0.1)], tmp_path / "bad.md")
    with pytest.raises(MergeError, match="a merged table"):
        merge([merged, late], tmp_path / "bad.md")
    with pytest.raises(MergeError, match="no method 'SMM'"):
        merge([early], tmp_path / "bad.md", pairs=[("SMM", "SAC")])
    with pytest.raises(MergeError, match="merge whole"):
        merge([early, late], tmp_path / "bad.md", at=[2])
