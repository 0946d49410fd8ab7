"""Ensemble comparison: every claim of the paper's tables as a distribution over paired seeds.

A *cell* is a backend, a paper path and whether the paper's push happens; in each, every *arm* runs on the same
seeds (the seed draws the scenario): ``anfis-mpc``, ``mpc`` at the paper's q, ``best fixed q`` (the q of
:data:`Q_GRID` with the lowest mean dl peak on half the seeds, reported on the other half) and ``best retuned`` (the
same with the slack weight rho at :data:`RETUNED_RHO`). All are scored over ``t >= WINDOW_START_S``, after the start
transient and the push's recovery. Extra arms (e.g. a tuned controller's parameter file, ``<controller>@<file>``)
are reported on every seed and compared with ANFIS-MPC.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mecanum_sim.errors import ConfigError
from mecanum_sim.runs.experiments import RolloutSpec
from mecanum_sim.runs.stats import PairedComparison, Summary, paired_comparison, split_half_select, summarize
from mecanum_sim.runs.store import job
from mecanum_sim.task.paths import get_path

#: Start of the common evaluation window of every arm and cell [s].
WINDOW_START_S = 15.0
#: Fixed weight ratios q of the sweep: 5 to 200, log-spaced [-] (wider than the paper's ranges).
Q_GRID: tuple[float, ...] = tuple(float(q) for q in np.round(np.geomspace(5.0, 200.0, 6), 2))
#: The retuned fixed MPC's q values: every other point of :data:`Q_GRID`.
RETUNED_Q_GRID: tuple[float, ...] = Q_GRID[1::2]
#: Slack weight rho of the retuned fixed MPC (default 100).
RETUNED_RHO = 1000.0
#: Metrics of the tables (the paper's units: dl in cm, dphi in 0.01 rad).
ENSEMBLE_METRICS = ("dl_peak", "dphi_peak", "dl_peak_to_peak", "dphi_peak_to_peak", "dl_rms")


@dataclass(frozen=True)
class Cell:
    """Backend, paper path and whether the paper's push happens."""

    backend: str
    path: str
    pushed: bool


@dataclass(frozen=True)
class Arm:
    """One controller configuration: a label, the controller and its settings (MPC overrides, keyword parameters)."""

    label: str
    controller: str
    q: float | None = None
    mpc: tuple[tuple[str, Any], ...] = ()
    params: tuple[tuple[str, Any], ...] = ()


def arms_for(path: str) -> list[Arm]:
    """The arms of a cell on ``path``: ANFIS-MPC, the paper's fixed q, and the two q sweeps."""
    arms = [Arm("anfis-mpc", "anfis-mpc"), Arm("mpc", "mpc", get_path(path).default_q)]
    arms += [Arm(f"q={q:g}", "mpc", q) for q in Q_GRID]
    arms += [
        Arm(f"q={q:g},rho={RETUNED_RHO:g}", "mpc", q, (("slack_weight_rho", RETUNED_RHO),)) for q in RETUNED_Q_GRID
    ]
    return arms


def _spec(
    cell: Cell, arm: Arm, seed: int, duration: float, anfis: dict[str, str], digests: dict[str, str]
) -> RolloutSpec:
    is_anfis = arm.controller == "anfis-mpc"
    return RolloutSpec(
        path=cell.path,
        controller=arm.controller,
        q=arm.q,
        anfis=anfis.get(cell.path) if is_anfis else None,
        anfis_sha256=digests[cell.path] if is_anfis else None,
        backend=cell.backend,
        disturbance="paper" if cell.pushed else None,
        duration=duration,
        seed=seed,
        mpc=dict(arm.mpc),
        params=dict(arm.params),
    )


def ensemble_jobs(
    cells: list[Cell],
    seeds: list[int],
    duration: float = 30.0,
    anfis: dict[str, str] | None = None,
    extra_arms: tuple[Arm, ...] = (),
) -> list[tuple[Cell, Arm, int, RolloutSpec]]:
    """Every (cell, arm, seed) with its rollout spec, in a fixed order.

    Args:
        cells: The cells.
        seeds: Seeds of every arm (paired across arms).
        duration: Episode length [s], >= :data:`WINDOW_START_S` + 5 s.
        anfis: ANFIS file per path (default: the shipped one); specs carry its sha256.
        extra_arms: Arms run in every cell after :func:`arms_for`'s (e.g. :func:`mecanum_sim.runs.params.tuned_arms`).
    """
    if not duration >= WINDOW_START_S + 5.0:
        raise ConfigError(
            f"an ensemble comparison scores t >= {WINDOW_START_S:g} s; its duration must be "
            f">= {WINDOW_START_S + 5:g} s, got {duration:g} s"
        )
    from mecanum_sim.runs.factories import default_anfis_file, file_sha256

    anfis = anfis or {}
    # The ANFIS arm's identity is its file's content: a retrained file never reuses stored results.
    digests = {p: file_sha256(anfis.get(p) or default_anfis_file(p)) for p in {c.path for c in cells}}
    return [
        (c, a, s, _spec(c, a, s, duration, anfis, digests))
        for c in cells
        for a in [*arms_for(c.path), *extra_arms]
        for s in seeds
    ]


