"""The rollout engines: job order, bit-identical results everywhere, worker set-up, cancellation, the model cache."""

from __future__ import annotations

import copy
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from mecanum_sim.errors import ConfigError, ModelError
from mecanum_sim.physics import model_cache
from mecanum_sim.physics.model import kinematics_from_model, load_model, model_dir
from mecanum_sim.runs.engine import ENGINES, LocalEngine, SerialEngine, make_engine, rollout_metrics
from mecanum_sim.runs.engine.jobs import WALL_CLOCK_METRICS, reproducible
from mecanum_sim.runs.engine.progress import progress_bar, progress_enabled
from mecanum_sim.runs.engine.ray_engine import check_address
from mecanum_sim.runs.experiments import RolloutSpec
from mecanum_sim.runs.store import ResultStore, load


# ------------------------------------------------------------ job functions (module level: picklable)
def sleep_then_return(job: tuple[int, float]) -> int:
    index, seconds = job
    time.sleep(seconds)
    return index


def worker_report(_job) -> dict:
    return {
        "pid": os.getpid(),
        "blas": os.environ.get("OPENBLAS_NUM_THREADS"),
        "mkl": os.environ.get("MKL_NUM_THREADS"),
        "sigint_ignored": signal.getsignal(signal.SIGINT) == signal.SIG_IGN,
    }


def fail_on_three(job: int) -> int:
    if job == 3:
        raise ConfigError("job three is bad")
    return job


def chassis_cache_misses(_job) -> int:
    model_cache.load_chassis("default")
    return model_cache.cache_info().misses


def scenario_specs() -> list[RolloutSpec]:
    """Short rollouts on both backends and both paths, starts moved by a few mm: distinct, chaotic on MuJoCo."""
    specs = []
    for i in range(6):
        backend = "mujoco" if i % 2 else "kinematic"
        path = "infinity" if i % 3 == 2 else "circle"
        start = (0.0, 0.0, 0.0) if path == "circle" else (1.1, 0.6, 0.0)
        pose = (start[0] + 0.002 * i, start[1] - 0.001 * i, 0.002 * i)
        controller = "anfis-mpc" if i % 4 < 2 else "mpc"
        specs.append(
            RolloutSpec(
                path=path, backend=backend, controller=controller, duration=3.0, disturbance=None, initial_pose=pose
            )
        )
    return specs


def canonical(results: list[dict]) -> str:
    """Reproducible metrics as exact text (JSON floats round-trip exactly, NaN included), for bit-identity checks."""
    assert all(set(WALL_CLOCK_METRICS) <= set(r) for r in results)
    return json.dumps([reproducible(r) for r in results], sort_keys=True)


@pytest.fixture(scope="module")
def reference_metrics():
    with SerialEngine() as engine:
        return engine.map(rollout_metrics, scenario_specs(), progress=False)


@pytest.fixture(scope="module")
def pool():
    with LocalEngine(workers=2) as engine:
        engine.start()
        yield engine


# ------------------------------------------------------------ registry and arguments
def test_registry_names_and_errors():
    assert {"local", "ray", "serial"} <= set(ENGINES)
    with pytest.raises(ConfigError, match="unknown engine 'cluster'; available: local, ray, serial"):
        make_engine("cluster")
    with pytest.raises(ConfigError, match="ray engine only"):
        make_engine("local", address="auto")
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ConfigError, match="workers must be an integer >= 1"):
            make_engine("local", workers=bad)
    with pytest.raises(ConfigError, match="one job at a time"):
        make_engine("serial", workers=2)
    assert isinstance(make_engine("local", workers=3), LocalEngine) and make_engine("local", workers=3).workers == 3


@pytest.mark.parametrize("address", ["auto", "10.0.0.5:6379", "ray://head.example.org:10001", "[::1]:6379"])
def test_ray_address_accepted(address):
    assert check_address(address) == address


@pytest.mark.parametrize("address", ["", "head", "10.0.0.5", "http://x:1", "host:port"])
def test_ray_address_rejected(address):
    with pytest.raises(ConfigError, match="'auto'.*HOST:PORT"):
        check_address(address)


