"""Headless rendering (rgb, metric depth), GL backend selection, the human-mode guard, and video files.

Rendering tests need EGL or OSMesa and skip, saying which backends failed and
why, where neither works; video tests need the ``video`` extra.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from mecanum_sim.errors import ConfigError, RecordingError
from mecanum_sim.io import gl_backend
from mecanum_sim.io.gl_backend import RenderError, select_gl_backend
from mecanum_sim.io.render import ChassisRenderer
from mecanum_sim.io.video import write_video
from mecanum_sim.physics.model import ChassisIndex

SIZE = 121  # odd: the centre pixel lies exactly on the optical axis


@pytest.fixture(scope="module")
def gl(default_model) -> str:
    """The working GL backend; skips, with each backend's failure, where none renders."""
    try:
        with ChassisRenderer(default_model, width=8, height=8) as renderer:
            return renderer.backend
    except RenderError as exc:
        pytest.skip(f"no headless OpenGL here: {exc}")


@pytest.fixture
def scene(default_model):
    data = mujoco.MjData(default_model)
    return default_model, data, ChassisIndex(default_model)


def place(model, data, index, x: float, y: float, z: float | None = None) -> None:
    """What the kinematic backend does: write the free joint, then make the body poses current."""
    data.qpos[index.qpos : index.qpos + 2] = [x, y]
    if z is not None:
        data.qpos[index.qpos + 2] = z
    mujoco.mj_kinematics(model, data)


def centre(image: np.ndarray, half: int = 2) -> np.ndarray:
    c = image.shape[0] // 2
    return (
        image[c - half : c + half + 1, c - half : c + half + 1].reshape(-1, *image.shape[2:]).astype(float).mean(axis=0)
    )


def test_rgb_frame_shows_the_chassis_at_the_centre_wherever_it_is(gl, scene):
    model, data, index = scene
    with ChassisRenderer(model, width=SIZE, height=SIZE) as renderer:
        place(model, data, index, 0.0, 0.0)
        home = renderer.render(data)
        place(model, data, index, 3.0, -2.0)
        moved = renderer.render(data)
        place(model, data, index, 3.0, -2.0, z=-1.0)  # under the opaque floor: only floor is seen
        hidden = renderer.render(data)
    assert home.shape == (SIZE, SIZE, 3) and home.dtype == np.uint8
    assert home.std() > 10.0  # not a blank image
    assert np.abs(centre(home) - centre(moved)).max() < 10.0  # the camera followed: same chassis face
    assert np.abs(centre(home) - centre(hidden)).max() > 40.0  # and it was the chassis, not the floor
    assert centre(home).mean() > centre(hidden).mean()  # light-grey chassis over the dark-blue floor


def test_reference_path_and_pose_are_drawn(gl, scene):
    model, data, index = scene
    place(model, data, index, 0.0, 0.0)
    path = np.column_stack([np.linspace(-1.0, 1.0, 50), np.full(50, 0.6), np.zeros(50)])
    with ChassisRenderer(model, width=SIZE, height=SIZE) as renderer:
        plain = renderer.render(data).astype(int)
        renderer.set_reference_path(path)
        with_path = renderer.render(data).astype(int)
        renderer.set_reference_path(None)
        with_pose = renderer.render(data, reference_pose=[0.6, -0.6, 0.5]).astype(int)
    changed = np.any(with_path != plain, axis=2)
    assert changed.sum() > 100
    r, g, b = with_path[changed].mean(axis=0)
    assert r > g > b  # the orange line
    changed = np.any(with_pose != plain, axis=2)
    assert changed.sum() > 50
    r, g, b = with_pose[changed].mean(axis=0)
    assert g > r and g > b  # the green footprint and arrow


