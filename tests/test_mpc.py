"""Tests of controllers.mpc: QP correctness, closed loop on the ideal model, limits, failures, API errors.

The reference arrays come straight from the paper's Eqs. 33/34 so these tests
do not depend on ``mecanum_sim.task.paths``; the plant is the ideal kinematic model
(Eq. 8 with constant wheel speeds over a period, integrated exactly on SE(2)).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import osqp
import pytest

from controllers import ControllerConfigError, ControllerError, MPCConfig, MPCController
from mecanum_sim.physics.kinematics import ChassisKinematics, default_chassis_table, integrate_pose, paper_table

T = 0.5
STEPS = 60  # the paper's 30 s runs
TOL = 1e-9  # float rounding of the projection onto the limits
# Polishing gives the exact active-set solution (plain ADMM at eps 1e-10 still differed by ~3e-7).
ACCURATE = dict(eps_abs=1e-10, eps_rel=1e-10, max_iter=200000, polish=True)


def circle(t):
    """Path I, Eq. 33."""
    w = 2 * np.pi / 30
    return np.stack([2.5 * np.sin(w * t), 3.5 - 2.5 * np.cos(w * t), np.full_like(t, 0.5)], axis=1)


def infinity(t):
    """Path II, Eq. 34."""
    w = 2 * np.pi / 30
    return np.stack([1.1 + 0.7 * np.sin(w * t), 0.9 + 0.7 * np.sin(2 * w * t), np.full_like(t, 0.5)], axis=1)


PATHS = {"circle": (circle, [0.0, 0.0, 0.0]), "infinity": (infinity, [1.1, 0.6, 0.0])}


def wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def rot(phi):
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def M():
    return ChassisKinematics.from_table(default_chassis_table()).body_from_wheel


def reference(path, extra=20):
    return PATHS[path][0](np.arange(STEPS + extra) * T)


def closed_loop(M, cfg, path, start=None, q=None):
    ref = reference(path)
    ctrl = MPCController(M, cfg)
    ctrl.reset(ref)
    pose = np.array(PATHS[path][1] if start is None else start, dtype=float)
    dl, us, steps = [], [np.zeros(4)], []
    for k in range(STEPS):
        r = ctrl.step(k, pose, q)
        pose = integrate_pose(pose, M @ r.u, T)
        dl.append(math.hypot(*(pose[:2] - ref[k + 1, :2])))
        us.append(r.u)
        steps.append(r)
    return np.array(dl), np.array(us), steps


def chord_input(M, ref, k):
    d = ref[k + 1] - ref[k]
    d[2] = wrap(d[2])
    return np.linalg.pinv(M) @ rot(ref[k, 2]) @ d / T


def independent_qp(M, cfg, ref, k, pose, u_prev, q):
    """The condensed QP written out directly from Eqs. 10-21 with plain loops (time selection, LTV)."""
    Np, Nc = cfg.prediction_horizon, cfg.control_horizon
    K = ref.shape[0]
    nu = 4 * Nc

    def ur(l):
        return chord_input(M, ref, l) if l < K - 1 else np.zeros(4)

    def clamp(l):
        return min(max(l, 0), K - 1)

    def predict(dU):
        dU = dU.reshape(Nc, 4)
        e = pose - ref[k]
        e[2] = wrap(e[2])
        uhat = u_prev - ur(max(k - 1, 0))
        out = []
        for i in range(Np):
            s = clamp(k + i)
            if i < Nc:
                uhat = uhat + dU[i]
            v = M @ ur(s)
            c, sn = np.cos(ref[s, 2]), np.sin(ref[s, 2])
            A = np.zeros((3, 3))
            A[:, 2] = [-sn * v[0] - c * v[1], c * v[0] - sn * v[1], 0.0]
            B = rot(ref[s, 2]).T @ M
            e = (np.eye(3) + T * A) @ e + T * B @ uhat
            out.append(e)
        return np.concatenate(out)

    e0 = predict(np.zeros(nu))
    theta = np.stack([predict(np.eye(nu)[c]) - e0 for c in range(nu)], axis=1)
    Q = np.diag(np.tile([q, q, 1.0], Np))
    H = np.zeros((nu + 1, nu + 1))
    H[:nu, :nu] = theta.T @ Q @ theta + cfg.input_rate_weight * np.eye(nu)
    H[nu, nu] = cfg.slack_weight_rho
    g = np.concatenate([theta.T @ Q @ e0, [0.0]])
    rows, lo, hi = [], [], []
    u_before = u_prev
    for i in range(Nc):  # applied input u_i = u_prev + sum of applied increments
        gamma = np.zeros(nu + 1)
        for l in range(i + 1):
            gamma[4 * l : 4 * l + 4] = 1.0
        for w in range(4):
            row = np.zeros(nu + 1)
            row[4 * np.arange(i + 1) + w] = 1.0
            base = u_prev[w] - ur(max(k - 1, 0))[w] + ur(clamp(k + i))[w]
            rows.append(row), lo.append(-cfg.u_max - base), hi.append(cfg.u_max - base)
            rate = np.zeros(nu + 1)
            rate[4 * i + w] = 1.0
            shift = ur(clamp(k + i))[w] - ur(clamp(k + i - 1) if i else max(k - 1, 0))[w]
            rows.append(rate), lo.append(-cfg.du_max - shift), hi.append(cfg.du_max - shift)
    del u_before
    assert np.max(np.abs(e0)) < cfg.slack_max  # margin c is 0 for these states
    for r in range(3 * Np):
        if r % 3 == 2:
            continue
        for sgn in (-1.0, 1.0):  # |e| <= eps  <=>  e - eps <= 0 and e + eps >= 0
            row = np.concatenate([theta[r], [sgn]])
            rows.append(row)
            lo.append(-np.inf if sgn < 0 else -e0[r])
            hi.append(-e0[r] if sgn < 0 else np.inf)
    rows.append(np.eye(nu + 1)[nu]), lo.append(0.0), hi.append(cfg.slack_max)
    import scipy.sparse as sp

    solver = osqp.OSQP()
    solver.setup(
        sp.csc_matrix(np.triu(H)),
        g,
        sp.csc_matrix(np.array(rows)),
        np.array(lo),
        np.array(hi),
        verbose=False,
        eps_abs=1e-10,
        eps_rel=1e-10,
        max_iter=200000,
        polishing=True,
    )
    res = solver.solve(raise_error=False)
    assert res.info.status_val == osqp.SolverStatus.OSQP_SOLVED
    dU = res.x[:nu].reshape(Nc, 4)
    planned = []
    uhat = u_prev - ur(max(k - 1, 0))
    for i in range(Nc):
        uhat = uhat + dU[i]
        planned.append(uhat + ur(clamp(k + i)))
    return np.array(planned), res.x[-1]


def test_qp_matches_independent_construction(M):
    """The tabulated, condensed QP equals one written out loop by loop from the equations."""
    cfg = MPCConfig(**ACCURATE)
    rng = np.random.default_rng(3)
    for path in PATHS:
        ref = reference(path)
        ctrl = MPCController(M, cfg)
        ctrl.reset(ref)
        for _ in range(6):
            k = int(rng.integers(0, ref.shape[0]))
            pose = ref[k] + rng.normal(0, [0.3, 0.3, 0.4])
            q = float(rng.uniform(1, 60))
            u_prev = ctrl.previous_input
            planned, slack = independent_qp(M, cfg, ref, k, pose, u_prev, q)
            r = ctrl.step(k, pose, q)
            assert r.ok, r.status
            np.testing.assert_allclose(r.planned_inputs, planned, atol=1e-8)
            assert abs(r.slack - slack) < 1e-8


def test_updated_qp_equals_freshly_built(M):
    """After many value updates OSQP solves the same problem as a fresh setup of the same data."""
    cfg = MPCConfig(**ACCURATE)
    rng = np.random.default_rng(7)
    ref = reference("circle")
    ctrl = MPCController(M, cfg)
    ctrl.reset(ref)
    for _ in range(15):
        k = int(rng.integers(0, ref.shape[0]))
        pose = ref[k] + rng.normal(0, [0.5, 0.5, 0.6])
        q = float(rng.uniform(0.5, 80))
        qp = ctrl.qp_matrices(k, pose, q)
        fresh = osqp.OSQP()
        fresh.setup(qp["P"], qp["q"], qp["A"], qp["l"], qp["u"], **cfg.osqp_settings())
        x = fresh.solve(raise_error=False).x.copy()
        r = ctrl.step(k, pose, q)
        assert r.ok, r.status
        np.testing.assert_allclose(r.increments.ravel(), x[:-1], atol=1e-9)
        assert abs(r.slack - x[-1]) < 1e-9


@pytest.mark.parametrize("table", ["mecanum", "paper_omni"])
@pytest.mark.parametrize("path", list(PATHS))
def test_closed_loop_converges_within_limits(path, table):
    M = ChassisKinematics.from_table(default_chassis_table() if table == "mecanum" else paper_table()).body_from_wheel
    dl, us, steps = closed_loop(M, MPCConfig(), path)
    assert all(s.ok for s in steps), [s.status for s in steps if not s.ok]
    # Measured with the defaults: peak after 10 s is ~2e-5 m (circle), ~1e-6 m (infinity).
    assert dl[20:].max() < 1e-3
    assert np.abs(us).max() <= 7.0 + TOL
    assert np.abs(np.diff(us, axis=0)).max() <= 3.0 + TOL


def test_zero_error_stays_zero(M):
    ref = reference("circle")
    ctrl = MPCController(M)
    ctrl.reset(ref, initial_input=chord_input(M, ref, 0))
    pose = ref[0].copy()
    worst = 0.0
    for k in range(STEPS):
        r = ctrl.step(k, pose)
        pose = integrate_pose(pose, M @ r.u, T)
        worst = max(worst, float(np.max(np.abs(pose - ref[k + 1]))))
    assert worst < 1e-4


def test_heading_wrap_takes_short_way(M):
    ref = np.tile([0.0, 0.0, np.pi - 0.05], (40, 1))
    ctrl = MPCController(M)
    ctrl.reset(ref)
    pose = np.array([0.0, 0.0, -np.pi + 0.05])  # 0.1 rad past the reference, across the cut
    r = ctrl.step(0, pose)
    assert (M @ r.u)[2] < 0.0  # turns back by 0.1 rad, not forward by 2 pi - 0.1
    for k in range(1, 20):
        pose = integrate_pose(pose, M @ r.u, T)
        r = ctrl.step(k, pose)
    assert abs(wrap(pose[2] - ref[0, 2])) < 1e-3
    assert abs(pose[2] - (-np.pi + 0.05)) < 0.2  # never went the long way round


def test_forced_solver_failure_holds_previous_input(M):
    ctrl = MPCController(M, MPCConfig(max_iter=1))
    u0 = np.array([1.0, -2.0, 0.5, 3.0])
    ctrl.reset(reference("circle"), initial_input=u0)
    for k in range(3):
        r = ctrl.step(k, [0.3, 0.1, 0.2])
        assert not r.ok
        assert "max" in r.status.lower()
        np.testing.assert_array_equal(r.u, u0)
        assert np.all(np.isfinite(r.predicted_poses)) and r.predicted_poses.shape == (ctrl.config.prediction_horizon, 3)


def test_solver_exception_and_nan_solution_are_handled(M):
    ctrl = MPCController(M)
    ctrl.reset(reference("circle"))
    ok = ctrl.step(0, [0.0, 0.0, 0.0])
    assert ok.ok

    def boom(**_):
        raise RuntimeError("boom")

    real_solve = ctrl.solver.solve
    ctrl.solver.solve = boom
    r = ctrl.step(1, [0.0, 0.1, 0.0])
    assert not r.ok and "boom" in r.status
    np.testing.assert_array_equal(r.u, ok.u)

    def nan_solve(**kw):
        res = real_solve(**kw)
        return SimpleNamespace(x=np.full_like(res.x, np.nan), y=res.y, info=res.info)

    ctrl.solver.solve = nan_solve
    r = ctrl.step(2, [0.0, 0.1, 0.0])
    assert not r.ok and "non-finite" in r.status
    np.testing.assert_array_equal(r.u, ok.u)
    ctrl.solver.solve = real_solve
    assert ctrl.step(3, [0.0, 0.1, 0.0]).ok

    def inf_solve(**kw):  # one infinite entry among finite ones (the finiteness check is a sum first)
        res = real_solve(**kw)
        x = res.x.copy()
        x[1] = np.inf
        return SimpleNamespace(x=x, y=res.y, info=res.info)

    ctrl.solver.solve = inf_solve
    held = ctrl.previous_input
    r = ctrl.step(4, [0.0, 0.1, 0.0])
    assert not r.ok and "non-finite" in r.status
    np.testing.assert_array_equal(r.u, held)
    ctrl.solver.solve = real_solve


def test_bad_input_raises(M):
    ctrl = MPCController(M)
    with pytest.raises(ControllerError, match="before reset"):
        ctrl.step(0, [0, 0, 0])
    ref = reference("circle")
    ctrl.reset(ref)
    for pose in (
        [0.0, 0.0],
        [0.0, np.nan, 0.0],
        [[0, 0, 0]],
        np.array([np.inf, -np.inf, 0.0]),
        np.array([0, 0, np.inf], np.float32),
    ):
        with pytest.raises(ControllerError, match="pose"):
            ctrl.step(0, pose)
    for k in (-1, ref.shape[0], 1.5, True):
        with pytest.raises(ControllerError, match="outside the reference"):
            ctrl.step(k, [0, 0, 0])
    for q in (0.0, -1.0, np.nan, np.inf, "25"):
        with pytest.raises(ControllerError, match="weight ratio q"):
            ctrl.step(0, [0, 0, 0], q)
    with pytest.raises(ControllerConfigError, match="row 3"):
        bad = ref.copy()
        bad[3, 1] = np.inf
        ctrl.reset(bad)
    with pytest.raises(ControllerConfigError, match="initial_input"):
        ctrl.reset(ref, initial_input=[8.0, 0, 0, 0])
    with pytest.raises(ControllerConfigError, match="3 x n matrix"):
        MPCController(np.zeros((4, 3)))
    with pytest.raises(ControllerConfigError, match="rank 3"):
        MPCController(np.zeros((3, 4)))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(prediction_horizon=4, control_horizon=4), "greater than control_horizon"),
        (dict(control_horizon=0), "control_horizon must be an integer >= 1"),
        (dict(reference_selection="closest"), "Available: time, nearest"),
        (dict(u_max=0.0), "u_max must be a positive"),
        (dict(du_max=-1.0), "du_max"),
        (dict(slack_weight_rho=-1.0), r"slack_weight_rho must be a finite number in \[0, 1e\+06\]"),
        (dict(control_period_s=float("nan")), "control_period_s"),
        (dict(time_varying="yes"), "True or False"),
        (dict(max_iter=0), "max_iter"),
        # An absurd QP is refused up front (today's failures: MemoryError at 1e5, OSQPException at 1e6).
        (
            dict(prediction_horizon=100_000),
            r"prediction_horizon must be an integer in \[2, 200\] \(memory of the dense",
        ),
        (dict(prediction_horizon=1_000_000), r"prediction_horizon must be an integer in \[2, 200\]"),
        (dict(prediction_horizon=300, control_horizon=60), r"control_horizon must be an integer in \[1, 50\]"),
        # Cost weights outside the range where OSQP's factorisation is sound (q = 1e300 broke it and printed).
        (dict(weight_ratio_q=1e300), r"weight_ratio_q must be a finite number in \[1e-06, 1e\+06\], got 1e\+300"),
        (dict(weight_ratio_q=1e-9), r"weight_ratio_q must be a finite number in \[1e-06, 1e\+06\]"),
        (dict(input_rate_weight=1e7), r"input_rate_weight must be a finite number in \[0, 1e\+06\]"),
        (dict(slack_weight_rho=float("inf")), r"slack_weight_rho must be a finite number in \[0, 1e\+06\]"),
        (dict(admm_rho=1e9), r"admm_rho must be a finite number in \[1e-06, 1e\+06\]"),
    ],
)
def test_config_validation(kwargs, match):
    with pytest.raises(ControllerConfigError, match=match):
        MPCConfig(**kwargs)


@pytest.mark.parametrize("q", [1e300, 1e7, 1e-7])
def test_step_refuses_q_outside_the_weight_range(M, q):
    ctrl = MPCController(M)
    ctrl.reset(reference("circle"))
    with pytest.raises(ControllerError, match=r"weight ratio q must be a finite number in \[1e-06, 1e\+06\]"):
        ctrl.step(0, [0.0, 0.0, 0.0], q)


def test_reference_needing_too_much_table_memory_is_refused(M):
    ctrl = MPCController(M, MPCConfig(prediction_horizon=200, control_horizon=50))
    with pytest.raises(ControllerConfigError, match=r"needs ~\d+ MiB of MPC tables .* at most 1024 MiB"):
        ctrl.reset(reference("circle", extra=200))


def test_table_memory_estimate_bounds_the_tables(M):
    from controllers.mpc.tables import table_bytes

    for cfg in (MPCConfig(), MPCConfig(prediction_horizon=40, control_horizon=6), MPCConfig(time_varying=False)):
        ctrl = MPCController(M, cfg)
        ref = reference("infinity")
        ctrl.reset(ref)
        kept = sum(v.nbytes for v in vars(ctrl._tables).values() if isinstance(v, np.ndarray))
        assert kept <= table_bytes(ref.shape[0], ctrl._layout, cfg.prediction_horizon) <= 2 * kept


@pytest.mark.parametrize(
    "cfg, q",
    [
        (MPCConfig(polish=True), 1e6),  # polishing with no active constraint: OSQP prints "Polishing not needed"
        (MPCConfig(input_rate_weight=0.0, slack_weight_rho=1e6), 1e-6),
        (MPCConfig(input_rate_weight=1e6, slack_weight_rho=1e6, polish=True), 1e6),
    ],
)
def test_osqp_never_writes_to_stdout(M, capfd, cfg, q):
    """Extreme-but-valid weights and polishing: not one byte on fd 1 or sys.stdout, from any OSQP call."""
    ctrl = MPCController(M, cfg)
    ctrl.reset(reference("circle"))
    pose = np.array(PATHS["circle"][1])
    for k in range(12):
        snap = ctrl.snapshot()
        r = ctrl.step(k, pose, q)
        ctrl.restore(snap)
        r = ctrl.step(k, pose, q)
        pose = integrate_pose(pose, M @ r.u, T)
    ctrl.reset(reference("circle"))
    out, _ = capfd.readouterr()
    assert out == ""


def _solver_that_prints(ctrl, text, **info):
    """Make the controller's OSQP print ``text`` during the solve and report ``info`` over its real result."""
    real_solve = ctrl.solver.solve

    def solve(**kw):
        print(text)
        res = real_solve(**kw)
        return SimpleNamespace(x=res.x, y=res.y, info=SimpleNamespace(**{**vars(res.info), **info}))

    ctrl.solver.solve = solve


