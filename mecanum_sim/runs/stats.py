"""Statistics for ensembles of rollouts: summaries with bootstrap CIs, paired comparisons, sample sizes, unbiased selection.

A contact-rich MuJoCo rollout is one draw from a distribution (moving the
start by 2 mm moves the dl peak by +-20-45 %), so every claim is made over
seeds: a :func:`summarize` of each metric, a :func:`paired_comparison` of two
controllers run on the same seeds, :func:`samples_needed` to choose the
number of seeds, and :func:`split_half_select` to pick a best configuration
(e.g. a fixed q) without the selection bias of reporting it on the seeds it
was picked on.

Confidence intervals are bootstrap BCa intervals (``scipy.stats.bootstrap``,
``method="BCa"``), not percentile intervals: tracking metrics are peaks of
error series, right-skewed and bounded below, and each end of a percentile
interval is only first-order accurate (its one-sided coverage error shrinks
like 1/sqrt(N)) while BCa's correction for the bias and skewness of the
statistic makes it second-order accurate (like 1/N; Efron & Tibshirani 1993,
ch. 14), which matters at the 10-30 seeds a cell can afford; the extra cost,
a jackknife of N evaluations, is negligible here. rliable's stratified
bootstrap pools many tasks into one score; a cell here is one task, where it
is the plain bootstrap. Every resampling is seeded
(``seed`` arguments), so a table computed twice from the same store is the same.
"""

from __future__ import annotations

import inspect
import math
import warnings
from collections.abc import Callable, Hashable, Sequence
from typing import NamedTuple

import numpy as np
from scipy import stats as sps

from mecanum_sim.errors import ConfigError

__all__ = [
    "Interval",
    "Summary",
    "PairedComparison",
    "SampleSize",
    "Selection",
    "SIGN_TEST_BELOW",
    "bootstrap_ci",
    "interquartile_mean",
    "summarize",
    "optimisation_ratio_of_means",
    "paired_comparison",
    "samples_needed",
    "split_half_select",
]

#: Below this many non-zero paired differences the sign test replaces Wilcoxon's
#: signed-rank test: there no two-sided test at 5 % can reject (the smallest exact
#: p of either is 2 / 2**n = 0.0625 at n = 5) and the signed-rank test's symmetry
#: assumption cannot be checked, so the exact, assumption-free sign test is reported.
SIGN_TEST_BELOW = 6

_RNG_KEYWORD = (
    "rng" if "rng" in inspect.signature(sps.bootstrap).parameters else "random_state"
)  # scipy >= 1.15 names it rng


class Interval(NamedTuple):
    """A confidence interval ``[low, high]`` (NaN when it cannot be computed, e.g. N < 2)."""

    low: float
    high: float


class Summary(NamedTuple):
    """One metric over N seeds.

    Attributes:
        n: Samples [-].
        mean: Sample mean.
        sd: Sample standard deviation (ddof = 1; NaN for N < 2).
        ci: BCa bootstrap CI of the mean at ``confidence``.
        iqm: Interquartile mean (mean of the middle 50 %, rliable's robust aggregate).
        confidence: Level of ``ci`` [-].
    """

    n: int
    mean: float
    sd: float
    ci: Interval
    iqm: float
    confidence: float

    @property
    def half_width(self) -> float:
        """Half the CI's width (same unit as the metric)."""
        return 0.5 * (self.ci.high - self.ci.low)


class PairedComparison(NamedTuple):
    """A candidate controller against a baseline on the same seeds, for an error metric (lower is better).

    Attributes:
        n: Seeds (pairs) [-].
        baseline_mean, candidate_mean: Means of the metric.
        p_or: The paper's Eq. 32 on the means, (e_baseline - e_candidate) / e_baseline [-];
            > 0 means the candidate's error is smaller.
        p_or_ci: Paired BCa bootstrap CI of ``p_or`` (seeds resampled jointly).
        wins, ties, losses: Seeds where the candidate is better, equal, worse.
        win_rate: (wins + ties / 2) / n, the probability of improvement [-].
        test: ``"wilcoxon"`` or ``"sign"`` (see :data:`SIGN_TEST_BELOW`).
        p_value: Two-sided p-value of the paired test.
        significant: ``p_value < alpha``.
        alpha: Significance level used [-].
    """

    n: int
    baseline_mean: float
    candidate_mean: float
    p_or: float
    p_or_ci: Interval
    wins: int
    ties: int
    losses: int
    win_rate: float
    test: str
    p_value: float
    significant: bool
    alpha: float


