"""Rerun recordings: what the file holds (read back with ``rerun.chunk.RrdReader``), and complete or absent."""

from __future__ import annotations

import dataclasses
import os
import stat
from collections import defaultdict
from dataclasses import dataclass

import gymnasium as gym
import mujoco
import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

import mecanum_sim  # noqa: F401  (registers the env)
from controllers.feedforward import FeedForwardController
from mecanum_sim.errors import RecordingError
from mecanum_sim.io import files, recording, recording_scene
from mecanum_sim.io.recording import WHEELS, Recorder
from mecanum_sim.runs.runner import run_episode

DURATION_S = 6.0
PUSH = {"displacement_m": 0.2, "time_s": 2.0}
FAILED_STEP = 3


@dataclass
class Report:
    u: np.ndarray
    q: float
    ok: bool
    status: str
    iterations: int
    solve_time_s: float
    predicted_poses: np.ndarray


class ReportingFeedForward(FeedForwardController):
    """Feed-forward with an MPC-like report (q, solver fields, a prediction, one failed step)."""

    name = "feedforward-test"

    def step(self, k, pose=None):
        u = super().step(k, pose).u
        ok = k != FAILED_STEP
        return Report(
            u,
            10.0 + k,
            ok,
            "solved" if ok else "max_iter_reached",
            5 + k,
            1e-4 * (k + 1),
            self._ref[k + 1 : k + 4].copy(),
        )


