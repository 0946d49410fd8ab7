"""``mecanum-sim rollout --seeds N``: one scenario over N seeds, its metrics as mean +- sd and a 95 % CI.

A contact-rich rollout is one draw from the distribution the seed draws the
scenario from (start noise by default), so one run can mislead; this shows
the spread first. Seeds ``seed .. seed + N - 1`` run on the worker pool
(:func:`mecanum_sim.experiments.run_specs`); each metric is summarised over
the seeds where it is finite by :func:`summarize`: the mean, the sample
standard deviation and a BCa bootstrap CI of the mean (``scipy.stats.bootstrap``,
seeded, so the same runs give the same interval).
"""

from __future__ import annotations

import argparse
import inspect
import math
import warnings
from collections import Counter
from dataclasses import replace
from typing import NamedTuple

import numpy as np

from mecanum_sim.cli.args import EXIT_PHYSICS_FAULT, progress_enabled
from mecanum_sim.cli.report import finite_or_none, fmt, say_error

__all__ = ["Spread", "run_seeds", "spread_table", "summarize"]

_CONFIDENCE = 0.95


class Spread(NamedTuple):
    """One metric over the seeds where it is finite.

    Attributes:
        n: Seeds with a finite value [-].
        mean: Sample mean (NaN for n = 0).
        sd: Sample standard deviation, ddof = 1 (NaN for n < 2).
        ci_low, ci_high: 95 % BCa bootstrap CI of the mean (NaN for n < 2; the value itself when all are equal).
    """

    n: int
    mean: float
    sd: float
    ci_low: float
    ci_high: float


def summarize(values, *, seed: int = 0) -> Spread:
    """Mean, sd and the 95 % BCa bootstrap CI of the mean of ``values`` (non-finite values left out).

    Args:
        values: One metric over seeds; None and NaN are skipped.
        seed: Seed of the bootstrap resampling.
    """
    from scipy import stats

    x = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if len(x) == 0:
        return Spread(0, math.nan, math.nan, math.nan, math.nan)
    mean = float(x.mean())
    if len(x) < 2:
        return Spread(1, mean, math.nan, math.nan, math.nan)
    sd = float(x.std(ddof=1))
    if np.ptp(x) == 0.0:
        return Spread(len(x), mean, sd, mean, mean)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", stats.DegenerateDataWarning)  # tiny samples; a NaN end is reported as such
        rng = "rng" if "rng" in inspect.signature(stats.bootstrap).parameters else "random_state"  # scipy >= 1.15: rng
        res = stats.bootstrap((x,), np.mean, confidence_level=_CONFIDENCE, n_resamples=9999, method="BCa", **{rng: np.random.default_rng(seed)})
    return Spread(len(x), mean, sd, float(res.confidence_interval.low), float(res.confidence_interval.high))


def _g(value: float) -> str:
    return "-" if not math.isfinite(value) else f"{value:.4g}"


def spread_table(summary: dict[str, Spread]) -> str:
    """The summaries as aligned lines: label, key, mean +- sd, CI, n, unit."""
    from mecanum_sim.metrics import METRIC_LABELS

    rows = [
        (METRIC_LABELS.get(k, (k, ""))[0], k, f"{_g(s.mean)} +- {_g(s.sd)}", f"[{_g(s.ci_low)}, {_g(s.ci_high)}]", f"n={s.n}", METRIC_LABELS.get(k, ("", ""))[1])
        for k, s in summary.items()
    ]
    widths = [max(len(r[i]) for r in rows) for i in range(5)]
    widths[3] = max(widths[3], len("95 % CI of the mean"))
    head = f"  {'metric':<{widths[0]}}  {'key':<{widths[1]}}  {'mean +- sd':>{widths[2]}}  {'95 % CI of the mean':<{widths[3]}}  {'seeds':>{widths[4]}} unit"
    lines = [f"  {a:<{widths[0]}}  {b:<{widths[1]}}  {c:>{widths[2]}}  {d:<{widths[3]}}  {e:>{widths[4]}} {f}" for a, b, c, d, e, f in rows]
    return "\n".join([head, *lines])


def run_seeds(args: argparse.Namespace, spec, say) -> tuple[dict, int]:
    """Run ``spec`` for seeds ``spec.seed .. spec.seed + args.seeds - 1`` and print the spread.

    Returns:
        The metrics JSON document (every run and the summary) and the exit code
        (:data:`~mecanum_sim.cli.args.EXIT_PHYSICS_FAULT` if a seed faulted, said on stderr).
    """
    from mecanum_sim.experiments import run_specs

    specs = [replace(spec, seed=spec.seed + i, frame_rate=None) for i in range(args.seeds)]
    workers = min(args.workers, len(specs))
    show = progress_enabled(args) and args.metrics_json != "-"

    def progress(done, total, s, result, wall) -> None:
        if show:
            print(f"  seed {s.seed}: {result.termination_reason}, dl_peak {fmt(result.metrics.dl_peak)} cm ({done}/{total}, {wall:.1f} s)", flush=True)

    if show:
        print(f"rollout: {spec.path}, {spec.label()}, {spec.backend} backend, {spec.duration:g} s, seeds {specs[0].seed}..{specs[-1].seed} on {workers} worker(s) ...", flush=True)
    results = run_specs(specs, workers=workers, on_result=progress)
    runs = [
        {"seed": s.seed, "termination_reason": r.termination_reason, "end_time_s": float(r.t[-1]), **finite_or_none(r.metrics.to_dict())}
        for s, r in zip(specs, results)
    ]
    summary = {k: summarize([run[k] for run in runs], seed=spec.seed) for k in results[0].metrics.to_dict()}
    ends = Counter(run["termination_reason"] for run in runs)
    say(f"path {spec.path} | controller {spec.label()} | backend {spec.backend} | {len(runs)} seeds | end: " + ", ".join(f"{n}x {why}" for why, n in ends.most_common()))
    say(spread_table(summary))
    doc = {"seeds": [s.seed for s in specs], "confidence": _CONFIDENCE, "runs": runs, "summary": {k: finite_or_none(s._asdict()) for k, s in summary.items()}}
    faulted = [run["seed"] for run in runs if run["termination_reason"].startswith("physics_fault")]
    if faulted:
        say_error(args.command, f"physics fault in {len(faulted)} of {len(runs)} seeds ({', '.join(map(str, faulted))}); see termination_reason per seed in --metrics-json")
        return doc, EXIT_PHYSICS_FAULT
    return doc, 0
