"""The batched backend and run_batch against single MuJoCo episodes: bitwise equal, pushes and faults included.

``mujoco.rollout`` runs ``mj_step``; with each world's own ``MjData`` (its
constraint-solver warmstart kept) the batch is bitwise the single backend, so
these tests assert exact equality (tolerance 0), not closeness.
"""

from __future__ import annotations

import numpy as np
import pytest

from mecanum_sim.backends import MuJoCoBackend, PhysicsParameters, PushEvent
from mecanum_sim.backends.batched import BatchedMuJoCoBackend, BatchWorld
from mecanum_sim.batch import run_batch
from mecanum_sim.disturbance import Disturbance
from mecanum_sim.env import MecanumTrackEnv
from mecanum_sim.errors import ConfigError
from mecanum_sim.experiments import RolloutSpec, make_controller, run_spec
from mecanum_sim.model import load_model
from mecanum_sim.robot import RobotSpec
from mecanum_sim.runner import run_episode

B = 4
POSES = np.array([[0.0, 0.0, 0.0], [0.1, -0.05, 0.3], [-0.2, 0.1, 3.1], [0.3, 0.3, -3.1]])
PHYSICS = [PhysicsParameters(), PhysicsParameters(payload_kg=2.0, com_offset_m=(0.02, -0.01)), PhysicsParameters(floor_friction=0.6), PhysicsParameters()]
PUSH_WORLD, PUSH_PERIOD = 1, 2
#: Starts at 1.1 s, in period 2, and its 0.6 s pulse runs on into period 3.
PUSH = PushEvent(550, Disturbance(0.1, time_s=1.1, pulse_s=0.6, direction=(0.0, 1.0)))
STATE_FIELDS = ("pose", "wheel_speeds", "wheel_angles", "twist", "slip")
SERIES = ("t", "pose", "reference", "dl", "dl_signed", "dphi", "wheel_speeds", "body_twist", "slip", "commands", "rewards", "q", "iterations")


@pytest.fixture(scope="module")
def chassis():
    model = load_model("default")
    return model, RobotSpec.from_model(model)


def _singles(chassis):
    model, robot = chassis
    singles = []
    for pose, physics in zip(POSES, PHYSICS):
        s = MuJoCoBackend(load_model("default"), robot, 0.5)
        s.configure(physics)
        s.reset(pose)
        singles.append(s)
    return singles


def test_batched_backend_is_bitwise_the_single_backend(chassis):
    model, robot = chassis
    commands = np.random.default_rng(3).uniform(-6.0, 6.0, (6, B, robot.n_wheels))
    singles = _singles(chassis)
    with BatchedMuJoCoBackend(model, robot, 0.5, B, nthread=2) as batch:
        batch.configure(PHYSICS)
        batch.reset(POSES)
        for k, cmd in enumerate(commands):
            events = [(PUSH,) if (b, k) == (PUSH_WORLD, PUSH_PERIOD) else () for b in range(B)]
            outcomes = batch.step(cmd, events)
            expected = [s.step(cmd[b], events[b]) for b, s in enumerate(singles)]
            assert [o.fault for o in outcomes] == [None] * B == [o.fault for o in expected]
            assert [o.push is not None for o in outcomes] == [o.push is not None for o in expected]
            if k == PUSH_PERIOD:
                assert outcomes[PUSH_WORLD].push.predicted_offset.tolist() == expected[PUSH_WORLD].push.predicted_offset.tolist()
                assert outcomes[PUSH_WORLD].push.predicted_displacement_m == pytest.approx(0.1, rel=0.02)
                assert batch.worlds[PUSH_WORLD].pulsing  # the pulse runs on into the next period: single path there too
            for world, single in zip(batch.worlds, singles):
                for field in STATE_FIELDS:
                    assert np.array_equal(getattr(world.state, field), getattr(single.state, field)), (k, field)
                assert np.array_equal(world.get_state().physics, single.get_state().physics), k
    moved = np.linalg.norm(np.array([s.pose[:2] for s in batch.states]) - POSES[:, :2], axis=1)
    assert np.all(moved > 0.01)  # every world really moved
    assert batch.physics_states().shape == (B, batch.physics_states().shape[1])


@pytest.mark.parametrize("kind", ["mujoco_warning", "kick"])
def test_faults_are_reported_per_world_as_on_the_single_backend(chassis, kind):
    """A NaN position (MuJoCo warns and resets; the rollout stops there) and a 50 m/s kick (the chassis flips)."""
    model, robot = chassis
    singles = _singles(chassis)
    with BatchedMuJoCoBackend(model, robot, 0.5, B, nthread=2) as batch:
        batch.configure(PHYSICS)
        batch.reset(POSES)
        for data in (batch.worlds[2].data, singles[2].data):
            if kind == "mujoco_warning":
                data.qpos[0] = np.nan  # mj_step warns (mjWARN_BADQPOS) and resets the data
            else:
                data.qvel[0] = 50.0
        cmd = np.full((B, robot.n_wheels), 2.0)
        outcomes = batch.step(cmd)
        expected = [s.step(cmd[b]) for b, s in enumerate(singles)]
        # The next period reports the fault again on both (the warning counters count from the episode start).
        again = batch.step(cmd)
        assert [o.fault for o in again] == [s.step(cmd[b]).fault for b, s in enumerate(singles)]
        assert again[2].fault is not None
    assert outcomes[2].fault is not None and outcomes[2].fault.kind == ("mujoco_warning" if kind == "mujoco_warning" else "tilted")
    assert outcomes[2].fault == expected[2].fault
    assert [o.fault for i, o in enumerate(outcomes) if i != 2] == [None] * (B - 1)


