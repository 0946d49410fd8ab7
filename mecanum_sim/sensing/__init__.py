"""Sensor models (encoders, IMU, absolute fixes) and pose estimators, in plain numpy.

Per control period: ``RawStream`` -> ``SensorSuite.measure`` -> ``Measurements`` -> estimator -> ``PoseEstimate``.
"""

from mecanum_sim.sensing.estimators import (
    FEEDBACK_MODES,
    EKFEstimator,
    Estimator,
    OdometryEstimator,
    OdometryGyroEstimator,
    PoseEstimate,
    TruthEstimator,
    make_estimator,
)
from mecanum_sim.sensing.sensors import Fix, Measurements, RawStream, SensorSuite
from mecanum_sim.sensing.spec import SensorSpec

__all__ = [
    "FEEDBACK_MODES",
    "EKFEstimator",
    "Estimator",
    "Fix",
    "Measurements",
    "OdometryEstimator",
    "OdometryGyroEstimator",
    "PoseEstimate",
    "RawStream",
    "SensorSpec",
    "SensorSuite",
    "TruthEstimator",
    "make_estimator",
]
