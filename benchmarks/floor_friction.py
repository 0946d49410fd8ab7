"""How far the chassis sinks into the floor against the floor's friction: the basis of FLOOR_FRICTION_RANGE.

For each friction coefficient the default scene is compiled with that floor
(bypassing the env's range check), the chassis is driven by pseudo-random
wheel commands for 6 s, and the lowest height of P is compared with its start
height. Above ~2 the soft contacts let the chassis sink ever deeper.

Run: python benchmarks/floor_friction.py
"""

from __future__ import annotations

import mujoco
import numpy as np

from mecanum_sim.physics.model import FLOOR_FRICTION_RANGE, ChassisIndex, load_model


def sink_mm(friction: float, seconds: float = 6.0, seed: int = 0) -> float:
    """Largest drop of P below its start height [mm] under random commands on a floor of ``friction``."""
    model = load_model()
    model.geom_friction[model.geom("floor").id, 0] = friction
    data, index = mujoco.MjData(model), ChassisIndex(model)
    mujoco.mj_forward(model, data)
    z0 = float(data.qpos[index.qpos + 2])
    rng = np.random.default_rng(seed)
    lowest = z0
    hold = int(round(0.5 / model.opt.timestep))
    for k in range(int(round(seconds / model.opt.timestep))):
        if k % hold == 0:
            data.ctrl[index.actuators] = rng.uniform(index.ctrl_range[:, 0], index.ctrl_range[:, 1])
        mujoco.mj_step(model, data)
        lowest = min(lowest, float(data.qpos[index.qpos + 2]))
    return 1e3 * (z0 - lowest)


def main() -> None:
    print(f"valid range FLOOR_FRICTION_RANGE = {FLOOR_FRICTION_RANGE}")
    for friction in (0.02, 0.3, 1.0, 2.0, 3.0, 5.0, 10.0):
        print(f"friction {friction:5.2f}: chassis sinks up to {sink_mm(friction):6.2f} mm below its start height")


if __name__ == "__main__":
    main()
