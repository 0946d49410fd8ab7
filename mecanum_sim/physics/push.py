"""Planning and applying a push on the MuJoCo backend (see :mod:`mecanum_sim.physics.disturbance`).

What a backend calls, at the physics step where the push starts::

    report = plan_push(model, data, body, qposadr, disturbance)  # scratch MjData; data untouched
    if report.mode == "jump":
        apply_jump(model, data, qposadr, report.offset)
    else:
        live = start_push(model, data, report)        # an immutable snapshot: keep it in the backend's state
        while live is not None:                       # one physics step per call, report.pulse_steps in all
            wrench, live = live.advance(model, data)  # reads data (state and ctrl); live is None after the last
            data.xfrc_applied[body] = wrench
            mujoco.mj_step(model, data)
        data.xfrc_applied[body] = 0.0

(:func:`apply_push` is that loop.) ``plan_push`` simulates the push with the
wheel commands held and refuses what cannot be realised; the live push follows
the same guide against a shadow of the unpushed run that takes ``data.ctrl`` at
every step. With the commands held the outcome is the plan's, bit for bit.
"""

from __future__ import annotations

import math
import time
import weakref
from dataclasses import dataclass, field, replace

import mujoco
import numpy as np

from mecanum_sim.errors import ConfigError
from mecanum_sim.physics.disturbance import Disturbance, PushReport, jump_report

__all__ = ["plan_push", "start_push", "apply_push", "apply_jump", "LivePush", "Guide", "MAX_FORCE_G", "MAX_TILT_RAD"]
__all__ += ["HOLD_FRACTION"]

#: Bound on the pulse's force as a multiple of the robot's weight [-].
MAX_FORCE_G = 30.0
#: A push that tilts the chassis further than this [rad] (10 deg) is refused.
MAX_TILT_RAD = np.radians(10.0)
#: Last fraction of the pulse in which the guided path holds still (lets the error settle) [-].
HOLD_FRACTION = 0.2
#: Closed-loop bandwidth of the guide times the timestep [-] (a triple pole at 0.2 / dt: 100 rad/s at 2 ms).
_BANDWIDTH_DT = 0.2
_MIN_JERK_PEAK_ACC = 10.0 / np.sqrt(3.0)  # peak |s''| of the unit min-jerk path over unit time
_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


def apply_jump(model: mujoco.MjModel, data: mujoco.MjData, qposadr: int, offset) -> None:
    """Translate the free joint at ``qposadr`` by ``offset`` (dx, dy) [m] in the world plane, in place.

    Velocities and orientation are kept, then ``mj_forward``; on a flat floor
    every contact stays valid under a horizontal translation.
    """
    dx, dy = np.asarray(offset, dtype=float).reshape(2)
    data.qpos[qposadr] += dx
    data.qpos[qposadr + 1] += dy
    mujoco.mj_forward(model, data)


def min_jerk(t: float, move_s: float) -> tuple[float, float, float]:
    """Unit minimum-jerk path from 0 to 1 over ``move_s`` [s]: (s, s' [1/s], s'' [1/s^2]) at ``t`` [s]."""
    if t >= move_s:
        return 1.0, 0.0, 0.0
    x = max(t, 0.0) / move_s
    s = x**3 * (10.0 - 15.0 * x + 6.0 * x * x)
    v = 30.0 * x * x * (1.0 - x) ** 2 / move_s
    a = 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / move_s**2
    return s, v, a


def _rotation(data: mujoco.MjData, qa: int) -> np.ndarray:
    rot = np.empty(9)
    mujoco.mju_quat2Mat(rot, data.qpos[qa + 3 : qa + 7])
    return rot.reshape(3, 3)


def _planar(data: mujoco.MjData, qa: int, va: int) -> np.ndarray:
    """(x, y, yaw, vx, vy, yaw rate) of the free joint in the world [m, rad, m/s, rad/s], from qpos and qvel only."""
    rot = _rotation(data, qa)
    omega_z = rot[2] @ data.qvel[va + 3 : va + 6]  # world z of the body-frame angular velocity
    yaw = math.atan2(rot[1, 0], rot[0, 0])
    return np.array([data.qpos[qa], data.qpos[qa + 1], yaw, data.qvel[va], data.qvel[va + 1], omega_z])


