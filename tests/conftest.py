"""Shared fixtures: compiled models are cached per session (compiling costs ~50 ms)."""

from __future__ import annotations

import os

# The suite's matrices are tiny; two BLAS threads per process on a shared 2-core
# machine only fight each other (measured 3-6x slower ANFIS fits). Must be set
# before numpy is imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import pytest  # noqa: E402

from mecanum_sim.physics.model import kinematics_from_model, load_model  # noqa: E402


@pytest.fixture(scope="session")
def default_model():
    return load_model("default")


@pytest.fixture(scope="session")
def low_friction_model():
    return load_model("low_friction")


@pytest.fixture(scope="session")
def default_kinematics(default_model):
    return kinematics_from_model(default_model)[0]
