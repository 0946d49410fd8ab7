"""Before/after table for the chassis physics options (models/README.md, "The fast variant").

    python benchmarks/physics_options.py                     # open-loop table, ~2 min
    python benchmarks/physics_options.py --no-open-loop --ensemble 30   # + closed-loop ensembles through the CLI
    python benchmarks/physics_options.py --table-only --store benchmarks/results/physics_options_ensemble.jsonl
                                                             # re-print the ensemble table of models/README.md

Open loop, one row per option set, "default" (the shipped default: 10 rollers,
2 ms, dense Jacobian) first and the ``fast`` variant (8 rollers, 4 ms, sparse;
``variant="fast"``) among the rest:

- speed: simulated seconds per CPU second under pseudo-random wheel commands
  (uniform +-5 rad/s, a new command every 0.5 s); every option set runs one
  0.5 s chunk per round, in a shuffled order, for ``--rounds`` rounds in this
  process, so the ratio to "default" is a paired, interleaved measurement
  (median of the per-round ratios, interquartile range in brackets). CPU time
  is ``time.process_time`` (MuJoCo steps on one thread).
- twist: for the five reference twists of ``benchmarks/chassis_report.py``,
  measured / commanded body twist after a 2 s transient; "worst" is the
  largest |ratio - 1| (the no-slip kinematics is ratio 1), "vs default" the
  largest |ratio - ratio of default|.
- slip: transient slip summed over the five twists, default floor / friction 0.3.
  Also with a longer window (4 s transient, 6 s mean): the 2 s window of the
  tests catches a phase of the roller hand-over cycle, worth up to ~0.008 in a
  ratio (translate+rotate), which the long window averages out.
- ripple: hull ripple of the roller chain (geometry) and the height ripple of P
  while strafing at 0.3 m/s (physics); rest: the contact penetration at rest
  (mean over the active contacts after 2 s), i.e. the static sink.
- random control: every option set on both floors, 3 seeds x 10 s, uniform
  commands over the whole +-7 rad/s range held 0.25 s: MuJoCo warnings, deepest
  contact penetration. Then the same for every shipped scene (``VARIANTS``).

Closed loop (``--ensemble N``): ``mecanum-sim rollout --randomization none``
for seeds i = 1..N with the start pose perturbed by dx, dy ~ N(0, 2 mm),
dphi ~ N(0, 2 mrad) (drawn from ``default_rng([2026, i])``, passed as
``--initial-pose``) around the paper's start, for paths circle and infinity,
controllers anfis-mpc and mpc, with the paper's push and without; the same
perturbation for every variant (paired). Two processes at a time. Every finished rollout is appended to
``--store`` (JSON Lines) as it finishes; a rerun skips what is there (resume)
and the table is computed from the store. The table: per cell, mean and 95 %
bootstrap CI (BCa) per variant, and the paired difference (variant - default)
with its CI, absolute and relative to the default mean; plus CPU seconds per
rollout (the children's user+sys time).

The measured store, ``benchmarks/results/physics_options_ensemble.jsonl``
(the table in models/README.md), is kept byte for byte as it was written on
the branch where the cheaper model was measured (2026-12-16), and its names
are mapped when it is read, not rewritten. There the 8-roller 4 ms model was
called "default" and today's default (bitwise the same physics) "fine", and
its ``command`` fields say ``--variant default`` / ``--variant fine``: that is
what was run, so the file keeps it. Reading maps "default" -> "fast", "fine"
-> "default" and "fine~X" -> "default~X" (the original name stays in
``recorded_variant``). Its code predates the seeded start noise, so its
commands have no ``--randomization none``: run today without it, the seed's
start noise is added to ``--initial-pose``. With it (as this script runs
them) its no-push rows reproduce bit for bit (checked for seed 1 on both
variants); its push rows do not, the push having been reworked since (the
guided force pulse). So new runs neither resume nor extend that store:
``--ensemble`` and ``--sensitivity`` refuse a store holding such rows and
write to ``--store`` (default ``benchmarks/results/fast_variant_ensemble.jsonl``).
"""

from __future__ import annotations

import argparse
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
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from chassis_report import REFERENCE_TWISTS, drive_twist, interleaved_speed, random_drive