def _spec(seed: int, push: bool) -> RolloutSpec:
    disturbance = {"displacement_m": 0.1, "time_s": 1.0} if push else None
    return RolloutSpec(path="circle", controller="mpc", duration=2.5, seed=seed, disturbance=disturbance)


def test_run_batch_gives_the_results_of_run_spec_bit_for_bit():
    specs = [_spec(seed, push=seed == 2) for seed in range(B)]
    run = run_batch(specs, nthread=2)
    for spec, got in zip(specs, run.results):
        want = run_spec(spec)
        for field in SERIES:
            assert np.array_equal(getattr(got, field), getattr(want, field)), field
        assert got.termination_reason == want.termination_reason == "duration"
        assert (got.push is None) == (want.push is None) == (spec.disturbance is None)
        assert got.metrics.dl_rms == want.metrics.dl_rms
        assert got.metadata["spec"] == want.metadata["spec"] and got.metadata["backend"] == "mujoco-batched"
    assert len({tuple(r.pose[0]) for r in run.results}) == B  # the seeds drew different start poses
    t = run.timing
    assert t.worlds == B and t.periods == 5
    assert t.physics_s > 0 and t.controller_s > 0 and t.physics_s + t.controller_s + t.task_s <= t.wall_s * 1.001
    assert "physics" in t.describe()


def test_an_episode_that_ends_early_leaves_the_batch_and_the_others_go_on():
    envs = [MecanumTrackEnv(backend="mujoco-batched", duration=2.0, disturbance=None, max_distance_error=(1e-4 if i == 1 else 2.0)) for i in range(3)]
    controllers = [make_controller(RolloutSpec(controller="mpc"), env) for env in envs]
    run = run_batch(envs, controllers, seeds=[0, 1, 2], nthread=2)
    reasons = [r.termination_reason for r in run.results]
    assert reasons == ["duration", "off_path", "duration"]
    for i, got in enumerate(run.results):
        env = MecanumTrackEnv(backend="mujoco", duration=2.0, disturbance=None, max_distance_error=(1e-4 if i == 1 else 2.0))
        want = run_episode(env, make_controller(RolloutSpec(controller="mpc"), env), seed=i)
        assert np.array_equal(got.pose, want.pose) and np.array_equal(got.commands, want.commands)


def test_a_mujoco_snapshot_restores_on_a_batch_world(chassis):
    model, robot = chassis
    single = MuJoCoBackend(load_model("default"), robot, 0.5)
    single.reset(POSES[1])
    single.step(np.array([3.0, -1.0, 2.0, 0.5]))
    snapshot = single.get_state()
    world = BatchWorld(load_model("default"), robot, 0.5)
    world.set_state(snapshot)
    command = np.array([-2.0, 1.0, 4.0, 0.0])
    world.step(command)
    single.step(command)
    assert np.array_equal(world.state.pose, single.state.pose)


def test_candidates_from_one_snapshot_are_the_single_what_ifs(chassis):
    """The ANFIS-labelling pattern: B candidate commands from one state, as one batch."""
    model, robot = chassis
    single = MuJoCoBackend(load_model("default"), robot, 0.5)
    single.reset(POSES[2])
    single.step(np.array([2.0, 2.0, 2.0, 2.0]))
    snapshot = single.get_state()
    candidates = np.random.default_rng(9).uniform(-6.0, 6.0, (3, robot.n_wheels))
    with BatchedMuJoCoBackend(model, robot, 0.5, 3, nthread=2) as batch:
        batch.set_state([snapshot] * 3)
        batch.step(candidates)
        for u, world in zip(candidates, batch.worlds):
            single.set_state(snapshot)
            single.step(u)
            assert np.array_equal(world.state.pose, single.state.pose)
        assert len({tuple(w.state.pose) for w in batch.worlds}) == 3


