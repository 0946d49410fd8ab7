"""Statistics over seeds: summaries with bootstrap CIs, paired comparisons, sample sizes, unbiased selection.

A MuJoCo rollout is one draw from a distribution, so every claim is made over seeds: :func:`summarize` a metric,
:func:`paired_comparison` of two controllers on the same seeds, :func:`samples_needed` to choose the number of seeds
and :func:`split_half_select` to pick a best configuration without selection bias. Intervals are seeded bootstrap
BCa intervals (``scipy.stats.bootstrap``): second-order accurate for the skewed, bounded error peaks (Efron &
Tibshirani 1993, ch. 14), where percentile intervals are first-order.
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

#: Below this many non-zero paired differences the exact, assumption-free sign test replaces Wilcoxon's signed-rank
#: test (neither can reject at 5 % there, and the symmetry assumption cannot be checked).
SIGN_TEST_BELOW = 6

_RNG_KEYWORD = (
    "rng" if "rng" in inspect.signature(sps.bootstrap).parameters else "random_state"
)  # scipy >= 1.15 names it rng


class Interval(NamedTuple):
    """A confidence interval ``[low, high]`` (NaN when it cannot be computed, e.g. N < 2)."""

    low: float
    high: float


class Summary(NamedTuple):
    """One metric over N seeds: mean, sd (ddof 1, NaN for N < 2), BCa CI of the mean, interquartile mean."""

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
        p_or: The paper's Eq. 32 on the means, (e_baseline - e_candidate) / e_baseline (> 0: the candidate is better).
        p_or_ci: Paired BCa bootstrap CI of ``p_or``.
        wins, ties, losses: Seeds where the candidate is better, equal, worse.
        win_rate: (wins + ties / 2) / n, the probability of improvement.
        test: ``"wilcoxon"`` or ``"sign"`` (see :data:`SIGN_TEST_BELOW`), two-sided, ``significant`` if p < alpha.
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
    """Seeds ``n`` needed for the target CI half-width, from a pilot's size, mean and sd, and the pilot's own width."""

    n: int
    pilot_n: int
    mean: float
    sd: float
    rel_half_width: float
    pilot_rel_half_width: float


class Selection(NamedTuple):
    """The outcome of :func:`split_half_select`: ``best`` on the selection half, its scores and summary on the other."""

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
        # A statistic constant over the resamples makes BCa's acceleration 0 / 0; answered below.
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


def summarize(samples: Sequence[float], *, confidence: float = 0.95, n_resamples: int = 9999, seed: int = 0) -> Summary:
    """Mean, sd, BCa CI of the mean and interquartile mean of one metric over seeds."""
    x = _samples(samples)
    ci = _bootstrap(
        (x,), np.mean, float(x.mean()), paired=False, confidence=confidence, n_resamples=n_resamples, seed=seed
    )
    sd = float(x.std(ddof=1)) if len(x) > 1 else math.nan
    return Summary(len(x), float(x.mean()), sd, ci, float(sps.trim_mean(x, 0.25)), confidence)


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
    """Compare two controllers' error metric on the same seeds (element i of both is seed i).

    Raises:
        ConfigError: Different lengths, non-finite values, fewer than 2 pairs, or a baseline mean of zero.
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
    """Seeds needed for the CI of the mean to be within ``+-rel_half_width`` of the mean, from >= 2 pilot values.

    Smallest N with ``t(1 - (1 - confidence) / 2, N - 1) sd / sqrt(N) <= rel_half_width |mean|`` (the bootstrap CI
    tends to the t interval); the pilot's sd is uncertain itself, so check :attr:`Summary.half_width` afterwards.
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
            f"more than max_n = {max_n} seeds would be needed (pilot mean {mean:.4g}, sd {sd:.4g}); "
            "relax rel_half_width"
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
    """Pick the lowest-scoring configuration on a random half of the seeds and report it on the other half.

    The minimum of noisy means is biased low on the seeds it was chosen on. ``evaluate(configs, seeds)`` returns
    scores (len(configs), len(seeds)); it is called for every config on the selection half, then for the best one on
    the report half.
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
