"""Path-tracking controllers for an omni-directional chassis (numpy, OSQP, scipy; never imports ``mecanum_sim``).

A controller gets plain values (the 3 x n wheel-to-body matrix, the wheel-speed limit, the control
period, the pose, the reference sampled at the control period), so it runs without MuJoCo.
"""

from controllers.anfis import ANFIS, ANFISFormatError
from controllers.anfis_mpc import ANFISMPCController, ANFISMPCStep
from controllers.feedforward import FeedForwardController, FeedForwardStep
from controllers.fuzzy_pid import FuzzyPIDController
from controllers.mpc import REFERENCE_SELECTIONS, MPCConfig, MPCController, MPCStep
from controllers.pid import PIDController
from controllers.preview import PreviewPointController
from controllers.types import Controller, ControllerConfigError, ControllerError, StepReport

__all__ = [
    "ANFIS",
    "ANFISFormatError",
    "ANFISMPCController",
    "ANFISMPCStep",
    "FeedForwardController",
    "FeedForwardStep",
    "FuzzyPIDController",
    "Controller",
    "ControllerConfigError",
    "ControllerError",
    "MPCConfig",
    "MPCController",
    "MPCStep",
    "PIDController",
    "PreviewPointController",
    "REFERENCE_SELECTIONS",
    "StepReport",
]