def _tilt(data: mujoco.MjData, qa: int) -> float:
    """Angle between the chassis' z axis and the world's [rad]."""
    qx, qy = data.qpos[qa + 4], data.qpos[qa + 5]
    return math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (qx * qx + qy * qy))))


@dataclass(frozen=True)
class Guide:
    """PID that carries P along a min-jerk path relative to the unpushed run, then holds it there.

    The path runs over the first ``1 - HOLD_FRACTION`` of the pulse, the
    rest holds still so the error settles and the chassis is released at rest
    relative to the unpushed run. The force acts at the robot's centre of mass
    (the chassis body's, plus the moment that carries it to the whole robot's,
    so the push itself does not pitch the chassis); with ``pure`` a yaw torque
    holds the unpushed run's heading too. Gains per unit inertia place a triple
    pole at ``0.2 / dt``; the force is capped at ``f_max`` (no integration while capped).

    Attributes:
        qa, va: Free joint addresses in qpos and qvel.
        mass, yaw_inertia: Inertia of the robot at the free joint [kg], [kg m^2].
        arm_body: Chassis centre of mass to robot centre of mass, chassis frame [m], shape (3,).
        offset: Where the path ends (the requested displacement, re-aimed by the plan's miss) [m], shape (2,).
        n: Pulse steps. dt: Timestep [s]. move_s: Duration of the path [s].
        f_max: Force cap [N]. pure: Hold the heading.
    """

    qa: int
    va: int
    mass: float
    yaw_inertia: float
    arm_body: np.ndarray = field(repr=False)
    offset: np.ndarray = field(repr=False)
    n: int
    dt: float
    move_s: float
    f_max: float
    pure: bool

    def wrench(
        self, i: int, state: np.ndarray, base: np.ndarray, integral: np.ndarray, data
    ) -> tuple[np.ndarray, np.ndarray]:
        """Wrench for pulse step ``i`` from the planar states pushed/unpushed: (wrench (6,), next integral (3,))."""
        wn = _BANDWIDTH_DT / self.dt
        kp, kd, ki = 3.0 * wn * wn, 3.0 * wn, wn**3
        rel = state - base
        rel[2] = (rel[2] + math.pi) % (2.0 * math.pi) - math.pi
        s, v, _ = min_jerk(i * self.dt, self.move_s)
        a_mid = min_jerk((i + 0.5) * self.dt, self.move_s)[2]
        e, ev = rel[:2] - s * self.offset, rel[3:5] - v * self.offset
        force = self.mass * (a_mid * self.offset - kp * e - kd * ev - ki * integral[:2])
        norm = math.hypot(force[0], force[1])
        nxt = integral.copy()
        if norm > self.f_max:
            force *= self.f_max / norm
        else:
            nxt[:2] += e * self.dt
        arm = _rotation(data, self.qa) @ self.arm_body
        torque = np.array([-arm[2] * force[1], arm[2] * force[0], arm[0] * force[1] - arm[1] * force[0]])  # arm x f
        if self.pure:
            torque[2] -= self.yaw_inertia * (kp * rel[2] + kd * rel[5] + ki * integral[2])
            nxt[2] += rel[2] * self.dt
        return np.array([force[0], force[1], 0.0, *torque]), nxt


