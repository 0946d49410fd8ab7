"""The task suite is registered, its thresholds separate the MPC from trivial policies, and the
reward cannot be gamed: bounded per step, leaving early never beats staying."""

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import mecanum_sim  # noqa: F401
from mecanum_sim.task.env import MecanumTrackEnv
from mecanum_sim.task.suite import BENCHMARKING, SENSING, TASKS, task

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
from suite_thresholds import episode_return  # noqa: E402


def test_every_task_is_registered_with_limits():
    for t in TASKS.values():
        spec = gym.spec(t.env_id)
        assert spec.max_episode_steps == t.max_episode_steps > 0
        assert spec.reward_threshold == t.reward_threshold is not None
        assert t.env_id.endswith("-v1")
    assert "MecanumTrack-v0" in gym.registry and "MecanumTrack-v1" in gym.registry
    twinned = [n for n in BENCHMARKING if not n.endswith("_odometry")]  # the 0.3 floor has no kinematic twin
    assert set(BENCHMARKING) | {f"{n}_kinematic" for n in twinned} == set(TASKS)
    with pytest.raises(mecanum_sim.ConfigError, match="Unknown task 'strafing'"):
        task("strafing")


@pytest.mark.parametrize("name", [n for n in TASKS if n.endswith("_kinematic")])
def test_threshold_between_mpc_and_trivial_policies(name):
    env = gym.make(TASKS[name].env_id)
    mpc, _ = episode_return(env, "mpc", seed=0)
    zero, _ = episode_return(env, "zero", seed=0)
    away, _ = episode_return(env, "away", seed=0)
    assert mpc > TASKS[name].reward_threshold > zero > away


def test_threshold_on_a_mujoco_task():
    env = gym.make(TASKS["strafe"].env_id)
    assert (
        episode_return(env, "mpc", seed=0)[0]
        > TASKS["strafe"].reward_threshold
        > episode_return(env, "zero", seed=0)[0]
    )


def test_reward_is_bounded_and_its_terms_sum_to_it():
    env = MecanumTrackEnv(backend="kinematic")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(20):
        _, reward, term, trunc, info = env.step(rng.uniform(env.ctrl_low, env.ctrl_high))
        assert 0.0 <= reward <= 1.0
        assert reward == pytest.approx(info["reward_distance"] + info["reward_heading"])
        if term or trunc:
            break


def _mpc_then_leave(env, leave_at: int | None) -> tuple[float, str]:
    """Track with the MPC, then (from step ``leave_at``) drive off at full speed until the episode ends."""
    from controllers import MPCConfig, MPCController
    from mecanum_sim.runs.runner import REFERENCE_MARGIN_STEPS

    base = env.unwrapped
    _, info = env.reset(seed=0)
    mpc = MPCController(
        base.wheel_to_body, MPCConfig(control_period_s=base.control_period, weight_ratio_q=base.path.default_q)
    )
    mpc.reset(base.reference_samples(REFERENCE_MARGIN_STEPS))
    total, k = 0.0, 0
    while True:
        leaving = leave_at is not None and k >= leave_at
        action = np.full(base.robot.n_wheels, 7.0) if leaving else mpc.step(k, info["pose"]).u
        _, reward, term, trunc, info = env.step(action)
        total, k = total + reward, k + 1
        if term or trunc:
            return total, info["termination_reason"]


@pytest.mark.parametrize("name", ["circle_kinematic", "paper_circle_kinematic", "strafe_kinematic"])
def test_ending_early_never_beats_staying(name):
    env = gym.make(TASKS[name].env_id)
    stay, reason = _mpc_then_leave(env, None)
    assert reason == "duration"
    for leave_at in (0, 5, 20, 40, 55):
        early, early_reason = _mpc_then_leave(env, leave_at)
        assert early_reason == "off_path" or leave_at >= 55
        assert early <= stay


def test_is_success_only_at_episode_end():
    env = gym.make(TASKS["strafe_kinematic"].env_id)
    _, info = env.reset(seed=0)
    assert "is_success" not in info
    _, _, _, _, info = env.step(np.zeros(4))
    assert "is_success" not in info


def test_dt_is_the_control_period():
    env = gym.make(TASKS["strafe_kinematic"].env_id)
    assert env.unwrapped.dt == 0.5


def test_every_family_has_sensing_twins():
    families = [n for n in BENCHMARKING if not n.endswith(("_ekf", "_odometry"))]
    for name in families:
        ekf, odometry = TASKS[f"{name}_ekf"], TASKS[f"{name}_odometry"]
        assert ekf.kwargs["feedback"] == "ekf" and TASKS[f"{name}_ekf_kinematic"].kwargs["backend"] == "kinematic"
        assert "randomization" in ekf.kwargs and ekf.max_episode_steps == TASKS[name].max_episode_steps
        assert odometry.kwargs["feedback"] == "odometry" and odometry.kwargs["variant"] == "low_friction"
    assert set(SENSING) == {n for n in TASKS if "_ekf" in n or n.endswith("_odometry")}
    assert TASKS["circle_ekf"].env_id == "MecanumCircleEKF-v1"


def test_a_sensing_task_feeds_the_estimate():
    env = gym.make(TASKS["strafe_odometry"].env_id)
    _, info = env.reset(seed=0)
    for _ in range(3):
        _, _, _, _, info = env.step(np.full(4, 2.0))
    assert env.unwrapped.feedback == "odometry" and not np.array_equal(info["estimate"], info["pose"])


@pytest.mark.slow
def test_check_env_passes_with_defaults_for_every_registered_id():
    """Gymnasium's checker, render modes included, on this (possibly headless) machine."""
    from gymnasium.utils.env_checker import check_env

    for t in TASKS.values():
        env = gym.make(t.env_id)
        check_env(env.unwrapped)
        env.close()
