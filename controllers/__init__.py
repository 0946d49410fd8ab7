"""Path-tracking controllers for a Mecanum (or any omni-directional) chassis: pure numpy + OSQP.

This package never imports ``mecanum_sim``: a controller is handed plain
arrays and values (the 3 x n wheel-to-body matrix, the wheel-speed limit, the
control period, the pose, the reference sampled at the control period) so it
can be tested without MuJoCo and used on a real robot.

Modules: :mod:`~controllers.mpc` (the paper's MPC), :mod:`~controllers.anfis`
(the ANFIS network and its training), :mod:`~controllers.anfis_mpc` (the MPC
with q chosen by the ANFIS), :mod:`~controllers.feedforward` (open-loop
baseline), :mod:`~controllers.pid`, :mod:`~controllers.fuzzy_pid` and
:mod:`~controllers.preview` (feedback baselines on
:mod:`~controllers.baseline`), :mod:`~controllers.se2` (angles, errors, chords),
:mod:`~controllers.paper` (the paper's constants), :mod:`~controllers.types`
(errors, step report, controller protocol).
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