class SampleSize(NamedTuple):
    """How many seeds make the CI of the mean narrow enough (see :func:`samples_needed`).

    Attributes:
        n: Seeds needed [-].
        pilot_n: Pilot samples it was computed from [-].
        mean, sd: Pilot mean and standard deviation.
        rel_half_width: Target half-width relative to |mean| [-].
        pilot_rel_half_width: The pilot's own relative half-width [-].
    """

    n: int
    pilot_n: int
    mean: float
    sd: float
    rel_half_width: float
    pilot_rel_half_width: float


class Selection(NamedTuple):
    """The outcome of :func:`split_half_select`.

    Attributes:
        best: The configuration with the best mean on the selection half.
        selection_seeds, report_seeds: The two disjoint halves of the seeds.
        selection_means: Mean score of every configuration on the selection half.
        report_scores: ``best``'s scores on ``report_seeds``, in that order.
        report: :func:`summarize` of ``report_scores``: the figure to publish.
    """

    best: Hashable
    selection_seeds: tuple
    report_seeds: tuple
    selection_means: dict
    report_scores: np.ndarray
    report: Summary


def _samples(values, name: str = "samples", min_n: int = 1) -> np.ndarray:
    x = np.asarray(values, dtype=float).ravel()
    if len(x) < min_n:
        raise ConfigError(f"{name} needs at least {min_n} values, got {len(x)}")
    if not np.all(np.isfinite(x)):
        raise ConfigError(
            f"{name} must be finite numbers; got {int(np.sum(~np.isfinite(x)))} NaN or infinite of {len(x)}"
        )
    return x


def _check_confidence(confidence: float) -> None:
    if not 0.0 < confidence < 1.0:
        raise ConfigError(f"confidence must be a level in (0, 1), e.g. 0.95; got {confidence!r}")


def interquartile_mean(samples: Sequence[float]) -> float:
    """Mean of the samples between the 25th and 75th percentile (25 % trimmed from each end)."""
    return float(sps.trim_mean(_samples(samples), 0.25))


def _bootstrap(
    data: tuple, statistic: Callable, point: float, *, paired: bool, confidence: float, n_resamples: int, seed: int
) -> Interval:
    """BCa interval of ``statistic``; a degenerate resampling distribution gives the point itself."""
    _check_confidence(confidence)
    if len(data[0]) < 2:
        return Interval(math.nan, math.nan)
    if all(np.ptp(d) == 0.0 for d in data):
        return Interval(point, point)  # every resample is the same sample
    with warnings.catch_warnings():
        # A statistic constant over the resamples (e.g. P_or of identical controllers) makes
        # BCa's acceleration 0 / 0; that case is answered below, so scipy's warning is noise.
        warnings.simplefilter("ignore", sps.DegenerateDataWarning)
        warnings.simplefilter("ignore", RuntimeWarning)
        res = sps.bootstrap(
            data,
            statistic,
            paired=paired,
            vectorized=True,
            axis=-1,
            confidence_level=confidence,
            n_resamples=n_resamples,
            method="BCa",
            **{_RNG_KEYWORD: np.random.default_rng(seed)},
        )
    low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
    if not (math.isfinite(low) and math.isfinite(high)):
        return Interval(point, point) if np.ptp(res.bootstrap_distribution) == 0.0 else Interval(math.nan, math.nan)
    return Interval(low, high)


def bootstrap_ci(
    samples: Sequence[float],
    statistic: Callable = np.mean,
    *,
    confidence: float = 0.95,
    n_resamples: int = 9999,
    seed: int = 0,
) -> Interval:
    """BCa bootstrap CI of ``statistic`` (a vectorised ``f(x, axis)``, e.g. ``np.mean``) of one sample.

    Args:
        samples: One metric over seeds.
        statistic: Aggregate of a sample along ``axis``.
        confidence: Level [-].
        n_resamples: Bootstrap resamples [-].
        seed: Seed of the resampling (the same seed gives the same interval).
    """
    x = _samples(samples)
    return _bootstrap(
        (x,),
        statistic,
        float(statistic(x, axis=-1)),
        paired=False,
        confidence=confidence,
        n_resamples=n_resamples,
        seed=seed,
    )


