"""Streaming a rollout to a Rerun viewer: ``--connect`` to a running one, ``--serve`` one; what the viewer receives."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from mecanum_sim.cli import main
from mecanum_sim.errors import RecordingError
from mecanum_sim.io.recording_live import viewer_address

RERUN = Path(sys.executable).parent / "rerun"
ROLLOUT = ["rollout", "--backend", "kinematic", "--controller", "mpc", "--duration", "3", "--frame-rate", "10"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_listening(port: int, proc: subprocess.Popen, timeout_s: float = 180.0) -> None:
    """Wait until ``proc`` listens on ``port``; fail at once if it exits (a loaded machine may start it slowly)."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1.0).close()
            return
        except OSError:
            if proc.poll() is not None:
                raise AssertionError(f"the process meant to listen on port {port} exited ({proc.returncode})") from None
            if time.monotonic() > deadline:
                raise AssertionError(f"nothing listens on port {port} after {timeout_s:g} s") from None
            time.sleep(0.1)


def _received(rrd: Path) -> dict[str, set[str]]:
    """Entity paths per recording id in a file a viewer saved (``rerun --save``; it has no footer)."""
    reader = RrdReader(rrd)
    return {
        store.recording_id: {c.entity_path.lstrip("/") for c in reader.stream(store=store).to_chunks()}
        for store in reader.recordings()
    }


def _stop(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_connect_streams_the_recording_to_a_running_viewer(tmp_path, monkeypatch, capsys):
    port = _free_port()
    saved = tmp_path / "viewer.rrd"
    viewer = subprocess.Popen(
        [RERUN, "--port", str(port), "--bind", "127.0.0.1", "--save", saved],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        _wait_listening(port, viewer)
        monkeypatch.chdir(tmp_path)
        url = f"rerun+http://127.0.0.1:{port}/proxy"
        assert main([*ROLLOUT, "--out", "run.rrd", "--connect", url]) == 0
        assert f"recording streamed to the viewer at {url}" in capsys.readouterr().out
    finally:
        _stop(viewer)
    (streamed,) = _received(saved).values()
    (written,) = _received(tmp_path / "run.rrd").values()
    assert {"errors/dl", "world/trajectory", "world/chassis"} <= streamed and streamed == written
    assert set(_received(saved)) == set(_received(tmp_path / "run.rrd"))  # one recording id for both
    assert RrdReader(saved).blueprints()


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_serve_keeps_serving_after_the_run_until_stopped(tmp_path):
    grpc_port, web_port = _free_port(), _free_port()
    cli = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mecanum_sim.cli",
            *ROLLOUT,
            "--no-record",
            "--serve",
            str(grpc_port),
            "--web-port",
            str(web_port),
            "--metrics-json",
            "-",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    saved = tmp_path / "viewer.rrd"
    try:
        _wait_listening(grpc_port, cli)
        _wait_listening(web_port, cli)
        # A viewer that connects after the run still gets the whole recording (the server keeps it).
        viewer = subprocess.Popen(
            [
                RERUN,
                "--connect",
                f"rerun+http://127.0.0.1:{grpc_port}/proxy",
                "--save",
                saved,
                "--port",
                str(_free_port()),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not (saved.exists() and "errors/dl" in str(_received(saved))):
            time.sleep(0.5)
        _stop(viewer)
    finally:
        cli.send_signal(signal.SIGTERM)
        out, err = cli.communicate(timeout=30)
    assert cli.returncode == 0, err
    assert "serving until Ctrl-C" in err and "stopped serving" in err and "Traceback" not in err
    assert '"end_time_s": 3.0' in out
    (entities,) = _received(saved).values()
    assert {"errors/dl", "world/trajectory", "world/chassis"} <= entities
    assert sorted(p.name for p in tmp_path.iterdir()) == ["viewer.rrd"]


def test_serve_on_a_port_in_use_fails_before_the_run(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main([*ROLLOUT, "--serve", str(port)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot serve the recording" in err and "Address already in use" in err
    assert list(tmp_path.iterdir()) == []


def test_viewer_urls():
    assert viewer_address("rerun+http://127.0.0.1:9876/proxy") == ("127.0.0.1", 9876)
    assert viewer_address("rerun+https://viewer.example/proxy") == ("viewer.example", 443)
    for bad in (
        "rerun+http://127.0.0.1:9876",
        "http://127.0.0.1:9876/proxy",
        "rerun+http:///proxy",
        "rerun+http://h:99999/proxy",
    ):
        with pytest.raises(RecordingError, match="viewer URL must look like"):
            viewer_address(bad)
