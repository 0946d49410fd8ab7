"""The `mecanum-sim` CLI: a recorded rollout read back, --metrics-json, bad input, signals, output files."""

from __future__ import annotations

import json
import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from mecanum_sim.cli import main
from mecanum_sim.runs.experiments import RolloutSpec, run_spec


def _table_values(stdout: str) -> dict:
    """Parse '  label  key  value unit' lines of the printed metrics table."""
    out = {}
    for line in stdout.splitlines():
        parts = line.split()
        for i, p in enumerate(parts):
            if p in EXPECTED_KEYS and i + 1 < len(parts):
                out[p] = None if parts[i + 1] == "-" else float(parts[i + 1])
    return out


EXPECTED_KEYS = {
    "dl_peak",
    "dphi_peak",
    "dl_peak_to_peak",
    "dphi_peak_to_peak",
    "settling_time_s",
    "solver_failures",
    "dl_rms",
}


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cli")
    rrd, js = folder / "run.rrd", folder / "m.json"
    argv = [
        "rollout",
        "--controller",
        "mpc",
        "--backend",
        "kinematic",
        "--duration",
        "12",
        "--out",
        str(rrd),
        "--metrics-json",
        str(js),
    ]
    return argv, rrd, js


def test_rollout_writes_recording_and_metrics_json(cli_run, capsys):
    argv, rrd, js = cli_run
    assert main(argv) == 0
    stdout = capsys.readouterr().out
    assert f"recording: {rrd}" in stdout
    metrics = json.loads(js.read_text())
    printed = _table_values(stdout)
    assert printed.keys() == EXPECTED_KEYS
    for key, value in printed.items():
        assert value == pytest.approx(metrics[key], rel=1e-5, abs=1e-12), key

    # The recording holds the runner's dl series over the rollout's time range, and a blueprint.
    spec = RolloutSpec(controller="mpc", backend="kinematic", duration=12.0, frame_rate=30.0)
    result = run_spec(spec)
    entities = {}
    for chunk in RrdReader(rrd).stream().to_chunks():
        entities.setdefault(chunk.entity_path.lstrip("/"), []).append(chunk)
    for name in ("errors/dl", "errors/dphi", "mpc/q"):
        assert name in entities, sorted(entities)
    times, values = [], []
    for chunk in entities["errors/dl"]:
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        times.append(batch.column("sim_time").cast(pa.int64()).to_numpy() / 1e9)
        values.extend(v[0] for v in batch.column("Scalars:scalars").to_pylist())
    t = np.concatenate(times)
    order = np.argsort(t)
    np.testing.assert_allclose(t[order], result.t, atol=1e-9)
    np.testing.assert_allclose(np.array(values)[order], result.dl, rtol=1e-12)
    assert any(k.startswith("chassis") or k.startswith("world") for k in entities)
    assert metrics["dl_peak"] == pytest.approx(result.metrics.dl_peak, rel=1e-12)


def test_metrics_json_to_stdout_is_pure_json(capsys):
    assert (
        main(
            [
                "rollout",
                "--controller",
                "mpc",
                "--backend",
                "kinematic",
                "--duration",
                "3",
                "--no-record",
                "--metrics-json",
                "-",
            ]
        )
        == 0
    )
    captured = capsys.readouterr()
    doc = json.loads(captured.out)  # nothing but the JSON on stdout
    assert doc["solver_failures"] == 0 and doc["termination_reason"] == "duration" and doc["end_time_s"] == 3.0
    assert "dl_peak" in captured.err  # the table went to stderr


def test_early_end_is_flagged(capsys):
    assert (
        main(["rollout", "--controller", "feedforward", "--backend", "kinematic", "--no-record", "--metrics-json", "-"])
        == 0
    )
    captured = capsys.readouterr()
    assert json.loads(captured.out)["termination_reason"] == "off_path"
    assert "WARNING: the episode ended early" in captured.err


def test_unwritable_json_fails_before_the_run(tmp_path, capsys):
    rrd = tmp_path / "r.rrd"
    assert main(["rollout", "--backend", "kinematic", "--out", str(rrd), "--metrics-json", "/proc/m.json"]) == 2
    assert main(["rollout", "--backend", "kinematic", "--out", str(rrd), "--metrics-json", "/dev/null"]) == 2
    err = capsys.readouterr().err
    assert "not writable" in err and "not a regular file" in err
    assert not rrd.exists() and list(tmp_path.iterdir()) == []


DATA = Path(__file__).parent / "data"


