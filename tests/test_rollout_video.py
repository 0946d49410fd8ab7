"""A rollout's video: frames at the video rate, bodies placed as mj_kinematics does, drawn as env.render() does."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from mecanum_sim.errors import RecordingError
from mecanum_sim.io.gl_backend import RenderError, select_gl_backend
from mecanum_sim.io.render import ChassisRenderer
from mecanum_sim.io.rollout_video import place_bodies, video_frame_indices, write_rollout_video
from mecanum_sim.runs.experiments import RolloutSpec, make_controller
from mecanum_sim.runs.runner import run_episode
from mecanum_sim.task.env import MecanumTrackEnv


def test_video_frames_are_the_samples_nearest_the_video_times():
    times = np.arange(0.0, 1.0001, 0.034)  # 30 Hz rounded to the 2 ms step, as the env samples
    picks = video_frame_indices(times, 10.0)
    assert len(picks) == 10  # t = 0, 0.1, ..., 0.9 (the last sample is at 0.986 s)
    assert np.all(np.abs(times[picks] - np.arange(10) / 10.0) <= 0.017 + 1e-12)
    np.testing.assert_array_equal(
        video_frame_indices(np.array([0.0, 0.5, 1.0]), 4.0), [0, 0, 1, 1, 2]
    )  # sparse: repeated
    np.testing.assert_array_equal(video_frame_indices(np.array([0.0]), 10.0), [0])


def test_placed_bodies_are_what_mj_kinematics_gives(default_model):
    data = mujoco.MjData(default_model)
    rng = np.random.default_rng(0)
    for _ in range(200):
        data.ctrl[:] = rng.uniform(-5, 5, default_model.nu)
        mujoco.mj_step(default_model, data)
    mujoco.mj_kinematics(default_model, data)
    mujoco.mj_camlight(default_model, data)
    placed = mujoco.MjData(default_model)
    place_bodies(default_model, placed, data.xpos.copy(), data.xquat.copy())
    for field in ("xpos", "xmat", "geom_xpos", "geom_xmat", "site_xpos", "site_xmat", "light_xpos", "light_xdir"):
        np.testing.assert_allclose(getattr(placed, field), getattr(data, field), atol=1e-12, err_msg=field)


def test_a_video_frame_is_what_env_render_draws():
    """On the mujoco backend, whose MjData has its lights placed by mj_step (the kinematic backend's has not)."""
    try:
        select_gl_backend()
    except RenderError as exc:
        pytest.skip(f"no headless GL here: {exc}")
    env = MecanumTrackEnv(backend="mujoco", duration=2.0, frame_rate=10.0, render_mode="rgb_array", width=96, height=96)
    result = run_episode(env, make_controller(RolloutSpec(controller="mpc"), env), seed=0)
    expected = env.render()  # the final state, the final reference pose
    with ChassisRenderer(env.model, width=96, height=96, reference_path=env.reference_samples()) as renderer:
        data = mujoco.MjData(env.model)
        place_bodies(env.model, data, result.frames.xpos[-1], result.frames.xquat[-1])
        frame = renderer.render(data, reference_pose=env.path.sample(np.array([2.0]))[0])
    env.close()
    np.testing.assert_array_equal(frame, expected)


def test_no_frames_no_video(tmp_path):
    env = MecanumTrackEnv(backend="kinematic", duration=1.0)
    with pytest.raises(RecordingError, match="sampled no body frames"):
        write_rollout_video(tmp_path / "v.mp4", env.model, None, env.path.sample, 10.0)
    assert list(tmp_path.iterdir()) == []


def test_a_result_video_draws_the_trail_the_estimate_the_push_and_the_numbers(tmp_path):
    try:
        select_gl_backend()
    except RenderError as exc:
        pytest.skip(f"no headless GL here: {exc}")
    from mecanum_sim.io.render_overlay import Overlay
    from mecanum_sim.io.rollout_video import result_overlays, write_result_video

    spec = RolloutSpec(controller="mpc", backend="kinematic", feedback="ekf", duration=3.0, disturbance="0.2,1")
    env = MecanumTrackEnv(backend="kinematic", feedback="ekf", duration=3.0, disturbance="0.2,1", frame_rate=10.0)
    result = run_episode(env, make_controller(spec, env), seed=0)
    overlays = result_overlays(result, env.robot.index.body, 10.0)
    during, after = overlays(12, 12), overlays(25, 25)  # 1.2 s: the push arrow is shown; 2.5 s: gone
    assert during.arrow is not None and after.arrow is None
    assert [len(points) for points, _ in after.trails] == [26, 6]  # body frames so far; control samples so far
    assert "t =  2.50 s" in after.text and "believed dl" in after.text
    with ChassisRenderer(env.model, width=96, height=96) as renderer:
        env.reset(seed=0)
        env.physics.body_poses()
        plain = renderer.render(env.data)
        drawn = renderer.render(env.data, overlay=Overlay(after.trails, during.arrow, after.text))
    assert np.any(plain != drawn)
    count = write_result_video(tmp_path / "run.mp4", env, result, 10.0, top_down=True, width=64, height=64)
    assert count == 31 and (tmp_path / "run.mp4").stat().st_size > 0
