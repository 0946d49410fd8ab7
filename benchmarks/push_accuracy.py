"""Accuracy of the push on the MuJoCo backend: realised / requested, heading kick, cost.

For each floor, start state, magnitude and direction the push is planned and
applied exactly as a backend does (``mecanum_sim.physics.push.apply_push``) on a copy
of the physics, and a second copy runs on without it, both with the wheel
commands held (the servos keep the commanded speeds). Printed per floor and
magnitude, over all directions and start states:

* ``err end``: max |realised - requested| / requested at the measurement
  point, the end of the pulse (the acceptance bound: 5 % default floor, 10 %
  low friction);
* ``err +0.2 s``: the same 0.2 s later, where a controller at T = 0.5 s first
  looks after the paper's push at 10 s (10.3 -> 10.5 s);
* ``kick``: max |heading change| at the end of the pulse [mrad], without and
  with ``pure_translation``; ``pure err``: the pure push's errors;
* ``tilt``: largest tilt during pulse and settle [deg]; ``cpu``: mean CPU time
  of one plan [ms].

A second table shows where the heading kick comes from: the kick of a 0.2 m
push from rest versus its direction in the chassis frame, for the shipped
model and for two edits of it (the chassis' centre of mass moved down to the
floor; the wheels' spin inertia cut to 1 %).

Run: python benchmarks/push_accuracy.py [--quick]
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from mecanum_sim.errors import ConfigError
from mecanum_sim.physics.disturbance import Disturbance
from mecanum_sim.physics.push import apply_push
from mecanum_sim.task.env import MecanumTrackEnv

FLOORS = ("default", "low_friction")
#: Start states: at rest, and an open-loop drive (body twist [m/s, m/s, rad/s]) while turning.
STARTS = {"rest": np.zeros(3), "drive": np.array([0.4, 0.2, 0.3])}
LOOK_LATER_STEPS = 100  # 0.2 s at the 2 ms timestep


def start_env(variant: str, twist: np.ndarray, heading: float = 0.3, edit=None) -> MecanumTrackEnv:
    """An env 1 s into a constant command (heading 0.3 rad: push directions are off the body axes)."""
    env = MecanumTrackEnv(
        disturbance=None,
        variant=variant,
        initial_pose=np.array([0.0, 0.0, heading]),
        max_distance_error=None,
        randomization="none",
    )
    if edit is not None:
        edit(env.model)
    env.reset(seed=0)
    u = env.kinematics.wheel_from_body @ twist
    for _ in range(2):
        env.step(u)
    return env


def _xy_yaw(env, d) -> np.ndarray:
    q = env.robot.index.qpos
    w, x, y, z = d.qpos[q + 3 : q + 7]
    return np.array([d.qpos[q], d.qpos[q + 1], np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))])


def one_push(env, dist: Disturbance) -> dict:
    """Apply ``dist`` to a copy of ``env``'s physics and compare with an unpushed copy, at the end and 0.2 s later."""
    m = env.model
    pushed, plain = mujoco.MjData(m), mujoco.MjData(m)
    mujoco.mj_copyData(pushed, m, env.data)
    mujoco.mj_copyData(plain, m, env.data)
    report = apply_push(m, pushed, env.robot.index.body, env.robot.index.qpos, dist)
    mujoco.mj_step(m, plain, nstep=report.pulse_steps)
    end = _xy_yaw(env, pushed) - _xy_yaw(env, plain)
    mujoco.mj_step(m, pushed, nstep=LOOK_LATER_STEPS)
    mujoco.mj_step(m, plain, nstep=LOOK_LATER_STEPS)
    later = _xy_yaw(env, pushed) - _xy_yaw(env, plain)
    size = dist.displacement_m
    return {
        "err": np.linalg.norm(end[:2] - dist.offset) / size,
        "err_later": np.linalg.norm(later[:2] - dist.offset) / size,
        "kick": abs(end[2]),
        "tilt": np.degrees(report.max_tilt_rad),
        "cpu": report.cpu_time_s,
    }


