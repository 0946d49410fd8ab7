"""`mecanum-sim rollout`: --video, --seeds, --feedback and sensors, the physics-fault exit code, --help's exit codes."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from mecanum_sim.cli import main
from mecanum_sim.cli.seeds import spread
from mecanum_sim.io.gl_backend import RenderError, select_gl_backend
from mecanum_sim.runs import runner
from mecanum_sim.runs.engine.jobs import reproducible

KINEMATIC = ["rollout", "--backend", "kinematic", "--controller", "mpc", "--duration", "6"]


def _needs_video():
    pytest.importorskip("imageio.v2", reason="needs the 'video' extra")
    pytest.importorskip("imageio_ffmpeg", reason="needs the 'video' extra")
    try:
        select_gl_backend()
    except RenderError as exc:
        pytest.skip(f"no headless GL here: {exc}")


def test_video_of_a_rollout(tmp_path, monkeypatch, capsys):
    _needs_video()
    import imageio.v2 as imageio

    monkeypatch.chdir(tmp_path)
    assert main([*KINEMATIC, "--duration", "3", "--no-record", "--video", "run.mp4", "--video-fps", "5"]) == 0
    assert "video: run.mp4 (16 frames at 5 fps" in capsys.readouterr().out  # t = 0, 0.2, ..., 3 s
    reader = imageio.get_reader(tmp_path / "run.mp4")
    frames = list(reader.iter_data())
    assert (
        len(frames) == 16 and frames[0].shape == (480, 480, 3) and reader.get_meta_data()["fps"] == pytest.approx(5.0)
    )
    assert not np.array_equal(frames[0], frames[-1])  # the chassis moved, the camera followed
    assert [p.name for p in tmp_path.iterdir()] == ["run.mp4"]


def test_video_without_the_extra_is_one_line_before_the_run(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "imageio.v2", None)
    monkeypatch.chdir(tmp_path)
    assert main([*KINEMATIC, "--video", "run.mp4"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'mecanum-sim[video]'" in err
    assert list(tmp_path.iterdir()) == []


def _seeds(tmp_path, *extra: str) -> dict:
    out = tmp_path / "seeds.json"
    assert main([*KINEMATIC, "--seeds", "4", "--engine", "serial", "--metrics-json", str(out), *extra]) == 0
    return json.loads(out.read_text())


def test_seeds_summarise_the_runs_of_consecutive_seeds(tmp_path, capsys):
    doc = _seeds(tmp_path, "--seed", "3")
    assert doc["seeds"] == [3, 4, 5, 6] and [run["seed"] for run in doc["runs"]] == [3, 4, 5, 6]
    dl = [run["dl_rms"] for run in doc["runs"]]
    summary = doc["summary"]["dl_rms"]
    assert (
        summary["n"] == 4
        and summary["mean"] == pytest.approx(np.mean(dl))
        and summary["sd"] == pytest.approx(np.std(dl, ddof=1))
    )
    assert summary["sd"] > 0  # the default randomisation draws another start per seed
    assert summary["ci_low"] <= summary["mean"] <= summary["ci_high"]
    table = capsys.readouterr().out
    assert (
        "4 seeds on 1 worker(s) (serial engine) | end: 4x duration" in table
        and "95 % CI of the mean" in table
        and "dl_rms" in table
    )
    # Each run is the single rollout of its seed.
    single = tmp_path / "single.json"
    assert main([*KINEMATIC, "--seed", "5", "--no-record", "--metrics-json", str(single)]) == 0
    assert json.loads(single.read_text())["dl_rms"] == doc["runs"][2]["dl_rms"]


def test_seeds_without_randomization_are_one_run(tmp_path):
    doc = _seeds(tmp_path, "--randomization", "none")
    summary = doc["summary"]["dl_peak"]
    assert summary["sd"] == 0.0 and summary["ci_low"] == summary["ci_high"] == summary["mean"]


@pytest.mark.parametrize("engine", [["--workers", "2"], ["--engine", "local", "--workers", "1"]])
def test_seeds_on_another_engine_give_the_same_runs(tmp_path, engine):
    one = _seeds(tmp_path)
    out = tmp_path / "other.json"
    assert main([*KINEMATIC, "--seeds", "4", *engine, "--metrics-json", str(out)]) == 0

    def physics(runs):  # the controller's wall time differs from run to run
        return [reproducible(run) for run in runs]

    assert physics(json.loads(out.read_text())["runs"]) == physics(one["runs"])


def test_the_summary_is_the_stats_modules(tmp_path):
    from mecanum_sim.runs.stats import summarize

    doc = _seeds(tmp_path, "--seed", "3")
    for key in ("dl_peak", "dphi_rms", "solver_failures"):
        expected = summarize([run[key] for run in doc["runs"]], seed=3)
        got = doc["summary"][key]
        assert (got["mean"], got["sd"], got["ci_low"], got["ci_high"], got["iqm"]) == pytest.approx(
            (expected.mean, expected.sd, *expected.ci, expected.iqm)
        )
    assert spread([None, float("nan")]) is None
    assert spread([2.0, None]).n == 1


def _faulting(monkeypatch):
    """Every rollout ends as if a physics fault had stopped it."""
    run_episode = runner.run_episode

    def faulted(*args, **kwargs):
        result = run_episode(*args, **kwargs)
        result.termination_reason = "physics_fault: non_finite"
        return result

    monkeypatch.setattr(runner, "run_episode", faulted)


def test_a_physics_fault_is_exit_3_with_the_outputs_written(tmp_path, monkeypatch, capsys):
    _faulting(monkeypatch)
    monkeypatch.chdir(tmp_path)
    assert main([*KINEMATIC, "--out", "run.rrd", "--metrics-json", "m.json"]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "mecanum-sim rollout: physics_fault: non_finite at t = 6 s (seed 0)" in err
    assert json.loads((tmp_path / "m.json").read_text())["termination_reason"] == "physics_fault: non_finite"
    assert (tmp_path / "run.rrd").stat().st_size > 0
    assert main([*KINEMATIC, "--seeds", "2", "--engine", "serial"]) == 3
    assert "physics fault in 2 of 2 seeds (0, 1)" in capsys.readouterr().err


def test_help_lists_the_exit_codes():
    for argv in (["--help"], ["rollout", "--help"]):
        out = subprocess.run(
            [sys.executable, "-m", "mecanum_sim", *argv], capture_output=True, text=True, check=True
        ).stdout
        for code in ("0 ", "2 ", "3 ", "130", "143"):
            assert f"\n  {code}" in out, (argv, code)
        assert "physics_fault" in out


def test_the_default_recording_name_tags_a_randomization_other_than_the_default(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main([*KINEMATIC, "--frame-rate", "5", "--randomization", "none"]) == 0
    assert [p.name for p in (tmp_path / "out").iterdir()] == [
        "rollout_circle_mpc_kinematic_nopush_dur6s_randnone.rrd"
    ]  # the push at 10 s is past 6 s


@pytest.mark.parametrize("backend", ["kinematic", "mujoco"])
def test_feedback_sensors_and_delay_on_both_backends(tmp_path, capsys, backend):
    sensors = tmp_path / "sensors.json"
    sensors.write_text(json.dumps({"fix_sigma_xy_m": 0.03, "fix_rate_hz": 5.0}))
    args = ["rollout", "--backend", backend, "--controller", "mpc", "--duration", "3", "--no-record", "--quiet"]
    sensed = [*args, "--feedback", "ekf", "--sensors", str(sensors), "--actuation-delay", "0.04"]
    assert main([*sensed, "--metrics-json", "-"]) == 0
    out = capsys.readouterr()
    doc = json.loads(out.out)
    assert doc["dl_peak"] > 0 and doc["estimate_error_peak_m"] > 0 and "belief_dl_peak" in doc
    true_at, belief_at = out.err.index("dl_peak"), out.err.index("what the robot believed (ekf estimate")
    assert true_at < belief_at < out.err.index("belief_dl_peak")  # the true metrics first
    assert main([*args, "--metrics-json", "-"]) == 0
    assert "belief_dl_peak" not in json.loads(capsys.readouterr().out)  # truth: today's metrics only


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--feedback", "gps"], "invalid choice: 'gps'"),
        (["--feedback", "ekf", "--sensors", "missing.json"], "cannot read the sensor file 'missing.json'"),
        (["--sensors", "s.json"], "sensors have no effect with feedback='truth'"),
        (["--feedback", "odometry", "--sensors", "s.json"], r"SensorSpec.encoder_rate_hz = 300.0 is invalid"),
        (["--actuation-delay", "0.003"], "actuation_delay = 0.003 s is invalid; valid: 0 to 0.1 s"),
    ],
)
def test_bad_sensing_options_are_one_line(tmp_path, monkeypatch, capsys, extra, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.json").write_text(json.dumps({"encoder_rate_hz": 300.0}))
    try:
        code = main([*KINEMATIC, "--no-record", *extra])
    except SystemExit as exc:  # argparse's own refusal
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
