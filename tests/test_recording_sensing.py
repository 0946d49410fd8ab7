"""Recordings of a sensed rollout: the estimate beside the truth, the fixes, the covariance and the raw streams."""

from __future__ import annotations

import numpy as np
import pytest
from test_recording import _chunks, _column

from mecanum_sim.io.recording import Recorder
from mecanum_sim.io.recording_scene import ESTIMATE, FIXES
from mecanum_sim.runs.experiments import RolloutSpec, run_spec


@pytest.fixture(scope="module")
def sensed(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "ekf.rrd"
    spec = RolloutSpec(controller="mpc", backend="kinematic", feedback="ekf", duration=4.0, frame_rate=10.0)
    return run_spec(spec, recorder=Recorder(path)), path


def test_the_estimate_is_drawn_beside_the_truth(sensed):
    result, path = sensed
    entities = _chunks(path)
    t, strips = _column(entities[ESTIMATE]["temporal"], "LineStrips3D:strips")
    np.testing.assert_allclose(t, result.t[1:], atol=1e-9)
    ends = np.array([strip[0][1][:2] for strip in strips])
    np.testing.assert_allclose(ends, result.estimate[1:, :2], atol=1e-6)
    t, rims = _column(entities["world/estimate_cov"]["temporal"], "LineStrips3D:strips")
    assert len(t) == len(result.t)
    rim = np.array(rims[-1][0])[:, :2] - result.estimate[-1, :2]  # the 2-sigma ellipse at the end
    sigma = np.sqrt(np.linalg.eigvalsh(result.estimate_cov[-1, :2, :2]))
    assert np.linalg.norm(rim, axis=1).max() == pytest.approx(2.0 * sigma.max(), rel=1e-3)


def test_the_fixes_and_the_raw_streams_are_on_their_own_entities(sensed):
    result, path = sensed
    entities = _chunks(path)
    fixes = [f for m in result.measurements for f in m.fixes]
    t, points = _column(entities[FIXES]["temporal"], "Points3D:positions")
    np.testing.assert_allclose(t, [f.t_available for f in fixes], atol=1e-9)
    np.testing.assert_allclose(np.array(points)[:, 0, :2], [f.pose[:2] for f in fixes], atol=1e-6)
    t, gyro = _column(entities["sensors/gyro_z"]["temporal"], "Scalars:scalars")
    np.testing.assert_allclose(t, np.concatenate([m.gyro_t for m in result.measurements]), atol=1e-9)
    np.testing.assert_allclose(np.ravel(gyro), np.concatenate([m.gyro_z for m in result.measurements]))
    for entity in ("sensors/encoder/fl", "sensors/encoder_rate/rr", "sensors/accel/z", "belief/dl"):
        assert entities[entity]["temporal"], entity


def test_a_truth_rollout_logs_no_sensing(tmp_path):
    path = tmp_path / "truth.rrd"
    run_spec(RolloutSpec(controller="mpc", backend="kinematic", duration=2.0), recorder=Recorder(path))
    assert not {e for e in _chunks(path) if e.startswith(("sensors", "belief", ESTIMATE, FIXES))}
