"""The ``mecanum-sim`` CLI as a process: signals at any moment, a closed stdout, a killed worker, MuJoCo's warnings."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mecanum_sim.cli import main
from mecanum_sim.io import recording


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