def test_a_failed_step_reports_what_osqp_printed(M, capfd):
    ctrl = MPCController(M)
    ctrl.reset(reference("circle"))
    _solver_that_prints(
        ctrl,
        "ERROR in osqp_update_data_mat: new KKT matrix is not quasidefinite",
        status_val=osqp.SolverStatus.OSQP_MAX_ITER_REACHED,
        status="maximum iterations reached",
    )
    r = ctrl.step(0, [0.0, 0.0, 0.0])
    assert not r.ok and r.status == (
        "OSQP: maximum iterations reached (OSQP printed: ERROR in osqp_update_data_mat: "
        "new KKT matrix is not quasidefinite)"
    )
    assert capfd.readouterr().out == ""


def test_ctrl_c_during_a_solve_is_not_swallowed(M, capfd):
    """OSQP catches SIGINT, prints "Solver interrupted" and returns: the step raises KeyboardInterrupt instead."""
    ctrl = MPCController(M)
    ctrl.reset(reference("circle"))
    _solver_that_prints(ctrl, "Solver interrupted", status_val=osqp.SolverStatus.OSQP_SIGINT)
    with pytest.raises(KeyboardInterrupt):
        ctrl.step(0, [0.0, 0.0, 0.0])
    assert capfd.readouterr().out == ""


