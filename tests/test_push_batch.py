"""plan_pushes (the pushes of B worlds planned together) against plan_push of each world alone: bitwise equal.

The batched planner claims bit-for-bit equality with the single-world plan
(see :mod:`mecanum_sim.push_batch`), so these tests assert exact equality
(tolerance 0) of every report field but the CPU time, and of the batched
backend's trajectories after the pushes.
"""

from __future__ import annotations

import copy
import dataclasses

import mujoco
import numpy as np
import pytest

from mecanum_sim.backends import MuJoCoBackend, PhysicsParameters, PushEvent
from mecanum_sim.backends.batched import BatchedMuJoCoBackend
from mecanum_sim.disturbance import Disturbance
from mecanum_sim.errors import ConfigError
from mecanum_sim.model import load_model
from mecanum_sim.push import plan_push
from mecanum_sim.push_batch import plan_pushes
from mecanum_sim.robot import RobotSpec

POSES = np.array([[0.0, 0.0, 0.0], [0.1, -0.05, 0.3], [-0.2, 0.1, 3.1], [0.3, 0.3, -3.1]])
PHYSICS = [PhysicsParameters(), PhysicsParameters(payload_kg=2.0, com_offset_m=(0.02, -0.01)), PhysicsParameters(floor_friction=0.6), PhysicsParameters()]
#: Different sizes, directions, pulse and settle lengths; the last tilts the chassis past 10 deg (refused in the guided run).
DISTURBANCES = [
    Disturbance(0.1, time_s=0.5, direction=(1.0, 0.0)),
    Disturbance(0.3, time_s=0.5, direction=(-0.3, 1.0), pure_translation=True, pulse_s=0.4),
    Disturbance(0.05, time_s=0.5, direction=(1.0, -1.0), pulse_s=0.25, settle_s=0.1),
    Disturbance(1.2, time_s=0.5, direction=(1.0, 1.0), pulse_s=0.2),
]
COMMAND = np.array([3.0, -1.0, 2.0, 0.5])
STATE_FIELDS = ("pose", "wheel_speeds", "wheel_angles", "twist", "slip")


@pytest.fixture(scope="module")
def robot():
    return RobotSpec.from_model(load_model("default"))


def _worlds(robot, timesteps=(None,) * 4):
    worlds = []
    for physics, pose, dt in zip(PHYSICS, POSES, timesteps):
        model = load_model("default")
        if dt is not None:
            model.opt.timestep = dt
        world = MuJoCoBackend(model, robot, 0.5)
        world.configure(physics)
        world.reset(pose)
        world.step(COMMAND)  # driving, half a second in
        worlds.append(world)
    return worlds


def _alone(world, robot, disturbance):
    try:
        return plan_push(world.model, world.data, robot.index.body, robot.index.qpos, disturbance)
    except ConfigError as exc:
        return exc


def _assert_same(got, want):
    if isinstance(want, ConfigError):
        assert isinstance(got, ConfigError) and str(got) == str(want)
        return
    for f in dataclasses.fields(want):
        if f.name == "cpu_time_s":
            continue
        a, b = getattr(got, f.name), getattr(want, f.name)
        if f.name == "guide" and b is not None:
            for g in dataclasses.fields(b):
                assert np.array_equal(getattr(a, g.name), getattr(b, g.name)), g.name
        elif isinstance(b, np.ndarray):
            assert np.array_equal(a, b), f.name
        else:
            assert a == b, f.name


def _integration_state(world):
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.empty(mujoco.mj_stateSize(world.model, spec))
    mujoco.mj_getState(world.model, world.data, state, spec)
    return state


@pytest.mark.parametrize("coarse", [False, True], ids=["2ms", "10ms-reaimed"])
def test_plan_pushes_is_plan_push_of_each_world_bitwise(robot, coarse):
    """Four worlds (own physics, poses, pushes; world 2 with a 10 ms timestep, where the plan re-aims)."""
    worlds = _worlds(robot, (None, None, 0.01, None) if coarse else (None,) * 4)
    before = [_integration_state(w) for w in worlds]
    got = plan_pushes([w.model for w in worlds], [w.data for w in worlds], robot.index.body, robot.index.qpos, DISTURBANCES)
    assert all(np.array_equal(_integration_state(w), s) for w, s in zip(worlds, before))  # the datas are untouched
    want = [_alone(w, robot, d) for w, d in zip(worlds, DISTURBANCES)]
    for g, w in zip(got, want):
        _assert_same(g, w)
    assert isinstance(got[3], ConfigError) and "tilts the chassis" in str(got[3])
    for b, (report, d) in enumerate(zip(got[:3], DISTURBANCES)):
        assert report.cpu_time_s > 0
        if not (coarse and b == 2):  # the realised push (the plan's, with the commands held) within 0.1 % at 2 ms
            assert abs(report.predicted_displacement_m - d.displacement_m) <= 1e-3 * d.displacement_m
    assert np.array_equal(got[2].guide.offset, DISTURBANCES[2].offset) != coarse  # re-aimed at 10 ms only