def accuracy_table(magnitudes, directions) -> list[str]:
    lines = [
        "| floor | requested [m] | err end | err +0.2 s | kick [mrad] | pure err end | pure err +0.2 s | pure kick "
        "[mrad] | tilt [deg] | cpu [ms] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for variant in FLOORS:
        envs = [start_env(variant, twist) for twist in STARTS.values()]
        for size in magnitudes:
            free, pure, refused = [], [], 0
            for env in envs:
                for deg in directions:
                    a = np.radians(deg)
                    dist = Disturbance(size, direction=(np.cos(a), np.sin(a)))
                    try:
                        free.append(one_push(env, dist))
                        pure.append(one_push(env, Disturbance(size, direction=dist.direction, pure_translation=True)))
                    except ConfigError:
                        refused += 1
            if not free:
                lines.append(f"| {variant} | {size:g} | refused ({refused}) | | | | | | | |")
                continue

            def worst(rows, key):
                return max(r[key] for r in rows)

            cpu = 1e3 * np.mean([r["cpu"] for r in free + pure])
            note = f" ({refused} of {len(envs) * len(directions)} refused)" if refused else ""
            lines.append(
                f"| {variant} | {size:g}{note} | {worst(free, 'err'):.2%} | {worst(free, 'err_later'):.2%} | "
                f"{1e3 * worst(free, 'kick'):.0f} | {worst(pure, 'err'):.2%} | {worst(pure, 'err_later'):.2%} | "
                f"{1e3 * worst(pure, 'kick'):.2f} | "
                f"{max(worst(free, 'tilt'), worst(pure, 'tilt')):.1f} | {cpu:.0f} |"
            )
    return lines


def _com_at_floor(model):
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "chassis")
    model.body_ipos[body] = [0.0, 0.0, -0.1275]  # the chassis' mass centre at floor height


def _light_wheels(model):
    for name in ("wheel_fl", "wheel_rl", "wheel_rr", "wheel_fr"):
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        model.body_inertia[b] *= 0.01
        model.dof_armature[model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)]] = 0.0


def kick_mechanism_table(angles) -> list[str]:
    lines = [
        "| model (0.2 m push from rest) | " + " | ".join(f"{a} deg" for a in angles) + " |",
        "|---|" + "---|" * len(angles),
    ]
    for label, edit in (
        ("shipped", None),
        ("chassis mass centre at floor height", _com_at_floor),
        ("wheel spin inertia x 0.01", _light_wheels),
    ):
        env = start_env("default", np.zeros(3), heading=0.0, edit=edit)
        kicks = []
        for deg in angles:
            a = np.radians(deg)
            report = one_push(env, Disturbance(0.2, direction=(np.cos(a), np.sin(a))))
            kicks.append(f"{1e3 * report['kick']:.1f}")
        lines.append(f"| {label} | " + " | ".join(kicks) + " mrad |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="3 directions, 3 magnitudes")
    args = parser.parse_args()
    magnitudes = (0.05, 0.2, 1.0) if args.quick else (0.05, 0.1, 0.2, 0.5, 1.0)
    directions = (0, 90, 225) if args.quick else (0, 45, 90, 135, 225, 300)
    t0 = time.perf_counter()
    print(
        f"mujoco {mujoco.__version__}; {len(directions)} directions x {len(STARTS)} start states "
        f"({', '.join(STARTS)}) per row; pulse 0.3 s; measured at the end of the pulse\n"
    )
    print("\n".join(accuracy_table(magnitudes, directions)))
    print(
        "\nHeading kick vs push direction in the chassis frame, from an exactly symmetric rest (kick = 0 by mirror "
        "symmetry at 0 and 90 deg):\n"
    )
    print("\n".join(kick_mechanism_table((0, 15, 30, 45, 60, 75, 90))))
    print(f"\n({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
