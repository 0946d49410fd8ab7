"""ANFIS-MPC and its training data: q clipping, the labelling rule, determinism, the committed files."""

from __future__ import annotations

import json
from dataclasses import asdict

import numpy as np
import pytest

from controllers import MPCConfig, MPCController
from controllers.anfis import ANFIS
from controllers.anfis_mpc import ANFISMPCController, paper_errors
from controllers.types import ControllerConfigError
from mecanum_sim.cli import main
from mecanum_sim.physics.kinematics import ChassisKinematics, default_chassis_table
from mecanum_sim.physics.model import anfis_file
from mecanum_sim.task.paths import get_path
from mecanum_sim.training.fit import TrainConfig, train
from mecanum_sim.training.labelling import LabelConfig, MuJoCoPlant, collect, label_step

M = ChassisKinematics.from_table(default_chassis_table()).body_from_wheel
REF = get_path("circle").sample(0.5 * np.arange(120))


def _constant_anfis(value: float, input_range=None) -> ANFIS:
    model = ANFIS.from_ranges([(0, 100), (-50, 50)], 2)
    cons = np.zeros((model.n_rules, 3))
    cons[:, -1] = value
    model = ANFIS(model.centers, model.widths, cons, mf_type=model.mf_type, slopes=model.slopes)
    if input_range is not None:
        model.metadata["input_range"] = input_range
    return model


def test_paper_errors_are_eq_29():
    dl, dphi = paper_errors(np.array([0.0, 0.0, 3.1]), np.array([0.3, 0.4, -3.1]))
    assert dl == pytest.approx(50.0)
    assert dphi == pytest.approx(100 * (2 * np.pi - 6.2))  # wrapped: the short way


@pytest.mark.parametrize("value, expected", [(100.0, 50.0), (1.0, 13.0), (20.0, 20.0)])
def test_q_is_clipped_to_the_range(value, expected):
    ctrl = ANFISMPCController(M, _constant_anfis(value), (13.0, 50.0))
    ctrl.reset(REF)
    s = ctrl.step(0, np.array([0.0, 0.0, 0.0]))
    assert s.q == pytest.approx(expected) and s.q_raw == pytest.approx(value)
    assert s.ok and s.dl == pytest.approx(100.0)


def test_inputs_saturate_to_the_training_range():
    model = ANFIS.from_ranges([(0, 10), (-5, 5)], 2)
    cons = np.zeros((model.n_rules, 3))
    cons[:, 0] = 1.0  # q = dl
    model = ANFIS(model.centers, model.widths, cons, mf_type=model.mf_type, slopes=model.slopes)
    model.metadata["input_range"] = [[0.0, 10.0], [-5.0, 5.0]]
    ctrl = ANFISMPCController(M, model, (1.0, 500.0))
    q, q_raw, dl, _ = (ctrl.reset(REF), ctrl.weight_for(np.zeros(3), 0))[1]
    assert dl == pytest.approx(100.0) and q_raw == pytest.approx(10.0, rel=1e-6)


def test_bad_anfis_and_range_are_rejected():
    with pytest.raises(ControllerConfigError, match="2-input"):
        ANFISMPCController(M, ANFIS.from_ranges([(0, 1)] * 3, 2), (13, 50))
    with pytest.raises(ControllerConfigError, match="q_range"):
        ANFISMPCController(M, _constant_anfis(20), (50, 13))


@pytest.mark.parametrize(
    "bounds",
    [[[np.nan, 10.0], [-5.0, 5.0]], [[0.0, np.inf], [-5.0, 5.0]], [[10.0, 0.0], [-5.0, 5.0]], [[0.0, 10.0]], "wide"],
)
def test_bad_input_range_in_code_is_refused(bounds):
    """The universe of discourse must be finite, ordered pairs, one per input (a file is checked at load)."""
    with pytest.raises(ControllerConfigError, match=r"input_range must be one \[low, high\] pair per input"):
        ANFISMPCController(M, _constant_anfis(20, input_range=bounds), (13.0, 50.0))


@pytest.mark.parametrize("q_range", [(0.0, 50.0), (13.0, 1e7), (1e-9, 1.0)])
def test_q_range_must_lie_in_the_mpc_weight_range(q_range):
    with pytest.raises(
        ControllerConfigError, match=r"q_range must be a pair \(low, high\) with 1e-06 <= low <= high <= 1e\+06"
    ):
        ANFISMPCController(M, _constant_anfis(20), q_range)


