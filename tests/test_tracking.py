"""Closed-loop tracking under slip: the paper's MPC and ANFIS-MPC in MuJoCo vs the ideal model.

Bounds come from measurements on this machine (see README, "Results"); each
is ~1.5x the measured value so a real regression fails and noise does not
(the runs are deterministic anyway).
"""

from __future__ import annotations

import numpy as np
import pytest

from mecanum_sim.runs.experiments import RolloutSpec, run_spec

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def circle_runs():
    specs = {
        "kinematic": RolloutSpec(controller="mpc", backend="kinematic", disturbance=None),
        "mujoco": RolloutSpec(controller="mpc", backend="mujoco", disturbance=None),
        "low_friction": RolloutSpec(controller="mpc", backend="mujoco", variant="low_friction", disturbance=None),
        "mujoco_push": RolloutSpec(controller="mpc", backend="mujoco"),
    }
    return {name: run_spec(spec) for name, spec in specs.items()}


def test_fixed_mpc_tracks_the_circle_in_mujoco(circle_runs):
    r = circle_runs["mujoco"]
    m = r.metrics
    assert r.termination_reason == "duration" and m.solver_failures == 0
    # Measured: settles at 5 s from the 1 m start offset; then peak dl 3.6 cm, RMS 1.6 cm, peak dphi 2.5 (0.01 rad).
    assert m.settling_time_s <= 8.0
    assert m.dl_peak < 5.5 and m.dl_rms < 2.4 and m.dphi_peak < 4.0
    # Every applied command within the actuator range and the paper's rate limit (Eq. 31).
    assert np.all(np.abs(r.commands) <= 7.0 + 1e-9)
    assert np.all(np.abs(np.diff(r.commands, axis=0)) <= 3.0 + 1e-6)


def test_slip_makes_mujoco_differ_from_the_ideal_model(circle_runs):
    kin, mj = circle_runs["kinematic"].metrics, circle_runs["mujoco"].metrics
    # Measured: dl RMS 0.05 cm (kinematic) vs 1.6 cm (mujoco); the ideal model has no slip at all.
    assert mj.dl_rms > 5 * kin.dl_rms
    assert circle_runs["kinematic"].metrics.peak_slip_mps == 0.0
    assert mj.peak_slip_mps > 0.02


def test_low_friction_tracks_worse(circle_runs):
    default, low = circle_runs["mujoco"].metrics, circle_runs["low_friction"].metrics
    # Measured: dl RMS 1.60 -> 2.28 cm, dphi peak 2.5 -> 4.2, peak slip 0.06 -> 0.14 m/s.
    assert low.dl_rms > 1.2 * default.dl_rms
    assert low.dphi_peak > 1.3 * default.dphi_peak
    assert low.peak_slip_mps > 1.5 * default.peak_slip_mps


def test_tracking_recovers_after_the_push(circle_runs):
    r = circle_runs["mujoco_push"]
    assert r.push is not None and r.push.time_s == 10.0
    before = r.dl[(r.t > 6) & (r.t < 10)].max()
    jump = r.dl[(r.t >= 10) & (r.t <= 11)].max()
    # Measured: 2.1 cm before, 26 cm right after the 0.2 m push, back under 1.1 cm 2.5 s later.
    assert jump > 15.0 > 5 * before
    assert r.dl[r.t >= 13.0].max() < 2.5
    assert r.metrics.solver_failures == 0


@pytest.mark.parametrize("path", ["circle", "infinity"])
@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_anfis_mpc_keeps_q_in_range_without_failures(path, backend):
    r = run_spec(RolloutSpec(path=path, controller="anfis-mpc", backend=backend))
    lo, hi = {"circle": (13.0, 50.0), "infinity": (9.0, 15.0)}[path]
    assert np.all((r.q >= lo) & (r.q <= hi)), (r.q.min(), r.q.max())
    assert r.metrics.solver_failures == 0 and r.termination_reason == "duration"
    assert np.ptp(r.q) > 0.5  # q really adapts
    assert r.metrics.dl_peak < 6.0
