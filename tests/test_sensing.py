"""Sensor models and pose estimators on a synthetic plant with exactly known motion.

The plant: the default chassis (wheels at alpha = 45, 135, -135, -45 deg, l = 0.291 m, r = 0.05 m) driven at a
constant commanded body twist; the wheels turn by the ideal kinematics u = J1 twist / r, the chassis moves by the
true twist (the command, scaled for systematic slip, plus white noise for random slip), integrated exactly per
physics step of 2 ms.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.stats import chi2

from mecanum_sim.errors import ConfigError
from mecanum_sim.sensing import (
    FEEDBACK_MODES,
    EKFEstimator,
    Fix,
    Measurements,
    OdometryEstimator,
    OdometryGyroEstimator,
    RawStream,
    SensorSpec,
    SensorSuite,
    TruthEstimator,
    make_estimator,
)

DT = 0.002
R_WHEEL, L_ARM = 0.05, 0.291
ALPHA = np.deg2rad([45.0, 135.0, -135.0, -45.0])
J1 = np.column_stack([np.sin(ALPHA), -np.cos(ALPHA), -L_ARM * np.ones(4)])
M = np.linalg.pinv(J1 / R_WHEEL)  # wheel speeds [rad/s] -> body twist
CIRCLE = np.array([0.5, 0.0, 0.5])  # radius 1 m
DIAGONAL = np.array([0.5, 0.2, 0.0])
POSE0 = np.array([1.0, -0.5, 0.2])


@dataclass
class Plant:
    t: np.ndarray  # (n + 1,) from 0
    wheel: np.ndarray  # (n + 1, 4)
    pose: np.ndarray  # (n + 1, 3)
    twist: np.ndarray  # (n, 3) true twist of step (t_k, t_k+1]


def slip_noise(spec: SensorSpec, cmd: np.ndarray, n: int, rng: np.random.Generator, steps_per_interval: int):
    """Random twist error per physics step, white per encoder interval, with exactly the estimators' slip model."""
    mmt = M @ M.T
    m = 0.5 * (mmt[0, 0] + mmt[1, 1])
    speed = math.hypot(cmd[0], cmd[1]) + math.sqrt(m / mmt[2, 2]) * abs(cmd[2])
    sigma_v = spec.slip_fraction * speed + spec.slip_floor_mps
    interval = steps_per_interval * DT
    cov = 2.0 * spec.slip_correlation_s * sigma_v**2 / interval * mmt / m
    e = rng.multivariate_normal(np.zeros(3), cov, size=n // steps_per_interval + 1)
    return np.repeat(e, steps_per_interval, axis=0)[:n]


def make_plant(cmd: np.ndarray, seconds: float, scale=(1.0, 1.0, 1.0), noise: np.ndarray | None = None) -> Plant:
    n = int(round(seconds / DT))
    t = np.arange(n + 1) * DT
    wheel = np.outer(t, J1 @ cmd / R_WHEEL) + 0.3
    twist = np.tile(cmd * np.asarray(scale), (n, 1)) + (0.0 if noise is None else noise)
    dphi = twist[:, 2] * DT
    phi = POSE0[2] + np.concatenate(([0.0], np.cumsum(dphi)))
    mid, c = phi[:-1] + 0.5 * dphi, np.sinc(0.5 * dphi / np.pi) * DT
    dx = c * (np.cos(mid) * twist[:, 0] - np.sin(mid) * twist[:, 1])
    dy = c * (np.sin(mid) * twist[:, 0] + np.cos(mid) * twist[:, 1])
    start = lambda a: np.concatenate(([0.0], np.cumsum(a)))  # noqa: E731
    pose = np.column_stack([POSE0[0] + start(dx), POSE0[1] + start(dy), phi])
    return Plant(t, wheel, pose, twist)


def raw_streams(plant: Plant, period_s: float, t0: float = 0.0):
    per, n = int(round(period_s / DT)), len(plant.twist)
    for i0 in range(0, n, per):
        sl = slice(i0 + 1, min(i0 + per, n) + 1)
        tw = plant.twist[sl.start - 1 : sl.stop - 1]
        gyro = np.column_stack([np.zeros(len(tw)), np.zeros(len(tw)), tw[:, 2]])
        accel = np.column_stack([-tw[:, 2] * tw[:, 1], tw[:, 2] * tw[:, 0], np.full(len(tw), 9.81)])
        yield RawStream(t0 + plant.t[sl], plant.wheel[sl], gyro, accel, plant.pose[sl])


def run(plant: Plant, spec: SensorSpec, names, seed: int = 0, period_s: float = 0.5, t0: float = 0.0):
    """Per period: ``est`` {name: [PoseEstimate]}, ``meas`` [Measurements], ``truth`` (n, 3); and the objects."""
    suite = SensorSuite(spec, DT, 4, np.random.default_rng(seed))
    counts0 = suite.reset(t0, plant.wheel[0], plant.pose[0])
    estimators = {name: make_estimator(name, spec, M) for name in names}
    for est in estimators.values():
        est.reset(plant.pose[0], t0, counts0)
    out, meas_list = {name: [] for name in names}, []
    for raw in raw_streams(plant, period_s, t0):
        meas = suite.measure(raw)
        meas_list.append(meas)
        for name, est in estimators.items():
            out[name].append(est.update(meas))
    truth = np.array([m.true_pose for m in meas_list])
    return SimpleNamespace(est=out, meas=meas_list, truth=truth, suite=suite, estimators=estimators, counts0=counts0)


def pose_error(est, truth: np.ndarray) -> np.ndarray:
    """(n, 3) truth minus estimate, heading wrapped."""
    e = truth - np.array([p.pose for p in est])
    e[:, 2] = (e[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return e


@pytest.mark.parametrize("cmd, t0", [(DIAGONAL, 0.0), (CIRCLE, 3.7)], ids=["constant", "circle"])
def test_ideal_sensors_give_the_true_pose(cmd, t0):
    r = run(make_plant(cmd, 6.0), SensorSpec.ideal(), FEEDBACK_MODES, t0=t0)
    assert np.array_equal(np.array([p.pose for p in r.est["truth"]]), r.truth)
    for name in ("odometry", "odometry_gyro", "ekf"):
        assert np.abs(pose_error(r.est[name], r.truth)).max() < 1e-9, name
        assert [p.t for p in r.est[name]] == [m.t_end for m in r.meas]


def test_quantisation_error_is_bounded_by_the_count_resolution():
    spec, seconds = replace(SensorSpec.ideal(), encoder_counts_per_rev=1024), 10.0
    r = run(make_plant(CIRCLE, seconds), spec, ["odometry"])
    err = pose_error(r.est["odometry"], r.truth)
    q = 2 * np.pi / spec.encoder_counts_per_rev  # each wheel reading is off by [0, q)
    heading_bound = np.abs(M[2]).sum() * q
    xy_step = q * math.hypot(np.abs(M[0]).sum(), np.abs(M[1]).sum())
    length, turn = np.hypot(*CIRCLE[:2]) * seconds, abs(CIRCLE[2]) * seconds
    xy_bound = 1.01 * heading_bound * length + xy_step * (2.0 + turn)  # heading error over the path + telescoped
    assert np.abs(err[:, 2]).max() <= heading_bound
    assert np.hypot(err[:, 0], err[:, 1]).max() <= xy_bound
    assert np.abs(err).max() > 1e-3 * heading_bound  # quantisation shows, unlike the ideal spec's 1e-9


def test_slip_odometry_drifts_linearly_while_the_ekf_stays_at_the_fix_noise():
    spec, seconds = SensorSpec(), 20.0
    r = run(make_plant(DIAGONAL, seconds, scale=(0.95, 0.95, 0.95)), spec, ["odometry", "ekf"])
    odo = np.hypot(*pose_error(r.est["odometry"], r.truth)[:, :2].T)
    expected = 0.05 * np.hypot(*DIAGONAL[:2]) * (np.arange(len(odo)) + 1) * 0.5  # 5 % of the distance
    assert np.allclose(odo, expected, rtol=0.05, atol=2e-3)
    ekf = np.hypot(*pose_error(r.est["ekf"], r.truth)[:, :2].T)
    assert np.sqrt(np.mean(ekf[len(ekf) // 2 :] ** 2)) < 2.0 * spec.fix_sigma_xy_m
    assert odo[-1] > 10 * ekf[-1]


def test_gyro_heading_ignores_yaw_slip_of_the_encoders():
    plant = make_plant(CIRCLE, 10.0, scale=(1.0, 1.0, 0.9))  # the wheels claim 10 % more rotation than happens
    r = run(plant, SensorSpec.ideal(), ["odometry", "odometry_gyro"])
    assert np.abs(pose_error(r.est["odometry_gyro"], r.truth)).max() < 1e-9
    assert abs(pose_error(r.est["odometry"], r.truth)[-1, 2]) > 0.9 * 0.1 * CIRCLE[2] * 10.0
    noisy = run(plant, SensorSpec(), ["odometry_gyro"], seed=3)
    err = pose_error(noisy.est["odometry_gyro"], noisy.truth)[:, 2]
    sigma = np.sqrt([p.cov[2, 2] for p in noisy.est["odometry_gyro"]])
    assert np.all(np.abs(err) < 4 * sigma) and sigma[-1] < 0.03


def test_ekf_converges_on_a_constant_velocity_run():
    spec = replace(SensorSpec(), gyro_bias_sigma=math.radians(0.5))
    r = run(make_plant(DIAGONAL, 20.0), spec, ["ekf"], seed=5)
    x, p = r.estimators["ekf"].state
    assert math.sqrt(p[3, 3]) < 0.1 * spec.gyro_bias_sigma
    assert abs(x[3] - r.suite.gyro_bias) < 3 * math.sqrt(p[3, 3])
    trace = np.array([np.trace(e.cov[:2, :2]) for e in r.est["ekf"]])
    assert abs(trace[-1] / trace[len(trace) // 2] - 1) < 0.3  # steady state
    err = pose_error(r.est["ekf"], r.truth)[-1]
    assert err @ np.linalg.solve(r.est["ekf"][-1].cov, err) < chi2.ppf(0.999, 3)


@pytest.mark.parametrize("name", ["ekf", "odometry_gyro", "odometry"])
def test_nees_lies_in_the_chi_square_band(name):
    """Plants whose slip is drawn from the modelled distribution: the mean NEES over 50 seeds fits chi2(3)."""
    spec, seeds, nees = SensorSpec(), 50, []
    for seed in range(seeds):
        noise = slip_noise(spec, CIRCLE, 2000, np.random.default_rng(1000 + seed), spec.period_steps(DT)[0])
        r = run(make_plant(CIRCLE, 4.0, noise=noise), spec, [name], seed=seed)
        e = pose_error(r.est[name], r.truth)[-1]
        nees.append(e @ np.linalg.solve(r.est[name][-1].cov, e))
    low, high = chi2.ppf([0.025, 0.975], 3 * seeds) / seeds
    assert low < np.mean(nees) < high


def _concat(meas: list[Measurements]) -> Measurements:
    cat = lambda a: np.concatenate([getattr(m, a) for m in meas])  # noqa: E731
    return Measurements(
        cat("encoder_t"),
        cat("encoder_counts"),
        cat("gyro_t"),
        cat("gyro_z"),
        cat("accel"),
        sum((m.fixes for m in meas), ()),
        meas[-1].true_pose,
        meas[-1].t_end,
    )


def test_a_late_fix_gives_the_filter_that_had_it_on_time():
    spec, fast = replace(SensorSpec(), fix_latency_s=0.13, fix_dropout=0.0), np.array([1.5, 0.5, 0.8])
    plant = make_plant(fast, 6.0)
    r = run(plant, spec, ["ekf"], seed=2)
    assert any(f.t_measured <= m0.t_end < f.t_available for m0, m1 in zip(r.meas, r.meas[1:]) for f in m1.fixes)
    for i in range(len(r.meas)):  # from scratch, every fix that has arrived inserted at its measured time
        scratch = EKFEstimator(spec, M)
        scratch.reset(POSE0, 0.0, r.counts0)
        again = scratch.update(_concat(r.meas[: i + 1]))
        assert np.abs(again.pose - r.est["ekf"][i].pose).max() < 1e-9
        assert np.abs(again.cov - r.est["ekf"][i].cov).max() < 1e-9
    naive = EKFEstimator(spec, M)  # applies each fix as if it was measured when it arrived
    naive.reset(POSE0, 0.0, r.counts0)
    as_current = [replace(m, fixes=tuple(Fix(f.t_available, f.t_available, f.pose) for f in m.fixes)) for m in r.meas]
    naive_err = pose_error([naive.update(m) for m in as_current], r.truth)[:, :2]
    good_err = pose_error(r.est["ekf"], r.truth)[:, :2]
    assert np.sqrt(np.mean(naive_err**2)) > 3 * np.sqrt(np.mean(good_err**2))


def test_fix_headings_may_come_wrapped():
    r = run(make_plant(CIRCLE, 14.0), SensorSpec(), [], seed=4)  # the heading passes 2 pi
    wrap = lambda z: np.array([z[0], z[1], (z[2] + np.pi) % (2 * np.pi) - np.pi])  # noqa: E731
    wrapped = [replace(m, fixes=tuple(replace(f, pose=wrap(f.pose)) for f in m.fixes)) for m in r.meas]
    assert any(abs(f.pose[2] - g.pose[2]) > 6 for m, w in zip(r.meas, wrapped) for f, g in zip(m.fixes, w.fixes))
    a, b = EKFEstimator(SensorSpec(), M), EKFEstimator(SensorSpec(), M)
    a.reset(POSE0, 0.0, r.counts0)
    b.reset(POSE0, 0.0, r.counts0)
    for m, w in zip(r.meas, wrapped):
        assert np.abs(a.update(m).pose - b.update(w).pose).max() < 1e-9


def test_a_fix_older_than_the_estimators_latency_raises():
    r = run(make_plant(CIRCLE, 2.0), replace(SensorSpec(), fix_latency_s=0.4), [])
    ekf = EKFEstimator(replace(SensorSpec(), fix_latency_s=0.0), M)
    ekf.reset(POSE0, 0.0, r.counts0)
    with pytest.raises(ValueError, match="fix_latency_s is too short"):
        for m in r.meas:
            ekf.update(m)


def test_sample_counts_follow_the_rates_and_fixes_wait_for_their_latency():
    spec, t0, period = replace(SensorSpec(), fix_dropout=0.0, fix_latency_s=0.07), 12.344, 0.5
    meas = run(make_plant(CIRCLE, 5.0), spec, [], period_s=period, t0=t0).meas
    ne, ng = [len(m.encoder_t) for m in meas], [len(m.gyro_t) for m in meas]
    assert set(ne) == {62, 63} and sum(ne) == 625 and ng == [125] * 10
    for name, rate in (("encoder_t", 125), ("gyro_t", 250)):
        t = np.concatenate([getattr(m, name) for m in meas])
        assert np.allclose((t - t0) * rate, np.arange(1, len(t) + 1), atol=1e-6)  # on the grid from t0, step 0 excluded
    fixes = [(i, f) for i, m in enumerate(meas) for f in m.fixes]
    assert [round((f.t_measured - t0) * 10) for _, f in fixes] == list(range(1, 50))  # the last one is still on its way
    for i, f in fixes:
        assert f.t_available == pytest.approx(f.t_measured + 0.07)
        assert (meas[i - 1].t_end if i else t0) < f.t_available <= meas[i].t_end + 1e-9


def _stream(seed: int, period: float) -> Measurements:
    spec = replace(SensorSpec(), fix_latency_s=0.0)
    return _concat(run(make_plant(CIRCLE, 3.0), spec, [], seed=seed, period_s=period).meas)


def test_the_same_seed_gives_bit_identical_readings_however_the_episode_is_cut():
    a, b, c, other = _stream(7, 0.5), _stream(7, 0.5), _stream(7, 0.3), _stream(8, 0.5)
    for name in ("encoder_t", "encoder_counts", "gyro_t", "gyro_z", "accel"):
        assert np.array_equal(getattr(a, name), getattr(b, name)) and np.array_equal(getattr(a, name), getattr(c, name))
    assert all(f.t_measured == g.t_measured and np.array_equal(f.pose, g.pose) for f, g in zip(a.fixes, c.fixes))
    assert len(a.fixes) == len(c.fixes) > 0 and not np.array_equal(a.gyro_z, other.gyro_z)


def test_dropout_half_drops_about_half_the_fixes():
    spec = replace(SensorSpec(), fix_dropout=0.5, fix_latency_s=0.0)
    kept = sum(len(m.fixes) for m in run(make_plant(DIAGONAL, 60.0), spec, [], period_s=1.0, seed=11).meas)
    assert abs(kept - 300) < 4 * math.sqrt(600 * 0.25)  # 600 fixes measured, binomial(600, 0.5)


@pytest.mark.parametrize(
    "change, dt, episode, valid",
    [
        (dict(gyro_noise_density=-1e-3), DT, None, ">= 0"),
        (dict(fix_sigma_xy_m=float("nan")), DT, None, ">= 0"),
        (dict(encoder_rate_hz=0.0), DT, None, "> 0"),
        (dict(gyro_rate_hz=300.0), DT, None, "integer multiple of the physics step"),
        (dict(fix_rate_hz=np.float64(7.0)), DT, None, "integer multiple of the physics step"),
        (dict(fix_latency_s=-0.01), DT, None, "in [0, inf)"),
        (dict(fix_latency_s=2.0), DT, 2.0, "in [0, the episode length 2.0 s)"),
        (dict(fix_dropout=1.0), DT, None, "[0, 1)"),
        (dict(encoder_counts_per_rev=0), DT, None, "integer >= 1"),
        (dict(encoder_counts_per_rev=100.5), DT, None, "integer >= 1"),
    ],
)
def test_validation_errors_name_the_field_and_the_valid_range(change, dt, episode, valid):
    with pytest.raises(ConfigError) as info:
        SensorSpec(**change).validate(dt, episode)
    message = str(info.value)
    assert "\n" not in message and f"SensorSpec.{next(iter(change))} =" in message and valid in message


def test_spec_round_trips_through_json_and_rejects_unknown_keys():
    spec = SensorSpec(encoder_counts_per_rev=np.int64(2048), fix_rate_hz=np.float32(20.0))
    spec.validate(DT, 10.0)
    assert SensorSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec
    assert type(spec.encoder_counts_per_rev) is int and type(spec.fix_rate_hz) is float
    with pytest.raises(ConfigError, match="unknown SensorSpec keys gyro_nosie; valid: encoder_counts_per_rev, "):
        SensorSpec.from_dict({"gyro_nosie": 0.1})
    with pytest.raises(ConfigError, match="a real number"):
        SensorSpec(fix_dropout="0.1")
    ideal = SensorSpec.ideal()
    assert ideal.gyro_noise_density == ideal.fix_sigma_xy_m == ideal.fix_latency_s == ideal.fix_dropout == 0.0


def test_make_estimator_knows_the_feedback_modes_and_nothing_else():
    kinds = [type(make_estimator(name, SensorSpec(), M)) for name in FEEDBACK_MODES]
    assert kinds == [TruthEstimator, OdometryEstimator, OdometryGyroEstimator, EKFEstimator]
    with pytest.raises(ConfigError, match=r"^unknown feedback 'x'; valid: truth, odometry, odometry_gyro, ekf$"):
        make_estimator("x", SensorSpec(), M)
    with pytest.raises(ConfigError, match="wheel_to_body"):
        make_estimator("ekf", SensorSpec(), M[:2])
