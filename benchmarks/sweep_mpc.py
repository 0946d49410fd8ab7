"""Sweep of the MPC parameters the paper leaves out (N_p, N_c, R, rho) on the ideal kinematic model.

For every combination: closed loop on Path I (circle, Eq. 33, q = 25) and
Path II (infinity, Eq. 34, q = 15) from the paper's start poses, 30 s at
T = 0.5 s, the plant being Eq. 8 integrated exactly over each period; once
undisturbed and once with the paper's push (a jump of 0.2 m / 0.1 m in X at
t = 10 s). Printed per path and combination:

* settle_s: time after which the distance error stays below 1 cm (no push);
* dl_pk_mm: peak distance error from t = 10 s on (no push) [mm];
* dphi_pk_mrad: peak heading error from t = 10 s on (no push) [mrad];
* rec_s: time after the push until the distance error stays below 1 cm;
* iae_push: integral of the distance error after the push [m s];
* iae_qlo/qhi: iae_push with q at the low / high end of the paper's ANFIS
  range (circle 13 / 50, infinity 9 / 15): how much room q has to act;
* step_ms: median / max wall time of one controller step [ms];
* it_max, fails: largest OSQP iteration count, failed solves.

Run: ``python benchmarks/sweep_mpc.py [--quick] [--markdown]``
"""

from __future__ import annotations

import argparse
import itertools
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from controllers import MPCConfig, MPCController  # noqa: E402
from mecanum_sim.physics.kinematics import ChassisKinematics, default_chassis_table, integrate_pose  # noqa: E402

T = 0.5
STEPS = 60
PUSH_STEP = 20  # t = 10 s
TOL_M = 0.01

from mecanum_sim.task.paths import get_path  # noqa: E402

PATHS = {
    name: (p.sample, list(p.start_pose), p.default_q, p.default_disturbance_m)
    for name, p in ((n, get_path(n)) for n in ("circle", "infinity"))
}
Q_RANGE = {"circle": (13.0, 50.0), "infinity": (9.0, 15.0)}


def rollout(M, cfg, path, push, q=None):
    fn, start, q_paper, push_m = PATHS[path]
    q = q_paper if q is None else q
    ref = fn(np.arange(STEPS + 60) * T)
    ctrl = MPCController(M, cfg)
    ctrl.reset(ref)
    pose = np.array(start, dtype=float)
    dl, dphi, us, times, iters, fails = [], [], [np.zeros(4)], [], [], 0
    for k in range(STEPS):
        r = ctrl.step(k, pose, q)
        times.append(r.step_time_s)
        iters.append(r.iterations)
        fails += not r.ok
        us.append(r.u)
        pose = integrate_pose(pose, M @ r.u, T)
        if push and k + 1 == PUSH_STEP:
            pose[0] += push_m
        e = pose - ref[k + 1]
        dl.append(np.hypot(e[0], e[1]))
        dphi.append(abs((e[2] + np.pi) % (2 * np.pi) - np.pi))
    return np.array(dl), np.array(dphi), np.array(us), np.array(times), max(iters), fails


def settle_time(dl, first=0):
    """Time [s] (from sample ``first``) after which dl stays below TOL_M; inf if never."""
    above = np.flatnonzero(dl[first:] >= TOL_M)
    if above.size == 0:
        return 0.0
    last = above[-1] + 1
    return (last + 1) * T if last < dl.size - first else np.inf


def evaluate(M, cfg, path):
    dl, dphi, us, times, it0, f0 = rollout(M, cfg, path, push=False)
    dlp, _, _, times_p, it1, f1 = rollout(M, cfg, path, push=True)
    iae_q = [float(np.sum(rollout(M, cfg, path, push=True, q=q)[0][PUSH_STEP - 1 :]) * T) for q in Q_RANGE[path]]
    settle = settle_time(dl)
    t = np.concatenate([times, times_p])
    return dict(
        settle_s=settle,
        dl_pk_mm=1e3 * dl[PUSH_STEP:].max(),
        dphi_pk_mrad=1e3 * dphi[PUSH_STEP:].max(),
        rec_s=settle_time(dlp, PUSH_STEP - 1),
        iae_push=float(np.sum(dlp[PUSH_STEP - 1 :]) * T),
        iae_q=iae_q,
        step_ms=(1e3 * np.median(t), 1e3 * t.max()),
        it_max=max(it0, it1),
        fails=f0 + f1,
    )


def fmt_row(params, res):
    return (
        f"| {params[0]:3d} | {params[1]:3d} | {params[2]:6g} | {params[3]:6g} | {res['settle_s']:5.1f} | "
        f"{res['dl_pk_mm']:8.3f} | {res['dphi_pk_mrad']:8.3f} | {res['rec_s']:5.1f} | {res['iae_push']:6.3f} | "
        f"{res['iae_q'][0]:6.3f} / {res['iae_q'][1]:6.3f} | {res['step_ms'][0]:5.3f} / {res['step_ms'][1]:5.3f} | "
        f"{res['it_max']:5d} | {res['fails']} |"
    )


HEADER = (
    "| N_p | N_c | R | rho | settle_s | dl_pk_mm | dphi_pk_mrad | rec_s | iae_push | iae_qlo / qhi | step_ms med / "
    "max | it_max | fails |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|---|---|"
)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="only vary one parameter at a time around the defaults")
    parser.add_argument("--np", dest="nps", type=int, nargs="*", default=[5, 8, 10, 15, 20])
    parser.add_argument("--nc", dest="ncs", type=int, nargs="*", default=[2, 3, 4, 6])
    parser.add_argument("--r", dest="rs", type=float, nargs="*", default=[0.01, 0.1, 1.0, 10.0])
    parser.add_argument("--rho", dest="rhos", type=float, nargs="*", default=[0.0, 100.0, 1e4])
    args = parser.parse_args(argv)
    base = MPCConfig()
    d = (base.prediction_horizon, base.control_horizon, base.input_rate_weight, base.slack_weight_rho)
    if args.quick:
        grid = {d}
        grid |= {(n, d[1], d[2], d[3]) for n in args.nps}
        grid |= {(d[0], n, d[2], d[3]) for n in args.ncs}
        grid |= {(d[0], d[1], r, d[3]) for r in args.rs}
        grid |= {(d[0], d[1], d[2], r) for r in args.rhos}
        grid = sorted(grid)
    else:
        grid = list(itertools.product(args.nps, args.ncs, args.rs, args.rhos))
    M = ChassisKinematics.from_table(default_chassis_table()).body_from_wheel
    print(f"defaults: N_p={d[0]} N_c={d[1]} R={d[2]:g} rho={d[3]:g}")
    for path in PATHS:
        print(f"\n{path} (q = {PATHS[path][2]:g}, push {PATHS[path][3]} m in X at 10 s)\n")
        print(HEADER)
        for params in grid:
            if params[1] >= params[0]:
                continue
            cfg = replace(
                base,
                prediction_horizon=params[0],
                control_horizon=params[1],
                input_rate_weight=params[2],
                slack_weight_rho=params[3],
            )
            print(fmt_row(params, evaluate(M, cfg, path)), flush=True)


if __name__ == "__main__":
    main()