def test_step_accepts_any_numeric_pose_and_q(M):
    """The hot path's type shortcuts give the same step for lists, ints, float32 and numpy scalars."""
    ref = reference("circle")
    results = []
    for pose, q in (
        ([0.0, 0.0, 0.0], 25.0),
        ([0, 0, 0], 25),
        (np.zeros(3, np.float32), np.float64(25.0)),
        (np.zeros(3), None),
    ):
        ctrl = MPCController(M)
        ctrl.reset(ref)
        r = ctrl.step(np.int64(0), pose, q)
        assert r.ok and r.q == 25.0 and type(r.q) is float
        results.append(r.u)
    for u in results[1:]:
        np.testing.assert_array_equal(u, results[0])


def test_reports_and_qp_matrices_do_not_alias_step_buffers(M):
    """Every step report and qp_matrices() result owns its arrays (the step fills preallocated buffers)."""
    ref = reference("infinity")
    ctrl = MPCController(M)
    ctrl.reset(ref)
    pose = np.array(PATHS["infinity"][1])
    qp = ctrl.qp_matrices(0, pose)
    kept_qp = {name: (v.toarray() if hasattr(v, "toarray") else v.copy()) for name, v in qp.items()}
    reports, kept = [], []
    for k in range(6):
        r = ctrl.step(k, pose, 10.0 + k)
        reports.append(r)
        kept.append([a.copy() for a in (r.u, r.du, r.predicted_poses, r.planned_inputs, r.increments)])
        pose = integrate_pose(pose, M @ r.u, T)
    for r, arrays in zip(reports, kept):
        for a, b in zip((r.u, r.du, r.predicted_poses, r.planned_inputs, r.increments), arrays):
            np.testing.assert_array_equal(a, b)
    for name, v in qp.items():
        np.testing.assert_array_equal(v.toarray() if hasattr(v, "toarray") else v, kept_qp[name])
    r = reports[-1]
    r.u[:] = 99.0  # a caller editing a report must not change the controller's state
    assert np.abs(ctrl.previous_input).max() <= 7.0