@dataclass(frozen=True)
class LivePush:
    """A pulse in progress: an immutable snapshot (safe to keep in a saved env state).

    Attributes:
        guide: The plan's guide.
        step: Index of the next pulse step.
        shadow: MuJoCo integration state of the unpushed run at this step.
        integral: The guide's integrator state (x, y, yaw).
    """

    guide: Guide
    step: int
    shadow: np.ndarray = field(repr=False)
    integral: np.ndarray = field(repr=False)

    def advance(self, model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, LivePush | None]:
        """The wrench for the physics step ``data`` is about to take, and the push after it (None when done).

        The shadow (the unpushed run) takes ``data.ctrl`` for this step, so it is
        the counterfactual with the commands actually given.
        """
        g = self.guide
        shadow = _scratch(model, data)
        mujoco.mj_setState(model, shadow, self.shadow, _STATE_SPEC)
        wrench, integral = g.wrench(
            self.step, _planar(data, g.qa, g.va), _planar(shadow, g.qa, g.va), self.integral, data
        )
        shadow.ctrl[:] = data.ctrl
        mujoco.mj_step(model, shadow)
        state = np.empty_like(self.shadow)
        mujoco.mj_getState(model, shadow, state, _STATE_SPEC)
        nxt = None if self.step + 1 >= g.n else LivePush(g, self.step + 1, state, integral)
        return wrench, nxt


#: Scratch data per simulated MjData (keyed by the MjData: a value keyed by its own
#: model would keep that model alive, as an MjData refers to its model).
_SCRATCH: weakref.WeakKeyDictionary[mujoco.MjData, mujoco.MjData] = weakref.WeakKeyDictionary()


def _scratch(model: mujoco.MjModel, data: mujoco.MjData) -> mujoco.MjData:
    """A reusable scratch MjData of ``model`` for the simulation ``data`` (always overwritten before use)."""
    scratch = _SCRATCH.get(data)
    if scratch is None:
        scratch = _SCRATCH[data] = mujoco.MjData(model)
    return scratch


def start_push(model: mujoco.MjModel, data: mujoco.MjData, report: PushReport) -> LivePush:
    """Begin applying the pulse ``report`` (from :func:`plan_push` at this very state of ``data``)."""
    if report.mode != "pulse" or report.guide is None:
        raise ConfigError("start_push needs a pulse planned by plan_push; apply a jump with apply_jump.")
    state = np.empty(mujoco.mj_stateSize(model, _STATE_SPEC))
    mujoco.mj_getState(model, data, state, _STATE_SPEC)
    return LivePush(report.guide, 0, state, np.zeros(3))


def apply_push(
    model: mujoco.MjModel, data: mujoco.MjData, body: int, qposadr: int, disturbance: Disturbance
) -> PushReport:
    """Plan and apply ``disturbance`` now, stepping ``data`` through the whole pulse (the backend's loop)."""
    report = plan_push(model, data, body, qposadr, disturbance)
    if report.mode == "jump":
        apply_jump(model, data, qposadr, report.offset)
        return report
    live = start_push(model, data, report)
    while live is not None:
        wrench, live = live.advance(model, data)
        data.xfrc_applied[body] = wrench
        mujoco.mj_step(model, data)
    data.xfrc_applied[body] = 0.0
    return report