def test_bad_input_is_refused(chassis):
    model, robot = chassis
    for bad in ({"n_worlds": 0}, {"n_worlds": 2, "nthread": 0}, {"n_worlds": 1.5}):
        with pytest.raises(ConfigError):
            BatchedMuJoCoBackend(model, robot, 0.5, **bad)
    with BatchedMuJoCoBackend(model, robot, 0.5, 2, nthread=1) as batch:
        batch.reset(np.zeros(3))
        with pytest.raises(ConfigError, match="shape"):
            batch.step(np.zeros((3, robot.n_wheels)))
        with pytest.raises(ConfigError, match="finite"):
            batch.step(np.full((2, robot.n_wheels), np.nan))
        with pytest.raises(ConfigError, match="one entry per world"):
            batch.step(np.zeros((2, robot.n_wheels)), events=[()])
        with pytest.raises(ConfigError, match="poses"):
            batch.reset(np.zeros((3, 3)))
        batch.step(np.ones((2, robot.n_wheels)), hand_over=True)
        with pytest.raises(RuntimeError, match="another command"):
            batch.worlds[0].step(np.zeros(robot.n_wheels))
    with pytest.raises(ConfigError, match="kinematic"):
        run_batch([RolloutSpec(backend="kinematic", controller="mpc")])
    env = MecanumTrackEnv(backend="mujoco", duration=1.0)
    with pytest.raises(ConfigError, match="mujoco-batched"):
        run_batch([env], [make_controller(RolloutSpec(controller="mpc"), env)])
    with pytest.raises(ConfigError, match="one controller per env"):
        run_batch([MecanumTrackEnv(backend="mujoco-batched", duration=1.0)], [])
    world = BatchWorld(model, robot, 0.5)
    with pytest.raises(ConfigError, match="same world twice"):
        BatchedMuJoCoBackend.from_worlds([world, world])
    with pytest.raises(ConfigError, match="one MjModel"):
        BatchedMuJoCoBackend.from_worlds([world, BatchWorld(model, robot, 0.5)])


def _warp_or_skip():
    """``mujoco_warp`` or a skip that says why (the optional ``warp`` extra; CI installs only ``test``)."""
    try:
        import mujoco_warp  # noqa: F401
        import warp  # noqa: F401
    except ImportError as exc:
        pytest.skip(f"MuJoCo Warp is not installed ({exc}); pip install -e '.[warp]' to run the Warp tests")


#: Largest pose gap [m] accepted between Warp (float32, solver tolerance 1e-6) and C MuJoCo (float64) over 1.5 s
#: without a push; measured <= 1e-6 m under random commands, 4e-7 m and 1.2e-6 rad closed loop (MPC).
WARP_POSE_TOL_M = 1e-5
#: The same for a world in the 0.5 s after a 0.1 m push: measured 2.5e-3 m (C MuJoCo itself moves by 1e-7 m for a
#: 1e-7 m change of that state, so the gap is Warp's physics there, not chaos).
WARP_PUSHED_POSE_TOL_M = 1e-2


def test_warp_backend_tracks_the_single_backend_on_warps_cpu_device(chassis):
    _warp_or_skip()
    from mecanum_sim.backends.batched_warp import BatchedWarpBackend

    model, robot = chassis
    commands = np.random.default_rng(5).uniform(-5.0, 5.0, (3, 2, robot.n_wheels))
    push = PushEvent(300, Disturbance(0.1, time_s=0.6))  # the default 0.3 s pulse, within period 1
    singles = [MuJoCoBackend(load_model("default"), robot, 0.5) for _ in range(2)]
    with BatchedWarpBackend(model, robot, 0.5, 2, device="cpu") as batch:
        batch.reset(POSES[:2])
        for s, pose in zip(singles, POSES[:2]):
            s.reset(pose)
        gaps = []
        for k, cmd in enumerate(commands):
            events = [(push,) if (b, k) == (1, 1) else () for b in range(2)]
            outcomes = batch.step(cmd, events)
            expected = [s.step(cmd[b], events[b]) for b, s in enumerate(singles)]
            assert [o.fault for o in outcomes] == [None, None] == [o.fault for o in expected]
            assert [o.push is not None for o in outcomes] == [False, k == 1]
            gaps.append([np.abs(w.state.pose - s.state.pose).max() for w, s in zip(batch.worlds, singles)])
        gaps = np.array(gaps)
        assert 0.0 < gaps[:, 0].max() < WARP_POSE_TOL_M  # close, and not bitwise (float32): the device really ran
        assert gaps[:2, 1].max() < WARP_POSE_TOL_M and gaps[2, 1] < WARP_PUSHED_POSE_TOL_M
        with pytest.raises(ConfigError, match="one PhysicsParameters"):
            batch.configure([PhysicsParameters(), PhysicsParameters(payload_kg=1.0)])


def test_run_batch_on_warp_follows_run_spec():
    _warp_or_skip()
    spec = RolloutSpec(path="circle", controller="mpc", duration=1.5, seed=1, disturbance=None)
    got = run_batch([spec], engine="warp", device="cpu").results[0]
    want = run_spec(spec)
    assert 0.0 < np.abs(got.pose - want.pose).max() < WARP_POSE_TOL_M
    assert got.termination_reason == want.termination_reason == "duration"
    with pytest.raises(ConfigError, match="unknown batch engine"):
        run_batch([spec], engine="tpu")
