"""Procedural paths: seeded, smooth, closed, inside the speed, acceleration and turn-rate limits."""

import numpy as np
import pytest

from mecanum_sim.errors import PathError
from mecanum_sim.task.procedural import LIMITS, PERIOD_S, parse, procedural_path


@pytest.mark.parametrize("seed", range(8))
def test_limits_hold_and_velocity_is_the_derivative(seed):
    p = procedural_path(seed)
    t = np.linspace(0.0, PERIOD_S, 6001)
    poses, vel = p.sample(t), p.velocity(t)
    acc = np.gradient(vel, t, axis=0)
    assert np.hypot(vel[:, 0], vel[:, 1]).max() <= LIMITS["speed"] * (1 + 1e-3)
    assert np.hypot(acc[:, 0], acc[:, 1]).max() <= LIMITS["accel"] * (1 + 1e-2)
    assert np.abs(vel[:, 2]).max() <= LIMITS["turn_rate"] * (1 + 1e-3)
    np.testing.assert_allclose(np.gradient(poses, t, axis=0)[5:-5], vel[5:-5], atol=1e-4)
    np.testing.assert_allclose(p.sample([0.0])[0], p.sample([PERIOD_S])[0], atol=1e-9)  # closed
    np.testing.assert_array_equal(p.start_pose, poses[0])


def test_seeded_and_distinct():
    np.testing.assert_array_equal(procedural_path(3).sample([1.0, 7.0]), parse("procedural:3").sample([1.0, 7.0]))
    assert not np.allclose(procedural_path(3).sample([7.0]), procedural_path(4).sample([7.0]))


@pytest.mark.parametrize("bad", ["procedural:", "procedural:-1", "procedural:x", "procedural:1.5"])
def test_bad_names_are_one_line_errors(bad):
    with pytest.raises(PathError, match="procedural:<seed>"):
        parse(bad)