class _Scratch:
    """The plan's simulations: a scratch copy of the state at the push's start, stepped with or without the guide."""

    def __init__(self, model, data, body: int, qposadr: int):
        joint = int(model.body_jntadr[body])
        if joint < 0 or model.jnt_type[joint] != mujoco.mjtJoint.mjJNT_FREE or model.jnt_qposadr[joint] != qposadr:
            raise ConfigError(
                f"body {body} has no free joint at qpos address {qposadr}; the push needs the chassis' free joint."
            )
        self.model, self.body, self.qa = model, body, qposadr
        self.va = int(model.jnt_dofadr[joint])
        self.state = np.empty(mujoco.mj_stateSize(model, _STATE_SPEC))
        mujoco.mj_getState(model, data, self.state, _STATE_SPEC)
        self.data = mujoco.MjData(model)
        self.reset()
        full = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, self.data, full)
        #: Translational and yaw inertia of the whole robot at the free joint [kg], [kg m^2].
        self.mass = float(full[self.va, self.va])
        self.yaw_inertia = float(full[self.va + 5, self.va + 5])
        d = self.data
        self.arm_body = _rotation(d, self.qa).T @ (d.subtree_com[body] - d.xipos[body])
        self.warnings0 = data.warning.number.copy()

    def reset(self) -> None:
        mujoco.mj_setState(self.model, self.data, self.state, _STATE_SPEC)
        mujoco.mj_forward(self.model, self.data)

    def fault(self) -> str | None:
        """MuJoCo warnings raised in the scratch runs so far, or None."""
        new = [mujoco.mjtWarning(i).name for i in np.nonzero(self.data.warning.number > self.warnings0)[0]]
        return ", ".join(new) or None

    def run(
        self, guide: Guide | None, nstep: int, base: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """Step ``nstep`` times from the saved state, guided against ``base`` for the guide's pulse steps.

        Returns the planar states before each step and after the last (nstep + 1, 6),
        the wrenches applied (pulse steps, 6) and the largest tilt [rad].
        """
        self.reset()
        d = self.data
        out = np.empty((nstep + 1, 6))
        wrenches, tilt, integral = [], 0.0, np.zeros(3)
        xfrc = d.xfrc_applied[self.body]
        for i in range(nstep):
            out[i] = _planar(d, self.qa, self.va)
            if guide is not None and i < guide.n:
                w, integral = guide.wrench(i, out[i], base[i], integral, d)
                xfrc[:] = w
                wrenches.append(w)
            else:
                xfrc[:] = 0.0
            mujoco.mj_step(self.model, d)
            tilt = max(tilt, _tilt(d, self.qa))
        out[nstep] = _planar(d, self.qa, self.va)
        xfrc[:] = 0.0
        return out, np.array(wrenches).reshape(-1, 6), tilt


def plan_push(
    model: mujoco.MjModel, data: mujoco.MjData, body: int, qposadr: int, disturbance: Disturbance
) -> PushReport:
    """Plan ``disturbance`` from the state of ``data`` (left untouched) at the step where the push starts.

    A pulse simulates, on a scratch ``MjData`` with the wheel commands held, the
    unpushed run and the guided push, ``pulse_s + settle_s`` each; a jump
    simulates nothing. ``body`` is the chassis body, ``qposadr`` its free joint's
    address in ``qpos``. Returns the plan (its guide, for :func:`start_push`) and
    its predicted outcome.

    Raises:
        ConfigError: The push needs more than the force bound (:data:`MAX_FORCE_G`
            x the robot's weight), tilts the chassis past :data:`MAX_TILT_RAD`,
            faults the physics, or misses the offset by more than ``tolerance``.
    """
    if disturbance.mode == "jump":
        return jump_report(disturbance, model.opt.timestep)
    cpu0 = time.process_time()
    scratch = _Scratch(model, data, body, qposadr)
    dt = model.opt.timestep
    n = max(1, int(round(disturbance.pulse_s / dt)))
    f_max = MAX_FORCE_G * scratch.mass * float(np.linalg.norm(model.opt.gravity) or 9.81)
    move_s = (1.0 - HOLD_FRACTION) * n * dt
    largest = f_max * move_s**2 / (_MIN_JERK_PEAK_ACC * scratch.mass)  # the path's own peak force is f_max
    if disturbance.displacement_m > largest:
        raise _refuse(disturbance, f"its path alone needs more than the force bound {f_max:.0f} N", largest)
    sc, pure = scratch, bool(disturbance.pure_translation)
    guide = Guide(sc.qa, sc.va, sc.mass, sc.yaw_inertia, sc.arm_body, disturbance.offset, n, dt, move_s, f_max, pure)
    n_total = n + int(round(disturbance.settle_s / dt))
    base, _, _ = scratch.run(None, n_total)
    if not np.all(np.isfinite(base)):
        raise _refuse(disturbance, "the physics faults without the push", largest)
    guide, rel, wrenches, tilt = _guided(scratch, guide, base, disturbance, largest)
    return _report(disturbance, guide, rel, wrenches, tilt, time.process_time() - cpu0)


#: Corrections of the guide's aim: the miss is re-aimed at most this many times [-].
_MAX_REAIMS = 3


def _guided(scratch: _Scratch, guide: Guide, base: np.ndarray, dist: Disturbance, largest: float):
    """Run the guided push, re-aiming the path by the miss until it is within a quarter of the tolerance.

    The guide's residual lag at release is systematic, so aiming past the target
    by the miss removes it. Returns the final guide, the planar states pushed
    minus unpushed (steps + 1, 6), the wrenches (pulse steps, 6) and the largest
    tilt [rad]; raises ConfigError for a fault, a tilt past :data:`MAX_TILT_RAD`
    or a final miss beyond ``dist.tolerance``.
    """
    n_total = base.shape[0] - 1
    for attempt in range(_MAX_REAIMS + 1):
        pushed, wrenches, tilt = scratch.run(guide, n_total, base)
        fault = scratch.fault()  # warnings count up over all runs; a NaN shows in the states
        if fault is not None or not np.all(np.isfinite(pushed)):
            raise _refuse(dist, f"the physics faults during the push ({fault or 'non-finite state'})", largest)
        if tilt > MAX_TILT_RAD:
            why = f"it tilts the chassis by {np.degrees(tilt):.1f} deg (limit {np.degrees(MAX_TILT_RAD):.0f} deg)"
            raise _refuse(dist, why, dist.displacement_m * MAX_TILT_RAD / tilt)  # conservative: tilt grows ~ D^1.5
        rel = pushed - base
        rel[:, 2] = (rel[:, 2] + np.pi) % (2.0 * np.pi) - np.pi
        miss = dist.offset - rel[guide.n, :2]
        if np.linalg.norm(miss) <= 0.25 * dist.tolerance * dist.displacement_m or attempt == _MAX_REAIMS:
            break
        guide = replace(guide, offset=guide.offset + miss)
    if np.linalg.norm(miss) > dist.tolerance * dist.displacement_m:
        why = f"the guided push ends {np.linalg.norm(miss):.3g} m from the offset (tolerance {dist.tolerance:g})"
        raise _refuse(dist, why, largest)
    return guide, rel, wrenches, tilt


def _refuse(dist: Disturbance, why: str, largest: float) -> ConfigError:
    """The error for an unrealisable push; ``largest`` [m] is the estimated largest realisable displacement."""
    return ConfigError(
        f"push of {dist.displacement_m:g} m (pulse_s {dist.pulse_s:g} s) cannot be realised: {why}. "
        f"Valid here: displacement_m in (0, {min(largest, 2.0):.3g}] m (estimate) for this pulse_s and state, "
        "or a longer pulse_s (the bounds grow with pulse_s^2), or mode='jump'."
    )


def _report(
    dist: Disturbance, guide: Guide, rel: np.ndarray, wrenches: np.ndarray, tilt: float, cpu_s: float
) -> PushReport:
    """The report of a planned pulse; ``rel`` are the planar states pushed minus unpushed, shape (steps + 1, 6)."""
    n = guide.n
    realised = rel[n, :2].copy()
    k = int(np.argmax(np.linalg.norm(wrenches[:, :3], axis=1)))
    return PushReport(
        time_s=dist.time_s,
        peak_force_n=float(np.linalg.norm(wrenches[k, :3])),
        predicted_displacement_m=float(np.linalg.norm(realised)),
        requested_displacement_m=dist.displacement_m,
        force=wrenches[k, :3].copy(),
        direction=dist.direction,
        mode="pulse",
        offset=dist.offset,
        predicted_offset=realised,
        heading_kick_rad=float(rel[n, 2]),
        residual_speed_mps=float(np.linalg.norm(rel[n, 3:5])),
        drift_m=float(np.linalg.norm(rel[-1, :2] - realised)),
        max_tilt_rad=tilt,
        peak_torque_nm=float(np.max(np.abs(wrenches[:, 5]))),
        pure_translation=bool(dist.pure_translation),
        timestep_s=guide.dt,
        wrenches=wrenches,
        cpu_time_s=cpu_s,
        guide=guide,
    )
