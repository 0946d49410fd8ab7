"""Rerun recordings of a rollout: the file, the time series, the paths and the events.

A :class:`Recorder` turns a finished :class:`~mecanum_sim.runs.runner.RolloutResult`
and the compiled ``mujoco.MjModel`` into a ``.rrd`` file, and/or streams it to
a Rerun viewer (:class:`~mecanum_sim.io.recording_live.LiveViewer`: connect to a
running one or serve one). The file is complete or not there: it is written
under a temporary name in the target folder and renamed on success
(:func:`mecanum_sim.io.files.atomic_output`); any failure removes the temporary
file and raises :class:`~mecanum_sim.errors.RecordingError`. This module,
:mod:`mecanum_sim.io.recording_scene` (the model's bodies and geoms, the
blueprint), :mod:`mecanum_sim.io.recording_sensing` (estimate, fixes, covariance,
raw sensor streams) and :mod:`mecanum_sim.io.recording_live` hold every line of
Rerun code in the project.

What is logged (timelines ``sim_time`` [s] and ``step``, the control step k;
a body frame between two control samples belongs to the step it leads up to):

* ``world/...``: the chassis as the shapes of the model's geoms, one entity
  per MuJoCo body following the body tree (``world/chassis/wheel_fl/roller_fl_0``),
  each with its pose relative to its parent body over time (``result.frames``)
  and its geoms logged once, static: ``<body>/visual/<shape>`` (geoms that do
  not collide) and ``<body>/collision/<shape>`` (hidden in the blueprint where
  the body also has visual geoms). Also the floor, the reference path, the
  driven trajectory, the controller's prediction per step and the disturbance
  as an arrow at the chassis. The trajectory is one segment per frame, logged
  once (linear in the run's length); the blueprint's view shows the segments
  from the start up to the time cursor, so the path grows as the run plays.
* Time series: ``errors/{dl,dphi,dl_signed}``, ``mpc/q``,
  ``wheels/{command,measured}/{fl,rl,rr,fr}``, ``slip/{vx,vy,omega}``,
  ``solver/{solve_time_ms,iterations,ok}``; ``solver/status`` and ``events``
  are text logs (solver failures, the push, the end of the run).
* ``run/metadata``: the run's metadata (the drawn scenario of
  ``info["scenario"]`` included) and metrics as a Markdown document; the
  metrics and the scenario also as recording properties.

Time series and body transforms are sent with ``send_columns``, one call per
entity (not one ``log`` call per body and frame);
``benchmarks/bench_recording.py`` measures a recorded rollout against an
unrecorded one.
"""

from __future__ import annotations

import json
import os
import uuid
from pathlib import Path

import mujoco
import numpy as np
import rerun as rr

from mecanum_sim.errors import RecordingError
from mecanum_sim.io.files import atomic_output, check_output_file
from mecanum_sim.io.recording_live import LiveViewer
from mecanum_sim.io.recording_scene import (
    TIMELINE,
    TRAJECTORY,
    blueprint,
    body_paths,
    chassis_body,
    log_floor,
    log_geometry,
    relative_poses,
    time_index,
    xyzw,
)
from mecanum_sim.io.recording_sensing import log_sensing
from mecanum_sim.physics.model import WHEEL_NAMES

__all__ = ["Recorder", "TIMELINE", "WHEELS"]

#: Short wheel names used in entity paths, in the env's action order (wheels 1..4).
WHEELS: tuple[str, ...] = tuple(n.removeprefix("wheel_") for n in WHEEL_NAMES)

_WHEEL_COLORS = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40)]
_SLIP = (("vx", "m/s"), ("vy", "m/s"), ("omega", "rad/s"))
_LINE_Z = 0.005  # paths are drawn just above the floor so the floor does not hide them [m]
_ARROW_Z = 0.4  # the push arrow is drawn above the chassis [m]
_ARROW_SHOWN_S = 1.0  # how long the push arrow stays visible [s]


