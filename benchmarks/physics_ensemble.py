"""The closed-loop ensembles of ``benchmarks/physics_options.py``: the result store, its rollouts through the CLI and
the default model's sensitivity references run in-process (see that script's docstring)."""

from __future__ import annotations

import functools
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

import mujoco
import numpy as np

from mecanum_sim.physics.model import VARIANTS, model_dir

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_STORE = ROOT / "benchmarks" / "results" / "fast_variant_ensemble.jsonl"
#: Rows written by this version carry ``"names": NAMES``; rows without it are the legacy store's.
NAMES = "fast-variant"

PATH_START = {"circle": (0.0, 0.0, 0.0), "infinity": (1.1, 0.6, 0.0)}
METRICS = ("dl_peak", "dl_rms", "dphi_peak")


def perturbation(i: int) -> np.ndarray:
    rng = np.random.default_rng([2026, i])
    return np.array([rng.normal(0.0, 2e-3), rng.normal(0.0, 2e-3), rng.normal(0.0, 2e-3)])


def start_pose(path: str, i: int) -> np.ndarray:
    """The paper's start plus perturbation i, rounded to the 12 digits the CLI is given (runs are chaotic:
    in-process runs must start from exactly the pose the CLI parses)."""
    return np.array([float(f"{x:.12g}") for x in np.array(PATH_START[path]) + perturbation(i)])


def cells() -> list[tuple[str, str, str]]:
    return [(p, c, d) for p in ("circle", "infinity") for c in ("anfis-mpc", "mpc") for d in ("paper", "none")]


def job_key(variant: str, path: str, controller: str, disturbance: str, i: int) -> str:
    return f"{variant}|{path}|{controller}|{disturbance}|{i}"


@functools.lru_cache(maxsize=1)
def _commit() -> str | None:
    """The checkout's commit, recorded with every new row (None outside a git checkout)."""
    try:
        out = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    if out.returncode != 0:
        return None
    return out.stdout.strip() or None


def _cli() -> str:
    local = Path(sys.executable).parent / "mecanum-sim"
    return str(local) if local.exists() else (shutil.which("mecanum-sim") or "mecanum-sim")


def _row(variant: str, path: str, controller: str, disturbance: str, i: int, pose: np.ndarray) -> dict:
    """The identity fields of a stored rollout (its metrics, times and stamp follow, in the stored key order)."""
    key = job_key(variant, path, controller, disturbance, i)
    return dict(
        key=key,
        variant=variant,
        path=path,
        controller=controller,
        disturbance=disturbance,
        seed=i,
        initial_pose=pose.tolist(),
    )


def _stamp(cmd: list[str] | None, reference: str = "") -> dict:
    """What ran (the CLI command, or the in-process sensitivity reference) and on which versions and commit."""
    command = " ".join(cmd[1:]) if cmd is not None else f"in-process run_spec: {reference}"
    return dict(
        command=command, mujoco=mujoco.__version__, python=platform.python_version(), names=NAMES, commit=_commit()
    )


def run_one(variant: str, path: str, controller: str, disturbance: str, i: int) -> dict:
    pose = start_pose(path, i)
    # --randomization none: the start is exactly the perturbed pose (no seeded start noise on top).
    cmd = [
        _cli(),
        "rollout",
        "--no-record",
        "--quiet",
        "--metrics-json",
        "-",
        "--variant",
        variant,
        "--path",
        path,
        "--controller",
        controller,
        "--disturbance",
        disturbance,
        "--randomization",
        "none",
        "--initial-pose=" + ",".join(f"{x:.12g}" for x in pose),
    ]
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    with tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=err, env=env)
        out = proc.stdout.read()
        proc.stdout.close()
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            err.seek(0)
            raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}): {err.read().decode()[-2000:]}")
    row = _row(variant, path, controller, disturbance, i, pose)
    return dict(row, metrics=json.loads(out), cpu_s=usage.ru_utime + usage.ru_stime, wall_s=wall, **_stamp(cmd))


# References for the closed-loop differences, run in-process (the CLI knows only the shipped
# variants): edits of the default model that are (a) finer still, to see whether the default model
# is converged, (b) one cost-cutting option alone, (c) no coarsening at all but a different roller
# hull or floor, to see how far these statistics move for a physically small change.
SENSITIVITY = {
    "default~12rollers": "finer: default model with 12 rollers per wheel (same roller, mass 0.6 kg per wheel kept)",
    "default~1ms": "finer: default model at a 1 ms timestep",
    "default~4ms": "one option: default model at 4 ms, sparse Jacobian (10 rollers, contact 8 ms)",
    "default~spacing": "other hull: default model with its 5 spheres spaced for the least ripple (0.21 mm)",
    "default~mu0.9": "other floor: default model with floor friction 0.9 instead of 1.0",
}