def _iqm_along(x: np.ndarray, axis: int = -1) -> np.ndarray:
    return sps.trim_mean(x, 0.25, axis=axis)


def summarize(samples: Sequence[float], *, confidence: float = 0.95, n_resamples: int = 9999, seed: int = 0) -> Summary:
    """Mean, sd, BCa CI of the mean and interquartile mean of one metric over seeds."""
    x = _samples(samples)
    ci = _bootstrap(
        (x,), np.mean, float(x.mean()), paired=False, confidence=confidence, n_resamples=n_resamples, seed=seed
    )
    sd = float(x.std(ddof=1)) if len(x) > 1 else math.nan
    return Summary(len(x), float(x.mean()), sd, ci, float(_iqm_along(x)), confidence)


def optimisation_ratio_of_means(baseline: np.ndarray, candidate: np.ndarray, axis: int = -1) -> np.ndarray:
    """Eq. 32 on the means, (mean(e_b) - mean(e_c)) / mean(e_b), along ``axis`` (vectorised for the bootstrap)."""
    mb = np.mean(baseline, axis=axis)
    return (mb - np.mean(candidate, axis=axis)) / mb


def _paired_test(diff: np.ndarray) -> tuple[str, float]:
    """Two-sided paired test of ``diff`` (baseline - candidate) against zero."""
    nonzero = diff[diff != 0.0]
    if len(nonzero) < SIGN_TEST_BELOW:
        wins = int(np.sum(nonzero > 0))
        p = 1.0 if len(nonzero) == 0 else float(sps.binomtest(wins, len(nonzero), 0.5).pvalue)
        return "sign", p
    return "wilcoxon", float(sps.wilcoxon(nonzero, zero_method="wilcox", alternative="two-sided").pvalue)


def paired_comparison(
    baseline: Sequence[float],
    candidate: Sequence[float],
    *,
    alpha: float = 0.05,
    confidence: float = 0.95,
    n_resamples: int = 9999,
    seed: int = 0,
) -> PairedComparison:
    """Compare two controllers' error metric on the same seeds (element i of both = seed i).

    Args:
        baseline: The reference's errors (e.g. fixed-q MPC), one per seed.
        candidate: The challenger's errors (e.g. ANFIS-MPC) on the same seeds.
        alpha: Significance level of the paired test [-].
        confidence: Level of the P_or interval [-].
        n_resamples: Bootstrap resamples [-].
        seed: Seed of the resampling.

    Raises:
        ConfigError: Different lengths, non-finite values, fewer than 2 pairs,
            or a baseline mean of zero (P_or undefined).
    """
    b = _samples(baseline, "baseline", 2)
    c = _samples(candidate, "candidate", 2)
    if len(b) != len(c):
        raise ConfigError(f"paired samples need the same seeds: baseline has {len(b)} values, candidate {len(c)}")
    if not 0.0 < alpha < 1.0:
        raise ConfigError(f"alpha must be a level in (0, 1), e.g. 0.05; got {alpha!r}")
    if b.mean() == 0.0:
        raise ConfigError("the baseline's mean error is 0, so P_or = (e_b - e_c) / e_b is undefined")
    diff = b - c
    p_or = float(optimisation_ratio_of_means(b, c))
    ci = _bootstrap(
        (b, c),
        optimisation_ratio_of_means,
        p_or,
        paired=True,
        confidence=confidence,
        n_resamples=n_resamples,
        seed=seed,
    )
    wins, losses = int(np.sum(diff > 0)), int(np.sum(diff < 0))
    ties = len(diff) - wins - losses
    test, p = _paired_test(diff)
    return PairedComparison(
        n=len(b),
        baseline_mean=float(b.mean()),
        candidate_mean=float(c.mean()),
        p_or=p_or,
        p_or_ci=ci,
        wins=wins,
        ties=ties,
        losses=losses,
        win_rate=(wins + 0.5 * ties) / len(b),
        test=test,
        p_value=p,
        significant=bool(p < alpha),
        alpha=alpha,
    )


