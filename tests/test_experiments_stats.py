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