def test_labelling_leaves_the_controller_state_alone():
    mpc = MPCController(M, MPCConfig())
    mpc.reset(REF)
    pose = np.array([0.1, 0.9, 0.4])
    mpc.step(0, pose)
    reference = MPCController(M, MPCConfig())
    reference.reset(REF)
    reference.step(0, pose)
    candidates = np.geomspace(13, 50, 5)
    q, costs = label_step(mpc, REF, 1, pose, candidates, 4, M, 0.5)
    assert costs.shape == (5,) and 13 <= q <= 50
    np.testing.assert_allclose(mpc.step(1, pose).u, reference.step(1, pose).u, atol=1e-9)


def test_ties_give_the_geometric_centre():
    """At rest on the reference every candidate is as good: the label is the middle of the range."""
    mpc = MPCController(M, MPCConfig())
    ref = np.tile([0.0, 0.0, 0.5], (40, 1))
    mpc.reset(ref)
    candidates = np.geomspace(13, 50, 6)
    q, costs = label_step(mpc, ref, 0, ref[0], candidates, 4, M, 0.5)
    assert np.ptp(costs) < 1e-6
    assert q == pytest.approx(np.sqrt(13 * 50))


def test_mujoco_lookahead_runs_each_candidate_from_the_real_state_and_leaves_it_alone():
    """Each candidate's MuJoCo lookahead starts from the real run's state; the real run is not disturbed by it."""
    from mecanum_sim.task.env import MecanumTrackEnv

    kwargs = dict(
        path="circle", backend="mujoco", duration=6.0, randomization="none", disturbance=None, max_distance_error=None
    )
    env, twin = (MecanumTrackEnv(initial_pose=[0.1, -0.1, 0.2], **kwargs) for _ in range(2))
    ref = env.reference_samples(4)
    mpc = MPCController(env.wheel_to_body, MPCConfig())
    mpc.reset(ref)
    _, info = env.reset()
    twin.reset()
    for k in range(2):  # move off the start so the state has velocities and contacts in play
        u = mpc.step(k, info["pose"]).u
        _, _, _, _, info = env.step(u)
        twin.step(u)
    k, pose, candidates = 2, info["pose"], np.geomspace(13, 50, 4)
    q, costs = label_step(mpc, ref, k, pose, candidates, 3, env.wheel_to_body, 0.5, plant=MuJoCoPlant(env))
    q_again, costs_again = label_step(mpc, ref, k, pose, candidates, 3, env.wheel_to_body, 0.5, plant=MuJoCoPlant(env))
    np.testing.assert_allclose(
        costs, costs_again, rtol=1e-9
    )  # every lookahead restarts from the same state (OSQP rounding aside)
    assert np.ptp(costs) > 1e-3 * np.max(costs)  # the candidates really differ here
    assert 13 <= q <= 50
    u = mpc.step(k, pose).u
    np.testing.assert_array_equal(env.step(u)[4]["pose"], twin.step(u)[4]["pose"])


def test_collection_and_training_are_deterministic():
    cfg = LabelConfig(runs=2, duration_s=6.0, candidates=4, lookahead_steps=3)
    a, b = collect("circle", cfg), collect("circle", cfg)
    assert np.array_equal(a.X, b.X) and np.array_equal(a.q, b.q)
    assert a.X.shape == (24, 2)
    assert np.all((a.q >= 13) & (a.q <= 50))
    m1, s1 = train(a, TrainConfig(n_mfs=3, epochs=5, check_every=2))
    m2, s2 = train(b, TrainConfig(n_mfs=3, epochs=5, check_every=2))
    assert json.dumps(m1.to_dict()) == json.dumps(m2.to_dict()) and s1 == s2


@pytest.mark.parametrize("path", ["circle", "infinity"])
def test_committed_anfis_files_match_the_current_settings(path):
    """The files in models/ were written by `mecanum-sim train-anfis` with today's defaults."""
    doc = json.loads(anfis_file(path).read_text())
    meta = doc["metadata"]
    labelling = {k: v for k, v in meta["labelling"].items() if k != "rule"}
    assert labelling == asdict(LabelConfig()), "defaults changed: rerun `mecanum-sim train-anfis --out-dir models`"
    assert meta["training"]["train_config"] == asdict(TrainConfig())
    assert meta["mpc_config"] == asdict(MPCConfig()), (
        "MPC defaults changed: rerun `mecanum-sim train-anfis --out-dir models`"
    )
    assert meta["data_size"] == 20 * 60 and meta["q_range"] == list(get_path(path).q_range)
    model = ANFIS.load(anfis_file(path))
    assert model.n_rules == 64 and model.n_inputs == 2


