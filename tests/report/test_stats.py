"""The seed aggregate of report rows: mean, sample std, 95% t-interval, n (hand-worked)."""

import pytest

from synth.report.context import fmt_mean_std, seed_stats


def test_seed_stats_by_hand():
    # values 1, 2, 3: mean 2, sample variance ((1)^2 + 0 + 1^2) / 2 = 1; t(0.975, 2) = 4.3027
    s = seed_stats([1.0, 2.0, 3.0])
    assert s["mean"] == 2.0 and s["std"] == 1.0 and s["n"] == 3
    assert s["ci95_high"] - 2.0 == pytest.approx(4.302653 / 3 ** 0.5, rel=1e-6)
    assert s["ci95_low"] == pytest.approx(2.0 - 4.302653 / 3 ** 0.5, rel=1e-6)
    assert seed_stats([5.0]) == {"mean": 5.0, "std": 0.0, "ci95_low": 5.0, "ci95_high": 5.0, "n": 1}


def test_fmt_uses_sample_std_not_population():
    assert fmt_mean_std([0.0, 2.0], 2) == "1.00 ± 1.41 [-11.71, 13.71]"  # population std would say 1.00
    assert fmt_mean_std([0.25]) == "0.250" and fmt_mean_std([]) == "-"
