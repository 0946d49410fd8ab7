"""The `mecanum-sim` CLI: a recorded rollout read back, --metrics-json, bad input, signals, output files."""

from __future__ import annotations

import json
import os
import select
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from mecanum_sim.cli import main
from mecanum_sim.io import recording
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


def _proc_stat(pid: int) -> list[str] | None:
    """Fields of /proc/<pid>/stat after the command name (state, ppid, ...), or None once the process is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return text[text.rindex(")") + 2 :].split()


def _children(pid: int) -> set[int]:
    kids = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        fields = _proc_stat(int(stat.parent.name))
        if fields is not None and int(fields[1]) == pid:
            kids.add(int(stat.parent.name))
    return kids


def _alive(pid: int) -> bool:
    fields = _proc_stat(pid)
    return fields is not None and fields[0] != "Z"


def _wait_for(condition, timeout_s: float = 60.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(0.05)


def _default_sigint() -> None:
    # A shell that runs the tests in the background (nohup, `&`) ignores SIGINT, and children inherit
    # that; give the CLI the default so Ctrl-C reaches it as it would from a terminal.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _cli(args: list[str], cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "mecanum_sim.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=cwd,
        preexec_fn=_default_sigint,
    )


def _wait_for_stderr(proc: subprocess.Popen, fragment: str, timeout_s: float = 60.0) -> str:
    """Read ``proc``'s stderr (unbuffered) until ``fragment`` appears; returns what was read."""
    fd, seen = proc.stderr.fileno(), ""
    deadline = time.monotonic() + timeout_s
    while fragment not in seen:
        ready, _, _ = select.select([fd], [], [], max(0.0, deadline - time.monotonic()))
        chunk = os.read(fd, 4096).decode(errors="replace") if ready else ""
        if not chunk:
            raise AssertionError(f"no {fragment!r} on stderr (got {seen!r})")
        seen += chunk
    return seen


