"""The paper's Tables 4-11 as one typed comparison: fixed-weight MPC against ANFIS-MPC.

:func:`compare` runs, for every backend and paper path, with and without the
paper's push (a *scenario*), the fixed-weight MPC at the path's q, the
ANFIS-MPC and optionally a sweep of fixed q over the path's q range. Every run
of a scenario is scored over one common window: from the later settling time
of the fixed MPC and the ANFIS-MPC, so both (and every sweep run) are measured
over the same samples. The result is a :class:`Comparison`; turning it into a
Markdown table, JSON or figures is the caller's business.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import NamedTuple

from mecanum_sim.errors import ConfigError
from mecanum_sim.runs.experiments import (
    PAPER_RESULTS,
    OnResult,
    RolloutSpec,
    fixed_q_sweep,
    make_env,
    paper_cases,
    rescore,
    run_specs,
)
from mecanum_sim.task.metrics import Metrics, optimisation_ratio
from mecanum_sim.task.paths import PAPER_PATHS, get_path

__all__ = [
    "BACKENDS",
    "TABLE_METRICS",
    "Comparison",
    "Scenario",
    "ScenarioComparison",
    "SweepPoint",
    "compare",
    "validate",
]

#: Backends a comparison can run on.
BACKENDS = ("mujoco", "kinematic")
#: The paper's table columns (dl in cm, dphi in 0.01 rad).
TABLE_METRICS = ("dl_peak", "dphi_peak", "dl_peak_to_peak", "dphi_peak_to_peak")
#: Time of the paper's push [s]; a comparison's episodes must contain it.
PAPER_PUSH_TIME_S = 10.0


class Scenario(NamedTuple):
    """One cell group of the tables: backend, paper path, and whether the paper's push happens."""

    backend: str
    path: str
    disturbed: bool


@dataclass(frozen=True)
class SweepPoint:
    """One fixed-q MPC run of the sweep, scored over the scenario's window.

    Attributes:
        q: Weight ratio q [-].
        metrics: Its metrics over the scenario's common window.
    """

    q: float
    metrics: Metrics


@dataclass(frozen=True)
class ScenarioComparison:
    """Fixed MPC, ANFIS-MPC and the sweep in one scenario, with the paper's values.

    Attributes:
        scenario: Backend, path and push.
        window_start_s: Start of the common evaluation window [s].
        fixed_q: Weight ratio of the fixed MPC (the path's) [-].
        fixed: Fixed MPC metrics over the window.
        anfis: ANFIS-MPC metrics over the window.
        sweep: Fixed-q runs of the sweep in increasing q (empty without a sweep).
        fixed_run: The fixed MPC rollout (a :class:`~mecanum_sim.runs.runner.RolloutResult`).
        anfis_run: The ANFIS-MPC rollout.
        paper: The paper's values: controller -> metric -> value (None: not given).
    """

    scenario: Scenario
    window_start_s: float
    fixed_q: float
    fixed: Metrics
    anfis: Metrics
    sweep: tuple[SweepPoint, ...]
    fixed_run: object
    anfis_run: object
    paper: dict[str, dict[str, float | None]]

    @property
    def best(self) -> SweepPoint | None:
        """The sweep run with the lowest dl peak (the first of equals), or None without a sweep."""
        return min(self.sweep, key=lambda p: p.metrics.dl_peak) if self.sweep else None

    @property
    def p_or(self) -> dict[str, float]:
        """Our optimisation ratio P_or (Eq. 32) per table metric; NaN where the fixed MPC's value is 0."""
        return {n: optimisation_ratio(getattr(self.fixed, n), getattr(self.anfis, n)) for n in TABLE_METRICS}

    @property
    def paper_p_or(self) -> dict[str, float]:
        """The paper's P_or per table metric; NaN where the paper gives no (or a zero) fixed-MPC value."""
        mpc, anfis = self.paper["mpc"], self.paper["anfis-mpc"]
        return {n: optimisation_ratio(mpc[n], anfis[n]) if mpc[n] else math.nan for n in TABLE_METRICS}


@dataclass(frozen=True)
class Comparison:
    """Every scenario of a comparison, in the order backend, path, push (without, with).

    Attributes:
        scenarios: One entry per scenario.
        rollouts: Number of rollouts run.
        wall_time_s: Wall time of all rollouts [s].
        workers: Worker processes used.
    """

    scenarios: tuple[ScenarioComparison, ...]
    rollouts: int
    wall_time_s: float
    workers: int