def test_q_changes_every_step_without_rebuild(M):
    ref = reference("circle")
    ctrl = MPCController(M)
    ctrl.reset(ref)
    solver = ctrl.solver
    pose = np.array(PATHS["circle"][1])
    qs = [13.0, 50.0, 1.0, 25.0, 200.0, 9.0] * 3
    for k, q in enumerate(qs):
        r = ctrl.step(k, pose, q)
        assert r.ok and r.q == q
        pose = integrate_pose(pose, M @ r.u, T)
    assert ctrl.solver is solver
    # q matters: the same state with a different q gives a different plan.
    snap = ctrl.snapshot()
    a = ctrl.step(len(qs), pose + [0.2, -0.1, 0.3], 1.0)
    ctrl.restore(snap)
    b = ctrl.step(len(qs), pose + [0.2, -0.1, 0.3], 100.0)
    assert np.abs(a.u - b.u).max() > 1e-3


def test_snapshot_restore_reproduces_run(M):
    ref = reference("infinity")
    ctrl = MPCController(M)
    ctrl.reset(ref)
    pose = np.array(PATHS["infinity"][1])
    for k in range(8):
        pose = integrate_pose(pose, M @ ctrl.step(k, pose).u, T)
    snap = ctrl.snapshot()

    def run(q):
        p, us = pose.copy(), []
        for k in range(8, 14):
            r = ctrl.step(k, p, q)
            us.append(r.u)
            p = integrate_pose(p, M @ r.u, T)
        return np.array(us)

    first = run(None)
    ctrl.restore(snap)
    run(5.0)  # a what-if with another q
    ctrl.restore(snap)
    # Not bitwise: OSQP re-scales its stored vectors through the previous step's scaling (~1e-15).
    np.testing.assert_allclose(run(None), first, rtol=0, atol=1e-12)