from mecanum_sim.physics.model import VARIANTS, kinematics_from_model, load_model, model_dir

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_STORE = ROOT / "benchmarks" / "results" / "fast_variant_ensemble.jsonl"
#: The ensemble measured on 2026-12-16 (models/README.md), under that day's names (module docstring).
LEGACY_STORE = ROOT / "benchmarks" / "results" / "physics_options_ensemble.jsonl"
#: Rows written by this version carry ``"names": NAMES``; rows without it are the legacy store's.
NAMES = "fast-variant"


# --------------------------------------------------------------------------- option sets


@dataclass(frozen=True)
class OptionSet:
    """A shipped variant with physics options overridden through MjSpec."""

    label: str
    variant: str
    timestep: float | None = None
    jacobian: str | None = None  # "dense" | "sparse" | "auto"
    contact_timeconst: float | None = None  # solref[0] of every colliding geom
    solver: str | None = None  # "newton" | "cg" | "pgs"
    cone: str | None = None  # "pyramidal" | "elliptic"
    iterations: int | None = None
    tolerance: float | None = None

    def compile(self, floor_friction: float | None = None) -> mujoco.MjModel:
        spec = mujoco.MjSpec.from_file(str(model_dir() / VARIANTS.get(self.variant)))
        if self.timestep is not None:
            spec.option.timestep = self.timestep
        if self.jacobian is not None:
            spec.option.jacobian = getattr(mujoco.mjtJacobian, f"mjJAC_{self.jacobian.upper()}")
        if self.solver is not None:
            spec.option.solver = getattr(mujoco.mjtSolver, f"mjSOL_{self.solver.upper()}")
        if self.cone is not None:
            spec.option.cone = getattr(mujoco.mjtCone, f"mjCONE_{self.cone.upper()}")
        if self.iterations is not None:
            spec.option.iterations = self.iterations
        if self.tolerance is not None:
            spec.option.tolerance = self.tolerance
        for geom in spec.geoms:
            if geom.contype or geom.conaffinity:
                if self.contact_timeconst is not None:
                    geom.solref = [self.contact_timeconst, geom.solref[1]]
                if floor_friction is not None and geom.name == "floor":
                    geom.friction = [floor_friction, geom.friction[1], geom.friction[2]]
        return spec.compile()


OPTION_SETS = [
    OptionSet("default: 10 rollers, 2 ms, dense", "default"),
    OptionSet("default + sparse Jacobian", "default", jacobian="sparse"),
    # MuJoCo raises a contact time constant below 2 timesteps to 2 timesteps
    # (bitwise the same as writing 0.008): stated explicitly here.
    OptionSet("default + 4 ms (contact 8 ms)", "default", timestep=0.004, contact_timeconst=0.008),
    OptionSet("8 rollers, 2 ms, dense", "fast", timestep=0.002, jacobian="dense", contact_timeconst=0.005),
    OptionSet("fast: 8 rollers, 4 ms, sparse", "fast"),
    OptionSet("rejected: 8 rollers, 5 ms (contact 10 ms)", "fast", timestep=0.005, contact_timeconst=0.010),
    OptionSet("rejected: default + CG solver", "default", solver="cg"),
    OptionSet("rejected: default + PGS solver", "default", solver="pgs"),
    OptionSet("rejected: default + elliptic cones", "default", cone="elliptic"),
    OptionSet("rejected: default + 10 iterations, tol 1e-6", "default", iterations=10, tolerance=1e-6),
]


# --------------------------------------------------------------------------- accuracy