class Recorder:
    """Writes a rollout to a Rerun ``.rrd`` file, streams it to a viewer, or both.

    The folder and suffix are checked here, so a bad ``path`` fails before a
    rollout is spent on it.

    Args:
        path: The ``.rrd`` file to write, or None for none; its folder must exist
            and be writable. An existing file is replaced only when the new one is complete.
        live: A viewer to stream the recording to as well (opened before the rollout), or None.
        application_id: Rerun application id (groups recordings in the viewer).
        blueprint: Store the default layout (3D view beside the error plots) in the file and stream.

    Raises:
        RecordingError: Neither a file nor a viewer, the suffix is not ``.rrd``, or the
            folder is missing or unwritable.
    """

    def __init__(
        self,
        path: str | os.PathLike | None = None,
        *,
        live: LiveViewer | None = None,
        application_id: str = "mecanum_sim",
        blueprint: bool = True,
    ):
        if path is None and live is None:
            raise RecordingError("A Recorder needs a file, a viewer or both.")
        self.path = None if path is None else Path(path)
        self.live = live
        self.application_id = application_id
        self.blueprint = blueprint
        if self.path is not None:
            self.check_writable()

    def check_writable(self) -> None:
        """Raise :class:`RecordingError` unless a ``.rrd`` file can be created at ``self.path``."""
        if self.path.suffix != ".rrd":
            raise RecordingError(f"Recording file {str(self.path)!r} must end in .rrd.")
        check_output_file(self.path, "recording", RecordingError)

    def record(self, result, model: mujoco.MjModel) -> Path | None:
        """Write ``result`` (a :class:`~mecanum_sim.runs.runner.RolloutResult`) of a rollout of ``model``.

        The viewer, if any, gets the same recording (same id) after the file is complete.

        Returns:
            The path of the complete recording, or None without a file.

        Raises:
            RecordingError: The file could not be written (nothing is left under
                ``self.path`` or under a temporary name).
        """
        bp = blueprint(model) if self.blueprint else None
        if self.path is not None:
            self._record_file(result, model, bp)
        if self.live is not None:
            rec = self.live.stream()
            if bp is not None:
                rec.send_blueprint(bp)
            _log_rollout(rec, result, model)
            self.live.flush()
        return self.path

    def _record_file(self, result, model: mujoco.MjModel, bp) -> None:
        self.check_writable()
        recording_id = self.live.recording_id if self.live is not None else uuid.uuid4()
        rec = rr.RecordingStream(self.application_id, recording_id=recording_id)
        try:
            with atomic_output(self.path, "recording", RecordingError) as tmp:
                try:
                    self._write(rec, tmp, result, model, bp)
                except BaseException:
                    rec.disconnect()
                    raise
        except Exception as exc:
            if isinstance(exc, RecordingError):
                raise
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else f"{type(exc).__name__}: {exc}"
            raise RecordingError(f"Cannot write recording {str(self.path)!r}: {reason}.") from exc

    def _write(self, rec: rr.RecordingStream, tmp: Path, result, model: mujoco.MjModel, bp) -> None:
        if not rec.is_enabled():
            raise RecordingError(
                f"Cannot write recording {str(self.path)!r}: Rerun logging is disabled (environment variable RERUN)."
            )
        rec.save(tmp, default_blueprint=bp)
        _log_rollout(rec, result, model)
        rec.flush()
        rec.disconnect()
        if tmp.stat().st_size == 0:
            raise RecordingError(f"Cannot write recording {str(self.path)!r}: Rerun wrote an empty file.")


def _at(result, ts) -> list:
    """The ``sim_time`` and ``step`` index columns of samples of ``result`` at times ``ts`` [s]."""
    return time_index(ts, float(result.metadata["control_period_s"]))


def _scalars(rec: rr.RecordingStream, entity: str, index: list, values: np.ndarray) -> None:
    rec.send_columns(entity, indexes=index, columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)))


# How a series is drawn between its samples: per-step values (commands, q, solver) hold over the
# control period that starts at their sample; period means (measured wheel speeds, slip) over the
# period that ends at theirs; dl and dphi are instantaneous.
_HELD, _MEAN_BEFORE, _POINT = "StepAfter", "StepBefore", "Linear"


def _series_style(rec: rr.RecordingStream, entity: str, name: str, interpolation: str, color=None) -> None:
    rec.log(
        entity,
        rr.SeriesLines(names=[name], colors=None if color is None else [color], interpolation_mode=interpolation),
        static=True,
    )


def _log_bodies(rec: rr.RecordingStream, result, model: mujoco.MjModel) -> None:
    paths = body_paths(model)
    frames = result.frames
    if frames is not None and len(frames.t):
        index = _at(result, frames.t)
        for b in range(1, model.nbody):  # one body at a time: no temporaries of all bodies' frames
            rel_t, rel_q = relative_poses(model, frames.xpos, frames.xquat, b)
            rec.send_columns(
                paths[b], indexes=index, columns=rr.Transform3D.columns(translation=rel_t, quaternion=xyzw(rel_q))
            )
        return
    # No body frames were sampled: place the chassis from the measured pose at the control
    # samples and keep every other body at its model pose relative to its parent.
    index = _at(result, result.t)
    n = len(result.t)
    chassis = chassis_body(model)
    phi = result.pose[:, 2]
    for b in range(1, model.nbody):
        rel_t = np.broadcast_to(model.body_pos[b], (n, 3)).copy()
        rel_q = np.broadcast_to(model.body_quat[b], (n, 4)).copy()
        if b == chassis:
            rel_t[:, :2] = result.pose[:, :2]
            rel_q = np.stack([np.cos(phi / 2), 0 * phi, 0 * phi, np.sin(phi / 2)], axis=1)
        rec.send_columns(
            paths[b], indexes=index, columns=rr.Transform3D.columns(translation=rel_t, quaternion=xyzw(rel_q))
        )