def _default_edit(name: str, chassis: str, scene: str) -> tuple[str, str]:
    """Text edits of mecanum.xml / scene.xml for reference ``name`` (MjSpec.to_xml writes 6 digits,
    too few for the roller directions, so the files are edited as text)."""
    import re

    from bench_model import RIM, ROLLER_CENTRE, optimal_offsets

    def sub(pattern: str, repl, text: str, count: int) -> str:
        out, n = re.subn(pattern, repl, text)
        assert n == count, (name, pattern, n)
        return out

    if name == "default~12rollers":
        chassis = sub(r'<replicate count="10" euler="0 36 0"', '<replicate count="12" euler="0 30 0"', chassis, 4)
        chassis = sub(
            r'mass="0.06" diaginertia="5.7e-5 5.7e-5 1.5e-5"',
            'mass="0.05" diaginertia="4.75e-5 4.75e-5 1.25e-5"',
            chassis,
            4,
        )
    elif name == "default~1ms":
        chassis = sub(r'timestep="0.002"', 'timestep="0.001"', chassis, 1)
    elif name == "default~4ms":
        chassis = sub(
            r'timestep="0.002" integrator="implicitfast"',
            'timestep="0.004" integrator="implicitfast" jacobian="sparse"',
            chassis,
            1,
        )
        chassis = sub(r'solref="0.005 1"', 'solref="0.008 1"', chassis, 1)
        scene = sub(r'solref="0.005 1"', 'solref="0.008 1"', scene, 1)
    elif name == "default~spacing":
        offsets = optimal_offsets(10, 5)

        def sphere(match: re.Match) -> str:
            s = offsets[int(match.group(2))]
            return (
                f'{match.group(1)} pos="0 0 {s:.10f}" size="{RIM - np.hypot(ROLLER_CENTRE, s / np.sqrt(2.0)):.10f}"/>'
            )

        chassis = sub(
            r'(<geom name="roller_\w\w_c(\d)" class="roller_collision") pos="[^"]*" size="[^"]*"/>', sphere, chassis, 20
        )
    return chassis, scene


def _sensitivity_init(tmpdir: str) -> None:
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    for name in SENSITIVITY:
        if name == "default~mu0.9":
            continue  # a floor_friction override of the default variant
        tag = name.replace("~", "_")
        path = Path(tmpdir) / f"scene_{tag}.xml"
        if not path.exists():
            chassis, scene = _default_edit(
                name, (model_dir() / "mecanum.xml").read_text(), (model_dir() / "scene.xml").read_text()
            )
            scene = sub_include(scene, f"mecanum_{tag}.xml")
            for file, text in ((Path(tmpdir) / f"mecanum_{tag}.xml", chassis), (path, scene)):
                tmp = file.with_suffix(f".{os.getpid()}.tmp")
                tmp.write_text(text)
                os.replace(tmp, file)  # the other worker may write the same file at the same time
        # An absolute path: model_dir() / it is itself.
        VARIANTS.register(name, str(path), SENSITIVITY[name], replace=True)


def sub_include(scene: str, chassis_file: str) -> str:
    """``scene`` with its ``<include file="mecanum.xml"/>`` pointing at ``chassis_file``."""
    old = '<include file="mecanum.xml"/>'
    assert scene.count(old) == 1, "scene.xml no longer includes mecanum.xml once"
    return scene.replace(old, f'<include file="{chassis_file}"/>')


def _sensitivity_one(job: tuple) -> dict:
    from mecanum_sim.runs.experiments import RolloutSpec, run_spec

    name, path, controller, disturbance, i = job
    variant, friction = ("default", 0.9) if name == "default~mu0.9" else (name, None)
    pose = start_pose(path, i)
    c0 = time.process_time()
    r = run_spec(
        RolloutSpec(
            path=path,
            controller=controller,
            variant=variant,
            floor_friction=friction,
            disturbance=disturbance if disturbance != "none" else None,
            initial_pose=tuple(pose),
            randomization="none",
        )
    )
    metrics = {
        k: float(v) if isinstance(v, (int, float, np.floating, np.integer)) else v for k, v in vars(r.metrics).items()
    }
    row = _row(name, path, controller, disturbance, i, pose)
    cpu_s = time.process_time() - c0
    return dict(row, metrics=metrics, cpu_s=cpu_s, wall_s=float("nan"), **_stamp(None, SENSITIVITY[name]))