def samples_needed(
    pilot: Sequence[float], *, rel_half_width: float = 0.10, confidence: float = 0.95, max_n: int = 100_000
) -> SampleSize:
    """Seeds needed for the CI of the mean to be within ``+-rel_half_width`` of the mean.

    Uses the t interval, ``t(1 - (1 - confidence) / 2, N - 1) * sd / sqrt(N) <= rel_half_width * |mean|``,
    with the pilot's mean and sd: the bootstrap CI of a mean tends to it as N
    grows. The pilot's sd is itself uncertain (with 10 pilot seeds by about
    +-25 %), so check the half-width of the full ensemble afterwards
    (:attr:`Summary.half_width`).

    Args:
        pilot: The metric over a few pilot seeds (>= 2).
        rel_half_width: Target half-width relative to |mean| [-], e.g. 0.10.
        confidence: CI level [-].
        max_n: Largest N considered [-].

    Raises:
        ConfigError: Fewer than 2 pilot values, a zero pilot mean, a bad
            target, or more than ``max_n`` seeds needed.
    """
    x = _samples(pilot, "pilot", 2)
    _check_confidence(confidence)
    if not 0.0 < rel_half_width < 1.0:
        raise ConfigError(f"rel_half_width must be a fraction in (0, 1), e.g. 0.10; got {rel_half_width!r}")
    mean, sd = float(x.mean()), float(x.std(ddof=1))
    if mean == 0.0:
        raise ConfigError(
            "the pilot mean is 0: a half-width relative to the mean is undefined; give an absolute target instead"
        )
    target = rel_half_width * abs(mean)
    q = 1.0 - (1.0 - confidence) / 2.0

    def half_width(n: np.ndarray) -> np.ndarray:
        return sps.t.ppf(q, n - 1) * sd / np.sqrt(n)

    ns = np.arange(2, max_n + 1)
    ok = np.nonzero(half_width(ns) <= target)[0]
    if not len(ok):
        raise ConfigError(
            f"more than max_n = {max_n} seeds would be needed (pilot mean {mean:.4g}, sd {sd:.4g}); relax rel_half_width"
        )
    return SampleSize(int(ns[ok[0]]), len(x), mean, sd, rel_half_width, float(half_width(np.array(len(x))) / abs(mean)))


def split_half_select(
    configs: Sequence[Hashable],
    seeds: Sequence[int],
    evaluate: Callable[[list, list], np.ndarray],
    *,
    split_seed: int = 0,
    confidence: float = 0.95,
    seed: int = 0,
) -> Selection:
    """Pick the best configuration on one half of the seeds and report it on the other (no selection bias).

    The minimum of several noisy means is biased low: reported on the seeds it
    was chosen on, the "best fixed q" looks better than it is. Here the seeds
    are split at random (``split_seed``) into a selection half and a report
    half; ``evaluate`` runs every configuration on the selection half only, and
    the chosen one on the report half only. Lower scores are better (errors).

    Args:
        configs: Candidate configurations (e.g. fixed q values), hashable labels.
        seeds: Distinct seeds, at least 2.
        evaluate: ``evaluate(configs, seeds) -> scores`` of shape
            (len(configs), len(seeds)); called twice: all configs on the
            selection half (one batch for the engine), then the best on the report half.
        split_seed: Seed of the random split.
        confidence: CI level of the report [-].
        seed: Seed of the report's bootstrap.

    Raises:
        ConfigError: No configs, fewer than 2 or repeated seeds, or scores of the wrong shape.
    """
    configs = list(configs)
    seeds = list(seeds)
    if not configs:
        raise ConfigError("split_half_select needs at least one configuration")
    if len(seeds) < 2 or len(set(seeds)) != len(seeds):
        raise ConfigError(f"split_half_select needs at least 2 distinct seeds (one per half), got {seeds!r}")
    order = np.random.default_rng(split_seed).permutation(len(seeds))
    half = len(seeds) // 2
    selection = tuple(sorted(seeds[i] for i in order[:half]))
    report = tuple(sorted(seeds[i] for i in order[half:]))
    scores = _scores(evaluate(configs, list(selection)), (len(configs), len(selection)))
    means = {cfg: float(s.mean()) for cfg, s in zip(configs, scores)}
    best = configs[int(np.argmin(scores.mean(axis=1)))]
    report_scores = _scores(evaluate([best], list(report)), (1, len(report)))[0]
    return Selection(
        best, selection, report, means, report_scores, summarize(report_scores, confidence=confidence, seed=seed)
    )


def _scores(values, shape: tuple[int, int]) -> np.ndarray:
    a = np.asarray(values, dtype=float)
    if a.shape != shape:
        raise ConfigError(
            f"evaluate(configs, seeds) must return scores of shape {shape} (configs x seeds), got {a.shape}"
        )
    return a