# ------------------------------------------------------------ order, results, failures
def test_map_returns_job_order_whatever_the_completion_order(pool):
    jobs = [(0, 0.3), (1, 0.0), (2, 0.2), (3, 0.0)]
    completed = list(pool.imap_unordered(sleep_then_return, jobs, progress=False))
    assert sorted(c.index for c in completed) == [0, 1, 2, 3]  # each job once, in whatever order it finished
    assert all(c.result == c.index and not c.from_store for c in completed)
    assert pool.map(sleep_then_return, jobs, progress=False) == [0, 1, 2, 3]


def test_nothing_to_run_starts_no_workers():
    with LocalEngine(workers=2) as engine:
        assert engine.map(sleep_then_return, [], progress=False) == []
        assert engine.worker_pids == [] and engine.start_cost_s is None


def test_same_jobs_bit_identical_serial_and_local(pool, reference_metrics):
    local = pool.map(rollout_metrics, scenario_specs(), progress=False)
    assert canonical(local) == canonical(reference_metrics)
    assert len({m["dl_peak"] for m in reference_metrics}) == len(reference_metrics)  # the scenarios differ


def test_workers_one_blas_thread_sigint_ignored_parent_env_untouched(pool):
    before = {k: os.environ.get(k) for k in ("MKL_NUM_THREADS", "OMP_NUM_THREADS")}
    reports = pool.map(worker_report, range(8), progress=False)
    assert {r["blas"] for r in reports} == {"1"} and {r["mkl"] for r in reports} == {"1"}
    assert all(r["sigint_ignored"] for r in reports)
    assert {r["pid"] for r in reports} <= set(pool.worker_pids) and len(pool.worker_pids) == 2
    assert {k: os.environ.get(k) for k in before} == before


def test_workers_persist_across_maps_and_cache_models(pool):
    pids = pool.worker_pids
    misses = pool.map(chassis_cache_misses, range(8), progress=False)
    assert pool.worker_pids == pids
    assert set(misses) == {1}  # each worker compiled the model once, whatever number of jobs it ran


def test_failed_job_raises_its_error_naming_the_job_and_keeps_finished_in_store(tmp_path):
    with LocalEngine(workers=2) as engine, ResultStore(tmp_path / "s.jsonl") as store:
        with pytest.raises(ConfigError, match="job three is bad") as info:
            engine.map(fail_on_three, [0, 1, 2, 3], progress=False, store=store)
        assert any("in job 3" in note for note in getattr(info.value, "__notes__", []))
        assert engine.worker_pids == []  # the pool was stopped, not left running
        assert engine.map(fail_on_three, [5], progress=False) == [5]  # and starts again
    assert {r.spec for r in load(tmp_path / "s.jsonl")} <= {0, 1, 2}


def test_store_duplicates_run_once(tmp_path):
    calls = []

    def count(job):
        calls.append(job)
        return {"value": job}

    with SerialEngine() as engine, ResultStore(tmp_path / "s.jsonl") as store:
        out = engine.map(count, [1, 2, 1, 1], progress=False, store=store)
    assert out == [{"value": 1}, {"value": 2}, {"value": 1}, {"value": 1}]
    assert calls == [1, 2] and len(load(tmp_path / "s.jsonl")) == 2


# ------------------------------------------------------------ Ray, for real
@pytest.fixture(scope="module")
def ray_engine():
    pytest.importorskip("ray", reason="ray is not installed (pip install 'mecanum-sim[ray]')")
    engine = make_engine("ray", workers=2)  # ray.init(num_cpus=2): a private local instance
    try:
        engine.start()
        yield engine
    finally:
        engine.close()


def test_ray_bit_identical_to_serial_and_resumes_from_store(ray_engine, reference_metrics, tmp_path):
    assert ray_engine.start_cost_s > 0.0
    specs = scenario_specs()
    with ResultStore(tmp_path / "ray.jsonl") as store:
        first = ray_engine.map(rollout_metrics, specs[:3], progress=False, store=store)
    with ResultStore(tmp_path / "ray.jsonl", resume=True) as store:
        done = list(ray_engine.imap_unordered(rollout_metrics, specs, progress=False, store=store))
    assert sorted(c.index for c in done if c.from_store) == [0, 1, 2]
    results = [c.result for c in sorted(done, key=lambda c: c.index)]
    assert canonical(results) == canonical(reference_metrics)
    assert canonical(first) == canonical(reference_metrics[:3])
    assert len(load(tmp_path / "ray.jsonl")) == len(specs)


