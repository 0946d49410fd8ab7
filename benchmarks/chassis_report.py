"""Print the open-loop chassis measurements quoted in README.md and models/README.md.

    python benchmarks/chassis_report.py [--variant fast]

For each reference twist: commanded vs measured body twist (after a 2 s
transient, mean over 2 s) and their ratio; the transient slip on the default
and the low-friction floor; the ride ripple while strafing at 0.3 m/s; the
effective rolling radius and hull ripple of the roller chain. ``--variant``
picks the chassis (``default``: the 10-roller 2 ms chassis; ``fast``: the
8-roller 4 ms one); the low-friction column is the same chassis with the
floor friction set to 0.3 (for the default chassis that is exactly the
``low_friction`` scene).
"""

from __future__ import annotations

import argparse

import mujoco
import numpy as np

from mecanum_sim.physics.chassis_report import REFERENCE_TWISTS, drive_twist
from mecanum_sim.physics.model import VARIANTS, kinematics_from_model, load_model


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
        f"variant {args.variant}: timestep {m.opt.timestep * 1e3:g} ms, {m.nbody - 6} rollers, mujoco {mujoco.__version__}"
    )
    kin = {v: kinematics_from_model(m) for v, m in models.items()}
    geo = kin["default"][1]
    print(
        f"effective rolling radius {np.mean(geo.rolling_radius):.5f} m, hull ripple {np.max(geo.hull_ripple) * 1e3:.2f} mm"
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
        print(
            f"{name:18s} {np.array2string(np.array(twist), precision=2):>22s} {np.array2string(r.measured, precision=4, suppress_small=True):>26s} "
            f"{ratio:>22s} {np.sum(r.transient_slip):13.4f} {np.sum(low.transient_slip):12.4f}"
        )
    r = drive_twist(models["default"], kin["default"][0], [0.0, 0.3, 0.0])
    print(
        f"strafe 0.3 m/s ride: height ripple {r.height_ripple * 1e3:.3f} mm, yaw-rate ripple {r.yaw_rate_ripple:.4f} rad/s"
    )


if __name__ == "__main__":
    main()