def open_loop(option: OptionSet, random_seconds: float, seeds: int) -> dict:
    model = option.compile()
    low = option.compile(floor_friction=0.3)
    kin, geo = kinematics_from_model(model)
    kin_low = kinematics_from_model(low)[0]
    ratios, long_ratios, slip, slip_low, warnings = {}, {}, 0.0, 0.0, 0
    for name, twist in REFERENCE_TWISTS.items():
        r = drive_twist(model, kin, twist)
        r_low = drive_twist(low, kin_low, twist)
        ratios[name] = r.ratio
        long = drive_twist(model, kin, twist, settle_s=4.0, measure_s=6.0)
        long_ratios[name] = long.ratio
        warnings += long.warnings
        slip += float(np.sum(r.transient_slip))
        slip_low += float(np.sum(r_low.transient_slip))
        warnings += r.warnings + r_low.warnings
    strafe = drive_twist(model, kin, [0.0, 0.3, 0.0])
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, nstep=int(round(2.0 / model.opt.timestep)))
    rest_penetration = float(-np.mean(data.contact.dist[: data.ncon]))
    rnd = [random_drive(m, seed=s, seconds=random_seconds) for m in (model, low) for s in range(seeds)]
    return dict(
        ratios=ratios,
        long_ratios=long_ratios,
        slip=slip,
        slip_low=slip_low,
        hull_ripple=float(geo.hull_ripple.max()),
        strafe_ripple=strafe.height_ripple,
        rest_penetration=rest_penetration,
        rolling_radius=float(geo.rolling_radius.mean()),
        twist_warnings=warnings,
        random_warnings=sum(sum(r.warnings.values()) for r in rnd) + sum(not r.finite for r in rnd),
        penetration=max(r.max_penetration for r in rnd),
        min_up=min(r.min_up for r in rnd),
    )


def print_open_loop(rounds: int, random_seconds: float, seeds: int) -> None:
    models = {o.label: o.compile() for o in OPTION_SETS}
    print(f"speed: {rounds} interleaved rounds of 0.5 s per option set, CPU time, ratio = median over rounds [IQR]")
    speed = interleaved_speed(models, rounds=rounds)
    rows = {o.label: open_loop(o, random_seconds, seeds) for o in OPTION_SETS}
    ref = rows[OPTION_SETS[0].label]
    header = (
        f"{'option set':44s} {'sim-s/CPU-s':>11s} {'speed vs default':>20s} {'|twist-1|':>9s} {'long':>6s} "
        f"{'vs def':>7s} {'long':>6s} {'slip':>6s} {'mu 0.3':>6s} {'hull':>7s} {'strafe z':>8s} {'rest':>7s} "
        f"{'random':>7s} {'warnings':>8s}"
    )
    print(header)
    for o in OPTION_SETS:
        r, s = rows[o.label], speed[o.label]
        worst = {w: max(np.nanmax(np.abs(v - 1.0)) for v in r[w].values()) for w in ("ratios", "long_ratios")}
        vs_ref = {w: max(np.nanmax(np.abs(v - ref[w][k])) for k, v in r[w].items()) for w in ("ratios", "long_ratios")}
        warn = r["twist_warnings"] + r["random_warnings"] + s.warnings
        print(
            f"{o.label:44s} {s.sim_per_cpu:11.1f} {s.ratio:7.2f}x [{s.q25:.2f}-{s.q75:.2f}] "
            f"{worst['ratios']:9.3f} {worst['long_ratios']:6.3f} {vs_ref['ratios']:7.3f} {vs_ref['long_ratios']:6.3f} "
            f"{r['slip']:6.3f} {r['slip_low']:6.3f} {r['hull_ripple'] * 1e3:4.2f} mm "
            f"{r['strafe_ripple'] * 1e3:5.2f} mm {r['rest_penetration'] * 1e3:4.2f} mm {r['penetration'] * 1e3:4.2f} "
            f"mm {warn:8d}"
        )
    print("  |twist-1|: worst |measured/commanded - 1| over the five twists (2 s window as in the tests; 'long': 6 s);")
    print(
        "  vs def: worst |ratio - ratio of default|; slip: transient slip summed over the twists, friction 1.0 / 0.3;"
    )
    print("  hull: roller-chain ripple; strafe z: height ripple of P at 0.3 m/s; rest: contact penetration at rest;")
    print("  random: deepest penetration under random commands; warnings: MuJoCo warnings in all of the above.")
    for window, title in (("ratios", "2 s window"), ("long_ratios", "long window")):
        print(f"\ntwist ratios, {title} (measured / commanded, non-zero components):")
        print(f"{'option set':44s} " + " ".join(f"{k:>20s}" for k in REFERENCE_TWISTS))
        for o in OPTION_SETS:
            cells = []
            for k in REFERENCE_TWISTS:
                v = rows[o.label][window][k]
                cells.append(" ".join(f"{x:.3f}" for x in v[~np.isnan(v)]))
            print(f"{o.label:44s} " + " ".join(f"{c:>20s}" for c in cells))
    print(f"\nrandom control over every shipped scene ({seeds} seeds x {random_seconds:g} s, +-7 rad/s held 0.25 s):")
    for variant in VARIANTS:
        scene = VARIANTS.get(variant)
        reps = [random_drive(load_model(variant), seed=s, seconds=random_seconds) for s in range(seeds)]
        warn = {}
        for r in reps:
            for k, v in r.warnings.items():
                warn[k] = warn.get(k, 0) + v
        print(
            f"  {variant:14s} {scene:24s} warnings {warn or 0}, finite {all(r.finite for r in reps)}, "
            f"min up {min(r.min_up for r in reps):.5f}, deepest penetration "
            f"{max(r.max_penetration for r in reps) * 1e3:.2f} mm"
        )


