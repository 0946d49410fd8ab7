"""The result store: stable hashes, durable records, torn lines, and kill-then-resume with nothing lost or run twice."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import asdict

import pytest

from mecanum_sim.runs.engine import SerialEngine
from mecanum_sim.runs.experiments import RolloutSpec
from mecanum_sim.runs.store import ResultStore, StoreError, StoreWarning, load, spec_hash, task_name, versions


def square(job: dict) -> dict:
    return {"square": job["x"] ** 2, "half": job["x"] / 2}


def jobs(n: int = 6) -> list[dict]:
    return [{"x": i, "seed": 100 + i} for i in range(n)]


# ------------------------------------------------------------ hashes
#: RolloutSpec fields added after records existed: hashed only when set.
NEW_FIELDS = ("anfis_sha256", "feedback", "sensors", "actuation_delay", "params")


def test_spec_hash_is_stable_and_canonical():
    # The canonical form itself: a change to it would orphan every stored sweep.
    assert spec_hash({"b": (1, 2.5), "a": None}) == hashlib.sha256(b'{"a":null,"b":[1,2.5]}').hexdigest()
    assert spec_hash({"q": 25}) == spec_hash({"q": 25.0})
    assert spec_hash({"q": 25.0}) != spec_hash({"q": 25.000001})
    spec = RolloutSpec(controller="mpc", q=25.0, initial_pose=(0.0, 0.001, 0.0))
    without_new_fields = {k: v for k, v in asdict(spec).items() if k not in NEW_FIELDS}
    assert spec_hash(spec) == spec_hash(without_new_fields)
    assert spec_hash(spec) != spec_hash(RolloutSpec(controller="mpc", q=25.0, initial_pose=(0.0, 0.002, 0.0)))


def test_an_optional_identity_field_keeps_old_records_and_tells_files_apart():
    """RolloutSpec.anfis_sha256 is hashed only when set: records made before it existed keep their keys."""
    old = RolloutSpec(path="circle", anfis="models/anfis_circle_mujoco.json")
    assert spec_hash(old) == spec_hash({k: v for k, v in asdict(old).items() if k not in NEW_FIELDS})
    a, b = (
        RolloutSpec(path="circle", anfis="models/anfis_circle_mujoco.json", anfis_sha256=d)
        for d in ("a" * 64, "b" * 64)
    )
    assert len({spec_hash(old), spec_hash(a), spec_hash(b)}) == 3


def test_the_anfis_digest_stands_for_the_files_path():
    """The same ANFIS file gives the same key from a checkout, an install or another machine."""
    a = RolloutSpec(path="circle", anfis="/checkout/models/anfis_circle_mujoco.json", anfis_sha256="a" * 64)
    b = RolloutSpec(
        path="circle", anfis="/site-packages/mecanum_sim/models/anfis_circle_mujoco.json", anfis_sha256="a" * 64
    )
    c = RolloutSpec(path="circle", anfis="/checkout/models/anfis_circle_mujoco.json", anfis_sha256="c" * 64)
    assert spec_hash(a) == spec_hash(b) != spec_hash(c)
    # without a digest the path is all there is to go by
    assert spec_hash(RolloutSpec(path="circle", anfis="x.json")) != spec_hash(
        RolloutSpec(path="circle", anfis="y.json")
    )


def test_a_store_of_another_command_is_refused_by_check_task(tmp_path):
    path = tmp_path / "runs.jsonl"
    with SerialEngine() as engine, ResultStore(path) as store:
        store.check_task(task_name(square))  # empty: anything may start it
        engine.map(square, jobs(2), progress=False, store=store)
        store.check_task(task_name(square))
        with pytest.raises(StoreError, match="holds the records of another command"):
            store.check_task(task_name(cube))


def test_a_rollout_refuses_an_anfis_file_that_changed(tmp_path):
    import shutil

    from mecanum_sim.errors import ConfigError
    from mecanum_sim.runs.experiments import run_spec
    from mecanum_sim.runs.factories import default_anfis_file, file_sha256

    file = tmp_path / "a.json"
    shutil.copy(default_anfis_file("circle"), file)
    spec = RolloutSpec(
        path="circle",
        backend="kinematic",
        duration=1.0,
        disturbance=None,
        anfis=str(file),
        anfis_sha256=file_sha256(file),
    )
    assert run_spec(spec).t[-1] == 1.0
    file.write_text(file.read_text().replace("{", "{ ", 1))
    with pytest.raises(ConfigError, match="has changed since this rollout was specified"):
        run_spec(spec)


def test_spec_hash_same_in_a_fresh_interpreter():
    spec = "RolloutSpec(path='infinity', controller='mpc', q=15.0, seed=7, mpc={'rho': 1000.0})"
    code = (
        "from mecanum_sim.runs.experiments import RolloutSpec; from mecanum_sim.runs.store import spec_hash; "
        f"print(spec_hash({spec}))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        env={**os.environ, "PYTHONHASHSEED": "123"},
    ).stdout.strip()
    assert out == spec_hash(RolloutSpec(path="infinity", controller="mpc", q=15.0, seed=7, mpc={"rho": 1000.0}))
    assert len(out) == 64 and int(out, 16) >= 0


def test_spec_hash_rejects_values_without_plain_form():
    with pytest.raises(TypeError, match="has no plain"):
        spec_hash({"f": object()})


# ------------------------------------------------------------ records
def test_record_fields_round_trip_and_fsync_per_record(tmp_path, monkeypatch):
    synced = []
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), real_fsync(fd)))
    path = tmp_path / "runs.jsonl"
    with SerialEngine() as engine, ResultStore(path) as store:
        out = engine.map(square, jobs(3), progress=False, store=store)
        assert len(synced) >= 3
    assert out == [{"square": 0, "half": 0.0}, {"square": 1, "half": 0.5}, {"square": 4, "half": 1.0}]
    records = load(path)
    assert [r.metrics for r in records] == out and [r.seed for r in records] == [100, 101, 102]
    assert records[1].spec == {"x": 1, "seed": 101} and records[1].spec_hash == spec_hash({"x": 1, "seed": 101})
    assert records[0].task == task_name(square) == "test_store.square"
    assert set(records[0].versions) == {
        "mecanum_sim",
        "mujoco",
        "numpy",
        "osqp",
        "scipy",
        "gymnasium",
        "source",
        "python",
        "platform",
        "machine",
    }
    assert records[0].versions == versions() and records[0].cpu_time_s >= 0.0 and records[0].wall_time_s >= 0.0
    assert all(json.loads(line)["schema"] == 1 for line in path.read_text().splitlines())


def test_refuses_to_mix_a_new_sweep_into_an_existing_store(tmp_path):
    path = tmp_path / "runs.jsonl"
    with SerialEngine() as engine, ResultStore(path) as store:
        engine.map(square, jobs(2), progress=False, store=store)
    with pytest.raises(StoreError, match="already holds 2 records; resume it"):
        ResultStore(path)
    with ResultStore(path, resume=True) as store:
        assert len(store) == 2


def test_one_writer_at_a_time(tmp_path):
    with ResultStore(tmp_path / "runs.jsonl"), pytest.raises(StoreError, match="being written by another process"):
        ResultStore(tmp_path / "runs.jsonl", resume=True)


def test_torn_last_line_is_ignored_with_a_warning_and_repaired_on_resume(tmp_path):
    path = tmp_path / "runs.jsonl"
    with SerialEngine() as engine, ResultStore(path) as store:
        engine.map(square, jobs(2), progress=False, store=store)
    whole = path.read_bytes()
    path.write_bytes(whole + whole.splitlines(keepends=True)[0][:37])  # killed in the middle of a write
    with pytest.warns(StoreWarning, match="last line is incomplete"):
        assert len(load(path)) == 2
    with pytest.warns(StoreWarning), SerialEngine() as engine, ResultStore(path, resume=True) as store:
        engine.map(square, jobs(3), progress=False, store=store)
    lines = path.read_bytes().splitlines(keepends=True)
    assert len(lines) == 3 and all(line.endswith(b"\n") and json.loads(line) for line in lines)


def test_resuming_records_of_other_versions_warns(tmp_path):
    path = tmp_path / "runs.jsonl"
    with SerialEngine() as engine, ResultStore(path) as store:
        engine.map(square, jobs(2), progress=False, store=store)
    lines = path.read_text().splitlines(keepends=True)
    edited = json.loads(lines[1])
    edited["versions"]["mujoco"] = "3.0.0"
    path.write_text(lines[0] + json.dumps(edited) + "\n")
    with pytest.warns(StoreWarning, match="1 of 2 records were made with other mujoco"):
        ResultStore(path, resume=True).close()


def test_corrupt_line_inside_the_file_is_an_error_naming_it(tmp_path):
    path = tmp_path / "runs.jsonl"
    with SerialEngine() as engine, ResultStore(path) as store:
        engine.map(square, jobs(3), progress=False, store=store)
    lines = path.read_text().splitlines(keepends=True)
    path.write_text(lines[0] + "{not json}\n" + lines[2])
    with pytest.raises(StoreError, match="line 2 is not a record"):
        load(path)


def test_other_task_records_do_not_stand_in(tmp_path):
    path = tmp_path / "runs.jsonl"
    with SerialEngine() as engine, ResultStore(path) as store:
        engine.map(square, jobs(2), progress=False, store=store)
        other = engine.map(cube, jobs(2), progress=False, store=store)
    assert other == [{"cube": 0}, {"cube": 1}] and len(load(path)) == 4


def cube(job: dict) -> dict:
    return {"cube": job["x"] ** 3}


# ------------------------------------------------------------ interrupt, then resume
def test_interrupted_sweep_resumes_with_nothing_lost_and_nothing_run_twice(tmp_path):
    path, ran = tmp_path / "runs.jsonl", []

    def counted(job):
        ran.append(job["x"])
        return square(job)

    with SerialEngine() as engine, ResultStore(path) as store:
        finished = engine.imap_unordered(counted, jobs(), progress=False, store=store)
        for _ in range(3):
            next(finished)
        finished.close()  # the interrupt: the generator is abandoned after 3 records
    assert len(load(path)) == 3 and ran == [0, 1, 2]
    with SerialEngine() as engine, ResultStore(path, resume=True) as store:
        done = list(engine.imap_unordered(counted, jobs(), progress=False, store=store))
    assert ran == [0, 1, 2, 3, 4, 5]
    assert sorted(c.index for c in done) == list(range(6)) and [c.from_store for c in done] == [True] * 3 + [False] * 3
    assert {r.spec["x"] for r in load(path)} == set(range(6)) and len(load(path)) == 6
    assert [c.result for c in sorted(done, key=lambda c: c.index)] == [square(j) for j in jobs()]


_KILLED_SWEEP = """
import sys
sys.path.insert(0, {tests!r})
from mecanum_sim.runs.engine import LocalEngine
from mecanum_sim.runs.store import ResultStore
from test_store import logged_square
with LocalEngine(workers=2) as engine, ResultStore({path!r}) as store:
    engine.map(logged_square, [{{"x": i, "seed": i}} for i in range(6)], progress=False, store=store)
