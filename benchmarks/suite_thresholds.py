"""Returns of the fixed-q MPC, the zero action and a drive-away policy on every suite task.

Checks that each task's ``reward_threshold`` lies strictly between what the
project's MPC reaches (worst of the seeds) and what the zero action reaches
(best of the seeds). Every policy sees what the task's robot sees (``info["estimate"]``: the truth
only with ``feedback="truth"``). Run: ``python benchmarks/suite_thresholds.py [--seeds N] [--tasks a,b]``
(``--tasks sensing``: the sensing twins).
"""

from __future__ import annotations

import argparse
import sys

import gymnasium as gym
import numpy as np

import mecanum_sim  # noqa: F401  (registers the suite)
from controllers import MPCConfig, MPCController
from mecanum_sim.runs.runner import REFERENCE_MARGIN_STEPS
from mecanum_sim.task.suite import SENSING, TASKS


def episode_return(env, policy: str, seed: int) -> tuple[float, bool]:
    """Return and is_success of one episode of ``policy`` in {"mpc", "zero", "away"}."""
    base = env.unwrapped
    _, info = env.reset(seed=seed)
    mpc = None
    if policy == "mpc":
        mpc = MPCController(
            base.wheel_to_body, MPCConfig(control_period_s=base.control_period, weight_ratio_q=base.path.default_q)
        )
        mpc.reset(base.reference_samples(REFERENCE_MARGIN_STEPS))
    away = np.linalg.pinv(base.wheel_to_body)
    total, k = 0.0, 0
    while True:
        if policy == "mpc":
            action = mpc.step(k, info["estimate"]).u
        elif policy == "zero":
            action = np.zeros(base.robot.n_wheels)
        else:  # drive straight away from the reference at full speed
            d = info["estimate"][:2] - info["reference"][:2]
            c, s = np.cos(info["estimate"][2]), np.sin(info["estimate"][2])
            body = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], 0.0]) / (np.linalg.norm(d) + 1e-9)
            action = away @ body
            action = action * base.robot.wheel_speed_max / np.abs(action).max()
        _, reward, terminated, truncated, info = env.step(action)
        total += reward
        k += 1
        if terminated or truncated:
            return total, bool(info.get("is_success", False))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--tasks", default=",".join(TASKS))
    args = parser.parse_args(argv)
    bad = 0
    header = ("threshold", "mpc min", "mpc mean", "zero max", "away max", "mpc success")
    print(f"{'task':36s} " + " ".join(f"{h:>9s}" for h in header))
    for name in SENSING if args.tasks == "sensing" else args.tasks.split(","):
        task = TASKS[name]
        env = gym.make(task.env_id)
        res = {p: [episode_return(env, p, s) for s in range(args.seeds)] for p in ("mpc", "zero", "away")}
        mpc = np.array([r for r, _ in res["mpc"]])
        zero = max(r for r, _ in res["zero"])
        away = max(r for r, _ in res["away"])
        ok = task.reward_threshold is not None and mpc.min() > task.reward_threshold > zero
        bad += not ok
        succ = sum(s for _, s in res["mpc"])
        values = f"{mpc.min():9.2f} {mpc.mean():9.2f} {zero:9.2f} {away:9.2f} {succ:>5d}/{args.seeds:<5d}"
        print(f"{name:36s} {task.reward_threshold!s:>9s} {values}{'' if ok else '  <-- threshold not between'}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
