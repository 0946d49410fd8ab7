"""Physics speed of the chassis scene and what the passive rollers cost: the roller-count trade-off.

For the fast variant's scene (``variant="fast"``: 8 rollers x 5 spheres), the
default chassis's roller chain (10 x 5), other roller counts and sphere counts,
and plain cylinder wheels, all at the fast variant's options (4 ms, sparse
Jacobian): speed relative to fast, measured interleaved in this run under the
same pseudo-random wheel commands
(``chassis_report.interleaved_speed``), the hull ripple of the
roller chain, the height ripple while strafing at 0.3 m/s and the worst twist
ratio |measured / commanded - 1| over the five reference twists. The last row
is the shipped default scene itself (10 x 5 at its own 2 ms, dense options).

Every chain other than the shipped ones is built here by an MjSpec edit of the
fast scene: n rollers per wheel (mass 0.6 / n each, the wheel keeps its
2.2 kg), k spheres at offsets s along the roller axis, each sphere's radius
putting its outer point on the 0.127 m rim (r = 0.127 - sqrt(R_c^2 + s^2 / 2),
R_c = 0.102 m). The offsets minimise the hull ripple (Nelder-Mead on
``mecanum_sim.physics.model._hull_profile``, symmetric chains); ``--print-offsets``
shows that search, which is where the fast chain's 0.0231 / 0.0471 m come from.

Target: every shipped scene >= 20x real time on one core.

Run: python benchmarks/bench_model.py [--rounds N] [--print-offsets]
"""

from __future__ import annotations

import argparse

import mujoco
import numpy as np
from chassis_report import REFERENCE_TWISTS, drive_twist, interleaved_speed, plain_wheel_model

from mecanum_sim.physics.model import WHEEL_NAMES, _hull_profile, kinematics_from_model, load_model, model_dir

RIM = 0.127
ROLLER_CENTRE = 0.102


def _chain(n: int, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sphere centres (wheel frame) and radii of n rollers with spheres at ``offsets`` (fl wheel's roller axis)."""
    centres, radii = [], []
    for j in range(n):
        a = 2.0 * np.pi * j / n
        Ry = np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]])
        for s in offsets:
            centres.append(Ry @ [s / np.sqrt(2.0), -s / np.sqrt(2.0), -ROLLER_CENTRE])
            radii.append(RIM - np.hypot(ROLLER_CENTRE, s / np.sqrt(2.0)))
    return np.array(centres), np.array(radii)


def chain_ripple(n: int, offsets) -> float:
    c, r = _chain(n, np.asarray(offsets, dtype=float))
    profile = _hull_profile(c, r, np.array([0.0, 1.0, 0.0]), samples=7200)
    return float(profile.max() - profile.min())


def _symmetric(k: int, x: np.ndarray) -> np.ndarray:
    x = np.sort(np.abs(x))
    return np.concatenate([-x[::-1], [0.0], x]) if k % 2 else np.concatenate([-x[::-1], x])


