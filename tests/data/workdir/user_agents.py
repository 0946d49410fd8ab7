"""Agents for the bad-input corpus (tests/data/bad_cli_args.txt): each breaks one rule of an agent."""

import contextlib
import time

import numpy as np

from controllers.types import BasicStep


def zeros(obs):
    return np.zeros(4)


def returns_nan(obs):
    return np.full(4, np.nan)


def returns_inf(obs):
    return np.array([np.inf, 0.0, 0.0, 0.0])


def returns_none(obs):
    return None


def returns_text(obs):
    return "fast"


def returns_matrix(obs):
    return np.zeros((2, 2))


def returns_five(obs):
    return [0.0] * 5


def returns_complex(obs):
    return np.zeros(4, dtype=complex)


def returns_bool(obs):
    return np.ones(4, dtype=bool)


def raises(obs):
    raise ZeroDivisionError("the policy divided by zero")


def sleeps(obs):
    # A policy that swallows errors still ends at the episode's time limit.
    with contextlib.suppress(Exception):
        time.sleep(3600)
    return np.zeros(4)


not_callable = 5


def factory_raises(env):
    raise RuntimeError("no GPU here")


def factory_returns_int(env):
    return 3


class _ThreeWheels:
    name = "three wheels"

    def __init__(self, control_period_s):
        self.control_period_s = control_period_s

    def reset(self, reference_poses):
        pass

    def step(self, k, pose):
        return BasicStep(np.zeros(3))


def three_wheels(env):
    return _ThreeWheels(env.control_period)