# --------------------------------------------------------------------------- ensembles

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
    return dict(
        key=job_key(variant, path, controller, disturbance, i),
        variant=variant,
        path=path,
        controller=controller,
        disturbance=disturbance,
        seed=i,
        initial_pose=pose.tolist(),
        metrics=json.loads(out),
        cpu_s=usage.ru_utime + usage.ru_stime,
        wall_s=wall,
        command=" ".join(cmd[1:]),
        mujoco=mujoco.__version__,
        python=platform.python_version(),
        names=NAMES,
        commit=_commit(),
    )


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
    return dict(
        key=job_key(name, path, controller, disturbance, i),
        variant=name,
        path=path,
        controller=controller,
        disturbance=disturbance,
        seed=i,
        initial_pose=pose.tolist(),
        metrics=metrics,
        cpu_s=time.process_time() - c0,
        wall_s=float("nan"),
        command=f"in-process run_spec: {SENSITIVITY[name]}",
        mujoco=mujoco.__version__,
        python=platform.python_version(),
        names=NAMES,
        commit=_commit(),
    )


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


def _ci(x: np.ndarray, rng_seed: int = 0) -> tuple[float, float]:
    from scipy.stats import bootstrap

    if np.ptp(x) == 0.0:
        return float(x[0]), float(x[0])
    res = bootstrap(
        (x,), np.mean, confidence_level=0.95, n_resamples=9999, method="BCa", rng=np.random.default_rng(rng_seed)
    )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def print_ensemble(store: Path, variants: list[str], threshold: float) -> None:
    rows = read_store(store)
    if not rows:
        print(f"no ensemble results in {store}")
        return
    base, others = variants[0], variants[1:]
    versions = sorted({(r["mujoco"], r["python"]) for r in rows.values()})
    seeds = sorted({r["seed"] for r in rows.values()})
    print(f"\nclosed-loop ensembles from {store} (mujoco, python: {versions}); paired seeds, 95 % BCa bootstrap CIs")
    print(f"'matters' = the paired CI excludes 0 and |mean difference| >= {threshold:.0%} of the {base} mean")
    for other in others:
        print(
            f"\n{'cell':34s} {'metric':9s} {'n':>3s} {base + ' mean [CI]':>22s} {other + ' mean [CI]':>22s} "
            f"{other + ' - ' + base + ' [CI]':>26s} {'relative [CI]':>20s}  matters"
        )
        for path, controller, dist in cells():
            pairs = [
                (
                    rows.get(job_key(base, path, controller, dist, i)),
                    rows.get(job_key(other, path, controller, dist, i)),
                )
                for i in seeds
            ]
            pairs = [(a, b) for a, b in pairs if a and b]
            if not pairs:
                continue
            cell = f"{path} {controller} {'push' if dist == 'paper' else 'no push'}"
            for metric in METRICS:
                a = np.array([p[0]["metrics"][metric] for p in pairs])
                b = np.array([p[1]["metrics"][metric] for p in pairs])
                d = b - a
                la, ha = _ci(a)
                lb, hb = _ci(b)
                ld, hd = _ci(d)
                m0 = a.mean()
                matters = (ld > 0 or hd < 0) and abs(d.mean()) >= threshold * abs(m0)
                print(
                    f"{cell:34s} {metric:9s} {len(d):3d} {a.mean():7.3f} [{la:6.3f},{ha:6.3f}] {b.mean():7.3f} "
                    f"[{lb:6.3f},{hb:6.3f}] "
                    f"{d.mean():+8.3f} [{ld:+7.3f},{hd:+7.3f}] {d.mean() / m0:+6.1%} "
                    f"[{ld / m0:+6.1%},{hd / m0:+6.1%}]  "
                    f"{'YES' if matters else 'no'}"
                )
        # The paper's verdict on each model: ANFIS-MPC vs fixed-q MPC, optimisation ratio of the means.
        print("\nANFIS-MPC vs MPC on each model: P_or = (mpc - anfis) / mpc of the ensemble means")
        print(f"{'path / push':22s} {'metric':9s} {base:>8s} {other:>8s}")
        for path in ("circle", "infinity"):
            for dist in ("paper", "none"):
                for metric in METRICS:
                    por = []
                    for v in (base, other):
                        an = [
                            rows[job_key(v, path, "anfis-mpc", dist, i)]["metrics"][metric]
                            for i in seeds
                            if job_key(v, path, "anfis-mpc", dist, i) in rows
                        ]
                        mp = [
                            rows[job_key(v, path, "mpc", dist, i)]["metrics"][metric]
                            for i in seeds
                            if job_key(v, path, "mpc", dist, i) in rows
                        ]
                        por.append((np.mean(mp) - np.mean(an)) / np.mean(mp) if an and mp else np.nan)
                    print(
                        f"{path + (' push' if dist == 'paper' else ' no push'):22s} {metric:9s} {por[0]:+8.1%} "
                        f"{por[1]:+8.1%}"
                    )
        cpu = {v: np.array([r["cpu_s"] for r in rows.values() if r["variant"] == v]) for v in (base, other)}
        paired = [
            (rows[job_key(base, *c, i)]["cpu_s"], rows[job_key(other, *c, i)]["cpu_s"])
            for c in cells()
            for i in seeds
            if job_key(base, *c, i) in rows and job_key(other, *c, i) in rows
        ]
        ratio = np.array([a / b for a, b in paired])
        if other in SENSITIVITY:
            continue  # in-process runs: no CLI CPU time, and the worst cases are the shipped models' business
        print(
            f"\nCPU per rollout (whole CLI process): {base} {cpu[base].mean():.2f} s, {other} "
            f"{cpu[other].mean():.2f} s; "
            f"paired ratio {base}/{other} median {np.median(ratio):.2f} [IQR "
            f"{np.percentile(ratio, 25):.2f}-{np.percentile(ratio, 75):.2f}]"
        )
        print("tests/test_tracking.py bounds (single runs) against the ensembles: share of seeds beyond the bound")
        for (path, controller, dist), bounds in {
            ("circle", "mpc", "none"): {"dl_peak": 5.5, "dl_rms": 2.4, "dphi_peak": 4.0},
            ("circle", "anfis-mpc", "paper"): {"dl_peak": 6.0},
            ("infinity", "anfis-mpc", "paper"): {"dl_peak": 6.0},
        }.items():
            for metric, bound in bounds.items():
                share = []
                for v in (base, other):
                    x = np.array(
                        [
                            rows[job_key(v, path, controller, dist, i)]["metrics"][metric]
                            for i in seeds
                            if job_key(v, path, controller, dist, i) in rows
                        ]
                    )
                    share.append(f"{v} {np.mean(x > bound):.0%} (max {x.max():.2f})" if len(x) else f"{v} -")
                print(
                    f"  {path} {controller} {'push' if dist == 'paper' else 'no push'} {metric} < {bound}: "
                    f"{', '.join(share)}"
                )
        print(f"worst case over the ensemble (for the test bounds), {other}:")
        for path, controller, dist in cells():
            vals = [
                rows[job_key(other, path, controller, dist, i)]["metrics"]
                for i in seeds
                if job_key(other, path, controller, dist, i) in rows
            ]
            base_vals = [
                rows[job_key(base, path, controller, dist, i)]["metrics"]
                for i in seeds
                if job_key(base, path, controller, dist, i) in rows
            ]

            def fmt(vs):
                return " ".join(f"{m} {max(v[m] for v in vs):.2f}" for m in METRICS)

            print(
                f"  {path} {controller} {'push' if dist == 'paper' else 'no push'}: max {other}: {fmt(vals)} | max "
                f"{base}: {fmt(base_vals)}"
            )