@job("mecanum_sim.ensemble.window_metrics")
def window_metrics(spec: RolloutSpec) -> dict:
    """Engine job: run ``spec`` and return its metrics over the common late window (JSON values)."""
    from mecanum_sim.runs.experiments import rescore, run_spec

    result = run_spec(spec)
    metrics = rescore(result, WINDOW_START_S).to_dict()
    return {
        **metrics,
        "return": float(np.sum(result.rewards)),
        "termination_reason": result.termination_reason,
        "end_time_s": float(result.t[-1]),
    }


@dataclass(frozen=True)
class CellReport:
    """The statistics of one cell.

    Attributes:
        summaries: Arm label -> metric -> :class:`~mecanum_sim.runs.stats.Summary`.
        versus: Baseline (``"mpc"``, ``"best fixed q"``, ``"best retuned"``) -> metric -> ANFIS-MPC against it.
        best_q, best_retuned: The selected arms' labels.
        failures: Arm label -> episodes that did not reach the end (off path, fault).
    """

    cell: Cell
    n: int
    summaries: dict[str, dict[str, Summary]]
    versus: dict[str, dict[str, PairedComparison]]
    best_q: str
    best_retuned: str
    failures: dict[str, int]


@dataclass(frozen=True)
class EnsembleReport:
    """Every cell's :class:`CellReport`, with the seeds and the window."""

    seeds: tuple[int, ...]
    window_start_s: float
    cells: tuple[CellReport, ...]


def _values(results: dict, cell: Cell, label: str, seeds, metric: str) -> np.ndarray:
    return np.array([results[(cell, label, s)][metric] for s in seeds], dtype=float)


def _select(results: dict, cell: Cell, labels: list[str], seeds: list[int]):
    def evaluate(configs, some_seeds):
        return np.array([[results[(cell, c, s)]["dl_peak"] for s in some_seeds] for c in configs])

    return split_half_select(labels, seeds, evaluate)


def _cell_report(results: dict, cell: Cell, seeds: list[int]) -> CellReport:
    labels = [a.label for a in arms_for(cell.path)]
    extra = [l for l in dict.fromkeys(l for c, l, _ in results if c == cell) if l not in labels]
    grid = [l for l in labels if l.startswith("q=") and ",rho=" not in l]
    retuned = [l for l in labels if ",rho=" in l]
    best_q, best_rt = _select(results, cell, grid, seeds), _select(results, cell, retuned, seeds)
    # The selected arms are summarised on the seeds they were not chosen on (no selection bias).
    shown = {
        "anfis-mpc": seeds,
        "mpc": seeds,
        best_q.best: list(best_q.report_seeds),
        best_rt.best: list(best_rt.report_seeds),
        **{l: seeds for l in extra},
    }
    summaries = {l: {m: summarize(_values(results, cell, l, s, m)) for m in ENSEMBLE_METRICS} for l, s in shown.items()}
    versus = {
        name: {
            m: paired_comparison(_values(results, cell, name, seeds, m), _values(results, cell, "anfis-mpc", seeds, m))
            for m in ENSEMBLE_METRICS
        }
        for name in ("mpc", *extra)
    }
    for name, sel in (("best fixed q", best_q), ("best retuned", best_rt)):
        report = list(sel.report_seeds)  # the selected arm is compared on the seeds it was not chosen on
        versus[name] = {
            m: paired_comparison(
                _values(results, cell, sel.best, report, m), _values(results, cell, "anfis-mpc", report, m)
            )
            for m in ENSEMBLE_METRICS
        }
    failures = {
        l: sum(results[(cell, l, s)]["termination_reason"] != "duration" for s in seeds) for l in labels + extra
    }
    return CellReport(
        cell, len(seeds), summaries, versus, best_q.best, best_rt.best, {k: v for k, v in failures.items() if v}
    )


def analyse(jobs: list[tuple[Cell, Arm, int, RolloutSpec]], metrics: list[dict], seeds: list[int]) -> EnsembleReport:
    """The report of :func:`ensemble_jobs` ``jobs`` and their :func:`window_metrics` results (same order)."""
    results = {(c, a.label, s): m for (c, a, s, _), m in zip(jobs, metrics)}
    cells = list(dict.fromkeys(c for c, _, _, _ in jobs))
    return EnsembleReport(tuple(seeds), WINDOW_START_S, tuple(_cell_report(results, c, seeds) for c in cells))
