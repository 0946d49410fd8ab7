"""Verdicts a reviewer accepts: paired comparisons in every window, corrected for multiple comparisons.

A verdict compares a candidate controller with a baseline on the same seeds of one cell (backend, path, push,
feedback). Every (cell, pair, metric, window) is one paired test; the family of all tests in a table is
corrected with Holm-Bonferroni (step-down, controls the family-wise error rate), and a row is marked
significant only after the correction. The windows show whether a verdict depends on where scoring starts.

Selecting a "best fixed q" from a grid on the same seeds it is reported on selects noise; :func:`selection_stability`
picks it on one random half of the seeds and reports it on the other, over many splits, and says how often the
same value wins.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from mecanum_sim.errors import ConfigError
from mecanum_sim.runs.stats import PairedComparison, paired_comparison

__all__ = ["WINDOWS", "VERDICT_METRICS", "window_set", "holm", "Verdict", "verdicts", "selection_stability"]

#: Scoring windows: name -> start time [s] (0: the whole run).
WINDOWS = {"from 5 s": 5.0, "from 10 s": 10.0, "from 15 s": 15.0, "whole run": 0.0}
#: Metrics of a verdict (the paper's units: dl in cm, dphi in 0.01 rad).
VERDICT_METRICS = ("dl_peak", "dphi_peak", "dl_rms", "dphi_rms")


def window_set(result) -> dict[str, dict[str, float]]:
    """The :data:`VERDICT_METRICS` of a rollout result in every window of :data:`WINDOWS`."""
    from mecanum_sim.runs.experiments import rescore

    out = {}
    for name, start in WINDOWS.items():
        m = rescore(result, start).to_dict()
        out[name] = {k: float(m[k]) for k in VERDICT_METRICS}
    return out


def holm(p_values) -> np.ndarray:
    """Holm-Bonferroni adjusted p-values (same order as given), monotone and capped at 1."""
    p = np.asarray(p_values, dtype=float)
    if p.ndim != 1 or not np.all((p >= 0) & (p <= 1)):
        raise ConfigError("holm() needs a 1-D array of p-values in [0, 1]")
    m = p.size
    order = np.argsort(p, kind="stable")
    stepped = np.maximum.accumulate((m - np.arange(m)) * p[order])
    adjusted = np.empty(m)
    adjusted[order] = np.minimum(stepped, 1.0)
    return adjusted


@dataclass(frozen=True)
class Verdict:
    """One paired comparison of a table, with its family-wise corrected p-value.

    Attributes:
        cell: The cell's label.
        candidate, baseline: Arm labels.
        metric, window: What was compared, and from when.
        comparison: The paired comparison (P_or of the means, win rate, raw p-value).
        p_holm: Holm-adjusted p-value over the whole table.
        significant: ``p_holm < alpha``.
    """

    cell: str
    candidate: str
    baseline: str
    metric: str
    window: str
    comparison: PairedComparison
    p_holm: float
    significant: bool


def verdicts(
    values: dict[tuple[str, str, str, str], np.ndarray],
    pairs: list[tuple[str, str, str]],
    metrics=VERDICT_METRICS,
    windows=tuple(WINDOWS),
    alpha: float = 0.05,
) -> list[Verdict]:
    """Every (cell, candidate, baseline) pair of ``pairs`` on every metric and window, Holm-corrected together.

    Args:
        values: ``(cell, arm, window, metric) -> per-seed values`` on the cell's seeds (paired by position).
        pairs: ``(cell, candidate, baseline)`` triples.
        metrics, windows: What to compare.
        alpha: Family-wise error rate.
    """
    rows = []
    for cell, cand, base in pairs:
        for w in windows:
            for m in metrics:
                b, c = values[(cell, base, w, m)], values[(cell, cand, w, m)]
                rows.append((cell, cand, base, m, w, paired_comparison(b, c, alpha=alpha)))
    if not rows:
        return []
    adjusted = holm([r[-1].p_value for r in rows])
    return [Verdict(*r, float(p), bool(p < alpha)) for r, p in zip(rows, adjusted)]


def selection_stability(scores: np.ndarray, labels: list[str], splits: int = 20, seed: int = 0) -> dict:
    """Pick the lowest-mean label on a random half of the seeds, report it on the other half, ``splits`` times.

    Args:
        scores: Errors, shape (len(labels), n_seeds), lower is better.
        labels: The candidates (e.g. fixed q values).
        splits: Random splits.
        seed: Seed of the splits.

    Returns:
        ``{"wins": label -> fraction of splits it won, "most_often": label, "reported": mean reported error per
        split (list), "splits": splits}``.
    """
    scores = np.asarray(scores, dtype=float)
    if scores.ndim != 2 or scores.shape[0] != len(labels) or scores.shape[1] < 2:
        raise ConfigError(f"scores must be (labels={len(labels)}, seeds >= 2), got {scores.shape}")
    if splits < 1:
        raise ConfigError(f"splits must be >= 1, got {splits}")
    rng = np.random.default_rng(seed)
    n = scores.shape[1]
    wins, reported = Counter(), []
    for _ in range(splits):
        order = rng.permutation(n)
        pick, report = order[: n // 2], order[n // 2 :]
        best = int(np.argmin(scores[:, pick].mean(axis=1)))
        wins[labels[best]] += 1
        reported.append(float(scores[best, report].mean()))
    return {
        "wins": {label: wins[label] / splits for label in labels if wins[label]},
        "most_often": wins.most_common(1)[0][0],
        "reported": reported,
        "splits": splits,
    }
