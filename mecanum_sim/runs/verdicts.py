"""Verdicts a reviewer accepts: paired comparisons in every window, corrected for multiple comparisons.

A verdict compares a candidate controller with a baseline on the same seeds of one cell (backend, path, push,
feedback). Every (cell, pair, metric, window) is one paired test (a t-test on the log error ratio); the family
of all tests in a table is
corrected with Holm-Bonferroni (step-down, controls the family-wise error rate), and a row is marked
significant only after the correction. The windows show whether a verdict depends on where scoring starts.

Selecting a "best fixed q" from a grid on the same seeds it is reported on selects noise; :func:`selection_stability`
picks it on one random half of the seeds and reports it on the other, over many splits, and says how often the
same value wins.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, replace
from pathlib import Path as FilePath

import numpy as np

from mecanum_sim.errors import ConfigError
from mecanum_sim.runs.experiments import RolloutSpec
from mecanum_sim.runs.stats import PairedComparison, paired_comparison, summarize
from mecanum_sim.runs.store import job

__all__ = [
    "WINDOWS",
    "VERDICT_METRICS",
    "VerdictArm",
    "VerdictCell",
    "parse_arm",
    "verdict_jobs",
    "verdict_metrics",
    "window_set",
    "holm",
    "Verdict",
    "verdicts",
    "selection_stability",
    "analyse",
]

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


@dataclass(frozen=True)
class VerdictCell:
    """Backend, path, push and what the controller sees."""

    backend: str
    path: str
    pushed: bool
    feedback: str

    @property
    def label(self) -> str:
        push = "push" if self.pushed else "no push"
        return f"{self.backend} {self.path} {push} {self.feedback}"


@dataclass(frozen=True)
class VerdictArm:
    """One controller configuration: label, controller, parameters, MPC overrides and ANFIS folder."""

    label: str
    controller: str
    params: tuple = ()
    anfis_dir: str | None = None
    q: float | None = None


def parse_arm(text: str) -> VerdictArm:
    """An arm from ``CONTROLLER[@PARAMS.json][+ANFIS_DIR]`` or ``q=<value>`` (the fixed MPC at that q).

    ``ANFIS_DIR`` holds ``anfis_<path>.json`` files (``mecanum-sim train-anfis --out-dir``).
    """
    from mecanum_sim.runs.factories import CONTROLLERS
    from mecanum_sim.runs.params import read_params

    if text.startswith("q="):
        try:
            return VerdictArm(text, "mpc", q=float(text[2:]))
        except ValueError:
            raise ConfigError(f"arm {text!r}: q=<number> expected") from None
    head, _, anfis_dir = text.partition("+")
    controller, at, file = head.partition("@")
    if controller not in CONTROLLERS:
        raise ConfigError(f"arm {text!r}: unknown controller {controller!r}; valid: {', '.join(CONTROLLERS.names())}")
    params = read_params(file, controller).params if at else {}
    if anfis_dir and not FilePath(anfis_dir).is_dir():
        raise ConfigError(f"arm {text!r}: ANFIS folder {anfis_dir!r} does not exist")
    if anfis_dir and controller != "anfis-mpc":
        raise ConfigError(f"arm {text!r}: only anfis-mpc takes an ANFIS folder (+DIR)")
    label = (
        controller + (f"@{FilePath(file).stem}" if at else "") + (f"+{FilePath(anfis_dir).name}" if anfis_dir else "")
    )
    return VerdictArm(label, controller, tuple(sorted(params.items())), anfis_dir or None)


def _spec(cell: VerdictCell, arm: VerdictArm, seed: int, base: RolloutSpec) -> RolloutSpec:
    from mecanum_sim.physics.model import anfis_file
    from mecanum_sim.runs.factories import default_anfis_file, file_sha256

    anfis = digest = None
    if arm.controller == "anfis-mpc":
        from mecanum_sim.task.paths import PAPER_PATHS

        own = cell.path if cell.path in PAPER_PATHS else "circle"  # the circle's ANFIS off the paper's paths
        anfis = str(anfis_file(own, arm.anfis_dir) if arm.anfis_dir else default_anfis_file(cell.path))
        if not FilePath(anfis).is_file():
            raise ConfigError(f"arm {arm.label!r}: ANFIS file {anfis!r} does not exist")
        digest = file_sha256(anfis)
    return replace(
        base,
        path=cell.path,
        controller=arm.controller,
        q=arm.q,
        anfis=anfis,
        anfis_sha256=digest,
        backend=cell.backend,
        disturbance="paper" if cell.pushed else None,
        seed=seed,
        feedback=cell.feedback,
        params=dict(arm.params),
    )


def verdict_jobs(
    cells: list[VerdictCell], arms: list[VerdictArm], seeds: list[int], base: RolloutSpec
) -> list[tuple[VerdictCell, VerdictArm, int, RolloutSpec]]:
    """Every (cell, arm, seed) with its rollout spec (``base`` holds the shared settings), in a fixed order."""
    if len({a.label for a in arms}) != len(arms):
        raise ConfigError(f"arms must have distinct labels, got {[a.label for a in arms]}")
    return [(c, a, s, _spec(c, a, s, base)) for c in cells for a in arms for s in seeds]


@job("mecanum_sim.verdicts.verdict_metrics")
def verdict_metrics(spec: RolloutSpec) -> dict:
    """Engine job: run ``spec``; its :func:`window_set`, how it ended and its belief error (JSON values)."""
    from mecanum_sim.runs.experiments import run_spec

    result = run_spec(spec)
    belief = result.belief_metrics
    return {
        "windows": window_set(result),
        "termination_reason": result.termination_reason,
        "belief_dl_peak": float(belief.belief_dl_peak) if belief else None,
        "estimate_error_peak_m": float(belief.estimate_error_peak_m) if belief else 0.0,
    }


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


def _compare(baseline: np.ndarray, candidate: np.ndarray, alpha: float) -> PairedComparison:
    """The paired comparison with the p-value of a paired t-test on the log error ratio.

    Errors are positive and act multiplicatively; the exact Wilcoxon test's smallest p-value at N = 8 (2 / 2^8)
    could never survive a Holm correction over a table of hundreds of tests, the t-test's can when the effect is
    consistent. Without positive errors (an exact controller) the Wilcoxon/sign p-value is kept.
    """
    from scipy import stats as sps

    comparison = paired_comparison(baseline, candidate, alpha=alpha)
    b, c = np.asarray(baseline, dtype=float), np.asarray(candidate, dtype=float)
    if np.all(b > 0) and np.all(c > 0):
        d = np.log(c) - np.log(b)
        p = 1.0 if np.ptp(d) == 0 and d[0] == 0 else float(sps.ttest_1samp(d, 0.0).pvalue)
        if np.ptp(d) == 0 and d[0] != 0:
            p = 0.0
        comparison = comparison._replace(test="t (log ratio)", p_value=p, significant=p < alpha)
    return comparison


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
                if not np.mean(b) > 1e-6:  # a baseline without error (exact on the ideal model): no P_or
                    continue
                rows.append((cell, cand, base, m, w, _compare(b, c, alpha)))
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


def analyse(jobs: list, results: list[dict], candidate: str, window: str = "from 15 s", splits: int = 20) -> dict:
    """The verdict tables of :func:`verdict_jobs` ``jobs`` and their :func:`verdict_metrics` ``results``.

    Returns ``{"summaries": rows of arm means per cell, "verdicts": Holm-corrected verdicts of ``candidate``
    against every other arm, "selection": best-fixed-q stability per cell (when ``q=`` arms exist)}``.
    """
    by = {(c, a.label, s): r for (c, a, s, _), r in zip(jobs, results)}
    cells = list(dict.fromkeys(c for c, _, _, _ in jobs))
    arms = list(dict.fromkeys(a.label for _, a, _, _ in jobs))
    seeds = list(dict.fromkeys(s for _, _, s, _ in jobs))
    if candidate not in arms:
        raise ConfigError(f"candidate {candidate!r} is not an arm; arms: {', '.join(arms)}")
    values = {
        (c.label, a, w, m): np.array([by[(c, a, s)]["windows"][w][m] for s in seeds])
        for c in cells
        for a in arms
        for w in WINDOWS
        for m in VERDICT_METRICS
    }
    fixed_q = [a for a in arms if a.startswith("q=")]
    named = [a for a in arms if a not in fixed_q]
    summaries = []
    for c in cells:
        for a in named:
            failed = sum(by[(c, a, s)]["termination_reason"] != "duration" for s in seeds)
            belief = np.mean([by[(c, a, s)]["estimate_error_peak_m"] for s in seeds])
            believed = [by[(c, a, s)]["belief_dl_peak"] for s in seeds]
            stats = {m: summarize(values[(c.label, a, window, m)]) for m in ("dl_peak", "dphi_peak")}
            summaries.append(
                {
                    "cell": c.label,
                    "arm": a,
                    "n": len(seeds),
                    "failed": int(failed),
                    "estimate_error_peak_cm": float(100 * belief),
                    "belief_dl_peak": None if None in believed else float(np.mean(believed)),
                    **stats,
                }
            )
    pairs = [(c.label, candidate, b) for c in cells for b in named if b != candidate]
    selection = {}
    if len(fixed_q) >= 2:
        for c in cells:
            scores = np.array([values[(c.label, q, window, "dl_peak")] for q in fixed_q])
            selection[c.label] = selection_stability(scores, fixed_q, splits=splits)
    return {
        "summaries": summaries,
        "verdicts": verdicts(values, pairs),
        "selection": selection,
        "window": window,
        "seeds": seeds,
    }
