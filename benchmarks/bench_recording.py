"""Cost of recording a rollout, measured in one run.

The paper's default case (circle, its disturbance: 0.2 m in X at 10 s, 30 s,
mujoco backend) is run unrecorded (env without body-frame sampling) and
recorded (env sampling body frames at ``--frame-rate`` plus writing the
``.rrd``), interleaved, ``--repeats`` times each; the ratio of the medians is
the recording overhead. Target: <= 1.25x. Also prints the file size and how
the recorded time splits into rollout and writing.

The controller is ``controllers.MPCController`` with its default config.
Last, the body transforms of a kinematic rollout are logged once as columns
(``send_columns``, what the recorder does) and once row by row, timed in the
same run.

Run: python benchmarks/bench_recording.py [--repeats N] [--frame-rate HZ]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
import uuid
from pathlib import Path

import gymnasium as gym
import mujoco
import rerun as rr

import controllers
import mecanum_sim  # noqa: F401  (registers the env)
from mecanum_sim.io.recording import Recorder
from mecanum_sim.io.recording_scene import (
    STEP_TIMELINE,
    TIMELINE,
    body_paths,
    relative_poses,
    step_of,
    time_index,
    xyzw,
)
from mecanum_sim.runs.runner import run_episode


def make_controller(env):
    base = env.unwrapped
    return controllers.MPCController(
        base.wheel_to_body, controllers.MPCConfig(control_period_s=base.control_period)
    ), "MPCController"


def rollout(frame_rate: float | None, out: Path | None) -> tuple[float, float, float]:
    """One default rollout, env creation included: wall time [s], process CPU time [s]
    (all threads, so Rerun's writer thread counts) and wall time of writing the recording [s].

    The recording is written the way ``run_episode(..., recorder=...)`` writes it, timed on its own.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    env = gym.make("mecanum_sim:MecanumTrack-v0", backend="mujoco", frame_rate=frame_rate)
    controller, _ = make_controller(env)
    recorder = Recorder(out) if out is not None else None
    result = run_episode(env, controller)
    t1 = time.perf_counter()
    if recorder is not None:
        recorder.record(result, env.unwrapped.model)
    t2, c2 = time.perf_counter(), time.process_time()
    return t2 - t0, c2 - c0, t2 - t1


def columnar_speedup(result, model: mujoco.MjModel, folder: Path, max_frames: int = 300) -> tuple[float, float, int]:
    """Time the body transforms logged as columns (what :class:`Recorder` does) vs one ``log`` per body per frame.

    Both go to ``.rrd`` files in ``folder`` over the first ``max_frames`` frames of
    ``result.frames``.

    Returns:
        ``(columnar_s, row_by_row_s, n_logged)``: the two wall times [s] and the number of poses logged.
    """
    frames = result.frames
    n = min(max_frames, len(frames.t))
    ts = frames.t[:n]
    rel_t, rel_q = relative_poses(model, frames.xpos[:n], frames.xquat[:n])
    quat = xyzw(rel_q)
    paths = body_paths(model)

    rec = rr.RecordingStream("mecanum_sim_bench", recording_id=uuid.uuid4())
    rec.save(folder / "columns.rrd")
    t0 = time.perf_counter()
    for b in range(1, model.nbody):
        rec.send_columns(
            paths[b],
            indexes=time_index(ts, result.metadata["control_period_s"]),
            columns=rr.Transform3D.columns(translation=rel_t[:, b], quaternion=quat[:, b]),
        )
    rec.flush()
    columnar = time.perf_counter() - t0
    rec.disconnect()

    rec = rr.RecordingStream("mecanum_sim_bench", recording_id=uuid.uuid4())
    rec.save(folder / "rows.rrd")
    step = step_of(ts, result.metadata["control_period_s"])
    t0 = time.perf_counter()
    for i in range(n):
        rec.set_time(TIMELINE, duration=float(ts[i]))
        rec.set_time(STEP_TIMELINE, sequence=int(step[i]))
        for b in range(1, model.nbody):
            rec.log(paths[b], rr.Transform3D(translation=rel_t[i, b], quaternion=quat[i, b]))
    rec.flush()
    rows = time.perf_counter() - t0
    rec.disconnect()
    return columnar, rows, n * (model.nbody - 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=7, help="rollouts of each kind (default 7)")
    parser.add_argument(
        "--frame-rate",
        type=float,
        default=50.0,
        help="body-frame sampling rate [Hz] (default 50; rounded to a multiple of the 2 ms physics step)",
    )
    args = parser.parse_args()

    env = gym.make("mecanum_sim:MecanumTrack-v0")
    print(f"controller: {make_controller(env)[1]}")
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "bench.rrd"
        rollout(None, None)  # warm-up: imports, first model compile, first Rerun stream
        rollout(args.frame_rate, out)
        plain, recorded = [], []
        for _ in range(args.repeats):
            plain.append(rollout(None, None))
            recorded.append(rollout(args.frame_rate, out))
        size = out.stat().st_size
    p_wall, p_cpu, _ = (statistics.median(x) for x in zip(*plain))
    r_wall, r_cpu, write = (statistics.median(x) for x in zip(*recorded))
    n = args.repeats
    print(f"median of {n} interleaved rollouts each      wall [ms]   CPU [ms]")
    print(f"unrecorded (30 s, mujoco, no frames)      {p_wall * 1e3:10.1f} {p_cpu * 1e3:10.1f}")
    print(f"recorded ({args.frame_rate:g} Hz frames + .rrd)         {r_wall * 1e3:10.1f} {r_cpu * 1e3:10.1f}")
    print(f"  of which Recorder.record                {write * 1e3:10.1f}")
    print(f"ratio recorded / unrecorded               {r_wall / p_wall:10.3f} {r_cpu / p_cpu:10.3f}   (target <= 1.25)")
    print(f"recording file size                       {size / 1e6:10.2f} MB")

    # Why the body transforms are logged as columns: the same data row by row, in one run.
    env = gym.make("mecanum_sim:MecanumTrack-v0", backend="kinematic", frame_rate=args.frame_rate, disturbance=None)
    result = run_episode(env, make_controller(env)[0])
    with tempfile.TemporaryDirectory() as folder:
        columns, rows, count = columnar_speedup(result, env.unwrapped.model, Path(folder))
    print(
        f"body transforms, {count} poses: send_columns {columns * 1e3:.1f} ms, one log() per pose {rows * 1e3:.1f} ms "
        f"-> columnar {rows / columns:.0f}x faster"
    )


if __name__ == "__main__":
    main()