@pytest.mark.slow
def test_train_anfis_cli_writes_files(tmp_path, capsys):
    assert (
        main(
            [
                "train-anfis",
                "--path",
                "infinity",
                "--runs",
                "1",
                "--epochs",
                "3",
                "--out-dir",
                str(tmp_path),
                "--data-csv",
                "--workers",
                "1",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "infinity: 60 samples" in out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["anfis_infinity.json", "anfis_infinity_data.csv"]
    assert ANFIS.load(tmp_path / "anfis_infinity.json").n_rules == 64


@pytest.mark.slow
def test_train_anfis_resumes_from_its_store_with_the_same_data(tmp_path, capsys):
    store = tmp_path / "labels.jsonl"
    args = [
        "train-anfis",
        "--path",
        "infinity",
        "--runs",
        "2",
        "--epochs",
        "2",
        "--out-dir",
        str(tmp_path),
        "--data-csv",
        "--engine",
        "serial",
        "--quiet",
        "--store",
        str(store),
    ]
    assert main(args) == 0
    first = (tmp_path / "anfis_infinity_data.csv").read_bytes()
    lines = store.read_text().splitlines()
    assert len(lines) == 2
    assert main(args[:-2]) == 0  # without the store: labelled afresh, same data
    assert (tmp_path / "anfis_infinity_data.csv").read_bytes() == first
    assert main(args + ["--resume"]) == 0
    assert (tmp_path / "anfis_infinity_data.csv").read_bytes() == first
    assert store.read_text().splitlines() == lines  # nothing was run twice
    assert main(args) == 2  # a store that holds records is only continued with --resume
    assert "--resume" in capsys.readouterr().err


def test_label_config_refuses_runs_too_short_for_their_push():
    from mecanum_sim.errors import ConfigError

    with pytest.raises(ConfigError, match="push comes at a random time"):
        LabelConfig(runs=2, duration_s=5.0)
    LabelConfig(runs=2, duration_s=5.0, disturbance_max_m=0.0)
    LabelConfig(runs=1, duration_s=2.0)  # run 0 is never pushed


def _doubled(job: dict) -> dict:
    return {"y": 2 * job["x"]}


def test_train_anfis_refuses_the_store_of_another_command(tmp_path, capsys):
    from mecanum_sim.runs.engine import SerialEngine
    from mecanum_sim.runs.store import ResultStore

    store = tmp_path / "other.jsonl"
    with SerialEngine() as engine, ResultStore(store) as opened:
        engine.map(_doubled, [{"x": 1}], progress=False, store=opened)
    before = store.read_text()
    code = main(
        [
            "train-anfis",
            "--path",
            "infinity",
            "--runs",
            "1",
            "--epochs",
            "2",
            "--out-dir",
            str(tmp_path),
            "--engine",
            "serial",
            "--quiet",
            "--store",
            str(store),
            "--resume",
        ]
    )
    assert code == 2 and "holds the records of another command" in capsys.readouterr().err
    assert store.read_text() == before


def test_compare_takes_the_anfis_files_of_a_folder(tmp_path, capsys):
    assert (
        main(
            [
                "compare",
                "--backend",
                "kinematic",
                "--paths",
                "infinity",
                "--seeds",
                "4",
                "--anfis-dir",
                str(tmp_path),
                "--quiet",
            ]
        )
        == 2
    )
    assert "train-anfis --out-dir DIR" in capsys.readouterr().err
    assert (
        main(
            [
                "compare",
                "--backend",
                "kinematic",
                "--paths",
                "infinity",
                "--seeds",
                "4",
                "--anfis-dir",
                str(tmp_path / "nope"),
                "--quiet",
            ]
        )
        == 2
    )
    assert "is not a folder" in capsys.readouterr().err


@pytest.mark.slow
def test_compare_runs_the_anfis_files_of_a_folder(tmp_path, capsys):
    import shutil

    shutil.copy(anfis_file("infinity"), tmp_path / "anfis_infinity_mine.json")
    args = [
        "compare",
        "--backend",
        "kinematic",
        "--paths",
        "infinity",
        "--seeds",
        "4",
        "--duration",
        "20",
        "--anfis-dir",
        str(tmp_path),
        "--anfis-tag",
        "mine",
        "--quiet",
        "--engine",
        "serial",
    ]
    assert main(args + ["--json", str(tmp_path / "c.json")]) == 0
    cells = json.loads((tmp_path / "c.json").read_text())["cells"]
    assert cells and "88 rollouts (88 run)" in capsys.readouterr().out