def test_jumps_and_early_refusals_mix_with_planned_pulses(robot):
    worlds = _worlds(robot)
    dists = [
        Disturbance(0.2, time_s=0.5, mode="jump"),
        Disturbance(0.5, time_s=0.5, pulse_s=0.1),  # beyond the force bound: refused before any simulation
        Disturbance(0.15, time_s=0.5, direction=(0.0, -1.0)),
        Disturbance(0.15, time_s=0.5, direction=(0.0, -1.0)),
    ]
    got = plan_pushes([w.model for w in worlds], [w.data for w in worlds], robot.index.body, robot.index.qpos, dists, nthread=2)
    assert got[0].mode == "jump" and isinstance(got[1], ConfigError) and "force bound" in str(got[1])
    for g, w, d in zip(got, worlds, dists):
        _assert_same(g, _alone(w, robot, d))
    with pytest.raises(ConfigError, match="one model, data and disturbance per world"):
        plan_pushes([worlds[0].model], [w.data for w in worlds], robot.index.body, robot.index.qpos, dists)
    with pytest.raises(ConfigError, match="free joint"):
        raise plan_pushes(worlds[0].model, [worlds[0].data], 0, robot.index.qpos, dists[2:3])[0]


def test_batched_backend_plans_the_pushes_of_a_period_together(robot, monkeypatch):
    """Three worlds pushed at different steps of one period, two pulses running on into the next: bitwise the singles.

    The batch plans them together and applies each pulse's steps in the period
    as one rollout, handing the live push over to the next period's single path.
    """
    import mecanum_sim.push_batch as push_batch

    calls = []
    real = push_batch.plan_and_hold

    def spy(*args, **kwargs):
        plans = real(*args, **kwargs)
        calls.append([None if hold is None else (hold.steps, hold.live is not None) for _, hold in plans])
        return plans

    monkeypatch.setattr(push_batch, "plan_and_hold", spy)
    pushes = {0: PushEvent(260, DISTURBANCES[0]), 1: PushEvent(400, DISTURBANCES[1]), 2: PushEvent(499, DISTURBANCES[2])}
    commands = np.random.default_rng(4).uniform(-5.0, 5.0, (4, 4, robot.n_wheels))
    singles = _worlds(robot)
    model = load_model("default")
    with BatchedMuJoCoBackend(model, robot, 0.5, 4, nthread=2) as batch:
        batch.configure(PHYSICS)
        batch.reset(POSES)
        batch.step(np.tile(COMMAND, (4, 1)))
        for k, cmd in enumerate(commands):
            events = [(pushes[b],) if k == 0 and b in pushes else () for b in range(4)]
            outcomes = batch.step(cmd, events)
            expected = [s.step(cmd[b], events[b]) for b, s in enumerate(singles)]
            for b in range(4):
                assert (outcomes[b].push is None) == (expected[b].push is None)
                if expected[b].push is not None:
                    _assert_same(outcomes[b].push, expected[b].push)
                for field in STATE_FIELDS:
                    assert np.array_equal(getattr(batch.worlds[b].state, field), getattr(singles[b].state, field)), (k, b, field)
                assert np.array_equal(_integration_state(batch.worlds[b]), _integration_state(singles[b])), (k, b)
            if k == 0:
                assert batch.worlds[1].pulsing and batch.worlds[2].pulsing  # on into period 1: the single path there
        # One batched plan for the three pushes of period 0; each held to the period's end (a rollout), two pulses go on live.
        # An unrealisable push raises its error after the other worlds finished the period, as the single step raises.
        period = batch.worlds[0]._period
        too_far = Disturbance(0.5, time_s=0.5, pulse_s=0.1)  # beyond the force bound in any state
        events = [(PushEvent(period * 250 + 10, too_far),), (), (), (PushEvent(period * 250 + 20, DISTURBANCES[0]),)]
        with pytest.raises(ConfigError, match="force bound"):
            batch.step(np.tile(COMMAND, (4, 1)), events)
        assert [w._period for w in batch.worlds] == [period, period + 1, period + 1, period + 1]
    # One batched plan for the three pushes of period 0, each held to the period's end (a rollout), two pulses going on
    # live; then the refused push (no hold) and a push that ends within its period.
    assert calls == [[(150, False), (100, True), (1, True)], [None, (150, False)]]