def print_summary(store: Path, variants: list[str], threshold: float) -> None:
    """One line per cell and metric: the paired relative difference to the baseline, per variant."""
    rows = read_store(store)
    base, others = variants[0], [v for v in variants[1:] if any(r["variant"] == v for r in rows.values())]
    seeds = sorted({r["seed"] for r in rows.values()})
    print(
        f"\nsummary: paired (variant - {base}) / {base} mean, 95 % BCa CI; * = matters (CI excludes 0 and >= "
        f"{threshold:.0%})"
    )
    print(f"{'cell':28s} {'metric':9s} {base + ' mean':>10s} " + " ".join(f"{v:>24s}" for v in others))
    for path, controller, dist in cells():
        for metric in METRICS:
            cols, m0 = [], None
            for v in others:
                pairs = [
                    (rows[job_key(base, path, controller, dist, i)], rows[job_key(v, path, controller, dist, i)])
                    for i in seeds
                    if job_key(base, path, controller, dist, i) in rows
                    and job_key(v, path, controller, dist, i) in rows
                ]
                if not pairs:
                    cols.append(f"{'-':>24s}")
                    continue
                a = np.array([p[0]["metrics"][metric] for p in pairs])
                d = np.array([p[1]["metrics"][metric] for p in pairs]) - a
                lo, hi = _ci(d)
                m0 = a.mean()
                star = "*" if (lo > 0 or hi < 0) and abs(d.mean()) >= threshold * abs(m0) else " "
                cols.append(f"{d.mean() / m0:+6.0%} [{lo / m0:+5.0%},{hi / m0:+5.0%}]{star}".rjust(24))
            if m0 is None:
                continue
            cell = f"{path} {controller} {'push' if dist == 'paper' else 'no push'}"
            print(f"{cell:28s} {metric:9s} {m0:10.3f} " + " ".join(cols))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rounds", type=int, default=200, help="interleaved speed rounds (default 200)")
    parser.add_argument(
        "--random-seconds", type=float, default=10.0, help="seconds per random-control run (default 10)"
    )
    parser.add_argument("--seeds", type=int, default=3, help="random-control seeds per scene (default 3)")
    parser.add_argument(
        "--ensemble", type=int, default=0, metavar="N", help="closed-loop seeds per cell (default 0: none)"
    )
    parser.add_argument(
        "--variants",
        default="default,fast",
        help="variants compared, the first is the baseline (default: default,fast)",
    )
    parser.add_argument(
        "--store",
        type=Path,
        default=DEFAULT_STORE,
        help=f"ensemble results (default {DEFAULT_STORE.relative_to(ROOT)})",
    )
    parser.add_argument("--workers", type=int, default=2, help="rollout processes at a time (default 2)")
    parser.add_argument("--threshold", type=float, default=0.10, help="relative difference that matters (default 0.10)")
    parser.add_argument(
        "--sensitivity",
        type=int,
        default=0,
        metavar="N",
        help="also run N seeds per no-push cell of the default model's sensitivity references (default 0)",
    )
    parser.add_argument("--table-only", action="store_true", help="only print the ensemble table from the store")
    parser.add_argument(
        "--no-open-loop", action="store_true", help="skip the open-loop table (run or print ensembles only)"
    )
    args = parser.parse_args()
    variants = args.variants.split(",")
    print(
        f"mujoco {mujoco.__version__}, numpy {np.__version__}, python {platform.python_version()}, "
        f"{platform.machine()}, {os.cpu_count()} CPUs, {time.strftime('%Y-%m-%d')}"
    )
    if not args.table_only:
        if not args.no_open_loop:
            print_open_loop(args.rounds, args.random_seconds, args.seeds)
        if args.ensemble:
            run_ensemble(args.ensemble, variants, args.store, args.workers)
        if args.sensitivity:
            run_sensitivity(args.sensitivity, args.store, args.workers)
    if args.ensemble or args.sensitivity or args.table_only:
        present = {r["variant"] for r in read_store(args.store).values()}
        compared = variants + [v for v in SENSITIVITY if v in present and v not in variants]
        print_ensemble(args.store, compared, args.threshold)
        print_summary(args.store, compared, args.threshold)


if __name__ == "__main__":
    main()
