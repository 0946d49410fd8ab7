"""Bad env arguments, reset options, actions and snapshots give a project error naming the value."""

import pickle
from pathlib import Path

import numpy as np
import pytest

from mecanum_sim.errors import ConfigError, MecanumSimError, PathError
from mecanum_sim.task.env import MAX_EPISODE_STEPS, MecanumTrackEnv
from mecanum_sim.task.paths import get_path

BAD_CSV = sorted((Path(__file__).parent / "data" / "bad_csv").glob("*.csv"))


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"distance_weight": float("nan")}, "distance_weight must be finite"),
        ({"heading_weight": -1.0}, "reward heading_weight must be a finite number >= 0"),
        ({"reward": "sparse"}, "Unknown reward 'sparse'. Available: tracking, error_penalty"),
        ({"control_period": "0.5"}, "control_period must be a real number"),
        ({"control_period": None}, "control_period must be a real number"),
        ({"duration": None}, "duration must be a real number"),
        ({"duration": 1e9}, f"at most {MAX_EPISODE_STEPS}"),
        ({"duration": 0.1}, "at least one control period"),
        ({"max_distance_error": "far"}, "max_distance_error must be a real number"),
        ({"initial_pose": "0,0,0"}, "initial_pose must be 3 finite numbers"),
        ({"initial_pose": [1j, 0, 0]}, "initial_pose must be 3 finite numbers"),
        ({"backend": "mujuco"}, "Unknown backend 'mujuco'. Available: mujoco, kinematic"),
        ({"variant": "icy"}, "Unknown model variant 'icy'"),
    ],
)
def test_bad_constructor_argument(kwargs, fragment):
    with pytest.raises(MecanumSimError, match=fragment.replace("(", r"\(").replace(")", r"\)")):
        MecanumTrackEnv(backend=kwargs.pop("backend", "kinematic"), **kwargs)


@pytest.mark.parametrize(
    "options, fragment",
    [
        ([("initial_pose", [0, 0, 0])], "reset options must be a dict"),
        ({"initial_pos": [0, 0, 0]}, r"unknown reset option\(s\) \['initial_pos'\]; valid keys: initial_pose"),
        ({"initial_pose": "0,0,0"}, "must be 3 finite numbers"),
    ],
)
def test_bad_reset_options(options, fragment):
    env = MecanumTrackEnv(backend="kinematic")
    with pytest.raises(ConfigError, match=fragment):
        env.reset(options=options)


def test_complex_action_is_refused():
    env = MecanumTrackEnv(backend="kinematic")
    env.reset()
    with pytest.raises(ValueError, match="complex"):
        env.step(np.array([1 + 1j, 0, 0, 0]))


def test_snapshot_from_another_scenario_is_refused():
    a = MecanumTrackEnv(backend="kinematic", path="circle")
    b = MecanumTrackEnv(backend="kinematic", path="infinity")
    a.reset()
    with pytest.raises(ConfigError, match="other arguments"):
        b.set_state(a.get_state())
    c = MecanumTrackEnv(variant="low_friction", disturbance=None, duration=1.0)
    d = MecanumTrackEnv(disturbance=None, duration=1.0)
    c.reset()
    with pytest.raises(ConfigError, match="other arguments"):
        d.set_state(c.get_state())


def test_snapshot_with_step_out_of_range_is_refused():
    env = MecanumTrackEnv(backend="kinematic")
    env.reset()
    state = env.get_state()
    for k in (-1, env.n_steps + 1):
        with pytest.raises(ConfigError, match="outside this episode"):
            env.set_state(type(state)(k, state.done, state.physics, state.scenario))


@pytest.mark.parametrize("file", BAD_CSV, ids=[f.stem for f in BAD_CSV])
def test_bad_csv_path_is_a_path_error(file):
    with pytest.raises(PathError, match=file.name):
        get_path(str(file))


def _circle_csv(file: Path, bom: bool, t_end: int = 30) -> Path:
    t = np.arange(0, t_end + 1, 0.5)
    w = 2 * np.pi / 30
    rows = "".join(f"{a},{2.5 * np.sin(w * a)},{3.5 - 2.5 * np.cos(w * a)},0.5\n" for a in t)
    file.write_text(("\ufeff" if bom else "") + "t,x,y,phi\n" + rows, encoding="utf-8")
    return file


def test_utf8_bom_csv_is_read(tmp_path):
    path = get_path(str(_circle_csv(tmp_path / "bom.csv", bom=True)))
    assert np.allclose(path.sample(np.array([7.5]))[0], [2.5, 3.5, 0.5], atol=1e-3)


def test_csv_env_pickles(tmp_path):
    env = MecanumTrackEnv(backend="kinematic", path=str(_circle_csv(tmp_path / "c.csv", bom=False)), disturbance=None)
    clone = pickle.loads(pickle.dumps(env))
    assert np.array_equal(clone.reference_samples(), env.reference_samples())


def test_duration_past_the_end_of_a_csv_path_is_refused(tmp_path):
    file = str(_circle_csv(tmp_path / "short.csv", bom=False, t_end=20))
    with pytest.raises(ConfigError, match="runs past the end of path"):
        MecanumTrackEnv(backend="kinematic", path=file, duration=30.0, disturbance=None)