@pytest.mark.parametrize("sig, code, word", [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")])
def test_a_signal_during_a_rollout_leaves_no_file(sig, code, word, tmp_path):
    proc = _cli(["rollout", "--duration", "300", "--out", str(tmp_path / "run.rrd"), "--metrics-json", "-"], tmp_path)
    # The frame-rate note is the last line before the rollout starts (30 Hz is not a multiple of the step).
    seen = _wait_for_stderr(proc, "note: frames are recorded")
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    err = seen + err
    assert proc.returncode == code, err
    assert word in err and "Traceback" not in err and out == ""
    assert list(tmp_path.iterdir()) == []


def test_sigterm_stops_compare_and_its_workers(tmp_path):
    proc = _cli(
        ["compare", "--backend", "mujoco", "--paths", "circle", "--seeds", "4", "--workers", "2", "--json", "c.json"],
        tmp_path,
    )

    def workers() -> set[int]:
        return {
            c for c in _children(proc.pid) if "spawn_main" in Path(f"/proc/{c}/cmdline").read_text(errors="replace")
        }

    _wait_for(lambda: len(workers()) >= 2 or proc.poll() is not None, what="two worker processes")
    children = _children(proc.pid)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert err.count("\n") == 1 and "terminated" in err and "Traceback" not in err
    _wait_for(lambda: not any(_alive(c) for c in children), timeout_s=10.0, what="the workers to exit")
    assert list(tmp_path.iterdir()) == []


def test_sigterm_while_writing_the_recording_leaves_no_file(tmp_path, monkeypatch, capsys):
    log_paths = recording._log_paths

    def terminated_midway(*args, **kwargs):
        log_paths(*args, **kwargs)
        os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(recording, "_log_paths", terminated_midway)
    monkeypatch.chdir(tmp_path)
    assert (
        main(["rollout", "--backend", "kinematic", "--controller", "mpc", "--duration", "3", "--out", "run.rrd"]) == 143
    )
    assert "terminated" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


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


def _unstable_step(_=None) -> int:
    """Step a free ball with a NaN velocity: MuJoCo warns (and by default appends to MUJOCO_LOG.TXT)."""
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='.1'/></body></worldbody></mujoco>"
    )
    data = mujoco.MjData(model)
    data.qvel[0] = np.nan
    mujoco.mj_step(model, data)
    return int(data.warning[mujoco.mjtWarning.mjWARN_BADQVEL].number)


def test_mujoco_warnings_go_to_stderr_not_to_a_log_file(tmp_path, monkeypatch, capfd):
    from mecanum_sim.cli import rollout as rollout_command
    from mecanum_sim.runs.engine import LocalEngine

    def warn_here_and_in_a_worker(args):
        assert _unstable_step() == 1
        with LocalEngine(workers=1) as engine:
            assert engine.map(_unstable_step, [None], progress=False) == [1]
        return 0

    monkeypatch.setattr(rollout_command, "run", warn_here_and_in_a_worker)
    monkeypatch.chdir(tmp_path)
    assert main(["rollout"]) == 0
    assert list(tmp_path.iterdir()) == []
    assert capfd.readouterr().err.count("Nan, Inf or huge value in QVEL") == 2
    assert mujoco.MjLogConfig.get().logto_file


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


def _catches(pid: int, sig: int) -> bool:
    """Whether process ``pid`` has a handler for ``sig`` (the SigCgt mask of /proc/<pid>/status)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigCgt:"):
            return bool(int(line.split()[1], 16) >> (sig - 1) & 1)
    return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc for the signal mask")
@pytest.mark.parametrize("sig, code, word", [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")])
def test_a_signal_while_the_package_imports_is_one_line(sig, code, word, tmp_path):
    """The console script handles Ctrl-C and SIGTERM before it imports mecanum_sim (numpy, MuJoCo, Gymnasium)."""
    launcher = "import mecanum_sim_launch; mecanum_sim_launch.run()"
    proc = subprocess.Popen(
        [sys.executable, "-c", launcher, "rollout", "--duration", "300", "--no-record"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
        preexec_fn=_default_sigint,
    )
    _wait_for(lambda: proc.poll() is not None or _catches(proc.pid, signal.SIGTERM), what="the SIGTERM handler")
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert err.count("\n") == 1 and word in err and "Traceback" not in err, err
    assert out == "" and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("how", ["reader gone", "closed"])
def test_a_closed_stdout_ends_quietly(how, tmp_path):
    """`mecanum-sim ... | head -0` (the reader is gone) and `mecanum-sim ... >&-` (no stdout) exit 0 without a word."""
    read, write = os.pipe()
    os.close(read)  # every write to the pipe fails with EPIPE
    argv = [sys.executable, "-m", "mecanum_sim.cli", "rollout", "--backend", "kinematic", "--controller", "mpc"]
    done = subprocess.run(
        [*argv, "--duration", "2", "--no-record"],
        stdout=write if how == "reader gone" else subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
        timeout=120,
        preexec_fn=(lambda: os.close(1)) if how == "closed" else None,
    )
    os.close(write)
    assert done.returncode == 0 and done.stderr == "", done.stderr


def _kill_worker(_job) -> int:
    os.kill(os.getpid(), signal.SIGKILL)
    return 0


def test_a_killed_worker_is_one_line_exit_1(tmp_path, monkeypatch, capsys):
    from mecanum_sim.cli import rollout as rollout_command
    from mecanum_sim.runs.engine import LocalEngine

    def run_a_job_that_dies(args):
        with LocalEngine(workers=1) as engine:
            engine.map(_kill_worker, [None], progress=False)
        return 0

    monkeypatch.setattr(rollout_command, "run", run_a_job_that_dies)
    monkeypatch.chdir(tmp_path)
    assert main(["rollout"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "a worker process died (SIGKILL" in err and "in job 0 of 1" in err, err
    assert "--resume" in err
