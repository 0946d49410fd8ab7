"""ANFIS training time and error, and the per-control-step evaluation cost, measured in one run.

Cases, all with the library's default settings:

* Jang's sinc example: z = sin(x)/x * sin(y)/y on an 11 x 11 grid over
  [-10, 10]^2, 4 MFs per input (16 rules), hybrid, 250 epochs.
  Target: RMSE <= 0.005 in <= 0.15 s.
* 64 rules: 2 inputs x 8 MFs, 2000 samples uniform over the paper's input
  ranges (dl in [0, 50], dphi in [-50, 50]), a smooth q-like target in
  (13, 50), hybrid, 150 epochs. Target: RMSE <= 1e-4 in <= 1 s.
* The same two trainings with ``direction="gradient"`` (MATLAB's plain
  normalised-gradient step instead of the default trust-region Gauss-Newton
  direction), once each, for reference (``--no-matlab`` skips them).
* Single-sample ``predict`` of the trained 64-rule system (what ANFIS-MPC
  pays each control step), and its ratio to the median MPC step on the
  circle if ``controllers.mpc.MPCController`` is importable.

If the optional peer package ``anfis-toolbox`` (import ``anfis_toolbox``) is
installed, it is trained on the same data with its defaults in the same run
and the time and error ratios are printed; it is never a dependency.

BLAS threads: on a machine whose 2 cores are shared, multi-threaded OpenBLAS
calls on these mid-size matrices were measured up to 20x slower than one
thread when the other core was busy, so unless OPENBLAS_NUM_THREADS is set the
benchmark sets it to 1 before numpy loads (``--blas-threads 0`` keeps the
library default). Wall and CPU times are both printed; a CPU time well below
the wall time means the machine was busy.

Run: ``python benchmarks/bench_anfis.py [--repeats 3] [--no-peer] [--no-matlab] [--blas-threads N]``
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path


def _parse() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=3, help="trainings per case; the median time is reported")
    parser.add_argument("--no-peer", action="store_true", help="skip the optional anfis-toolbox comparison")
    parser.add_argument("--no-matlab", action="store_true", help="skip the direction='gradient' reference runs")
    parser.add_argument(
        "--blas-threads", type=int, default=1, help="OPENBLAS_NUM_THREADS if unset (0: library default)"
    )
    return parser.parse_args()


ARGS = _parse()
if ARGS.blas_threads > 0 and "OPENBLAS_NUM_THREADS" not in os.environ:
    os.environ["OPENBLAS_NUM_THREADS"] = str(ARGS.blas_threads)

import time  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from controllers.anfis import ANFIS  # noqa: E402


def sinc_case() -> tuple[np.ndarray, np.ndarray]:
    g = np.linspace(-10.0, 10.0, 11)
    xx, yy = np.meshgrid(g, g, indexing="ij")
    X = np.column_stack([xx.ravel(), yy.ravel()])
    return X, np.sinc(X[:, 0] / np.pi) * np.sinc(X[:, 1] / np.pi)


def rules64_case() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(0.0, 50.0, 2000), rng.uniform(-50.0, 50.0, 2000)])
    dl, dphi = X[:, 0], X[:, 1]
    q = 13.0 + 37.0 / (1.0 + np.exp(-(dl - 20.0) / 8.0)) * (0.6 + 0.4 * np.cos(dphi / 30.0))
    return X, q


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((np.asarray(a) - b) ** 2)))


def train_ours(X, y, n_mfs, epochs, repeats, **fit_kwargs):
    walls, cpus = [], []
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        model = ANFIS.from_data(X, n_mfs)
        model.fit(X, y, epochs=epochs, **fit_kwargs)
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    return model, rmse(model.predict(X), y), float(np.median(walls)), float(np.median(cpus))


def train_peer(X, y, n_mfs, epochs):
    try:
        from anfis_toolbox import ANFISRegressor
    except ImportError:
        return None
    w0 = time.perf_counter()
    reg = ANFISRegressor(n_mfs=n_mfs, mf_type="bell", epochs=epochs, random_state=0)
    reg.fit(X, y)
    return rmse(reg.predict(X), y), time.perf_counter() - w0


def report(name, X, y, n_mfs, epochs, target_rmse, target_s, repeats, peer):
    model, err, wall, cpu = train_ours(X, y, n_mfs, epochs, repeats)
    ok = "OK" if err <= target_rmse and wall <= target_s else "MISSED"
    print(
        f"{name}: RMSE {err:.3g} (target <= {target_rmse:g}), training {wall:.3f} s wall / {cpu:.3f} s CPU "
        f"(target <= {target_s:g} s, median of {repeats}) -> {ok}"
    )
    if not ARGS.no_matlab:
        _, m_err, m_wall, m_cpu = train_ours(X, y, n_mfs, epochs, 1, direction="gradient")
        print(f"  direction='gradient' (MATLAB's step): RMSE {m_err:.3g} in {m_wall:.3f} s wall / {m_cpu:.3f} s CPU")
    if peer:
        res = train_peer(X, y, n_mfs, epochs)
        if res is None:
            print("  anfis-toolbox not installed: peer comparison skipped (pip install anfis-toolbox)")
        else:
            p_err, p_wall = res
            print(
                f"  anfis-toolbox (defaults, bell, {epochs} epochs): RMSE {p_err:.3g} in {p_wall:.3f} s -> "
                f"ours {p_wall / wall:.1f}x faster, RMSE ratio ours/peer {err / p_err:.3g}"
            )
    return model


def predict_cost(model: ANFIS, X: np.ndarray) -> float:
    xs = [np.asarray(x) for x in X[:200]]
    for x in xs:
        model.predict(x)
    times = []
    for _ in range(25):
        t0 = time.perf_counter()
        for x in xs:
            model.predict(x)
        times.append((time.perf_counter() - t0) / len(xs))
    return float(np.median(times))


def mpc_step_time() -> float | None:
    try:
        from controllers.mpc import MPCConfig, MPCController
        from mecanum_sim.physics.kinematics import ChassisKinematics, default_chassis_table, integrate_pose
    except ImportError:
        return None
    T, steps = 0.5, 60
    cfg = MPCConfig()
    w = 2 * np.pi / 30
    t = np.arange(steps + cfg.prediction_horizon + 1) * T
    ref = np.stack([2.5 * np.sin(w * t), 3.5 - 2.5 * np.cos(w * t), np.full_like(t, 0.5)], axis=1)
    M = ChassisKinematics.from_table(default_chassis_table()).body_from_wheel
    ctrl = MPCController(M, cfg)
    times = []
    for _ in range(3):
        ctrl.reset(ref)
        pose = np.zeros(3)
        for k in range(steps):
            t0 = time.perf_counter()
            u = ctrl.step(k, pose).u
            times.append(time.perf_counter() - t0)
            pose = integrate_pose(pose, M @ u, T)
    return float(np.median(times))


def main() -> None:
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', '(library default)')}")
    peer = not ARGS.no_peer
    report("sinc (16 rules, 121 samples, 250 epochs)", *sinc_case(), 4, 250, 0.005, 0.15, ARGS.repeats, peer)
    X64, y64 = rules64_case()
    model = report("64 rules (2000 samples, 150 epochs)", X64, y64, 8, 150, 1e-4, 1.0, ARGS.repeats, peer)
    per_call = predict_cost(model, X64)
    print(f"single-sample predict, 64 rules: {per_call * 1e6:.1f} us per control step")
    mpc = mpc_step_time()
    if mpc is None:
        print("MPC step: controllers.mpc.MPCController not importable, ratio skipped")
    else:
        print(
            f"MPC step (circle, default config, median): {mpc * 1e3:.3f} ms -> ANFIS evaluation = "
            f"{per_call / mpc:.1%} of it"
        )


if __name__ == "__main__":
    main()