# Peak distance error after 10 s at the default horizons, measured: LTV + nearest ~3e-5 m; the
# paper's frozen model predicts along a straight line for N_p T = 7.5 s and lags by ~0.26-0.30 m.
@pytest.mark.parametrize(
    "variant, bound",
    [
        (dict(reference_selection="nearest"), 1e-3),
        (dict(time_varying=False), 0.4),
        (dict(time_varying=False, reference_selection="nearest"), 0.4),
    ],
)
@pytest.mark.parametrize("path", list(PATHS))
def test_variants_run(M, path, variant, bound):
    dl, us, steps = closed_loop(M, MPCConfig(**variant), path)
    assert all(s.ok for s in steps)
    assert np.abs(us).max() <= 7.0 + TOL and np.abs(np.diff(us, axis=0)).max() <= 3.0 + TOL
    assert dl[20:].max() < bound


def test_horizon_past_reference_end_holds_last_sample(M):
    ref = reference("circle", extra=1)
    K = ref.shape[0]
    ctrl = MPCController(M)
    ctrl.reset(ref, initial_input=chord_input(M, ref, K - 4))
    r = ctrl.step(K - 3, ref[K - 3])  # on track, the horizon runs 7 samples past the end
    assert r.ok
    # The plan follows the last chords, then brakes (rate-limited) towards the held last sample.
    assert np.linalg.norm(r.predicted_poses[0, :2] - ref[K - 2, :2]) < 0.02
    assert np.linalg.norm(r.predicted_poses[-1, :2] - ref[-1, :2]) < 0.1
    assert ctrl.step(K - 1, ref[-1]).ok  # the last row itself is a valid step


def test_controllers_does_not_import_mecanum_sim():
    import subprocess
    import sys

    code = "import sys, controllers; print(any(m.startswith('mecanum_sim') for m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
