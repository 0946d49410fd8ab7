"""Pushes a pulse cannot realise are refused when the Disturbance is made; pushes at the bound are realised."""

from __future__ import annotations

import numpy as np
import pytest

from mecanum_sim.errors import ConfigError
from mecanum_sim.physics import push
from mecanum_sim.physics.disturbance import Disturbance, max_pulse_displacement_m
from mecanum_sim.physics.push import MAX_TILT_RAD, plan_push
from mecanum_sim.task.env import MecanumTrackEnv

DRIVE = np.array([0.2, 0.1, 0.2])  # a slow diagonal drive while turning [m/s, m/s, rad/s]
START = np.array([0.0, 0.0, 0.3])


def _direction(angle_deg: float) -> tuple[float, float]:
    return (float(np.cos(np.radians(angle_deg))), float(np.sin(np.radians(angle_deg))))


def _plan_from_rest(dist, variant="default"):
    env = MecanumTrackEnv(disturbance=None, variant=variant, initial_pose=START, max_distance_error=None)
    env.reset(seed=0)
    env.step(np.zeros(4))
    return plan_push(env.model, env.data, env.robot.index.body, env.robot.index.qpos, dist)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"displacement_m": 2.0, "pulse_s": 0.01}, r"must be in \(0, 0.0016\] m for a pulse of pulse_s 0.01 s"),
        ({"displacement_m": 1.5}, r"must be in \(0, 1\] m for a pulse of pulse_s 0.3 s, got 1.5 .* pulse_s >= 0.45 s"),
        ({"displacement_m": 2.0, "pulse_s": 0.5}, r"\(0, 1.67\] m for a pulse of pulse_s 0.5 s"),
        ({"displacement_m": 0.7, "pulse_s": 0.2}, r"\(0, 0.64\] m"),
    ],
)
def test_a_push_a_pulse_cannot_realise_is_refused_when_it_is_made(kwargs, message):
    """Inside the documented (0, 2] m, a pulse too short for the displacement is refused up front, not mid-episode."""
    with pytest.raises(ConfigError, match=message):
        Disturbance(**kwargs)
    with pytest.raises(ConfigError, match=message):
        MecanumTrackEnv(disturbance={**kwargs, "time_s": 0.5}, duration=2.0)
    assert Disturbance(**kwargs, mode="jump").displacement_m == kwargs["displacement_m"]  # a jump has no pulse


@pytest.mark.slow
@pytest.mark.parametrize("variant", ["default", "low_friction"])
@pytest.mark.parametrize("pulse_s", [0.1, 0.3, 0.6])
def test_pushes_at_the_bound_are_realised(variant, pulse_s):
    """At max_pulse_displacement_m the plan succeeds, at rest and driving, in directions off the body axes."""
    size = max_pulse_displacement_m(pulse_s)
    for drive in (np.zeros(3), DRIVE):
        env = MecanumTrackEnv(disturbance=None, variant=variant, initial_pose=START, max_distance_error=None)
        env.reset(seed=0)
        action = env.kinematics.wheel_from_body @ drive
        for _ in range(2):
            env.step(action)
        for angle in (20, 70, 135):
            dist = Disturbance(size, direction=_direction(angle), pulse_s=pulse_s, pure_translation=angle == 70)
            report = plan_push(env.model, env.data, env.robot.index.body, env.robot.index.qpos, dist)
            assert report.predicted_displacement_m == pytest.approx(size, rel=dist.tolerance)
            assert report.max_tilt_rad <= MAX_TILT_RAD


def test_push_that_tips_the_chassis_is_refused_by_the_planner(monkeypatch):
    """From a state where even an allowed push would tip the chassis, the planner refuses (here: a 1 deg limit)."""
    monkeypatch.setattr(push, "MAX_TILT_RAD", np.radians(1.0))
    with pytest.raises(ConfigError, match=r"tilts the chassis by .* deg \(limit 1 deg\)"):
        _plan_from_rest(Disturbance(0.6, direction=_direction(90), pulse_s=0.2))
