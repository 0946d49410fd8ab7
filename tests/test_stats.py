"""Ensemble statistics: coverage of the CIs, power and size of the paired test, sample sizes, unbiased selection."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sps

from mecanum_sim.errors import ConfigError
from mecanum_sim.runs import stats


# ------------------------------------------------------------ summaries and intervals
def test_mean_ci_covers_the_true_mean_at_about_the_nominal_rate():
    rng = np.random.default_rng(0)
    trials, true_mean = 300, 5.0
    covered = sum(
        (s := stats.summarize(rng.normal(true_mean, 2.0, 20), n_resamples=2000, seed=i)).ci.low
        <= true_mean
        <= s.ci.high
        for i in range(trials)
    )
    # 95 % nominal; a too-narrow interval (e.g. sd / N instead of sd / sqrt(N)) falls far below,
    # a too-wide one (e.g. +-2 sd) far above.
    assert 0.88 <= covered / trials <= 0.99


def test_mean_ci_of_a_skewed_metric_still_covers():
    rng = np.random.default_rng(1)
    true_mean = math.exp(0.5 * 0.6**2)  # lognormal(0, 0.6): right-skewed like a peak error
    trials = 300
    covered = sum(
        (s := stats.summarize(rng.lognormal(0.0, 0.6, 20), n_resamples=2000, seed=i)).ci.low <= true_mean <= s.ci.high
        for i in range(trials)
    )
    assert 0.86 <= covered / trials <= 0.99


def test_summary_fields_and_reproducible_seeding():
    x = np.array([3.0, 1.0, 4.0, 1.0, 5.0, 9.0, 2.0, 6.0])
    s = stats.summarize(x, seed=3)
    assert s.n == 8 and s.mean == pytest.approx(x.mean()) and s.sd == pytest.approx(x.std(ddof=1))
    assert s.ci.low < s.mean < s.ci.high and s.half_width == pytest.approx((s.ci.high - s.ci.low) / 2)
    assert s == stats.summarize(x, seed=3)
    y = np.random.default_rng(0).normal(0.0, 1.0, 12)
    assert stats.summarize(y, seed=1).ci != stats.summarize(y, seed=2).ci  # the seed is what fixes the table
    assert stats.summarize(np.arange(1.0, 9.0)).iqm == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert s.iqm == pytest.approx(sps.trim_mean(x, 0.25))


def test_degenerate_and_tiny_samples():
    same = stats.summarize([2.5, 2.5, 2.5])
    assert same.ci == (2.5, 2.5) and same.sd == 0.0
    one = stats.summarize([4.0])
    assert one.n == 1 and math.isnan(one.sd) and math.isnan(one.ci.low)
    with pytest.raises(ConfigError, match="finite"):
        stats.summarize([1.0, float("nan")])
    with pytest.raises(ConfigError, match="at least 1"):
        stats.summarize([])
    with pytest.raises(ConfigError, match="confidence must be a level in"):
        stats.summarize([1.0, 2.0], confidence=95)


# ------------------------------------------------------------ paired comparisons
def _pair(rng, n, shift_sd):
    """Paired errors: a shared per-seed difficulty plus noise; the candidate lower by shift_sd sd of the differences."""
    difficulty = rng.normal(10.0, 2.0, n)
    noise_b, noise_c = rng.normal(0.0, 1.0 / math.sqrt(2), (2, n))
    return difficulty + noise_b, difficulty + noise_c - shift_sd


def test_paired_test_detects_one_sd_at_n20_and_holds_its_size_at_zero():
    rng = np.random.default_rng(2)
    detected = np.mean(
        [stats.paired_comparison(*_pair(rng, 20, 1.0), n_resamples=500, seed=i).significant for i in range(60)]
    )
    false_alarms = np.mean(
        [stats.paired_comparison(*_pair(rng, 20, 0.0), n_resamples=500, seed=i).significant for i in range(300)]
    )
    assert detected >= 0.9  # Wilcoxon's power at d = 1, N = 20 is ~0.99
    assert false_alarms <= 0.10  # nominal 0.05


def test_paired_por_ci_covers_the_true_ratio():
    rng = np.random.default_rng(3)
    covered = 0
    for i in range(200):
        baseline = rng.normal(10.0, 1.0, 20)
        candidate = 0.7 * baseline + rng.normal(0.0, 0.5, 20)  # true P_or of the means: 0.3
        ci = stats.paired_comparison(baseline, candidate, n_resamples=1000, seed=i).p_or_ci
        covered += ci.low <= 0.3 <= ci.high
    assert 0.85 <= covered / 200 <= 0.99


def test_paired_comparison_counts_wins_ties_and_uses_the_sign_test_when_tiny():
    c = stats.paired_comparison([4.0, 4.0, 4.0, 4.0, 2.0, 1.0, 5.0, 6.0], [3.0, 3.0, 3.0, 4.0, 3.0, 0.5, 4.0, 5.0])
    assert (c.wins, c.ties, c.losses) == (6, 1, 1) and c.win_rate == pytest.approx(6.5 / 8)
    assert c.p_or == pytest.approx((3.75 - 3.1875) / 3.75)
    assert c.test == "wilcoxon" and c.p_or_ci.low < c.p_or < c.p_or_ci.high
    tiny = stats.paired_comparison([5.0, 6.0, 7.0], [1.0, 2.0, 3.0])
    assert tiny.test == "sign" and tiny.p_value == pytest.approx(0.25) and not tiny.significant
    equal = stats.paired_comparison([1.0, 2.0], [1.0, 2.0])
    assert equal.p_value == 1.0 and equal.p_or == 0.0 and equal.p_or_ci == (0.0, 0.0) and equal.win_rate == 0.5


def test_paired_comparison_errors():
    with pytest.raises(ConfigError, match="baseline has 3 values, candidate 2"):
        stats.paired_comparison([1.0, 2.0, 3.0], [1.0, 2.0])
    with pytest.raises(ConfigError, match="mean error is 0"):
        stats.paired_comparison([0.0, 0.0], [1.0, 2.0])
    with pytest.raises(ConfigError, match="alpha must be"):
        stats.paired_comparison([1.0, 2.0], [1.0, 2.0], alpha=5)


# ------------------------------------------------------------ sample size
def test_samples_needed_is_the_smallest_n_meeting_the_target():
    pilot = np.random.default_rng(4).normal(10.0, 3.0, 12)
    plan = stats.samples_needed(pilot)
    mean, sd = pilot.mean(), pilot.std(ddof=1)

    def rel_half(n):
        return sps.t.ppf(0.975, n - 1) * sd / math.sqrt(n) / mean

    assert rel_half(plan.n) <= 0.10 < rel_half(plan.n - 1)
    assert plan.pilot_n == 12 and plan.pilot_rel_half_width == pytest.approx(rel_half(12))
    assert stats.samples_needed(pilot, rel_half_width=0.05).n > 3 * plan.n  # quarter the width: ~4x the seeds


def test_samples_needed_matches_the_known_answer_for_a_large_pilot():
    pilot = np.random.default_rng(5).normal(10.0, 3.0, 4000)
    # (z sd / (0.1 mean))^2 = (1.96 * 3 / 1)^2 = 34.6
    assert 31 <= stats.samples_needed(pilot).n <= 40


def test_samples_needed_errors():
    with pytest.raises(ConfigError, match="at least 2"):
        stats.samples_needed([1.0])
    with pytest.raises(ConfigError, match="mean is 0"):
        stats.samples_needed([-1.0, 1.0])
    with pytest.raises(ConfigError, match="max_n"):
        stats.samples_needed([1.0, 100.0], rel_half_width=0.001, max_n=100)


# ------------------------------------------------------------ split-half selection
def test_split_half_never_evaluates_on_the_selection_half():
    seeds = list(range(10, 30))
    calls = []

    def evaluate(configs, some_seeds):
        calls.append((list(configs), list(some_seeds)))
        # Config "lucky" is best on every seed... of the selection half (the first call).
        first = len(calls) == 1
        return np.array([[0.0 if (c == "lucky" and first) else 5.0 + 0.01 * s for s in some_seeds] for c in configs])

    sel = stats.split_half_select(["plain", "lucky", "other"], seeds, evaluate)
    assert len(calls) == 2
    (configs1, seeds1), (configs2, seeds2) = calls
    assert configs1 == ["plain", "lucky", "other"] and configs2 == ["lucky"]
    assert set(seeds1).isdisjoint(seeds2) and sorted(seeds1 + seeds2) == seeds
    assert tuple(seeds1) == sel.selection_seeds and tuple(seeds2) == sel.report_seeds
    assert sel.best == "lucky" and sel.selection_means["lucky"] == 0.0
    assert sel.report.mean == pytest.approx(np.mean([5.0 + 0.01 * s for s in seeds2]))  # the honest figure
    assert sel.report.n == 10 and list(sel.report_scores) == [5.0 + 0.01 * s for s in seeds2]


def test_split_half_removes_the_winners_curse():
    rng = np.random.default_rng(6)
    naive, honest = [], []
    for trial in range(200):
        table = rng.normal(1.0, 0.5, (8, 20))  # 8 equally good configs: every true mean is 1

        def evaluate(configs, seeds, table=table):
            return table[np.ix_(configs, seeds)]

        naive.append(table.mean(axis=1).min())  # best mean, reported on the seeds it was picked on
        honest.append(stats.split_half_select(range(8), range(20), evaluate, split_seed=trial).report.mean)
    assert np.mean(naive) < 0.85  # biased low by the selection (~ -1.4 sd of a 20-seed mean)
    assert abs(np.mean(honest) - 1.0) < 0.04  # unbiased: sd of the average of 200 ten-seed means ~ 0.011


def test_split_half_errors():
    ok = lambda c, s: np.zeros((len(c), len(s)))  # noqa: E731
    with pytest.raises(ConfigError, match="at least 2 distinct seeds"):
        stats.split_half_select([1.0], [3], ok)
    with pytest.raises(ConfigError, match="at least 2 distinct seeds"):
        stats.split_half_select([1.0], [3, 3], ok)
    with pytest.raises(ConfigError, match="at least one configuration"):
        stats.split_half_select([], [1, 2], ok)
    with pytest.raises(ConfigError, match=r"shape \(2, 2\)"):
        stats.split_half_select([1.0, 2.0], [1, 2, 3, 4], lambda c, s: np.zeros(3))