def compare(
    backends=BACKENDS,
    paths=tuple(PAPER_PATHS),
    *,
    sweep: int = 8,
    anfis_tag: str | None = None,
    workers: int = 1,
    on_result: OnResult | None = None,
    **overrides,
) -> Comparison:
    """Run and score the paper's comparison.

    Args:
        backends: Backends to run on, a subset of :data:`BACKENDS`.
        paths: Paper paths, a subset of ``circle``, ``infinity``.
        sweep: Fixed-q values per path swept over the path's q range (log grid);
            0 for no sweep, else >= 2.
        anfis_tag: ANFIS-MPC uses ``models/anfis_<path>_<tag>.json`` instead of
            ``models/anfis_<path>.json``.
        workers: Worker processes, >= 1.
        on_result: Progress callback, see :func:`mecanum_sim.runs.experiments.run_specs`.
        **overrides: :class:`~mecanum_sim.runs.experiments.RolloutSpec` fields applied
            to every rollout (``variant``, ``floor_friction``, ``duration``,
            ``control_period``, ``mpc``).

    Raises:
        ConfigError: A bad backend, path, sweep size, worker count, or a duration
            that does not contain the paper's push and its settling.
    """
    validate(backends, paths, sweep, workers, overrides.get("duration", RolloutSpec.duration))
    runs, specs = _plan(backends, paths, sweep, anfis_tag, overrides)
    _check_pushes(specs)
    t0 = time.perf_counter()
    results = run_specs(specs, workers, on_result)
    wall = time.perf_counter() - t0
    grouped: dict[Scenario, list] = {}
    for (scenario, role), spec, result in zip(runs, specs, results):
        grouped.setdefault(scenario, []).append((role, spec, result))
    scenarios = tuple(_score(scenario, group) for scenario, group in grouped.items())
    return Comparison(scenarios, len(specs), wall, workers)


def validate(backends, paths, sweep: int, workers: int, duration: float) -> None:
    """Raise :class:`ConfigError` unless :func:`compare` can run with these arguments (see there)."""
    backends, paths = list(backends), list(paths)
    bad = [b for b in backends if b not in BACKENDS]
    if bad or not backends:
        raise ConfigError(f"backends must be a non-empty list of {', '.join(BACKENDS)}; got {backends}")
    badp = [p for p in paths if p not in PAPER_PATHS]
    if badp or not paths:
        raise ConfigError(f"paths must be a non-empty list of the paper's {', '.join(PAPER_PATHS)}; got {paths}")
    if duration <= PAPER_PUSH_TIME_S:
        raise ConfigError(
            f"compare needs a duration > {PAPER_PUSH_TIME_S:g} s, the time of the paper's push; got {duration:g}"
        )
    if sweep < 0 or sweep == 1:
        raise ConfigError(f"sweep must be 0 (none) or >= 2 fixed-q values, got {sweep}")
    if workers < 1:
        raise ConfigError(f"workers must be >= 1, got {workers}")


def _check_pushes(specs: list[RolloutSpec]) -> None:
    """Build one pushed env per path before any rollout: it refuses a push that would not complete."""
    first_pushed = {}
    for spec in specs:
        if spec.disturbance is not None:
            first_pushed.setdefault(spec.path, spec)
    for spec in first_pushed.values():
        make_env(spec)


def _plan(
    backends, paths, sweep: int, anfis_tag: str | None, overrides: dict
) -> tuple[list[tuple[Scenario, str]], list[RolloutSpec]]:
    """The rollouts to run, each with its scenario and role (``mpc``, ``anfis-mpc`` or ``sweep``)."""
    runs, specs = [], []
    for backend in backends:
        for (path, disturbed, controller), spec in paper_cases(backend, paths, anfis_tag, **overrides):
            runs.append((Scenario(backend, path, disturbed), controller))
            specs.append(spec)
        for path in paths:
            for disturbed in (False, True):
                for spec in fixed_q_sweep(path, backend, sweep, disturbed, **overrides) if sweep else []:
                    runs.append((Scenario(backend, path, disturbed), "sweep"))
                    specs.append(spec)
    return runs, specs


def _score(scenario: Scenario, group: list) -> ScenarioComparison:
    by_role = {role: result for role, _, result in group if role != "sweep"}
    fixed_run, anfis_run = by_role["mpc"], by_role["anfis-mpc"]
    window = max(fixed_run.metrics.settling_time_s, anfis_run.metrics.settling_time_s)
    return ScenarioComparison(
        scenario=scenario,
        window_start_s=window,
        fixed_q=get_path(scenario.path).default_q,
        fixed=rescore(fixed_run, window),
        anfis=rescore(anfis_run, window),
        sweep=tuple(
            SweepPoint(float(spec.q), rescore(result, window)) for role, spec, result in group if role == "sweep"
        ),
        fixed_run=fixed_run,
        anfis_run=anfis_run,
        paper=PAPER_RESULTS[(scenario.path, scenario.disturbed)],
    )