def _refuse_legacy(store: Path) -> None:
    """New rollouts never go into a store with legacy rows (other names, other code, other start perturbation)."""
    if any(r.get("recorded_variant") is not None for r in read_store(store).values()):
        raise SystemExit(
            f"{store} holds rows measured on 2026-12-16 under that day's variant names and start perturbation "
            "(module docstring); give new runs their own --store (default "
            f"{DEFAULT_STORE.relative_to(ROOT)}). Printing it needs only --table-only."
        )


def run_sensitivity(n: int, store: Path, workers: int) -> None:
    from multiprocessing import get_context

    _refuse_legacy(store)
    store.parent.mkdir(parents=True, exist_ok=True)
    done = read_store(store)
    no_push = [c for c in cells() if c[2] == "none"]
    jobs = [(v, *c, i) for i in range(1, n + 1) for c in no_push for v in SENSITIVITY if job_key(v, *c, i) not in done]
    print(f"sensitivity references: {len(jobs)} rollouts to run, {workers} at a time", flush=True)
    with (
        tempfile.TemporaryDirectory() as tmpdir,
        get_context("spawn").Pool(workers, _sensitivity_init, (tmpdir,)) as pool,
        store.open("a") as fh,
    ):
        for k, row in enumerate(pool.imap_unordered(_sensitivity_one, jobs), 1):
            fh.write(json.dumps(row) + "\n")
            fh.flush()
            if k % 20 == 0 or k == len(jobs):
                print(f"  {k}/{len(jobs)} done", flush=True)


#: The legacy store's names -> this branch's (the physics is bitwise the same under both names).
LEGACY_NAMES = {"default": "fast", "fine": "default"}


def _legacy_name(variant: str) -> str:
    if variant in LEGACY_NAMES:
        return LEGACY_NAMES[variant]
    if variant.startswith("fine~"):
        return "default~" + variant[len("fine~") :]
    raise ValueError(f"unknown variant {variant!r} in a legacy ensemble row")


def read_store(store: Path) -> dict[str, dict]:
    """The store's rows by key, under this branch's variant names.

    Rows without ``"names"`` are the legacy store's (module docstring): their
    variant is mapped (``"default"`` -> ``"fast"``, ``"fine"`` -> ``"default"``,
    ``"fine~X"`` -> ``"default~X"``), the key rebuilt from it and the name
    as recorded kept in ``recorded_variant``; ``command`` stays what was run.
    The file itself is never rewritten.
    """
    done = {}
    if store.exists():
        for line in store.read_text().splitlines():
            if line.strip():
                row = json.loads(line)
                if row.get("names") != NAMES:
                    recorded = row["variant"]
                    row = dict(row, variant=_legacy_name(recorded), recorded_variant=recorded)
                    row["key"] = job_key(
                        row["variant"], row["path"], row["controller"], row["disturbance"], row["seed"]
                    )
                done[row["key"]] = row
    return done


def run_ensemble(n: int, variants: list[str], store: Path, workers: int) -> None:
    _refuse_legacy(store)
    store.parent.mkdir(parents=True, exist_ok=True)
    done = read_store(store)
    # Paired jobs next to each other, so load drift hits both variants alike.
    jobs = [(v, *c, i) for i in range(1, n + 1) for c in cells() for v in variants if job_key(v, *c, i) not in done]
    print(f"ensemble: {len(jobs)} rollouts to run ({len(done)} already in {store}), {workers} at a time", flush=True)
    lock = threading.Lock()
    t0 = time.perf_counter()
    pool = ThreadPoolExecutor(max_workers=workers)
    try:
        with store.open("a") as fh:
            futures = [pool.submit(run_one, *job) for job in jobs]
            for k, fut in enumerate(as_completed(futures), 1):
                row = fut.result()  # a failed rollout stops the sweep (what finished is kept)
                with lock:
                    fh.write(json.dumps(row) + "\n")
                    fh.flush()
                if k % 20 == 0 or k == len(jobs):
                    rate = k / (time.perf_counter() - t0)
                    print(f"  {k}/{len(jobs)} done, {rate:.2f}/s, ETA {(len(jobs) - k) / rate:.0f} s", flush=True)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