def _bad_cli_args() -> list:
    """The cases of tests/data/bad_cli_args.txt; ``{data}`` in a command line is the tests/data folder."""
    cases = []
    for line in (DATA / "bad_cli_args.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            argv, fragment = line.split(" => ")
            words = [w.replace("{data}", str(DATA)) for w in shlex.split(argv)]
            cases.append(pytest.param(words, fragment, id=argv))
    return cases


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("argv, message", _bad_cli_args())
def test_bad_input_is_one_line_exit_2(argv, message, capsys, tmp_path, monkeypatch):
    """Each case of the corpus: exit 2, one line on stderr, no traceback, the working folder's files untouched."""
    shutil.copytree(DATA / "workdir", tmp_path, dirs_exist_ok=True)
    (tmp_path / "pyproject.toml").write_text("")
    before = _snapshot(tmp_path)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", list(sys.path))  # evaluate puts the current folder on it
    for name in ("user_agents", "broken_agents"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    with pytest.raises(SystemExit) as exit_info:
        sys.exit(main(argv))
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert "Traceback" not in err
    assert _snapshot(tmp_path) == before


def test_unwritable_folder(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):
            pytest.skip("running as a user that can write anywhere (root)")
        assert main(["rollout", "--out", str(locked / "x.rrd"), "--backend", "kinematic"]) == 2
        assert "not writable" in capsys.readouterr().err
    finally:
        locked.chmod(0o700)


def test_metrics_json_stdout_stays_pure_when_a_library_prints(tmp_path, monkeypatch, capfd):
    # A C library (OSQP, MuJoCo) writing to file descriptor 1 during the rollout must not reach stdout.
    from mecanum_sim.runs import runner

    run_episode = runner.run_episode

    def noisy(*args, **kwargs):
        os.write(1, b"ERROR in some_c_library\n")
        return run_episode(*args, **kwargs)

    monkeypatch.setattr(runner, "run_episode", noisy)
    monkeypatch.chdir(tmp_path)
    argv = [
        "rollout",
        "--backend",
        "kinematic",
        "--controller",
        "mpc",
        "--duration",
        "3",
        "--no-record",
        "--metrics-json",
        "-",
    ]
    assert main(argv) == 0
    out, err = capfd.readouterr()
    assert "ERROR in some_c_library" in err
    assert json.loads(out)["end_time_s"] > 0


@pytest.mark.parametrize("link", ["symlink", "hardlink"])
def test_outputs_that_are_one_file_through_a_link_are_refused(link, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "run.rrd").write_text("old")
    getattr(os, "symlink" if link == "symlink" else "link")("run.rrd", "other.rrd")
    assert main(["rollout", "--backend", "kinematic", "--out", "run.rrd", "--metrics-json", "other.rrd"]) == 2
    assert "are the same file" in capsys.readouterr().err
    assert (tmp_path / "run.rrd").read_text() == "old"


def test_metrics_json_on_the_default_recording_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "out").mkdir()
    assert (
        main(["rollout", "--backend", "kinematic", "--metrics-json", "out/rollout_circle_anfis-mpc_kinematic.rrd"]) == 2
    )
    assert (
        "the default recording 'out/rollout_circle_anfis-mpc_kinematic.rrd' and --metrics-json"
        in capsys.readouterr().err
    )
    assert list((tmp_path / "out").iterdir()) == []


def test_default_recording_names_differ_by_scenario(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    common = ["rollout", "--backend", "kinematic", "--controller", "mpc", "--duration", "12", "--frame-rate", "5"]
    for extra in (
        [],
        ["--disturbance", "none"],
        ["--disturbance", "0.3,11"],
        ["--disturbance", "0.2"],
        ["--q", "30"],
        ["--seed", "1"],
    ):
        assert main(common + extra) == 0
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == sorted(
        [
            "rollout_circle_mpc_kinematic_dur12s.rrd",  # the paper's push, also what --disturbance 0.2 is on the circle
            "rollout_circle_mpc_kinematic_nopush_dur12s.rrd",
            "rollout_circle_mpc_kinematic_push0.3m-at11s_dur12s.rrd",
            "rollout_circle_mpc_kinematic_q30_dur12s.rrd",
            "rollout_circle_mpc_kinematic_dur12s_seed1.rrd",
        ]
    )


def test_help_explains_units_and_defaults():
    out = " ".join(
        subprocess.run(
            [sys.executable, "-m", "mecanum_sim.cli", "rollout", "--help"], capture_output=True, text=True, check=True
        ).stdout.split()
    )
    for fragment in ("--disturbance", "[s]", "default: anfis-mpc", "--metrics-json", "--no-record"):
        assert fragment in out


@pytest.mark.parametrize("link", ["symlink", "hardlink"])
def test_an_output_that_is_an_input_through_a_link_is_refused(link, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    shutil.copy(DATA / "workdir" / "path.csv", "path.csv")
    getattr(os, "symlink" if link == "symlink" else "link")("path.csv", "metrics.json")
    assert main(["rollout", "--path", "path.csv", "--no-record", "--metrics-json", "metrics.json"]) == 2
    assert "and the input --path 'path.csv' are the same file" in capsys.readouterr().err
    assert (tmp_path / "path.csv").read_bytes() == (DATA / "workdir" / "path.csv").read_bytes()


def test_train_anfis_creates_its_output_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    argv = ["train-anfis", "--path", "circle", "--runs", "1", "--candidates", "2", "--lookahead", "1", "--epochs", "1"]
    assert main([*argv, "--out-dir", "new/anfis", "--engine", "serial", "--quiet"]) == 0
    assert [p.name for p in (tmp_path / "new" / "anfis").iterdir()] == ["anfis_circle.json"]