def test_depth_is_metric_and_matches_a_ray_cast(gl, scene):
    model, data, index = scene
    place(model, data, index, 0.5, 0.2)
    distance, azimuth, elevation = 3.0, 60.0, -30.0
    with ChassisRenderer(
        model,
        mode="depth_array",
        width=SIZE,
        height=SIZE,
        camera_distance=distance,
        camera_azimuth=azimuth,
        camera_elevation=elevation,
    ) as renderer:
        depth = renderer.render(data)
    assert depth.shape == (SIZE, SIZE) and depth.dtype == np.float32
    az, el = np.radians(azimuth), np.radians(elevation)
    forward = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    lookat = np.array([0.5, 0.2, model.qpos0[index.qpos + 2]])
    geomid = np.zeros(1, dtype=np.int32)
    visible = np.array([1, 1, 1, 0, 0, 0], dtype=np.uint8)  # the groups MjvOption shows by default
    hit = mujoco.mj_ray(model, data, lookat - distance * forward, forward, visible, 1, -1, geomid)
    assert model.geom_bodyid[geomid[0]] == index.body  # the axis hits the chassis
    assert depth[SIZE // 2, SIZE // 2] == pytest.approx(hit, abs=0.005)
    assert 0.5 < hit < distance
    near, far = (model.vis.map.znear * model.stat.extent, model.vis.map.zfar * model.stat.extent)
    assert near <= depth.min() and depth.max() <= far
    assert depth[-1].max() < depth[0].min()  # the floor recedes towards the top of the image


def test_depth_is_the_far_plane_where_nothing_is_hit_and_has_no_overlays(gl, scene):
    model, data, index = scene
    place(model, data, index, 0.0, 0.0)
    path = np.column_stack([np.linspace(-1.0, 1.0, 20), np.zeros(20)])
    with ChassisRenderer(
        model, mode="depth_array", width=SIZE, height=SIZE, camera_distance=1.0, camera_elevation=-5.0
    ) as renderer:
        up = renderer.render(data)  # near the horizon: the upper part of the 45 deg view is sky
        renderer.set_reference_path(path)
        up_with_path = renderer.render(data, reference_pose=[0.0, 0.0, 0.0])
    far = model.vis.map.zfar * model.stat.extent
    assert up[0] == pytest.approx(np.full(SIZE, far), rel=1e-4)
    # rtol: the first frame of a context differs by ~0.2 mm at 40 m; an overlay would move depth by centimetres.
    np.testing.assert_allclose(up, up_with_path, rtol=1e-5, atol=0.0)


def test_close_is_idempotent_and_render_after_close_fails(gl, scene):
    model, data, _ = scene
    renderer = ChassisRenderer(model, width=32, height=32)
    renderer.close()
    renderer.close()
    with pytest.raises(RenderError, match="closed"):
        renderer.render(data)


def test_frames_larger_than_the_model_framebuffer_enlarge_it(gl, scene):
    model, data, _ = scene
    mujoco.mj_kinematics(model, data)
    width = model.vis.global_.offwidth + 40
    with ChassisRenderer(model, width=width, height=64) as renderer:
        assert renderer.render(data).shape == (64, width, 3)


def test_bad_arguments_say_what_is_valid(gl, scene):
    model, data, _ = scene
    with pytest.raises(ConfigError, match="rgb_array, depth_array, human"):
        ChassisRenderer(model, mode="rgb")
    with pytest.raises(ConfigError, match="width"):
        ChassisRenderer(model, width=0)
    with pytest.raises(ConfigError, match="camera_distance"):
        ChassisRenderer(model, camera_distance=-1.0)
    with pytest.raises(ConfigError, match="reference_path"):
        ChassisRenderer(model, reference_path=np.zeros((5, 4)))
    with ChassisRenderer(model, width=32, height=32) as renderer, pytest.raises(ConfigError, match="reference_pose"):
        renderer.render(data, reference_pose=[0.0, np.nan, 0.0])


def test_human_mode_without_a_display_raises_before_any_viewer(monkeypatch, default_model):
    import mujoco.viewer

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.setattr(mujoco.viewer, "launch_passive", lambda *a, **k: pytest.fail("viewer launched headless"))
    with pytest.raises(RenderError, match="needs a display"):
        ChassisRenderer(default_model, mode="human")


HUMAN_SCRIPT = """
import mujoco, numpy as np
from mecanum_sim.physics.model import load_model
from mecanum_sim.io.render import ChassisRenderer
model = load_model(); data = mujoco.MjData(model); mujoco.mj_kinematics(model, data)
path = np.column_stack([np.linspace(0.0, 3.0, 11), np.zeros(11)])
renderer = ChassisRenderer(model, mode="human", reference_path=path)
frames = [renderer.render(data, reference_pose=[1.0, 0.0, 0.0]) for _ in range(3)]
print(frames, renderer._viewer.user_scn.ngeom)
renderer.close()
renderer.close()
print("closed")
"""


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="needs xvfb-run (apt-get install xvfb) for a display")
def test_human_mode_shows_the_overlay_in_the_viewer_and_exits_cleanly():
    """In a subprocess under a virtual display: the viewer must never take the test process down."""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    run = subprocess.run(
        ["xvfb-run", "-a", sys.executable, "-c", HUMAN_SCRIPT], env=env, capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.split() == ["[None,", "None,", "None]", "12", "closed"]  # 10 path segments, footprint, arrow


def test_kinematics_between_steps_leaves_the_physics_unchanged(default_model):
    """The renderer's contract for the mujoco backend: refreshing body poses before a frame is harmless."""
    index = ChassisIndex(default_model)
    plain, refreshed = mujoco.MjData(default_model), mujoco.MjData(default_model)
    for d in (plain, refreshed):
        d.ctrl[index.actuators] = [3.0, -2.0, 3.0, -2.0]
    for _ in range(100):
        mujoco.mj_step(default_model, plain)
        mujoco.mj_step(default_model, refreshed)
        mujoco.mj_kinematics(default_model, refreshed)
    np.testing.assert_array_equal(plain.qpos, refreshed.qpos)
    np.testing.assert_array_equal(plain.qvel, refreshed.qvel)


# --------------------------------------------------------------------- GL backend selection


def test_explicit_mujoco_gl_is_used_without_probing(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "OSMesa")
    monkeypatch.setattr(gl_backend, "probe", lambda name: pytest.fail("probed although MUJOCO_GL is set"))
    assert select_gl_backend() == "osmesa"
    monkeypatch.setenv("MUJOCO_GL", "vulkan")
    with pytest.raises(RenderError, match="egl, osmesa, glfw"):
        select_gl_backend()


def test_headless_selection_falls_back_to_osmesa_and_exports_it(monkeypatch):
    for name in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    tried = []
    monkeypatch.setattr(
        gl_backend, "probe", lambda name: tried.append(name) or ("no EGL device" if name == "egl" else None)
    )
    assert select_gl_backend() == "osmesa"
    assert tried == ["egl", "osmesa"]
    assert os.environ["MUJOCO_GL"] == "osmesa"  # children (async vector envs) inherit the choice


def test_selection_error_names_every_backend_tried_and_its_fix(monkeypatch):
    for name in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.setattr(gl_backend, "probe", lambda name: f"{name} is broken")
    with pytest.raises(RenderError) as err:
        select_gl_backend()
    message = str(err.value)
    assert "Tried egl, osmesa" in message and "egl is broken" in message and "osmesa is broken" in message
    assert "libegl1" in message and "libosmesa6" in message
    monkeypatch.setenv("PYOPENGL_PLATFORM", "osmesa")  # PyOpenGL already bound: nothing else can load
    with pytest.raises(RenderError, match="Tried osmesa\\."):
        select_gl_backend()


def test_real_fallback_when_egl_finds_no_driver():
    """With glvnd's EGL vendor list emptied, selection in a fresh process must not pick EGL."""
    env = {
        k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY")
    }
    env["__EGL_VENDOR_LIBRARY_FILENAMES"] = os.devnull
    code = (
        "from mecanum_sim.io.gl_backend import RenderError, probe, select_gl_backend\n"
        "if probe('egl') is None: print('egl-still-works')\n"
        "else:\n"
        "    try: print(select_gl_backend())\n"
        "    except RenderError as exc: print('error', exc)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300
    ).stdout.strip()
    if out == "egl-still-works":
        pytest.skip("this EGL does not use glvnd's vendor list; cannot disable it")
    osmesa_works = gl_backend.probe("osmesa") is None
    if osmesa_works:
        assert out == "osmesa"
    else:
        assert out.startswith("error") and "Tried egl, osmesa" in out and "libosmesa6" in out


# --------------------------------------------------------------------- video


def test_missing_video_extra_names_it(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "imageio", None)  # makes `import imageio` raise ImportError
    monkeypatch.setitem(sys.modules, "imageio.v2", None)
    with pytest.raises(RecordingError, match=r"mecanum-sim\[video\]"):
        write_video([np.zeros((8, 8, 3), np.uint8)], 10.0, tmp_path / "out.mp4")


def test_video_arguments_are_checked(tmp_path):
    frame = np.zeros((8, 8, 3), np.uint8)
    with pytest.raises(RecordingError, match=".mp4"):
        write_video([frame], 10.0, tmp_path / "out.avi")
    with pytest.raises(RecordingError, match="does not exist"):
        write_video([frame], 10.0, tmp_path / "missing" / "out.mp4")
    with pytest.raises(RecordingError, match="fps"):
        write_video([frame], 0.0, tmp_path / "out.mp4")


def test_video_file_has_every_frame(tmp_path):
    imageio = pytest.importorskip("imageio.v2", reason="needs the 'video' extra")
    pytest.importorskip("imageio_ffmpeg", reason="needs the 'video' extra")
    frames = [np.full((47, 63, 3), 10 * i, np.uint8) for i in range(12)]  # odd sizes get padded
    target = tmp_path / "out.mp4"
    assert write_video(iter(frames), 12.5, target) == 12
    reader = imageio.get_reader(target)
    assert reader.get_meta_data()["fps"] == pytest.approx(12.5)
    decoded = list(reader.iter_data())
    assert len(decoded) == 12 and decoded[0].shape == (48, 64, 3)
    assert decoded[7].mean() == pytest.approx(70.0, abs=3.0)
    assert [p.name for p in tmp_path.iterdir()] == ["out.mp4"]


def test_failed_video_leaves_the_old_file_and_no_partial_one(tmp_path):
    pytest.importorskip("imageio.v2", reason="needs the 'video' extra")
    pytest.importorskip("imageio_ffmpeg", reason="needs the 'video' extra")
    target = tmp_path / "out.mp4"
    target.write_bytes(b"old video")
    frames = [np.zeros((16, 16, 3), np.uint8)] * 3 + [np.zeros((16, 16), np.float32)]
    with pytest.raises(RecordingError, match="frame 3"):
        write_video(frames, 10.0, target)
    with pytest.raises(RecordingError, match="No frames"):
        write_video([], 10.0, target)
    assert target.read_bytes() == b"old video"
    assert [p.name for p in tmp_path.iterdir()] == ["out.mp4"]


class _RenderOnlyEnv(gym.Env):
    """The smallest env with this renderer behind render(), as the lead wires it into MecanumTrack."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(self, model):
        self.render_mode = "rgb_array"
        self.model, self.data, self.index = model, mujoco.MjData(model), ChassisIndex(model)
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (1,))
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,))
        self.renderer = ChassisRenderer(model, width=64, height=64)
        self.k = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.k = 0
        return np.zeros(1, np.float32), {}

    def step(self, action):
        self.k += 1
        place(self.model, self.data, self.index, 0.1 * self.k, 0.0)
        return np.zeros(1, np.float32), 0.0, False, self.k >= 5, {}

    def render(self):
        return self.renderer.render(self.data)

    def close(self):
        self.renderer.close()


def test_gymnasium_record_video_works_with_the_video_extra(gl, default_model, tmp_path):
    pytest.importorskip("moviepy", reason="needs the 'video' extra")
    imageio = pytest.importorskip("imageio.v2", reason="needs the 'video' extra")
    env = gym.wrappers.RecordVideo(
        _RenderOnlyEnv(default_model), str(tmp_path / "videos"), episode_trigger=lambda e: True
    )
    env.reset(seed=0)
    truncated = False
    while not truncated:
        truncated = env.step(env.action_space.sample())[3]
    env.close()
    (video,) = (tmp_path / "videos").glob("*.mp4")
    assert len(list(imageio.get_reader(video).iter_data())) == 6  # the reset frame and one per step


@pytest.mark.parametrize("backend", ["mujoco", "kinematic"])
def test_env_renders_rgb_and_depth_on_both_backends(backend):
    import gymnasium as gym

    try:
        select_gl_backend()
    except RenderError as exc:
        pytest.skip(f"no headless GL here: {exc}")
    env = gym.make("mecanum_sim:MecanumStrafe-v1", backend=backend, render_mode="rgb_array", width=96, height=96)
    env.reset(seed=0)
    first = env.render()
    for _ in range(4):
        env.step(np.full(4, 6.0))
    later = env.render()
    assert first.shape == (96, 96, 3) and first.dtype == np.uint8 and first.std() > 1.0
    assert not np.array_equal(first, later)  # the chassis moved (the kinematic backend places it too)
    env.close()
    depth = gym.make("mecanum_sim:MecanumStrafe-v1", backend=backend, render_mode="depth_array", width=64, height=64)
    depth.reset(seed=0)
    d = depth.render()
    assert d.shape == (64, 64) and 0.1 < float(np.median(d)) < 50.0
    depth.close()
