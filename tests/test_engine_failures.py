"""The local and Ray engines when things go wrong: Ctrl-C, SIGTERM, a killed parent, a killed worker, no cluster."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from mecanum_sim.errors import ConfigError
from mecanum_sim.runs.engine import LocalEngine, make_engine
from mecanum_sim.runs.engine.base import WorkerDied
from mecanum_sim.runs.store import ResultStore, load


def kill_self_on_negative(job: tuple[int, float]) -> int:
    if job[1] < 0:
        os.kill(os.getpid(), signal.SIGKILL)
    return job[0]


# ------------------------------------------------------------ cancellation leaves no process behind
_CANCEL_SCRIPT = """
import sys, time
from mecanum_sim.runs.engine import LocalEngine
sys.path.insert(0, {tests!r})
from test_engine import sleep_then_return
print("start", flush=True)
with LocalEngine(workers=2) as engine:
    engine.start()
    print(" ".join(map(str, engine.worker_pids)), flush=True)
    engine.map(sleep_then_return, [(i, 30.0) for i in range(6)], progress=False)
"""


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc to find the workers")
@pytest.mark.parametrize("how", ["ctrl-c", "sigterm"])
def test_interrupt_stops_parent_and_workers(how):
    script = textwrap.dedent(_CANCEL_SCRIPT).format(tests=str(Path(__file__).parent))
    # SIGINT restored to the default: a background test run (nohup, `&`) ignores it, and children inherit that.
    proc = subprocess.Popen(
        [sys.executable, "-c", script],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    assert proc.stdout.readline().strip() == "start"
    pids = [int(p) for p in proc.stdout.readline().split()]
    assert len(pids) == 2 and all(_alive(p) for p in pids)
    time.sleep(0.5)  # the workers are inside their 30 s jobs
    t0 = time.monotonic()
    if how == "ctrl-c":
        os.killpg(proc.pid, signal.SIGINT)  # a terminal sends Ctrl-C to the whole process group
    else:
        os.kill(proc.pid, signal.SIGTERM)  # e.g. a batch scheduler stopping the parent only
    proc.wait(timeout=20)
    assert time.monotonic() - t0 < 10.0  # did not wait for the 30 s jobs
    assert proc.returncode != 0
    if how == "sigterm":
        assert proc.returncode == 128 + signal.SIGTERM
    assert not [p for p in pids if _alive(p)]


_ORPHAN_SCRIPT = """
import sys
from multiprocessing import resource_tracker
from mecanum_sim.runs.engine import LocalEngine
sys.path.insert(0, {tests!r})
from test_engine import sleep_then_return
engine = LocalEngine(workers=2)
engine.start()
print(*engine.worker_pids, resource_tracker._resource_tracker._pid or 0, flush=True)
engine.map(sleep_then_return, [(i, 60.0) for i in range(4)], progress=False)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc to find the workers")
def test_workers_and_resource_tracker_exit_when_the_parent_is_killed():
    """SIGKILL of the parent (the OOM killer, a scheduler) leaves no worker and no resource tracker behind."""
    script = textwrap.dedent(_ORPHAN_SCRIPT).format(tests=str(Path(__file__).parent))
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True, start_new_session=True)
    *workers, tracker = (int(p) for p in proc.stdout.readline().split())
    children = [p for p in (*workers, tracker) if p]
    assert len(workers) == 2 and all(_alive(p) for p in children)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    deadline = time.monotonic() + 5.0
    while any(_alive(p) for p in children) and time.monotonic() < deadline:
        time.sleep(0.05)
    left = [p for p in children if _alive(p)]
    for p in left:  # do not leave them behind for the next test, whatever the outcome
        os.kill(p, signal.SIGKILL)
    assert not left, f"still running 5 s after the parent was killed: {left} (workers {workers}, tracker {tracker})"


def test_a_killed_worker_is_one_error_naming_the_job_and_how_to_resume(tmp_path):
    jobs = [(0, 0.0), (1, -1.0), (2, 0.0)]
    with LocalEngine(workers=1) as engine:
        with pytest.raises(WorkerDied, match=r"SIGKILL.* in job 1 of 3 \(\(1, -1.0\)\); run again with --store FILE"):
            engine.map(kill_self_on_negative, jobs, progress=False)
        with ResultStore(tmp_path / "s.jsonl") as store, pytest.raises(WorkerDied, match="--resume") as info:
            engine.map(kill_self_on_negative, jobs, progress=False, store=store)
    assert str(tmp_path / "s.jsonl") in str(info.value) and "\n" not in str(info.value)
    assert [r.spec for r in load(tmp_path / "s.jsonl")] == [[0, 0.0]]


def test_a_ray_address_that_does_not_answer_fails_in_one_line(monkeypatch):
    pytest.importorskip("ray", reason="ray is not installed (pip install 'mecanum-sim[ray]')")
    from mecanum_sim.runs.engine import ray_engine

    with pytest.raises(ConfigError, match="no Ray cluster answers at '127.0.0.1:1'"):
        ray_engine.probe_address("127.0.0.1:1", timeout_s=2.0)
    monkeypatch.setattr(ray_engine.importlib.util, "find_spec", lambda name: None)
    with pytest.raises(ConfigError, match=r"uses Ray Client, which needs: pip install 'ray\[client\]'"):
        make_engine("ray", address="ray://127.0.0.1:1").start()


def test_script_without_main_guard_gets_a_hint_not_a_hang(tmp_path):
    script = tmp_path / "unguarded.py"
    script.write_text("from mecanum_sim.runs.engine import LocalEngine\nLocalEngine(workers=1).start()\n")
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    assert out.returncode != 0
    assert "could not start" in out.stderr and "if __name__ == '__main__':" in out.stderr