def _rollout(backend: str, frame_rate: float | None = 50.0, controller=ReportingFeedForward):
    env = gym.make(
        "MecanumTrack-v1",
        backend=backend,
        duration=DURATION_S,
        disturbance=PUSH,
        frame_rate=frame_rate,
        initial_pose=[0.0, 1.0, 0.5],
    )  # the circle's reference at t = 0
    base = env.unwrapped
    result = run_episode(env, controller(base.wheel_to_body, base.control_period), seed=0)
    return result, base.model


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A recorded kinematic and mujoco rollout each: (result, model, file)."""
    out = {}
    for backend in ("kinematic", "mujoco"):
        result, model = _rollout(backend)
        path = tmp_path_factory.mktemp(backend) / "run.rrd"
        assert Recorder(path).record(result, model) == path
        out[backend] = (result, model, path)
    return out


def _chunks(path):
    """Chunks of the recording store by entity path (no leading '/'): {path: {"static": [...], "temporal": [...]}}."""
    by_entity = defaultdict(lambda: {"static": [], "temporal": []})
    for chunk in RrdReader(path).stream().to_chunks():
        by_entity[chunk.entity_path.lstrip("/")]["static" if chunk.is_static else "temporal"].append(chunk)
    return by_entity


def _column(chunks, name):
    """A component column of temporal chunks, sorted by sim_time: (times [s], values as Python lists)."""
    times, values = [], []
    for chunk in chunks:
        batch = chunk.to_record_batch()
        times.append(batch.column("sim_time").cast(pa.int64()).to_numpy() / 1e9)
        values.extend(batch.column(name).to_pylist())
    t = np.concatenate(times)
    order = np.argsort(t, kind="stable")
    return t[order], [values[i] for i in order]


def _rollers(model, w):
    """Roller body names of wheel ``w`` (their count and index suffix come from the MJCF's ``<replicate>``:
    ``roller_fl_00`` .. ``roller_fl_09`` on the default chassis, ``roller_fl_0`` .. ``roller_fl_7`` on ``fast``)."""
    wheel = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"wheel_{w}")
    names = [model.body(b).name for b in range(model.nbody) if model.body_parentid[b] == wheel]
    assert names, f"wheel_{w} has no rollers"
    return names


def _static_value(chunks, name):
    return chunks[0].to_record_batch().column(name).to_pylist()[0]


@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_recording_holds_every_entity(runs, backend):
    result, model, path = runs[backend]
    entities = _chunks(path)
    temporal = {e for e, c in entities.items() if c["temporal"]}
    static = {e for e, c in entities.items() if c["static"]}
    expected_temporal = {
        "world/chassis",
        "world/trajectory",
        "world/prediction",
        "world/disturbance",
        "events",
        "errors/dl",
        "errors/dphi",
        "errors/dl_signed",
        "mpc/q",
        "slip/vx",
        "slip/vy",
        "slip/omega",
        "solver/solve_time_ms",
        "solver/iterations",
        "solver/ok",
        "solver/status",
        *(f"wheels/{kind}/{w}" for kind in ("command", "measured") for w in WHEELS),
        *(f"world/chassis/wheel_{w}" for w in WHEELS),
        *(f"world/chassis/wheel_{w}/{r}" for w in WHEELS for r in _rollers(model, w)),
    }
    expected_static = {
        "world",
        "world/floor",
        "world/reference",
        "run/metadata",
        "world/chassis/visual/box",
        "world/chassis/collision/box",
        *(f"world/chassis/wheel_{w}/visual/cylinder" for w in WHEELS),
        *(f"world/chassis/wheel_{w}/{r}/visual/ellipsoid" for w in WHEELS for r in _rollers(model, w)),
        *(f"world/chassis/wheel_{w}/{r}/collision/sphere" for w in WHEELS for r in _rollers(model, w)),
    }
    assert expected_temporal <= temporal, sorted(expected_temporal - temporal)
    assert expected_static <= static, sorted(expected_static - static)


@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_dl_series_equals_the_runner_values(runs, backend):
    result, _, path = runs[backend]
    stream = RrdReader(path).stream()
    chunks = stream.filter(content="errors/dl", is_static=False, has_timeline="sim_time").to_chunks()
    t, values = _column(chunks, "Scalars:scalars")
    np.testing.assert_allclose(t, result.t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.concatenate(values), result.dl, rtol=1e-12, atol=1e-12)
    _, dphi = _column(_chunks(path)["errors/dphi"]["temporal"], "Scalars:scalars")
    np.testing.assert_allclose(np.concatenate(dphi), result.dphi, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_time_range_is_the_rollouts(runs, backend):
    result, _, path = runs[backend]
    times = [
        chunk.to_record_batch().column("sim_time").cast(pa.int64()).to_numpy()
        for chunk in RrdReader(path).stream().to_chunks()
        if not chunk.is_static and "sim_time" in chunk.timeline_names
    ]
    times = np.concatenate(times) / 1e9
    assert times.min() == pytest.approx(result.t[0], abs=1e-9)
    assert times.max() == pytest.approx(result.t[-1], abs=1e-9)
    assert result.t[-1] == pytest.approx(DURATION_S)


def test_blueprint_is_stored(runs):
    _, model, path = runs["kinematic"]
    reader = RrdReader(path)
    assert len(reader.recordings()) == 1
    (blueprint,) = reader.blueprints()
    assert blueprint.application_id == "mecanum_sim"
    paths = {chunk.entity_path for chunk in reader.stream(store=blueprint).to_chunks()}
    assert sum(p.startswith("/view/") and p.count("/") == 2 for p in paths) >= 10  # 3D view, plots, logs, document
    # Collision spheres and boxes are there to toggle on, hidden by default behind the visual geoms.
    hidden = {p.split("/overrides/")[1].removesuffix("/visualizers") for p in paths if "/overrides/" in p}
    assert (
        "world/chassis/collision" in hidden
        and f"world/chassis/wheel_rr/{_rollers(model, 'rr')[-1]}/collision" in hidden
    )
    assert not any("visual/" in p or p.endswith("/visual") for p in hidden)


def test_no_blueprint_when_disabled(runs, tmp_path):
    result, model, _ = runs["kinematic"]
    path = Recorder(tmp_path / "plain.rrd", blueprint=False).record(result, model)
    assert RrdReader(path).blueprints() == []


def _pose_chain(entities, model, body, frame):
    """World pose of ``body`` at frame index ``frame``, composed from the logged parent-relative transforms."""
    paths = recording_scene.body_paths(model)
    chain = []
    while body != 0:
        chain.append(body)
        body = model.body_parentid[body]
    pos, quat = np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
    for b in reversed(chain):
        temporal = entities[paths[b]]["temporal"]
        _, translation = _column(temporal, "Transform3D:translation")
        _, rotation = _column(temporal, "Transform3D:quaternion")
        ((x, y, z, w),) = rotation[frame]
        q_local = np.array([w, x, y, z])
        moved = np.zeros(3)
        mujoco.mju_rotVecQuat(moved, np.array(translation[frame][0], dtype=float), quat)
        pos = pos + moved
        out = np.zeros(4)
        mujoco.mju_mulQuat(out, quat, q_local)
        quat = out
    return pos, quat


@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_body_transforms_compose_to_the_simulated_poses(runs, backend):
    result, model, path = runs[backend]
    entities = _chunks(path)
    roller = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, _rollers(model, "rr")[-1])
    frames = result.frames
    for frame in (0, len(frames.t) // 2, len(frames.t) - 1):
        pos, quat = _pose_chain(entities, model, roller, frame)
        # Transform3D stores float32.
        np.testing.assert_allclose(pos, frames.xpos[frame, roller], atol=1e-5)
        assert abs(np.dot(quat, frames.xquat[frame, roller])) == pytest.approx(1.0, abs=1e-5)


def test_geometry_is_the_models(runs):
    result, model, path = runs["kinematic"]
    entities = _chunks(path)
    chassis_box = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "chassis_visual")
    half_sizes = _static_value(entities["world/chassis/visual/box"]["static"], "Boxes3D:half_sizes")
    assert any(np.allclose(h, model.geom_size[chassis_box]) for h in half_sizes)
    spheres = _static_value(
        entities[f"world/chassis/wheel_fl/{_rollers(model, 'fl')[0]}/collision/sphere"]["static"],
        "Ellipsoids3D:half_sizes",
    )
    assert len(spheres) == 5
    hub = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "hub_fl")
    radii = _static_value(entities["world/chassis/wheel_fl/visual/cylinder"]["static"], "Cylinders3D:radii")
    assert radii == pytest.approx([model.geom_size[hub][0]])


@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_disturbance_is_an_arrow_and_a_text_log_at_its_time(runs, backend):
    result, _, path = runs[backend]
    entities = _chunks(path)
    t, vectors = _column(
        [
            c
            for c in entities["world/disturbance"]["temporal"]
            if "Arrows3D:vectors" in c.to_record_batch().schema.names
        ],
        "Arrows3D:vectors",
    )
    assert t[0] == pytest.approx(PUSH["time_s"])
    (vector,) = vectors[0]
    assert vector[0] > 0 and abs(vector[1]) < 1e-3 * vector[0]  # the push is along +X
    t, texts = _column(entities["events"]["temporal"], "TextLog:text")
    push_logs = [(ti, text) for ti, text in zip(t, texts) if "push" in text[0]]
    assert len(push_logs) == 1 and push_logs[0][0] == pytest.approx(PUSH["time_s"])


def test_solver_failures_are_text_logs(runs):
    result, _, path = runs["kinematic"]
    t, texts = _column(_chunks(path)["solver/status"]["temporal"], "TextLog:text")
    assert t == pytest.approx([result.t[FAILED_STEP]])
    assert "max_iter_reached" in texts[0][0]


def test_metadata_document_has_the_run_and_its_metrics(runs):
    result, _, path = runs["kinematic"]
    (text,) = _static_value(_chunks(path)["run/metadata"]["static"], "TextDocument:text")
    assert "feedforward-test" in text and "kinematic" in text and "circle" in text
    assert f"{result.metrics.dl_peak:.6g}" in text and "rerun-sdk" in text


def test_without_frames_the_chassis_follows_the_measured_pose(tmp_path):
    result, model = _rollout("kinematic", frame_rate=None, controller=FeedForwardController)
    assert result.frames is None
    path = Recorder(tmp_path / "noframes.rrd").record(result, model)
    t, translation = _column(_chunks(path)["world/chassis"]["temporal"], "Transform3D:translation")
    np.testing.assert_allclose(t, result.t, atol=1e-9)
    np.testing.assert_allclose(np.array(translation)[:, 0, :2], result.pose[:, :2], atol=1e-5)


def _leftovers(folder):
    return sorted(p.name for p in folder.iterdir())


def test_a_failure_mid_write_leaves_no_file(runs, tmp_path, monkeypatch):
    result, model, _ = runs["kinematic"]

    def broken(*args, **kwargs):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(recording, "_log_series", broken)
    with pytest.raises(RecordingError, match="disk on fire") as info:
        Recorder(tmp_path / "run.rrd").record(result, model)
    assert str(tmp_path / "run.rrd") in str(info.value)
    assert _leftovers(tmp_path) == []


def test_a_failed_write_keeps_the_previous_recording(runs, tmp_path, monkeypatch):
    result, model, _ = runs["kinematic"]
    path = Recorder(tmp_path / "run.rrd").record(result, model)
    before = path.read_bytes()
    monkeypatch.setattr(recording, "_log_events", lambda *a: (_ for _ in ()).throw(ValueError("bad push")))
    with pytest.raises(RecordingError, match="bad push"):
        Recorder(path).record(result, model)
    assert _leftovers(tmp_path) == ["run.rrd"] and path.read_bytes() == before


def test_interrupt_mid_write_leaves_no_file(runs, tmp_path, monkeypatch):
    result, model, _ = runs["kinematic"]

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(recording, "_log_paths", interrupted)
    with pytest.raises(KeyboardInterrupt):
        Recorder(tmp_path / "run.rrd").record(result, model)
    assert _leftovers(tmp_path) == []


def test_missing_folder_is_one_clear_error(tmp_path):
    target = tmp_path / "nope" / "run.rrd"
    with pytest.raises(RecordingError) as info:
        Recorder(target)
    message = str(info.value)
    assert message == f"Cannot write recording {str(target)!r}: folder {str(target.parent)!r} does not exist."


def test_file_gets_the_usual_permissions(runs, tmp_path):
    result, model, _ = runs["kinematic"]
    path = Recorder(tmp_path / "run.rrd").record(result, model)
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask


def test_wrong_suffix_is_an_error(tmp_path):
    with pytest.raises(RecordingError, match=r"must end in \.rrd"):
        Recorder(tmp_path / "run.txt")


def test_unwritable_folder_is_one_clear_error(tmp_path, monkeypatch):
    folder = tmp_path / "locked"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        probe = folder / "probe"
        try:
            probe.touch()
            probe.unlink()
            # Permission bits do not stop root: make the folder unwritable for the recorder instead.
            monkeypatch.setattr(files, "_create_new", _deny)
        except PermissionError:
            pass
        with pytest.raises(RecordingError) as info:
            Recorder(folder / "run.rrd")
        assert str(info.value).startswith(f"Cannot write recording {str(folder / 'run.rrd')!r}: folder ")
        assert "is not writable" in str(info.value) and "\n" not in str(info.value)
    finally:
        folder.chmod(0o700)


def _deny(*args, **kwargs):
    raise PermissionError(13, "Permission denied")


def test_every_shape_of_a_custom_model(runs, tmp_path):
    """Capsules, meshes and a finite floor plane, on a model of one's own (the chassis pose from the result)."""
    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 2, 0.1], rgba=[0.2, 0.3, 0.4, 1])
    spec.add_mesh(name="tetra", uservert=[0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1])
    body = spec.worldbody.add_body(name="chassis", pos=[0, 0, 0.2])
    body.add_freejoint()
    body.add_geom(
        name="arm",
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        size=[0.05, 0.2, 0],
        euler=[90, 0, 0],
        pos=[0.1, 0, 0],
        contype=0,
        conaffinity=0,
    )
    body.add_geom(name="tetra", type=mujoco.mjtGeom.mjGEOM_MESH, meshname="tetra", contype=0, conaffinity=0)
    model = spec.compile()
    result, _, _ = runs["kinematic"]
    path = Recorder(tmp_path / "custom.rrd").record(dataclasses.replace(result, frames=None), model)
    entities = _chunks(path)
    capsule = entities["world/chassis/visual/capsule"]["static"]
    (start,) = _static_value(capsule, "Capsules3D:translations")
    # MuJoCo's capsule is centred on its frame; Rerun's starts at its origin and runs along its +z.
    arm = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "arm")
    axis = np.zeros(3)
    mujoco.mju_rotVecQuat(axis, np.array([0.0, 0.0, 1.0]), model.geom_quat[arm])
    np.testing.assert_allclose(start, model.geom_pos[arm] - 0.2 * axis, atol=1e-6)
    assert _static_value(capsule, "Capsules3D:lengths") == pytest.approx([0.4])
    tetra = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "tetra")
    mesh = entities[f"world/chassis/visual/mesh_{tetra}"]["static"]
    assert len(_static_value(mesh, "Mesh3D:vertex_positions")) == model.mesh_vertnum[0]
    corners = np.array(_static_value(entities["world/floor"]["static"], "Mesh3D:vertex_positions"))
    np.testing.assert_allclose(corners[:, :2].min(axis=0), [-3, -2])
    np.testing.assert_allclose(corners[:, :2].max(axis=0), [3, 2])


def test_rerun_switched_off_is_an_error_not_an_empty_file(runs, tmp_path, monkeypatch):
    result, model, _ = runs["kinematic"]
    monkeypatch.setenv("RERUN", "off")
    with pytest.raises(RecordingError, match="disabled"):
        Recorder(tmp_path / "run.rrd").record(result, model)
    assert _leftovers(tmp_path) == []