def optimal_offsets(n: int, k: int, starts: int = 6) -> np.ndarray:
    """Symmetric sphere offsets along the roller axis that minimise the hull ripple of n rollers x k spheres."""
    from scipy.optimize import minimize

    best = None
    for trial in range(starts):
        x0 = np.sort(np.random.default_rng(trial).uniform(0.005, 0.08, k // 2))
        res = minimize(
            lambda x: chain_ripple(n, _symmetric(k, x)),
            x0,
            method="Nelder-Mead",
            options=dict(xatol=1e-6, fatol=1e-9, maxiter=800),
        )
        if best is None or res.fun < best.fun:
            best = res
    return _symmetric(k, best.x)


def rollers_model(n: int, offsets, scene: str = "scene_fast.xml") -> mujoco.MjModel:
    """The fast scene with every wheel's rollers replaced by n rollers with spheres at ``offsets``."""
    return rollers_spec(n, offsets, scene).compile()


def rollers_spec(n: int, offsets, scene: str = "scene_fast.xml") -> mujoco.MjSpec:
    """The MjSpec of :func:`rollers_model` (``scene`` is a file in models/, e.g. ``scene.xml``)."""
    spec = mujoco.MjSpec.from_file(str(model_dir() / scene))
    for wheel_name in WHEEL_NAMES:
        wheel = spec.body(wheel_name)
        template = wheel.bodies[0]
        zaxis = np.array(template.alt.zaxis, dtype=float)
        mass0, inertia0 = template.mass, np.array(template.inertia)
        total = mass0 * len(wheel.bodies)
        for child in list(wheel.bodies):
            spec.delete(child)
        w = wheel_name[len("wheel_") :]
        mass = total / n
        for j in range(n):
            a = 2.0 * np.pi * j / n
            qy = np.array([np.cos(a / 2), 0.0, np.sin(a / 2), 0.0])
            qz = np.zeros(4)
            mujoco.mju_quatZ2Vec(qz, zaxis)
            quat = np.zeros(4)
            mujoco.mju_mulQuat(quat, qy, qz)
            pos = ROLLER_CENTRE * np.array([-np.sin(a), 0.0, -np.cos(a)])  # (0, 0, -R_c) turned by a about the axle
            body = wheel.add_body(
                name=f"roller_{w}_{j:02d}",
                pos=pos,
                quat=quat,
                mass=mass,
                inertia=inertia0 * mass / mass0,
                explicitinertial=True,
                ipos=[0.0, 0.0, 0.0],
                iquat=[1.0, 0.0, 0.0, 0.0],
            )
            body.add_joint(spec.find_default("roller"), name=f"roller_{w}_{j:02d}")
            body.add_geom(spec.find_default("roller_visual"), name=f"roller_{w}_visual_{j:02d}")
            for i, s in enumerate(offsets):
                radius = RIM - np.hypot(ROLLER_CENTRE, s / np.sqrt(2.0))
                body.add_geom(
                    spec.find_default("roller_collision"),
                    name=f"roller_{w}_c{i}_{j:02d}",
                    size=[radius, 0.0, 0.0],
                    pos=[0.0, 0.0, s],
                )
    return spec


def worst_twist(model: mujoco.MjModel) -> float:
    kin = kinematics_from_model(model)[0]
    worst = 0.0
    for twist in REFERENCE_TWISTS.values():
        ratio = drive_twist(model, kin, twist).ratio
        worst = max(worst, float(np.nanmax(np.abs(ratio - 1.0))))
    return worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=200, help="interleaved 0.5 s rounds per model (default 200)")
    parser.add_argument("--print-offsets", action="store_true", help="print the ripple-minimising sphere offsets")
    args = parser.parse_args()

    if args.print_offsets:
        print(f"ripple-minimising sphere offsets, R_c = {ROLLER_CENTRE} m, outer points on the {RIM} m rim:")
        for n in (6, 7, 8, 9, 10):
            for k in (3, 4, 5):
                x = optimal_offsets(n, k)
                print(
                    f"  {n:2d} rollers x {k} spheres: ripple {chain_ripple(n, x) * 1e3:.3f} mm, "
                    f"offsets {np.array2string(x, precision=4)}"
                )
        print()

    fast = load_model("fast")
    chains = {
        "fast: 8 rollers x 5 spheres": fast,
        "default's chain: 10 x 5 (uniform 0.025)": rollers_model(10, [-0.05, -0.025, 0.0, 0.025, 0.05]),
        "10 x 5, ripple-optimal spacing": rollers_model(10, optimal_offsets(10, 5)),
        "8 x 4": rollers_model(8, optimal_offsets(8, 4)),
        "8 x 3": rollers_model(8, optimal_offsets(8, 3)),
        "7 x 5": rollers_model(7, optimal_offsets(7, 5)),
        "6 x 5": rollers_model(6, optimal_offsets(6, 5)),
        "plain cylinder wheels": plain_wheel_model("fast"),
        "default scene (10 x 5, 2 ms, dense)": load_model("default"),
    }
    dt = fast.opt.timestep
    print(
        f"timestep {dt * 1e3:.0f} ms, sparse Jacobian, {args.rounds} interleaved 0.5 s rounds of pseudo-random "
        "commands, speed = median of per-round CPU-time ratios [IQR]\n"
    )
    speed = interleaved_speed(chains, rounds=args.rounds)
    print(
        f"{'roller chain':40s} {'steps/s':>8s} {'x real time':>11s} {'vs fast':>19s} {'hull ripple':>11s} "
        f"{'strafe z':>9s} {'|twist-1|':>9s}"
    )
    for name, model in chains.items():
        s = speed[name]
        if "plain" in name:
            ripple = strafe = twist = "-"
        else:
            kin, geo = kinematics_from_model(model)
            ripple = f"{geo.hull_ripple.max() * 1e3:.2f} mm"
            strafe = f"{drive_twist(model, kin, [0.0, 0.3, 0.0]).height_ripple * 1e3:.2f} mm"
            twist = f"{worst_twist(model):.3f}"
        steps = s.sim_per_cpu / model.opt.timestep
        print(
            f"{name:40s} {steps:8.0f} {s.sim_per_cpu:11.1f} {s.ratio:9.2f} [{s.q25:.2f}-{s.q75:.2f}] "
            f"{ripple:>11s} {strafe:>9s} {twist:>9s}"
        )


if __name__ == "__main__":
    main()
