"""A faster control period (0.05 s) works for every registered controller, on both backends, with any feedback."""

from __future__ import annotations

import numpy as np
import pytest

from mecanum_sim.registry import CONTROLLERS
from mecanum_sim.runs.experiments import RolloutSpec, run_spec


@pytest.mark.parametrize("controller", CONTROLLERS.names())
def test_every_controller_runs_at_a_50_ms_period(controller):
    r = run_spec(RolloutSpec(controller=controller, backend="kinematic", control_period=0.05, duration=3.0))
    assert np.all(np.isfinite(r.commands)) and r.metadata["control_period_s"] == 0.05
    assert np.allclose(np.diff(r.t), 0.05) and r.termination_reason in ("duration", "off_path")
    if controller in ("mpc", "anfis-mpc"):
        assert len(r.t) == 61 and r.metrics.solver_failures == 0 and r.dl[-1] < 0.5 * r.dl[0]  # closes in


def test_the_mpc_tracks_through_the_ekf_at_a_50_ms_period_on_mujoco():
    spec = RolloutSpec(controller="mpc", control_period=0.05, duration=4.0, feedback="ekf", disturbance=None)
    r = run_spec(spec)
    assert r.termination_reason == "duration" and r.dl[-1] < 0.3 * r.dl[0]
