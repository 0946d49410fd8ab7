"""Cost of one MPC step against the bare OSQP update+solve of the same QP, measured in one run.

Closed loop on the ideal kinematic model (paper Eq. 8 integrated exactly over
each period) along Path I (circle, Eq. 33) and Path II (infinity, Eq. 34) from
the paper's start poses records the measured poses; the timed part then
replays them: ``MPCController.step`` (QP values from the tables + update +
solve + projection + report) versus a second OSQP object, set up exactly as
the controller's (by a twin controller's constructor and ``reset``), that only
gets ``update(q, l, u, Px, Ax)`` + ``warm_start(x, y)`` + ``solve()`` with the
values and the warm start the controller used (``qp_matrices`` and
``snapshot`` during the recording): the same QPs from the same starting
points, so the same ADMM iterations (counts printed to show it). Each round
times one replay of each side, in rotating order, so both see the same
machine load; a warm-up round is dropped. Printed: the medians over rounds of
the per-round median times, the median (and quartiles) of the per-round
ratios step / bare, which pairs the two sides measured moments apart and is
the headline, and for comparison the ratios of the medians of medians and of
the pooled medians. Also timed, for reference: a bare solve without the
``warm_start`` call, which starts from OSQP's own last iterate (a different
z, so a different number of iterations). Targets: step <= 2x bare, step
< 1 ms at the default horizons.

Run: ``python benchmarks/bench_mpc.py [--rounds 50] [--np 10 --nc 4]``
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import osqp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from controllers import MPCConfig, MPCController  # noqa: E402
from mecanum_sim.physics.kinematics import ChassisKinematics, default_chassis_table, integrate_pose  # noqa: E402

T = 0.5
STEPS = 60  # 30 s at T = 0.5 s

from mecanum_sim.task.paths import get_path  # noqa: E402

PATHS = {name: (get_path(name).sample, list(get_path(name).start_pose)) for name in ("circle", "infinity")}


def record(M, cfg, path):
    """Closed loop once: the measured pose of every step and the QP the controller built for it."""
    fn, start = PATHS[path]
    ref = fn(np.arange(STEPS + cfg.prediction_horizon + 1) * T)
    ctrl = MPCController(M, cfg)
    ctrl.reset(ref)
    pose = np.array(start, dtype=float)
    poses, qps = [], []
    for k in range(STEPS):
        poses.append(pose.copy())
        qp = ctrl.qp_matrices(k, pose)
        state = ctrl.snapshot()
        qp["x0"], qp["y0"] = state.x, state.y  # the warm start the step will use
        qps.append(qp)
        pose = integrate_pose(pose, M @ ctrl.step(k, pose).u, T)
    return ref, poses, qps


def time_controller(M, cfg, ref, poses):
    """Wall time of every ``step`` of one replay [s], and the OSQP iteration counts.

    A new controller per replay, as in :func:`record`: OSQP's re-scaling keeps a rounding-level
    memory of earlier solves, so a reused one would drift from the recorded QPs by ~1e-15 and
    occasionally stop at a different termination check than the bare solve of them.
    """
    ctrl = MPCController(M, cfg)
    ctrl.reset(ref)
    out = np.empty(len(poses))
    iters = np.empty(len(poses), dtype=int)
    for k, pose in enumerate(poses):
        t0 = time.perf_counter()
        r = ctrl.step(k, pose)
        out[k] = time.perf_counter() - t0
        iters[k] = r.iterations
    return out, iters


def time_bare(solver, qps, warm=True):
    """Wall time of ``update`` (+ ``warm_start``) + ``solve`` of the same QPs on ``solver`` [s] and the iterations.

    With ``warm`` the solver is warm-started from the same point as the controller's step
    (its stored last solution), so both run the same ADMM iterations; without it, OSQP
    starts from its own last iterate, which differs from the controller's in z and takes
    different (here more) iterations.
    """
    out = np.empty(len(qps))
    iters = np.empty(len(qps), dtype=int)
    for k, qp in enumerate(qps):
        t0 = time.perf_counter()
        solver.update(q=qp["q"], l=qp["l"], u=qp["u"], Px=qp["P"].data, Ax=qp["A"].data)
        if warm:
            solver.warm_start(x=qp["x0"], y=qp["y0"])
        res = solver.solve(raise_error=False)
        out[k] = time.perf_counter() - t0
        iters[k] = res.info.iter
    return out, iters


def bare_solver(M, cfg, ref):
    """An OSQP object in the state the controller's is in after ``reset(ref)``: set up by a
    second controller's constructor (same pattern, settings and initial values) and reset
    (ADMM step size back to its initial value). Only the OSQP calls are timed."""
    twin = MPCController(M, cfg)
    twin.reset(ref)
    return twin.solver


def own_solver(cfg, qps):
    """A fresh OSQP object set up with the first QP (the baseline without the controller's warm start)."""
    solver = osqp.OSQP()
    first = qps[0]
    # Copies: OSQP's wrapper keeps the matrices it was set up with and later assigns every
    # update's values array to them, which would rewrite the recorded first QP.
    P, A = first["P"].copy(), first["A"].copy()
    solver.setup(P, first["q"].copy(), A, first["l"].copy(), first["u"].copy(), **cfg.osqp_settings())
    return solver


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=50)
    parser.add_argument("--np", dest="n_p", type=int, default=None, help="prediction horizon (default: MPCConfig's)")
    parser.add_argument("--nc", dest="n_c", type=int, default=None, help="control horizon (default: MPCConfig's)")
    args = parser.parse_args(argv)
    cfg = MPCConfig()
    if args.n_p is not None or args.n_c is not None:
        cfg = replace(
            cfg, prediction_horizon=args.n_p or cfg.prediction_horizon, control_horizon=args.n_c or cfg.control_horizon
        )
    M = ChassisKinematics.from_table(default_chassis_table()).body_from_wheel
    print(f"N_p={cfg.prediction_horizon} N_c={cfg.control_horizon} rounds={args.rounds}, {STEPS} steps per path")
    recorded = {path: record(M, cfg, path) for path in PATHS}
    sides = ("step", "bare", "bare_own")  # bare_own: no warm_start call, OSQP's own last iterate
    times = {path: {side: [] for side in sides} for path in PATHS}
    iters = {}
    for rnd in range(1 + args.rounds):  # round 0 warms up (caches, lazy imports) and is not counted
        for path in PATHS:
            ref, poses, qps = recorded[path]
            runs = {
                "step": lambda ref=ref, poses=poses: time_controller(M, cfg, ref, poses),
                "bare": lambda ref=ref, qps=qps: time_bare(bare_solver(M, cfg, ref), qps),
                "bare_own": lambda qps=qps: time_bare(own_solver(cfg, qps), qps, warm=False),
            }
            # Rotate the order so no side always runs right after the same other one.
            order = sides[rnd % 3 :] + sides[: rnd % 3]
            if (rnd // 3) % 2:
                order = order[::-1]
            for side in order:
                t, it = runs[side]()
                if rnd:
                    times[path][side].append(t)
                iters[path, side] = it
    for path in PATHS:
        report(path, times[path], {side: iters[path, side] for side in sides}, M, cfg, recorded[path][0])


def report(path: str, times: dict, it: dict, M: np.ndarray, cfg: MPCConfig, ref: np.ndarray) -> None:
    """Print one path's step and bare-solver times, their ratios, iterations and the reset time."""
    arr = {side: np.array(t) for side, t in times.items()}  # (rounds, STEPS)
    per_round = {side: np.median(a, axis=1) for side, a in arr.items()}
    mm = {side: float(np.median(v)) for side, v in per_round.items()}  # median of per-round medians
    pooled = {side: float(np.median(a)) for side, a in arr.items()}
    round_ratio = per_round["step"] / per_round["bare"]
    q25, q50, q75 = np.percentile(round_ratio, [25, 50, 75])
    resets = []
    ctrl = MPCController(M, cfg)
    for _ in range(5):
        t0 = time.perf_counter()
        ctrl.reset(ref)
        resets.append(time.perf_counter() - t0)
    same_iters = "identical" if np.array_equal(it["step"], it["bare"]) else "DIFFERENT"
    print(
        f"{path:9s} step {mm['step'] * 1e3:.3f} ms | bare OSQP update+warm_start+solve {mm['bare'] * 1e3:.3f} ms "
        f"(medians of per-round medians) | ratio {q50:.2f} (median of per-round ratios; target <= 2, step < 1 ms)\n"
        f"{'':9s} ratio of the medians of medians {mm['step'] / mm['bare']:.2f}, of the pooled medians "
        f"{pooled['step'] / pooled['bare']:.2f} (step {pooled['step'] * 1e3:.3f} / bare "
        f"{pooled['bare'] * 1e3:.3f} ms) | "
        f"per-round ratio quartiles {q25:.2f} / {q75:.2f}\n"
        f"{'':9s} ADMM iterations per solve: step {it['step'].mean():.1f}, bare {it['bare'].mean():.1f} "
        f"({same_iters}) | "
        f"without warm_start (OSQP's own iterate): {mm['bare_own'] * 1e3:.3f} ms, "
        f"{it['bare_own'].mean():.1f} iterations | reset {np.median(resets) * 1e3:.2f} ms"
    )


if __name__ == "__main__":
    main()
