"""The `mecanum-sim` CLI: a recorded rollout read back, --metrics-json, errors, Ctrl-C."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from mecanum_sim.cli import main
from mecanum_sim.experiments import RolloutSpec, run_spec


def _table_values(stdout: str) -> dict:
    """Parse '  label  key  value unit' lines of the printed metrics table."""
    out = {}
    for line in stdout.splitlines():
        parts = line.split()
        for i, p in enumerate(parts):
            if p in EXPECTED_KEYS and i + 1 < len(parts):
                out[p] = None if parts[i + 1] == "-" else float(parts[i + 1])
    return out


EXPECTED_KEYS = {"dl_peak", "dphi_peak", "dl_peak_to_peak", "dphi_peak_to_peak", "settling_time_s", "solver_failures", "dl_rms"}


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cli")
    rrd, js = folder / "run.rrd", folder / "m.json"
    argv = ["rollout", "--controller", "mpc", "--backend", "kinematic", "--duration", "12", "--out", str(rrd), "--metrics-json", str(js)]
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
    assert main(["rollout", "--controller", "mpc", "--backend", "kinematic", "--duration", "3", "--no-record", "--metrics-json", "-"]) == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out)  # nothing but the JSON on stdout
    assert doc["solver_failures"] == 0 and doc["termination_reason"] == "duration" and doc["end_time_s"] == 3.0
    assert "dl_peak" in captured.err  # the table went to stderr


def test_early_end_is_flagged(capsys):
    assert main(["rollout", "--controller", "feedforward", "--backend", "kinematic", "--no-record", "--metrics-json", "-"]) == 0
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


@pytest.mark.parametrize(
    "argv, message",
    [
        (["rollout", "--q", "-3"], "positive"),
        (["rollout", "--q", "20"], "fixed q applies to the 'mpc' controller"),
        (["rollout", "--path", "no_such.csv", "--no-record"], "does not exist"),
        (["rollout", "--path", "square", "--no-record"], "valid: circle, infinity"),
        (["rollout", "--out", "/no/such/folder/x.rrd"], "does not exist"),
        (["rollout", "--out", "x.txt"], ".rrd"),
        (["rollout", "--out", "pyproject.toml/x.rrd"], "not a folder"),
        (["rollout", "--disturbance", "lots", "--no-record"], "disturbance"),
        (["rollout", "--backend", "bullet"], "invalid choice"),
        (["rollout", "--control-period", "0.0031", "--no-record"], "control_period"),
        (["rollout", "--anfis", "missing.json", "--no-record"], "does not exist"),
        (["rollout", "--controller", "mpc", "--q-range", "13,50"], "--q-range applies to --controller anfis-mpc"),
        (["rollout", "--disturbance", "0.3,40"], "not within the 30 s run"),
        (["rollout", "--frame-rate", "1000"], "at most one frame per physics step"),
        (["rollout", "--initial-pose", "1,2"], "X,Y,PHI"),
        (["compare", "--backend", "gpu"], "backends must be a non-empty list of mujoco, kinematic"),
        (["compare", "--duration", "8"], "duration > 10 s"),
        (["compare", "--json", "/proc/x.json"], "not writable"),
        (["compare", "--anfis-tag", "nosuch"], "anfis_circle_nosuch.json' does not exist"),
        (["train-anfis", "--out-dir", "/proc"], "not writable"),
        (["train-anfis", "--path", "square"], "--path"),
    ],
)
def test_bad_input_is_one_line_exit_2(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "pyproject.toml").write_text("")
    with pytest.raises(SystemExit) as exit_info:
        sys.exit(main(argv))
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert "Traceback" not in err
    assert not list(tmp_path.glob("**/*.rrd*")) and not (tmp_path / "out").exists()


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


def test_ctrl_c_leaves_no_file(tmp_path):
    out = tmp_path / "run.rrd"
    proc = subprocess.Popen(
        [sys.executable, "-m", "mecanum_sim.cli", "rollout", "--duration", "300", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    time.sleep(3.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_help_explains_units_and_defaults():
    out = " ".join(subprocess.run([sys.executable, "-m", "mecanum_sim.cli", "rollout", "--help"], capture_output=True, text=True, check=True).stdout.split())
    for fragment in ("--disturbance", "[s]", "default: anfis-mpc", "--metrics-json", "--no-record"):
        assert fragment in out