"""


def logged_square(job: dict) -> dict:
    """:func:`square`, logging each finished run to $STORE_TEST_LOG; with $STORE_TEST_SLOW jobs 3-5 take 30 s."""
    if os.environ.get("STORE_TEST_SLOW"):
        time.sleep(0.3 if job["x"] < 3 else 30.0)
    with open(os.environ["STORE_TEST_LOG"], "a") as fh:
        fh.write(f"{job['x']}\n")
    return square(job)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_killed_process_resumes(tmp_path, monkeypatch, sig):
    path, log = tmp_path / "runs.jsonl", tmp_path / "ran.log"
    script = textwrap.dedent(_KILLED_SWEEP).format(tests=os.path.dirname(__file__), path=str(path))
    env = {**os.environ, "STORE_TEST_LOG": str(log), "STORE_TEST_SLOW": "1"}
    proc = subprocess.Popen([sys.executable, "-c", script], start_new_session=True, env=env)
    deadline = time.monotonic() + 60
    while (not path.exists() or path.read_bytes().count(b"\n") < 3) and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, sig) if sig == signal.SIGKILL else os.kill(proc.pid, sig)
    proc.wait(timeout=20)
    assert {r.spec["x"] for r in load(path)} == {0, 1, 2}
    monkeypatch.setenv("STORE_TEST_LOG", str(log))
    with SerialEngine() as engine, ResultStore(path, resume=True) as store:
        out = engine.map(logged_square, [{"x": i, "seed": i} for i in range(6)], progress=False, store=store)
    assert sorted(int(x) for x in log.read_text().split()) == [0, 1, 2, 3, 4, 5]  # over both processes: each job once
    assert out == [square({"x": i}) for i in range(6)] and len(load(path)) == 6


def test_a_record_whose_spec_was_edited_is_refused_naming_its_line(tmp_path):
    """The spec hash stands for the spec: a record edited to another spec under the old hash never stands in."""
    path = tmp_path / "runs.jsonl"
    with SerialEngine() as engine, ResultStore(path) as store:
        engine.map(square, jobs(3), progress=False, store=store)
    lines = path.read_text().splitlines(keepends=True)
    edited = json.loads(lines[1])
    edited["spec"]["x"] = 99  # the metrics now claim to be those of x = 99, under the hash of x = 1
    path.write_text(lines[0] + json.dumps(edited) + "\n" + lines[2])
    refused = pytest.raises(StoreError, match=r"runs.jsonl' line 2: its spec does not match its spec_hash")
    with SerialEngine() as engine, ResultStore(path, resume=True) as store, refused:
        engine.map(square, jobs(3), progress=False, store=store)


def test_metrics_a_command_reads_are_checked_naming_the_line(tmp_path):
    path = tmp_path / "runs.jsonl"
    with SerialEngine() as engine, ResultStore(path) as store:
        engine.map(square, jobs(2), progress=False, store=store)
        store.check_task(task_name(square), {"square": int, "half": float})
    lines = path.read_text().splitlines(keepends=True)
    edited = json.loads(lines[1])
    del edited["metrics"]["half"]
    path.write_text(lines[0] + json.dumps(edited) + "\n")
    with ResultStore(path, resume=True) as store, pytest.raises(StoreError, match="line 2: its metrics lack half"):
        store.check_task(task_name(square), {"square": int, "half": float})


def test_a_write_error_names_the_store(tmp_path, monkeypatch):
    """A full disk (ENOSPC from the write or the fsync) is one error naming the store file."""
    import errno

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    with SerialEngine() as engine, ResultStore(tmp_path / "runs.jsonl") as store:
        monkeypatch.setattr(os, "fsync", full)
        with pytest.raises(StoreError, match=r"cannot write to result store '.*runs.jsonl': No space left on device"):
            engine.map(square, jobs(1), progress=False, store=store)


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_a_device_is_not_a_store():
    with pytest.raises(StoreError, match="'/dev/full' is not a regular file"):
        ResultStore("/dev/full")
