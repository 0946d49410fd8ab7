"""MecanumTrack-v1 (and -v0): API conformance, determinism, action handling, faults and the push."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mecanum_sim  # noqa: F401  (registers the env)
from controllers.feedforward import FeedForwardController
from mecanum_sim.errors import ConfigError
from mecanum_sim.runs.runner import run_episode


@pytest.mark.parametrize("backend", ["mujoco", "kinematic"])
def test_check_env_passes(backend):
    env = gym.make("MecanumTrack-v1", backend=backend, duration=3.0)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_make_without_prior_import():
    code = (
        "import gymnasium as g; e = g.make('mecanum_sim:MecanumTrack-v1', duration=1.0, backend='kinematic'); "
        "print(e.reset(seed=0)[0].shape)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "(25,)"


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(mode):
    envs = gym.make_vec("mecanum_sim:MecanumTrack-v1", num_envs=2, vectorization_mode=mode, duration=1.0)
    obs, info = envs.reset(seed=0)
    assert obs.shape == (2, 25)
    obs, rew, term, trunc, info = envs.step(np.zeros((2, 4), dtype=np.float32))
    assert rew.shape == (2,) and np.all(np.isfinite(obs))
    envs.close()


def _rollout(env, actions, seed=0):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, *_ = env.step(a)
        out.append(obs)
    return np.array(out)


def test_same_seed_and_actions_bit_identical():
    rng = np.random.default_rng(3)
    actions = rng.uniform(-2, 2, size=(8, 4)).astype(np.float32)
    env = gym.make("MecanumTrack-v1", duration=4.0, disturbance=None, max_distance_error=None)
    a = _rollout(env, actions)
    b = _rollout(gym.make("MecanumTrack-v1", duration=4.0, disturbance=None, max_distance_error=None), actions)
    c = _rollout(env, actions)  # the same env again after reset
    assert np.array_equal(a, b) and np.array_equal(a, c)


def test_info_keys_and_paper_errors():
    env = gym.make("MecanumTrack-v1", backend="kinematic", randomization="none")
    _, info = env.reset()
    for key in ("pose", "reference", "dl", "dphi", "wheel_speeds", "slip", "time", "scenario"):
        assert key in info
    # Path I starts at [0, 0, 0] against a reference at [0, 1, 0.5]: 1 m and 0.5 rad, x100 (Eq. 29).
    assert info["dl"] == pytest.approx(100.0) and info["dphi"] == pytest.approx(50.0)
    _, _, _, _, info = env.step(np.zeros(4))
    assert {"reward_distance", "reward_heading", "command"} <= set(info)


def test_actions_checked_and_clipped():
    env = gym.make("MecanumTrack-v1", backend="kinematic", duration=2.0)
    env.reset()
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([0, np.nan, 0, 0]))
    _, _, _, _, info = env.step(np.array([20.0, -20.0, 1.0, 0.0]))
    assert np.array_equal(info["command"], [7.0, -7.0, 1.0, 0.0])


def test_truncates_at_duration_and_resets_after_termination():
    env = gym.make("MecanumTrack-v1", backend="kinematic", duration=2.0, max_distance_error=None)
    env.reset()
    steps = 0
    while True:
        _, _, term, trunc, info = env.step(np.zeros(4))
        steps += 1
        if term or trunc:
            break
    assert trunc and steps == 4 and info["termination_reason"] == "duration"
    # Drive away from the path: terminated off_path, then reset works.
    env = gym.make("MecanumTrack-v1", backend="kinematic", duration=2.0, max_distance_error=1.2)
    env.reset()
    away = env.unwrapped.kinematics.wheel_from_body @ np.array([0.0, -1.0, 0.0])  # body -y = away from the circle
    for _ in range(4):
        _, _, term, _, info = env.step(away)
        if term:
            break
    assert term and info["termination_reason"] == "off_path"
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(4))
    obs, info = env.reset()
    assert info["time"] == 0.0 and np.all(np.isfinite(obs))


def test_physics_fault_ends_episode_with_reason(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes MUJOCO_LOG.TXT into the working directory on a warning
    env = gym.make("MecanumTrack-v1", duration=3.0, disturbance=None)
    env.reset()
    env.unwrapped.data.qvel[0] = np.nan
    _, _, term, trunc, info = env.step(np.zeros(4))
    assert term and not trunc and info["termination_reason"].startswith("physics_fault")
    env.reset()
    _, _, term, _, _ = env.step(np.zeros(4))
    assert not term


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"backend": "bullet"}, "backend"),
        ({"control_period": 0.0031}, "control_period"),
        ({"duration": -1.0}, "duration"),
        ({"initial_pose": [0, 0]}, "initial_pose"),
        ({"variant": "ice"}, "low_friction"),
        ({"disturbance": "lots"}, "disturbance"),
        ({"disturbance": "0.2,100"}, "not within the 30 s episode"),
        ({"disturbance": {"distance_m": 0.2}}, "valid fields: displacement_m"),
    ],
)
def test_bad_options_raise_project_error(kwargs, message):
    with pytest.raises((ConfigError, mecanum_sim.MecanumSimError), match=message):
        gym.make("MecanumTrack-v1", **kwargs)


def _feedforward_run(**kwargs):
    env = gym.make("MecanumTrack-v1", initial_pose=[0.0, 1.0, 0.5], **kwargs)
    base = env.unwrapped
    return run_episode(env, FeedForwardController(base.wheel_to_body, base.control_period), seed=0)


@pytest.mark.parametrize("displacement, direction", [(0.2, (1, 0)), (0.1, (-1, -1))])
def test_push_realises_requested_displacement(displacement, direction):
    """Open loop, pushed vs not pushed: the position difference at the end of the
    0.3 s pulse (10.3 s) is the requested one within 5 %, although the
    feed-forward commands change every 0.1 s during the pulse."""
    common = dict(duration=11.0, control_period=0.1)
    dist = {"displacement_m": displacement, "direction": direction}
    pushed = _feedforward_run(disturbance=dist, **common)
    plain = _feedforward_run(disturbance=None, **common)
    k = int(round(10.3 / 0.1))
    delta = pushed.pose[k, :2] - plain.pose[k, :2]
    assert pushed.push is not None and pushed.push.peak_force_n > 0 and pushed.push.end_time_s == pytest.approx(10.3)
    requested = displacement * np.array(direction) / np.linalg.norm(direction)
    assert np.linalg.norm(delta - requested) <= 0.05 * displacement
    # Before the push the two runs are identical.
    k0 = int(round(10.0 / 0.1))
    assert np.array_equal(pushed.pose[: k0 + 1], plain.pose[: k0 + 1])


def test_kinematic_push_is_an_exact_jump():
    pushed = _feedforward_run(
        backend="kinematic", disturbance={"displacement_m": 0.2, "time_s": 2.0, "direction": (0, 1)}, duration=3.0
    )
    plain = _feedforward_run(backend="kinematic", disturbance=None, duration=3.0)
    np.testing.assert_allclose(pushed.pose[-1, :2] - plain.pose[-1, :2], [0.0, 0.2], atol=1e-12)


@pytest.mark.parametrize("backend", ["mujoco", "kinematic"])
def test_frame_sampling_does_not_change_the_physics(backend):
    """30 Hz frames (every 17 physics steps, not a divisor of 250 per period): exact times, uniform spacing."""
    runs = {}
    for rate in (None, 30.0):
        env = gym.make("MecanumTrack-v1", backend=backend, duration=2.0, frame_rate=rate, disturbance=None)
        obs = _rollout(env, [np.array([1.0, 2.0, 1.5, 0.5])] * 4)
        runs[rate] = obs
        if backend == "mujoco":
            assert env.unwrapped.data.time == pytest.approx(2.0, abs=1e-9)
    assert np.array_equal(runs[None], runs[30.0])
    frames = env.unwrapped.frames
    gaps = np.diff(frames.t)
    assert frames.t[0] == 0.0 and frames.t[-1] == pytest.approx(2.0)
    assert np.allclose(gaps[:-1], gaps[0]) and gaps[-1] <= gaps[0] + 1e-12


@pytest.mark.parametrize("backend", ["mujoco", "kinematic"])
def test_get_set_state_continues_bit_identically(backend):
    actions = [np.array([2.0, 1.0, -1.0, 0.5])] * 3 + [np.array([-1.0, 2.0, 2.0, 1.0])] * 3
    env = gym.make("MecanumTrack-v1", backend=backend, duration=5.0).unwrapped
    env.reset()
    for a in actions[:2]:
        env.step(a)
    state = env.get_state()
    first = [env.step(a)[0] for a in actions[2:]]
    other = gym.make("MecanumTrack-v1", backend=backend, duration=5.0).unwrapped
    other.reset()
    other.set_state(state)
    env.set_state(state)
    assert np.array_equal(first, [env.step(a)[0] for a in actions[2:]])
    assert np.array_equal(first, [other.step(a)[0] for a in actions[2:]])
    with pytest.raises(TypeError, match="EnvState"):
        env.set_state("nope")


def test_step_before_reset_is_refused():
    env = gym.make("MecanumTrack-v1", backend="kinematic").unwrapped
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(4))


def test_runner_refuses_a_controller_built_for_another_period():
    from controllers import MPCConfig, MPCController

    env = gym.make("MecanumTrack-v1", backend="kinematic", control_period=0.25)
    with pytest.raises(ConfigError, match=r"control period \(0.5 s\) differs from the env's \(0.25 s\)"):
        run_episode(env, MPCController(env.unwrapped.wheel_to_body, MPCConfig()))


@pytest.mark.parametrize("backend", ["mujoco", "kinematic"])
def test_fast_variant_runs_periods_of_whole_4ms_steps(backend):
    """models/README.md, "The fast variant": 4 ms steps, so 0.25 s is refused naming the timestep; 0.2 s runs."""
    with pytest.raises(ConfigError, match=r"multiple of the physics timestep 0.004 s"):
        gym.make("MecanumTrack-v1", variant="fast", backend=backend, control_period=0.25)
    env = gym.make(
        "MecanumTrack-v1", variant="fast", backend=backend, control_period=0.2, duration=1.0, disturbance=None
    )
    base = env.unwrapped
    assert base.robot.timestep_s == 0.004 and base.dt == pytest.approx(0.2)
    result = run_episode(env, FeedForwardController(base.wheel_to_body, base.control_period), seed=0)
    assert result.termination_reason == "duration" and result.t[-1] == pytest.approx(1.0)
    assert np.all(np.isfinite(result.pose))


def test_v0_keeps_its_reward_and_deterministic_start():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        env = gym.make("mecanum_sim:MecanumTrack-v0", backend="kinematic")
    a = env.reset(seed=0)[1]["pose"]
    b = env.reset(seed=1)[1]["pose"]
    assert np.array_equal(a, b) and np.array_equal(a, [0.0, 0.0, 0.0])
    _, reward, _, _, info = env.step(np.zeros(4))
    assert reward == pytest.approx(-info["dl"] / 100.0 - 0.1 * abs(info["dphi"]) / 100.0)