def test_ray_labels_the_same_anfis_data_as_serial(ray_engine):
    """train-anfis's labelled runs (MuJoCo lookahead batch included) are the same on Ray as in this process."""
    from mecanum_sim.training.labelling import LabelConfig, collect

    cfg = LabelConfig(runs=2, duration_s=6.0, candidates=3, lookahead_steps=2, backend="mujoco")  # run 1 is pushed
    serial, on_ray = collect("circle", cfg), collect("circle", cfg, engine=ray_engine)
    assert serial.X.shape == (24, 2)
    assert np.array_equal(serial.X, on_ray.X) and np.array_equal(serial.q, on_ray.q)


_JOIN_SCRIPT = """
import json, sys
sys.path.insert(0, {tests!r})
from mecanum_sim.runs.engine import make_engine, rollout_metrics
from test_engine import scenario_specs
with make_engine("ray", address={address!r}) as engine:
    metrics = engine.map(rollout_metrics, scenario_specs()[:2], progress=False)
    print(json.dumps({{"workers": engine.workers, "metrics": metrics}}))
"""


def test_ray_joins_a_running_cluster_by_address(ray_engine, reference_metrics):
    import ray

    address = ray.get_runtime_context().gcs_address  # HOST:PORT of the instance the fixture started
    script = textwrap.dedent(_JOIN_SCRIPT).format(tests=str(Path(__file__).parent), address=address)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    doc = json.loads(out.stdout.strip().splitlines()[-1])
    assert doc["workers"] == 2  # the cluster's CPUs, not this machine's default
    assert canonical(doc["metrics"]) == canonical(reference_metrics[:2])
    assert ray.is_initialized() and ray.cluster_resources().get("CPU") == 2  # the joiner left the cluster running


# ------------------------------------------------------------ progress
class _Terminal:
    def __init__(self):
        self.text = ""

    def isatty(self):
        return True

    def write(self, s):
        self.text += s

    def flush(self):
        pass


def test_progress_drawn_on_terminal_only():
    import io

    assert progress_enabled(stream=_Terminal()) and not progress_enabled(quiet=True, stream=_Terminal())
    assert not progress_enabled(stream=io.StringIO())
    term = _Terminal()
    with progress_bar(3, desc="rollouts", resumed=2, stream=term) as bar:
        for _ in range(3):
            bar.update(1)
    assert "3/3" in term.text and "rollouts (2 from store)" in term.text and "job/s" in term.text
    piped = io.StringIO()
    with progress_bar(3, stream=piped) as bar:
        bar.update(3)
    assert piped.getvalue() == ""


# ------------------------------------------------------------ model cache
def test_model_cache_compiles_once_and_returns_private_copies():
    model_cache.cache_clear()
    a = model_cache.load_chassis("default")
    b = model_cache.load_chassis("default")
    info = model_cache.cache_info()
    assert (info.misses, info.hits) == (1, 1)
    assert a.model is not b.model and a.kinematics.J1 is not b.kinematics.J1
    a.model.geom_friction[:] = 9.0
    a.kinematics.J1[:] = 0.0
    c = model_cache.load_chassis("default")
    fresh = load_model("default")
    kin, geometry = kinematics_from_model(fresh)
    np.testing.assert_array_equal(c.model.geom_friction, fresh.geom_friction)
    np.testing.assert_array_equal(c.kinematics.J1, kin.J1)
    np.testing.assert_array_equal(c.kinematics.J2, kin.J2)
    np.testing.assert_array_equal(c.geometry.rolling_radius, geometry.rolling_radius)


def test_model_cache_keys_friction_file_and_does_not_cache_errors():
    model_cache.cache_clear()
    low = model_cache.load_chassis("default", floor_friction=0.3)
    floor = low.model.geom("floor").id
    assert low.model.geom_friction[floor, 0] == 0.3
    assert model_cache.load_chassis("default").model.geom_friction[floor, 0] != 0.3
    by_file = model_cache.load_chassis(xml_path=model_dir() / "scene.xml")
    assert model_cache.cache_info().misses == 3
    np.testing.assert_array_equal(by_file.kinematics.J1, model_cache.load_chassis("default").kinematics.J1)
    for _ in range(2):
        with pytest.raises(ModelError, match="Unknown model variant 'nope'"):
            model_cache.load_chassis("nope")
    copy.deepcopy(low)  # a Chassis is an ordinary, copyable value
