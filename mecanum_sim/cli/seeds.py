"""``mecanum-sim rollout --seeds N``: one scenario over N seeds, its metrics as mean +- sd and a 95 % CI.

A contact-rich rollout is one draw from the distribution the seed draws the
scenario from (start noise by default), so one run can mislead; this shows
the spread first. Seeds ``seed .. seed + N - 1`` run on the rollout engine
(``--engine local|ray|serial``, :func:`mecanum_sim.runs.engine.make_engine`), each
job :func:`mecanum_sim.runs.engine.rollout_metrics`; each metric is summarised over
the seeds where it is finite by :func:`mecanum_sim.runs.stats.summarize`: mean,
sample standard deviation, BCa bootstrap CI of the mean (seeded: the same runs
give the same interval) and interquartile mean.
"""

from __future__ import annotations

import argparse
import math
from collections import Counter
from dataclasses import replace

from mecanum_sim.cli.args import EXIT_PHYSICS_FAULT, progress_enabled
from mecanum_sim.cli.report import finite_or_none, say_error

__all__ = ["CONFIDENCE", "run_seeds", "spread", "spread_table"]

#: Level of the confidence intervals [-].
CONFIDENCE = 0.95


def spread(values, seed: int = 0):
    """The :class:`mecanum_sim.runs.stats.Summary` of the finite ``values``, or None if there are none."""
    from mecanum_sim.runs.stats import summarize

    finite = [v for v in values if isinstance(v, (int, float)) and math.isfinite(v)]
    return summarize(finite, confidence=CONFIDENCE, seed=seed) if finite else None


def _g(value: float) -> str:
    return "-" if not math.isfinite(value) else f"{value:.4g}"


def spread_table(summary: dict) -> str:
    """The summaries (metric -> Summary or None) as aligned lines: label, key, mean +- sd, CI, IQM, seeds, unit."""
    from mecanum_sim.task.metrics import METRIC_LABELS

    head = ("metric", "key", "mean +- sd", f"{100 * CONFIDENCE:g} % CI of the mean", "IQM", "seeds", "unit")
    rows = [head]
    for key, s in summary.items():
        label, unit = METRIC_LABELS.get(key, (key, ""))
        if s is None:
            rows.append((label, key, "-", "-", "-", "0", unit))
        else:
            rows.append(
                (
                    label,
                    key,
                    f"{_g(s.mean)} +- {_g(s.sd)}",
                    f"[{_g(s.ci.low)}, {_g(s.ci.high)}]",
                    _g(s.iqm),
                    str(s.n),
                    unit,
                )
            )
    widths = [max(len(row[i]) for row in rows) for i in range(6)]
    return "\n".join(
        f"  {a:<{widths[0]}}  {b:<{widths[1]}}  {c:>{widths[2]}}  {d:<{widths[3]}}  {e:>{widths[4]}}  {f:>{widths[5]}} "
        f"{g}"
        for a, b, c, d, e, f, g in rows
    )


def _summary_doc(s) -> dict | None:
    if s is None:
        return None
    return finite_or_none(
        {"n": s.n, "mean": s.mean, "sd": s.sd, "ci_low": s.ci.low, "ci_high": s.ci.high, "iqm": s.iqm}
    )


def run_seeds(args: argparse.Namespace, spec, say) -> tuple[dict, int]:
    """Run ``spec`` for seeds ``spec.seed .. spec.seed + args.seeds - 1`` and print the spread.

    Returns:
        The metrics JSON document (every run and the summary) and the exit code
        (:data:`~mecanum_sim.cli.args.EXIT_PHYSICS_FAULT` if a seed faulted, said on stderr).
    """
    from mecanum_sim.runs.engine import default_workers, make_engine, rollout_metrics

    specs = [replace(spec, seed=spec.seed + i, frame_rate=None) for i in range(args.seeds)]
    # No more workers than seeds; the serial engine takes no count unless one is given (then it must be 1).
    workers = (
        None if args.engine == "serial" and args.workers is None else min(args.workers or default_workers(), len(specs))
    )
    with make_engine(args.engine, workers=workers, address=args.ray_address) as engine:
        rows = engine.map(rollout_metrics, specs, progress=progress_enabled(args), desc="seeds")
        workers = engine.workers
    runs = [{"seed": s.seed, **finite_or_none(row)} for s, row in zip(specs, rows)]
    keys = [k for k in rows[0] if k not in ("termination_reason", "end_time_s")]
    summary = {k: spread([run[k] for run in runs], seed=spec.seed) for k in keys}
    ends = Counter(run["termination_reason"] for run in runs)
    say(
        f"path {spec.path} | controller {spec.label()} | backend {spec.backend} | {len(runs)} seeds on {workers} "
        f"worker(s) ({args.engine} engine) | end: " + ", ".join(f"{n}x {why}" for why, n in ends.most_common())
    )
    say(spread_table(summary))
    doc = {
        "seeds": [s.seed for s in specs],
        "confidence": CONFIDENCE,
        "runs": runs,
        "summary": {k: _summary_doc(s) for k, s in summary.items()},
    }
    faulted = [run["seed"] for run in runs if run["termination_reason"].startswith("physics_fault")]
    if faulted:
        say_error(
            args.command,
            f"physics fault in {len(faulted)} of {len(runs)} seeds ({', '.join(map(str, faulted))}); see "
            "termination_reason per seed in --metrics-json",
        )
        return doc, EXIT_PHYSICS_FAULT
    return doc, 0
