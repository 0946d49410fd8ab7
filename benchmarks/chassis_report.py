"""Open-loop measurements of the MuJoCo chassis (twist accuracy, slip, ride ripple), and the report of them quoted
in README.md and models/README.md; tests/test_model.py and the other model benchmarks use the measurements.

    python benchmarks/chassis_report.py [--variant fast]

For each reference twist: commanded vs measured body twist (after a 2 s transient, mean over 2 s) and their ratio;
the transient slip on the default and the low-friction (0.3) floor; the ride ripple while strafing at 0.3 m/s; the
effective rolling radius and hull ripple of the roller chain. ``--variant`` picks the chassis.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import mujoco
import numpy as np

from mecanum_sim.physics.kinematics import ChassisKinematics
from mecanum_sim.physics.model import VARIANTS, ChassisIndex, kinematics_from_model, load_model, model_dir
from mecanum_sim.physics.robot import read_state

#: The open-loop test cases of the chassis [vx m/s, vy m/s, omega rad/s] (tests and README).
REFERENCE_TWISTS = {
    "forward": (0.3, 0.0, 0.0),
    "strafe": (0.0, 0.3, 0.0),
    "diagonal": (0.2, 0.2, 0.0),
    "rotation": (0.0, 0.0, 0.5),
    "translate+rotate": (0.25, 0.15, 0.4),
}


@dataclass(frozen=True)
class TwistResponse:
    """What the chassis did for a constant commanded body twist.

    Attributes:
        commanded: Commanded body twist [m/s, m/s, rad/s].
        measured: Mean measured body twist after the transient.
        implied: Mean body twist the measured wheel speeds imply (no-slip kinematics).
        transient_slip: Integral of |implied - measured| (x, y, yaw) over the transient [m, m, rad].
        height_ripple: Peak-to-peak height of P after the transient [m].
        mean_height: Mean height of P after the transient [m].
        yaw_rate_ripple: Peak-to-peak yaw rate after the transient [rad/s].
        warnings: Sum of MuJoCo warning counters at the end.
    """

    commanded: np.ndarray
    measured: np.ndarray
    implied: np.ndarray
    transient_slip: np.ndarray
    height_ripple: float
    mean_height: float
    yaw_rate_ripple: float
    warnings: int

    @property
    def ratio(self) -> np.ndarray:
        """Measured over commanded, per non-zero component (NaN where commanded is 0)."""
        cmd = np.where(self.commanded == 0.0, np.nan, self.commanded)
        return self.measured / cmd


def drive_twist(
    model: mujoco.MjModel,
    kinematics: ChassisKinematics,
    twist: np.ndarray,
    *,
    settle_s: float = 2.0,
    measure_s: float = 2.0,
) -> TwistResponse:
    """Command the wheel speeds of ``twist`` from rest and measure the response."""
    index = ChassisIndex(model)
    data = mujoco.MjData(model)
    twist = np.asarray(twist, dtype=float)
    data.ctrl[index.actuators] = kinematics.wheel_from_body @ twist
    dt = model.opt.timestep
    n_settle = int(round(settle_s / dt))
    n_measure = int(round(measure_s / dt))
    body_from_wheel = kinematics.body_from_wheel
    slip = np.zeros(3)
    measured, implied, heights = [], [], []
    for i in range(n_settle + n_measure):
        mujoco.mj_step(model, data)
        s = read_state(index, data)
        imp = body_from_wheel @ s.wheel_speeds
        if i < n_settle:
            slip += np.abs(imp - s.twist) * dt
        else:
            measured.append(s.twist)
            implied.append(imp)
            heights.append(s.height)
    measured = np.array(measured)
    return TwistResponse(
        commanded=twist,
        measured=measured.mean(axis=0),
        implied=np.mean(implied, axis=0),
        transient_slip=slip,
        height_ripple=float(np.ptp(heights)),
        mean_height=float(np.mean(heights)),
        yaw_rate_ripple=float(np.ptp(measured[:, 2])),
        warnings=int(data.warning.number.sum()),
    )


@dataclass(frozen=True)
class RandomDriveReport:
    """What a scene did under pseudo-random wheel commands (a Menagerie-style stability check).

    Attributes:
        seconds: Simulated time [s].
        warnings: MuJoCo warning counts by name (only the non-zero ones).
        finite: Whether qpos and qvel stayed finite.
        min_up: Lowest z component of the chassis z axis seen (1 = level) [-].
        max_penetration: Deepest contact penetration seen [m].
    """

    seconds: float
    warnings: dict[str, int]
    finite: bool
    min_up: float
    max_penetration: float

    @property
    def ok(self) -> bool:
        return not self.warnings and self.finite


def random_drive(
    model: mujoco.MjModel,
    *,
    seed: int = 0,
    seconds: float = 10.0,
    hold_s: float = 0.25,
    amplitude: float | None = None,
    sample_every: int = 5,
) -> RandomDriveReport:
    """Drive the wheels with uniform random commands (``amplitude`` default: the ctrl range) held ``hold_s``."""
    index = ChassisIndex(model)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    lo, hi = index.ctrl_range[:, 0], index.ctrl_range[:, 1]
    if amplitude is not None:
        lo, hi = np.maximum(lo, -amplitude), np.minimum(hi, amplitude)
    dt = model.opt.timestep
    n = int(round(seconds / dt))
    hold = max(1, int(round(hold_s / dt)))
    min_up, max_pen, finite = 1.0, 0.0, True
    for i in range(n):
        if i % hold == 0:
            data.ctrl[index.actuators] = rng.uniform(lo, hi)
        mujoco.mj_step(model, data)
        if i % sample_every == 0:
            min_up = min(min_up, float(data.xmat[index.body][8]))
            if data.ncon:
                max_pen = max(max_pen, float(-data.contact.dist[: data.ncon].min()))
            if not (np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))):
                finite = False
                break
    warnings = {mujoco.mjtWarning(i).name: int(n) for i, n in enumerate(data.warning.number) if n}
    return RandomDriveReport(seconds=n * dt, warnings=warnings, finite=finite, min_up=min_up, max_penetration=max_pen)


@dataclass(frozen=True)
class SpeedRatio:
    """Physics speed of one model relative to the first of an interleaved measurement.

    Attributes:
        sim_per_cpu: Simulated seconds per CPU second over all rounds [-].
        ratio: Median over rounds of (CPU time of the first model / this model's) for the same simulated time.
        q25, q75: Interquartile range of that per-round ratio.
        warnings: MuJoCo warnings counted over the whole measurement.
    """

    sim_per_cpu: float
    ratio: float
    q25: float
    q75: float
    warnings: int


def interleaved_speed(
    models: dict[str, mujoco.MjModel], *, rounds: int = 200, chunk_s: float = 0.5, amplitude: float = 5.0
) -> dict[str, SpeedRatio]:
    """Time every model interleaved in this process, ``chunk_s`` of random driving each per shuffled round.

    Ratios are paired per round (``time.process_time``), so load from other processes hits both sides alike.
    """

    class _Stepper:
        def __init__(self, model: mujoco.MjModel):
            self.model, self.data, self.index = model, mujoco.MjData(model), ChassisIndex(model)
            self.rng = np.random.default_rng(0)
            self.n = int(round(chunk_s / model.opt.timestep))

        def chunk(self) -> float:
            c0 = time.process_time()
            self.data.ctrl[self.index.actuators] = self.rng.uniform(
                -amplitude, amplitude, size=len(self.index.actuators)
            )
            mujoco.mj_step(self.model, self.data, nstep=self.n)
            return time.process_time() - c0

    steppers = {k: _Stepper(m) for k, m in models.items()}
    cpu: dict[str, list[float]] = {k: [] for k in steppers}
    order_rng = np.random.default_rng(1)
    for _ in range(rounds):
        order = list(steppers)
        order_rng.shuffle(order)
        for k in order:
            cpu[k].append(steppers[k].chunk())
    base = np.array(cpu[next(iter(cpu))])
    out = {}
    for k, t in cpu.items():
        t = np.array(t)
        ratio = base / np.maximum(t, 1e-12)
        out[k] = SpeedRatio(
            sim_per_cpu=float(chunk_s * len(t) / t.sum()),
            ratio=float(np.median(ratio)),
            q25=float(np.percentile(ratio, 25)),
            q75=float(np.percentile(ratio, 75)),
            warnings=int(steppers[k].data.warning.number.sum()),
        )
    return out


def plain_wheel_model(variant: str = "default") -> mujoco.MjModel:
    """The chassis with every wheel's rollers replaced by one plain cylinder (it cannot strafe; what rollers cost)."""
    model = load_model(variant)
    _, geometry = kinematics_from_model(model)
    index = ChassisIndex(model)
    spec = mujoco.MjSpec.from_file(str(model_dir() / VARIANTS[variant]))
    for wheel_body, radius in zip(index.wheel_bodies, geometry.rolling_radius):
        wheel = model.body(wheel_body).name
        body = spec.body(wheel)
        for child in list(body.bodies):
            spec.delete(child)
        body.add_geom(
            name=f"{wheel}_cylinder",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[float(radius), 0.035, 0.0],
            quat=[np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0],
            contype=0,
            conaffinity=1,
            density=0.0,
        )
    return spec.compile()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--variant",
        default="default",
        choices=[v for v in VARIANTS if v != "low_friction"],
        help="chassis variant (default: default)",
    )
    args = parser.parse_args()
    models = {"default": load_model(args.variant), "low_friction": load_model(args.variant, floor_friction=0.3)}
    m = models["default"]
    print(
        f"variant {args.variant}: timestep {m.opt.timestep * 1e3:g} ms, {m.nbody - 6} rollers, "
        f"mujoco {mujoco.__version__}"
    )
    kin = {v: kinematics_from_model(m) for v, m in models.items()}
    geo = kin["default"][1]
    print(
        f"effective rolling radius {np.mean(geo.rolling_radius):.5f} m, "
        f"hull ripple {np.max(geo.hull_ripple) * 1e3:.2f} mm"
    )
    rest = drive_twist(models["default"], kin["default"][0], [0.0, 0.0, 0.0])
    print(f"at rest (2 s settle + 2 s): P at height {rest.mean_height:.5f} m (static sink = rolling radius - height)")
    print(
        f"{'case':18s} {'commanded':>22s} {'measured':>26s} {'ratio':>22s} {'slip default':>13s} {'slip low-mu':>12s}"
    )
    for name, twist in REFERENCE_TWISTS.items():
        r = drive_twist(models["default"], kin["default"][0], twist)
        low = drive_twist(models["low_friction"], kin["low_friction"][0], twist)
        ratio = " ".join("  -  " if np.isnan(x) else f"{x:.3f}" for x in r.ratio)
        commanded = np.array2string(np.array(twist), precision=2)
        measured = np.array2string(r.measured, precision=4, suppress_small=True)
        slips = f"{np.sum(r.transient_slip):13.4f} {np.sum(low.transient_slip):12.4f}"
        print(f"{name:18s} {commanded:>22s} {measured:>26s} {ratio:>22s} {slips}")
    r = drive_twist(models["default"], kin["default"][0], [0.0, 0.3, 0.0])
    print(
        f"strafe 0.3 m/s ride: height ripple {r.height_ripple * 1e3:.3f} mm, "
        f"yaw-rate ripple {r.yaw_rate_ripple:.4f} rad/s"
    )


if __name__ == "__main__":
    main()
