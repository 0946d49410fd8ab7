"""The paper's Tables 4-11 as one typed comparison: fixed-weight MPC against ANFIS-MPC.

For every backend, paper path and push or none (a *scenario*), :func:`compare` runs the fixed MPC at the path's q,
the ANFIS-MPC and optionally a sweep of fixed q, all scored from the later of the two controllers' settling times.
"""

from __future__ import annotations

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
    """One fixed-q MPC run of the sweep and its metrics over the scenario's window."""

    q: float
    metrics: Metrics


@dataclass(frozen=True)
class ScenarioComparison:
    """Fixed MPC, ANFIS-MPC and the sweep in one scenario, with the paper's values.

    Attributes:
        window_start_s: Start of the common evaluation window [s].
        fixed, anfis: The two controllers' metrics over the window.
        sweep: Fixed-q runs in increasing q (empty without a sweep).
        fixed_run, anfis_run: The two rollouts (:class:`~mecanum_sim.runs.runner.RolloutResult`).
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


@dataclass(frozen=True)
class Comparison:
    """Every scenario (in the order backend, path, push), the rollouts run, their wall time [s] and workers."""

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
        backends: A subset of :data:`BACKENDS`.
        paths: A subset of the paper paths.
        sweep: Fixed-q values per path over the path's q range (log grid); 0 for none, else >= 2.
        anfis_tag: ANFIS-MPC uses ``models/anfis_<path>_<tag>.json``.
        workers: Worker processes, >= 1.
        on_result: Progress callback, see :func:`mecanum_sim.runs.experiments.run_specs`.
        **overrides: :class:`~mecanum_sim.runs.experiments.RolloutSpec` fields for every rollout.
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
