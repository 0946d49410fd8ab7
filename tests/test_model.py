"""The MJCF chassis in MuJoCo: kinematics from the model, tracking under slip, robustness."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mecanum_sim import ModelError
from mecanum_sim.physics.kinematics import (
    ChassisKinematics,
    default_chassis_table,
    integrate_pose,
    paper_table,
    rotation,
)
from mecanum_sim.physics.model import (
    VARIANTS,
    ChassisIndex,
    kinematics_from_model,
    load_model,
    model_dir,
)
from mecanum_sim.physics.robot import read_state

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
from chassis_report import REFERENCE_TWISTS, drive_twist, plain_wheel_model, random_drive  # noqa: E402

# Feasible under |u| <= 7 rad/s: pure x, pure y, diagonal, pure rotation, translation + rotation.
TWISTS = REFERENCE_TWISTS


def test_model_geometry_matches_design(default_model):
    kin, geo = kinematics_from_model(default_model)
    angles = np.rad2deg(np.arctan2(geo.positions[:, 1], geo.positions[:, 0]))
    np.testing.assert_allclose(angles, [45, 135, -135, -45], atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(geo.positions, axis=1), 0.291, atol=1e-6)
    np.testing.assert_allclose(geo.axles, np.tile([0.0, 1.0, 0.0], (4, 1)), atol=1e-12)
    # Rollers at 45 deg to the axle, X arrangement: the driven direction is tangential.
    tangential = np.column_stack([-np.sin(np.deg2rad(angles)), np.cos(np.deg2rad(angles))])
    np.testing.assert_allclose(np.abs(np.sum(geo.roller_axes * tangential, axis=1)), 1.0, atol=1e-9)
    # Near-round hull: effective radius within 0.2 % of the 0.127 m rim, sub-millimetre ripple.
    np.testing.assert_allclose(geo.rolling_radius, 0.127, rtol=2e-3)
    assert np.all(geo.hull_ripple < 0.5e-3)
    assert 30.0 < default_model.body_subtreemass[ChassisIndex(default_model).body] < 60.0


def _rollers_per_wheel(model):
    index = ChassisIndex(model)
    wheels = model.jnt_bodyid[index.wheel_joints]
    return [int(np.sum(model.body_parentid == w)) for w in wheels]


@pytest.fixture(scope="module")
def fast_model():
    return load_model("fast")


def test_default_is_the_reference_and_fast_the_cheap_model(default_model, fast_model):
    """models/README.md, "The fast variant": 10 rollers at 2 ms by default, 8 rollers at 4 ms (sparse) as 'fast'."""
    fast = fast_model
    assert _rollers_per_wheel(default_model) == [10] * 4 and _rollers_per_wheel(fast) == [8] * 4
    assert default_model.opt.timestep == 0.002 and fast.opt.timestep == 0.004
    # <replicate> numbers the rollers with as many digits as the count needs: roller_fl_00 .. 09, roller_fl_0 .. 7.
    for model, digits in ((default_model, 2), (fast, 1)):
        wheels = set(model.jnt_bodyid[ChassisIndex(model).wheel_joints])
        names = [model.body(b).name for b in range(model.nbody) if model.body_parentid[b] in wheels]
        assert all(re.fullmatch(rf"roller_(fl|rl|rr|fr)_\d{{{digits}}}", n) for n in names), names
    assert default_model.opt.jacobian == mujoco.mjtJacobian.mjJAC_AUTO
    assert fast.opt.jacobian == mujoco.mjtJacobian.mjJAC_SPARSE
    for model in (default_model, fast, load_model("low_friction")):
        steps = 0.5 / model.opt.timestep  # the paper's control period is a whole number of physics steps
        assert steps == round(steps)
        # The contact time constant is >= 2 steps as written (MuJoCo would silently raise it otherwise).
        colliding = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
        assert np.all(model.geom_solref[colliding, 0] >= 2 * model.opt.timestep - 1e-12)
    # Same wheel, coarser discretisation: the same masses and a rolling radius within 0.02 % of the default hull's,
    # so the kinematics the controller uses hardly move.
    np.testing.assert_allclose(fast.body_subtreemass[1], default_model.body_subtreemass[1], rtol=1e-12)
    kin, geo = kinematics_from_model(default_model)
    kin_fast, geo_fast = kinematics_from_model(fast)
    np.testing.assert_allclose(geo_fast.rolling_radius, geo.rolling_radius, rtol=2e-4)
    np.testing.assert_allclose(kin_fast.wheel_from_body, kin.wheel_from_body, rtol=2e-4)
    np.testing.assert_allclose(geo_fast.roller_axes, geo.roller_axes, atol=1e-9)
    # The 8-roller chain is spaced for a rounder hull than the 10-roller one (0.32 vs 0.38 mm).
    assert np.all(geo_fast.hull_ripple < geo.hull_ripple)


def test_model_kinematics_equal_table(default_model):
    kin, geo = kinematics_from_model(default_model)
    table = ChassisKinematics.from_table(default_chassis_table(r=float(geo.rolling_radius[0])))
    # The XML rounds wheel positions to 1 um.
    np.testing.assert_allclose(kin.wheel_from_body, table.wheel_from_body, rtol=1e-5)
    np.testing.assert_allclose(kin.body_from_wheel, table.body_from_wheel, rtol=1e-5)


def test_paper_table_is_omni_x_drive():
    paper = ChassisKinematics.from_table(paper_table(r=0.127))
    ours = ChassisKinematics.from_table(default_chassis_table(r=0.127))
    # Table 1 (beta = gamma = 0): J1 rows [sin a, -cos a, -l], J2 = r.
    a = np.deg2rad([45, 135, -135, -45])
    np.testing.assert_allclose(paper.J1, np.column_stack([np.sin(a), -np.cos(a), -0.291 * np.ones(4)]), atol=1e-12)
    np.testing.assert_allclose(paper.J2, 0.127)
    # Same J1 for the Mecanum chassis; only J2 = r cos(gamma) differs, |cos gamma| = cos 45 deg.
    np.testing.assert_allclose(ours.J1, paper.J1, atol=1e-12)
    np.testing.assert_allclose(np.abs(ours.J2), 0.127 * np.cos(np.pi / 4))
    np.testing.assert_allclose(
        np.abs(ours.wheel_from_body), np.abs(paper.wheel_from_body) / np.cos(np.pi / 4), rtol=1e-12
    )


def test_inverse_and_forward_kinematics_are_consistent(default_kinematics):
    np.testing.assert_allclose(
        default_kinematics.body_from_wheel @ default_kinematics.wheel_from_body, np.eye(3), atol=1e-12
    )
    rng = np.random.default_rng(0)
    for phi in rng.uniform(-np.pi, np.pi, 20):
        np.testing.assert_allclose(rotation(phi) @ rotation(-phi), np.eye(3), atol=1e-12)


def test_exact_pose_integration_matches_fine_euler():
    rng = np.random.default_rng(2)
    for twist in ([0.3, -0.2, 0.7], [0.5, 0.1, 0.0], [0.0, 0.0, -1.2], [0.2, 0.3, 1e-11]):
        pose = rng.normal(size=3)
        n = 20000
        fine = pose.copy()
        for _ in range(n):
            fine = fine + (0.5 / n) * (rotation(fine[2]).T @ np.array(twist))
        np.testing.assert_allclose(integrate_pose(pose, twist, 0.5), fine, atol=2e-5)


@pytest.mark.parametrize("variant", ["default", "fast"])
@pytest.mark.parametrize("name", list(TWISTS))
def test_twist_tracking_under_slip(default_model, default_kinematics, fast_model, name, variant):
    model = default_model if variant == "default" else fast_model
    kinematics = default_kinematics if variant == "default" else kinematics_from_model(model)[0]
    r = drive_twist(model, kinematics, TWISTS[name])
    cmd = np.array(TWISTS[name])
    err = np.abs(r.measured - cmd)
    scale = np.linalg.norm(cmd[:2]) + 0.291 * abs(cmd[2])  # speed of the fastest wheel centre
    print(f"{name}: commanded {cmd}, measured {np.round(r.measured, 4)}, ratio {np.round(r.ratio, 3)}")
    nz = cmd != 0
    assert np.all(np.abs(r.ratio[nz] - 1.0) <= 0.05), r.ratio
    assert np.all(err[~nz] <= 0.05 * scale)
    # Slip is real: never an exact match.
    assert np.max(np.abs(r.ratio[nz] - 1.0)) > 1e-3
    assert r.warnings == 0


def test_low_friction_slips_more(default_model, low_friction_model):
    twist = [0.3, 0.3, 0.3]
    slips = []
    for model in (default_model, low_friction_model):
        kin = kinematics_from_model(model)[0]
        slips.append(np.sum(drive_twist(model, kin, twist).transient_slip))
    print(f"transient slip default {slips[0]:.4f}, low friction {slips[1]:.4f}")
    assert slips[1] > 1.5 * slips[0]


@pytest.mark.parametrize("variant", ["default", "fast"])
def test_strafe_ride_ripple_small(default_model, default_kinematics, fast_model, variant):
    model = default_model if variant == "default" else fast_model
    kinematics = default_kinematics if variant == "default" else kinematics_from_model(model)[0]
    r = drive_twist(model, kinematics, [0.0, 0.3, 0.0])
    print(
        f"{variant}, strafe 0.3 m/s: height ripple {r.height_ripple * 1e3:.3f} mm, "
        f"yaw-rate ripple {r.yaw_rate_ripple:.4f} rad/s"
    )
    # Measured: 0.38 mm (default, 10 rollers, 2 ms), 0.26 mm (fast, 8 rollers, 4 ms); the design bound is 0.5 mm.
    assert r.height_ripple < 0.5e-3
    assert r.yaw_rate_ripple < 0.02


def _random_drive(model, seed, seconds=10.0):
    index = ChassisIndex(model)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    n = int(round(seconds / model.opt.timestep))
    hold = int(round(0.25 / model.opt.timestep))
    traj = np.empty((n, model.nq))
    min_up = 1.0
    for i in range(n):
        if i % hold == 0:
            data.ctrl[index.actuators] = rng.uniform(-7.0, 7.0, size=4)
        mujoco.mj_step(model, data)
        traj[i] = data.qpos
        if i % 50 == 0:
            min_up = min(min_up, read_state(index, data).up)
    return traj, data, min_up


def test_random_wheel_commands_are_stable_and_deterministic(default_model):
    traj, data, min_up = _random_drive(default_model, seed=7)
    assert all(w.number == 0 for w in data.warning), [w.number for w in data.warning]
    assert np.all(np.isfinite(traj))
    assert min_up > 0.98  # upright
    traj2, _, _ = _random_drive(default_model, seed=7, seconds=2.0)
    np.testing.assert_array_equal(traj[: len(traj2)], traj2)


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_every_scene_survives_random_control_without_warnings(variant):
    """Menagerie-style: every shipped scene for some seconds under pseudo-random commands over the whole
    +-7 rad/s range (a new one every 0.25 s); any MuJoCo warning fails."""
    model = load_model(variant)
    for seed in range(3):
        r = random_drive(model, seed=seed, seconds=10.0, hold_s=0.25)
        assert r.ok, (variant, seed, r.warnings, r.finite)
        assert r.min_up > 0.98  # stays upright
        assert r.max_penetration < 2e-3  # measured: 0.38 mm default, 0.35 mm low_friction, 0.77 mm fast


def test_every_variant_loads_and_plain_wheels_compile():
    for variant in VARIANTS:
        ChassisIndex(load_model(variant))
    plain = plain_wheel_model()
    assert plain.nbody == 6  # world, chassis, four wheels


def test_bad_model_inputs_raise_project_error(tmp_path):
    with pytest.raises(ModelError, match="Available: default, low_friction, fast"):
        load_model("slippery")
    with pytest.raises(ModelError, match="does not exist"):
        load_model(xml_path=tmp_path / "missing.xml")
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(ModelError, match="bad.xml"):
        load_model(xml_path=bad)
    not_chassis = tmp_path / "box.xml"
    not_chassis.write_text("<mujoco><worldbody><geom type='box' size='1 1 1'/></worldbody></mujoco>")
    with pytest.raises(ModelError, match="chassis"):
        load_model(xml_path=not_chassis)
    with pytest.raises(ModelError, match="floor_friction"):
        load_model(floor_friction=-1.0)
    assert (model_dir() / "scene.xml").is_file()


def test_model_files_found_from_another_folder(tmp_path):
    """The MJCF and ANFIS files come with the installed package (package data), not the working directory."""
    import subprocess
    import sys

    code = (
        "from mecanum_sim.physics.model import load_model, model_dir, anfis_file; "
        "m = load_model('low_friction'); print(m.nbody, anfis_file('circle').is_file(), model_dir())"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, check=True
    ).stdout.split()
    assert out[1] == "True" and int(out[0]) == load_model("low_friction").nbody
