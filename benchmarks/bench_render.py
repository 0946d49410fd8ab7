"""Cost of one rendered frame against one control period of physics.

Renders the default scene at 480x480 (chassis on Path I, the 30 s circle drawn
as 300 line segments, the reference-pose marker) in ``rgb_array`` without the
path, with it, with it and shadows and reflection, and in ``depth_array``; times the physics of one
0.5 s control period (250 ``mj_step`` calls at random wheel commands, as
``bench_env.py``). Prints ms per frame and the ratio frame / physics period, and
frame / 0.5 s of real time. Each timing is interleaved with the others and the
median of its repeats is kept, so load on the shared machine hits them alike.

Run: python benchmarks/bench_render.py [--frames N] [--size PX]
     MUJOCO_GL=osmesa python benchmarks/bench_render.py   # another backend
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from mecanum_sim.io.render import ChassisRenderer
from mecanum_sim.physics.model import ChassisIndex, load_model
from mecanum_sim.task.paths import get_path

CONTROL_PERIOD_S = 0.5


def time_physics(model: mujoco.MjModel, periods: int) -> float:
    """Wall time of one control period of physics [s]."""
    data = mujoco.MjData(model)
    index = ChassisIndex(model)
    n_sub = int(round(CONTROL_PERIOD_S / model.opt.timestep))
    u = np.random.default_rng(0).uniform(-3.0, 3.0, size=(periods, 4))
    t0 = time.perf_counter()
    for k in range(periods):
        data.ctrl[index.actuators] = u[k]
        for _ in range(n_sub):
            mujoco.mj_step(model, data)
    return (time.perf_counter() - t0) / periods


def time_frames(renderer: ChassisRenderer, model: mujoco.MjModel, frames: int) -> float:
    """Wall time of one frame [s], the chassis moving along the circle as in an episode."""
    path = get_path("circle")
    data = mujoco.MjData(model)
    index = ChassisIndex(model)
    poses = path.sample(np.linspace(0.0, 30.0, frames))
    renderer.render(data)  # the first frame of a context uploads textures
    t0 = time.perf_counter()
    for pose in poses:
        data.qpos[index.qpos : index.qpos + 2] = pose[:2]
        mujoco.mj_kinematics(model, data)
        renderer.render(data, reference_pose=pose)
    return (time.perf_counter() - t0) / frames


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=30, help="frames per timing (default 30)")
    parser.add_argument("--size", type=int, default=480, help="image width = height [px] (default 480)")
    parser.add_argument("--repeats", type=int, default=3, help="interleaved repeats, median kept (default 3)")
    args = parser.parse_args()

    model = load_model()
    drawn = get_path("circle").sample(np.linspace(0.0, 30.0, 301))
    setups = {
        "rgb_array, no path drawn": dict(mode="rgb_array", reference_path=None),
        "rgb_array": dict(mode="rgb_array"),
        "rgb_array + shadows, reflection": dict(mode="rgb_array", shadows_and_reflection=True),
        "depth_array": dict(mode="depth_array"),
    }
    renderers = {
        name: ChassisRenderer(model, width=args.size, height=args.size, **{"reference_path": drawn, **kw})
        for name, kw in setups.items()
    }
    times: dict[str, list[float]] = {name: [] for name in [*setups, "physics"]}
    for _ in range(args.repeats):
        for name, renderer in renderers.items():
            times[name].append(time_frames(renderer, model, args.frames))
        times["physics"].append(time_physics(model, 4))
    for renderer in renderers.values():
        renderer.close()

    physics = float(np.median(times["physics"]))
    backend = next(iter(renderers.values())).backend
    print(f"mujoco {mujoco.__version__}, GL backend {backend}, {args.size}x{args.size} px, median of {args.repeats}")
    print(f"physics of one {CONTROL_PERIOD_S} s control period: {physics * 1e3:.1f} ms")
    for name in setups:
        frame = float(np.median(times[name]))
        print(
            f"{name:32s} {frame * 1e3:7.1f} ms/frame = {frame / physics:5.2f}x the physics period, "
            f"{frame / CONTROL_PERIOD_S:5.3f}x real time"
        )


if __name__ == "__main__":
    main()
