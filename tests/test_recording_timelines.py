"""Recordings as Rerun users expect: a ``step`` timeline beside ``sim_time``, a trajectory logged once, the scenario."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader
from test_recording import _chunks, _column, runs  # noqa: F401  (runs is a fixture)

from mecanum_sim.errors import RecordingError
from mecanum_sim.io.recording import Recorder
from mecanum_sim.io.recording_scene import STEP_TIMELINE, TIMELINE, TRAJECTORY, chassis_body, step_of


def _steps(chunks) -> tuple[np.ndarray, np.ndarray]:
    """(sim_time [s], step) of temporal chunks, sorted by time."""
    t, k = [], []
    for chunk in chunks:
        batch = chunk.to_record_batch()
        t.append(batch.column(TIMELINE).cast(pa.int64()).to_numpy() / 1e9)
        k.append(batch.column(STEP_TIMELINE).to_numpy())
    t, k = np.concatenate(t), np.concatenate(k)
    order = np.argsort(t, kind="stable")
    return t[order], k[order]


def test_step_of_maps_a_time_to_the_step_it_leads_up_to():
    np.testing.assert_array_equal(step_of([0.0, 0.01, 0.5, 0.5 + 1e-12, 0.51, 1.0], 0.5), [0, 1, 1, 1, 2, 2])


@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_every_temporal_chunk_has_a_step_timeline(runs, backend):  # noqa: F811
    result, model, path = runs[backend]
    period = result.metadata["control_period_s"]
    for chunk in RrdReader(path).stream().to_chunks():
        if not chunk.is_static:
            assert {TIMELINE, STEP_TIMELINE} <= set(chunk.timeline_names), chunk.entity_path
    entities = _chunks(path)
    _, k = _steps(entities["errors/dl"]["temporal"])
    np.testing.assert_array_equal(k, np.arange(len(result.t)))  # sample k is step k
    t, k = _steps(entities["world/chassis"]["temporal"])
    assert np.all((k - 1) * period < t + 1e-9) and np.all(t <= k * period + 1e-9)
    # The last frame of step k is the state at k T (the env samples a frame at the episode's end).
    last = {step: time for time, step in zip(t, k)}
    assert last[int(k[-1])] == pytest.approx(result.t[-1])


@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_the_trajectory_is_one_segment_per_frame(runs, backend):  # noqa: F811
    """Logged once, linear in the run's length (before: the whole path so far at every step, quadratic)."""
    result, model, path = runs[backend]
    t, strips = _column(_chunks(path)[TRAJECTORY]["temporal"], "LineStrips3D:strips")
    frames = result.frames
    np.testing.assert_allclose(t, frames.t[1:], atol=1e-9)
    points = np.array([strip[0] for strip in strips])  # (F - 1, 2 points, 3)
    assert points.shape == (len(frames.t) - 1, 2, 3)
    chassis = frames.xpos[:, chassis_body(model), :2]
    np.testing.assert_allclose(points[:, 0, :2], chassis[:-1], atol=1e-5)
    np.testing.assert_allclose(points[:, 1, :2], chassis[1:], atol=1e-5)


def test_the_view_accumulates_the_trajectory_up_to_the_cursor(runs):  # noqa: F811
    _, _, path = runs["kinematic"]
    reader = RrdReader(path)
    (blueprint,) = reader.blueprints()
    ranges = [
        chunk
        for chunk in reader.stream(store=blueprint).to_chunks()
        if chunk.entity_path.endswith(f"/overrides/{TRAJECTORY}/visualizers")
    ]
    names = {name for chunk in ranges for name in chunk.to_record_batch().schema.names}
    assert any("VisibleTimeRanges" in name for name in names), names
    text = " ".join(
        str(chunk.to_record_batch().column(name).to_pylist())
        for chunk in ranges
        for name in chunk.to_record_batch().schema.names
        if "VisibleTimeRanges" in name
    )
    assert TIMELINE in text and STEP_TIMELINE in text


def test_the_drawn_scenario_is_in_the_metadata_and_the_properties(runs):  # noqa: F811
    result, _, path = runs["kinematic"]
    scenario = result.metadata["scenario"]
    assert scenario["seed"] == 0
    entities = _chunks(path)
    (row,) = entities["__properties/scenario"]["static"][0].to_record_batch().to_pylist()
    np.testing.assert_allclose(row["initial_pose"], scenario["initial_pose"])
    assert row["seed"] == [0] and row["disturbance"] == [scenario["disturbance"]]
    (text,) = entities["run/metadata"]["static"][0].to_record_batch().column("TextDocument:text").to_pylist()[0]
    assert "| scenario |" in text and f"{scenario['initial_pose'][0]}" in text


def test_a_recorder_needs_a_file_or_a_viewer():
    with pytest.raises(RecordingError, match="a file, a viewer or both"):
        Recorder(None)