def _trajectory_points(result, model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """Times and ground points of the driven path of P (dense from the frames when there are any)."""
    frames = result.frames
    if frames is not None and len(frames.t):
        pts = frames.xpos[:, chassis_body(model)].copy()
        pts[:, 2] = _LINE_Z
        return frames.t, pts
    return result.t, np.column_stack([result.pose[:, :2], np.full(len(result.t), _LINE_Z)])


def _log_paths(rec: rr.RecordingStream, result, model: mujoco.MjModel) -> None:
    ref = np.column_stack([result.reference[:, :2], np.full(len(result.reference), _LINE_Z)])
    rec.log(
        "world/reference",
        rr.LineStrips3D([ref], colors=[(40, 160, 255)], radii=[0.01], labels=["reference"], show_labels=False),
        static=True,
    )
    ts, pts = _trajectory_points(result, model)
    # One segment per frame, from the previous point to this one, at the frame's time: the view
    # accumulates them up to the cursor (blueprint), so the file grows linearly with the run.
    if len(ts) > 1:
        segments = np.stack([pts[:-1], pts[1:]], axis=1)
        rec.send_columns(
            TRAJECTORY,
            indexes=_at(result, ts[1:]),
            columns=rr.LineStrips3D.columns(strips=list(segments)).partition([1] * len(segments)),
        )
    rec.log(TRAJECTORY, rr.LineStrips3D.from_fields(colors=[(255, 140, 0)], radii=[0.012]), static=True)
    log_floor(rec, model, np.vstack([ref, pts]))
    if result.predicted_poses is not None and len(result.predicted_poses):
        k = len(result.predicted_poses)
        pred = np.concatenate([result.pose[:k, None, :2], result.predicted_poses[:, :, :2]], axis=1)
        pred = np.concatenate([pred, np.full((*pred.shape[:2], 1), 2 * _LINE_Z)], axis=2)
        rec.send_columns(
            "world/prediction",
            indexes=_at(result, result.t[:k]),
            columns=rr.LineStrips3D.columns(strips=list(pred)).partition([1] * k),
        )
        rec.log("world/prediction", rr.LineStrips3D.from_fields(colors=[(200, 60, 200)], radii=[0.008]), static=True)


def _log_series(rec: rr.RecordingStream, result) -> None:
    t = result.t
    k = len(result.commands)
    t_step = t[:k]  # per-step values hold from the start of their control period
    every, per_step = _at(result, t), _at(result, t_step)
    _scalars(rec, "errors/dl", every, result.dl)
    _series_style(rec, "errors/dl", "dl = 100 |p_ref - p| [cm]", _POINT, (214, 39, 40))
    _scalars(rec, "errors/dl_signed", every, result.dl_signed)
    _series_style(rec, "errors/dl_signed", "dl signed (left of path +) [cm]", _POINT, (255, 152, 150))
    _scalars(rec, "errors/dphi", every, result.dphi)
    _series_style(rec, "errors/dphi", "dphi = 100 (phi_ref - phi) [0.01 rad]", _POINT, (31, 119, 180))
    _scalars(rec, "mpc/q", per_step, result.q)
    _series_style(rec, "mpc/q", "weight ratio q [-]", _HELD, (148, 103, 189))
    for i, (wheel, color) in enumerate(zip(WHEELS, _WHEEL_COLORS)):
        _scalars(rec, f"wheels/command/{wheel}", per_step, result.commands[:, i])
        _series_style(rec, f"wheels/command/{wheel}", f"{wheel} command [rad/s]", _HELD, color)
        _scalars(rec, f"wheels/measured/{wheel}", every, result.wheel_speeds[:, i])
        _series_style(
            rec,
            f"wheels/measured/{wheel}",
            f"{wheel} measured, period mean [rad/s]",
            _MEAN_BEFORE,
            tuple(c // 2 for c in color),
        )
    for i, ((name, unit), color) in enumerate(zip(_SLIP, _WHEEL_COLORS)):
        _scalars(rec, f"slip/{name}", every, result.slip[:, i])
        _series_style(rec, f"slip/{name}", f"slip {name}, period mean [{unit}]", _MEAN_BEFORE, color)
    _scalars(rec, "solver/solve_time_ms", per_step, 1e3 * result.solve_time_s)
    _series_style(rec, "solver/solve_time_ms", "solve time [ms]", _HELD)
    _scalars(rec, "solver/iterations", per_step, result.iterations)
    _series_style(rec, "solver/iterations", "iterations", _HELD)
    _scalars(rec, "solver/ok", per_step, result.solver_ok.astype(float))
    _series_style(rec, "solver/ok", "solver ok (1) / failed (0)", _HELD)
    bad = np.nonzero(~result.solver_ok)[0]
    if len(bad):
        rec.send_columns(
            "solver/status",
            indexes=_at(result, t_step[bad]),
            columns=rr.TextLog.columns(
                text=[f"step {j}: solver status {result.solver_status[j]}" for j in bad], level=["WARN"] * len(bad)
            ),
        )


def _log_events(rec: rr.RecordingStream, result, model: mujoco.MjModel) -> None:
    push = result.push
    if push is not None:
        ts, pts = _trajectory_points(result, model)
        at = np.array([np.interp(push.time_s, ts, pts[:, i]) for i in range(2)])
        direction = _push_direction(push)
        length = max(2.0 * push.requested_displacement_m, 0.3)
        vector = np.array([*direction * length, 0.0])
        origin = np.array([*at, _ARROW_Z]) - vector / 2
        force = f", peak force {push.peak_force_n:.0f} N" if push.peak_force_n > 0 else ""
        text = (
            f"push: {push.requested_displacement_m:g} m requested{force}, "
            f"predicted {push.predicted_displacement_m:.3f} m"
        )
        end = min(push.time_s + _ARROW_SHOWN_S, float(result.t[-1]))
        rec.send_columns(
            "world/disturbance",
            indexes=_at(result, [push.time_s]),
            columns=rr.Arrows3D.columns(
                origins=[origin], vectors=[vector], colors=[(230, 30, 30)], radii=[0.02], labels=[text]
            ),
        )
        if end > push.time_s:
            rec.send_columns(
                "world/disturbance", indexes=_at(result, [end]), columns=rr.Clear.columns(is_recursive=[False])
            )
        rec.send_columns(
            "events", indexes=_at(result, [push.time_s]), columns=rr.TextLog.columns(text=[text], level=["WARN"])
        )
    rec.send_columns(
        "events",
        indexes=_at(result, [result.t[-1]]),
        columns=rr.TextLog.columns(text=[f"end of run: {result.termination_reason}"], level=["INFO"]),
    )


def _push_direction(push) -> np.ndarray:
    """Unit push direction in the world plane."""
    direction = np.asarray(push.direction, dtype=float)
    return direction / np.linalg.norm(direction)


def _markdown(result) -> str:
    meta = dict(result.metadata)
    versions = meta.pop("versions", {})
    lines = ["# Run", "", "| key | value |", "|---|---|"]
    for key, value in meta.items():
        text = json.dumps(value, default=str) if isinstance(value, (dict, list, tuple)) else str(value)
        lines.append(f"| {key} | {text.replace('|', '/')} |")
    lines += [f"| termination | {result.termination_reason} |", "", "# Metrics", "", "| metric | value |", "|---|---|"]
    for key, value in result.all_metrics().items():
        lines.append(f"| {key} | {value:.6g} |" if isinstance(value, float) else f"| {key} | {value} |")
    lines += ["", "# Versions", "", "| package | version |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in {**versions, "rerun-sdk": rr.__version__}.items()]
    return "\n".join(lines) + "\n"


def _log_metadata(rec: rr.RecordingStream, result) -> None:
    rec.log("run/metadata", rr.TextDocument(_markdown(result), media_type=rr.MediaType.MARKDOWN), static=True)
    meta = result.metadata
    rec.send_recording_name(
        f"{meta.get('path', 'path')} / {meta.get('controller', 'controller')} / {meta.get('backend', 'backend')}"
    )
    metrics = {k: v for k, v in result.all_metrics().items() if isinstance(v, (int, float))}
    rec.send_property("metrics", rr.AnyValues(**metrics))
    scenario = {k: v for k, v in (meta.get("scenario") or {}).items() if v is not None}
    if scenario:
        rec.send_property("scenario", rr.AnyValues(**scenario))


def _log_rollout(rec: rr.RecordingStream, result, model: mujoco.MjModel) -> None:
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    log_geometry(rec, model)
    _log_bodies(rec, result, model)
    _log_paths(rec, result, model)
    _log_series(rec, result)
    log_sensing(rec, result, WHEELS)
    _log_events(rec, result, model)
    _log_metadata(rec, result)
