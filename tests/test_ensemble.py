"""The ensemble comparison: paired arms, split-half selection, a common late window."""

import numpy as np
import pytest

from mecanum_sim.errors import ConfigError
from mecanum_sim.runs.ensemble import (
    ENSEMBLE_METRICS,
    Q_GRID,
    RETUNED_Q_GRID,
    WINDOW_START_S,
    Cell,
    analyse,
    arms_for,
    ensemble_jobs,
    window_metrics,
)


def _synthetic(jobs, anfis_level=1.0, base_level=2.0, best_label="q=45.73"):
    rng = np.random.default_rng(0)
    metrics = []
    for _, arm, _seed, _ in jobs:
        level = anfis_level if arm.label == "anfis-mpc" else (1.5 if arm.label == best_label else base_level)
        value = level * (1.0 + 0.05 * rng.standard_normal())
        metrics.append({**{m: value for m in ENSEMBLE_METRICS}, "termination_reason": "duration"})
    return metrics


def test_arms_pair_every_controller_on_the_same_seeds():
    jobs = ensemble_jobs([Cell("kinematic", "circle", False)], [0, 1, 2, 3])
    labels = {a.label for _, a, _, _ in jobs}
    assert {"anfis-mpc", "mpc"} <= labels and len(labels) == 2 + len(Q_GRID) + len(RETUNED_Q_GRID)
    for label in labels:
        assert sorted(s for _, a, s, _ in jobs if a.label == label) == [0, 1, 2, 3]
    assert min(Q_GRID) == 5.0 and max(Q_GRID) == 200.0


def test_analysis_finds_the_better_controller_and_the_best_q_without_peeking():
    seeds = list(range(12))
    jobs = ensemble_jobs([Cell("mujoco", "circle", True)], seeds)
    report = analyse(jobs, _synthetic(jobs), seeds)
    cell = report.cells[0]
    assert cell.best_q == "q=45.73"
    v = cell.versus["mpc"]["dl_peak"]
    assert v.significant and v.p_or == pytest.approx(0.5, abs=0.05) and v.win_rate == 1.0 and v.n == 12
    best = cell.versus["best fixed q"]["dl_peak"]
    assert best.n == 6  # reported on the half it was not selected on
    assert best.p_or == pytest.approx(1 / 3, abs=0.05)


def test_no_difference_is_not_significant():
    seeds = list(range(12))
    jobs = ensemble_jobs([Cell("mujoco", "infinity", False)], seeds)
    report = analyse(jobs, _synthetic(jobs, anfis_level=2.0, base_level=2.0, best_label="none"), seeds)
    assert not report.cells[0].versus["mpc"]["dl_peak"].significant


def test_window_metrics_score_the_common_late_window():
    spec = ensemble_jobs([Cell("kinematic", "circle", True)], [0])[1][3]
    metrics = window_metrics(spec)
    assert metrics["settling_time_s"] == WINDOW_START_S and metrics["termination_reason"] == "duration"
    assert 0 < metrics["return"] <= 60


def test_duration_must_leave_a_window():
    with pytest.raises(ConfigError, match="duration must be >= 20 s"):
        ensemble_jobs([Cell("kinematic", "circle", False)], [0, 1], duration=12.0)
    assert arms_for("infinity")[1].q == 15.0
