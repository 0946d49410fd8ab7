"""Start-up cost of the default ``mecanum-sim rollout`` against its floor, measured in one run.

The README's first command, ``mecanum-sim rollout`` with no options (Path I,
ANFIS-MPC, mujoco backend, the paper's push, 30 s, a Rerun ``.rrd`` recording
with body frames at 30 Hz, the metrics printed), is run end to end in a fresh
interpreter (``python -m mecanum_sim rollout --out <tmp>/rollout.rrd`` in a
temporary working directory), and so is its floor; the two are interleaved
``--repeats`` times and the medians compared. Target: rollout / floor <= 1.3
in wall time. Every child is timed twice: wall (``time.perf_counter`` around
it) and CPU (user + sys, from ``os.wait4`` for a whole process, from
``time.process_time``, all threads, for a part of one).

The floor is the work the command cannot avoid, each part in a fresh interpreter:

A. Imports: a whole process (interpreter start-up and site included; it ends
   with ``os._exit``, as the command does, so no module teardown) that
   imports ``mujoco`` (the physics), ``numpy``, ``osqp`` (the MPC's QP solver;
   it imports ``scipy.sparse`` itself) and ``gymnasium`` (the env is a
   ``gymnasium.Env``), then the project modules the command runs
   (:data:`PROJECT_MODULES`: the CLI, the experiment specs, the env, the
   runner, the ANFIS-MPC). The project's own modules count whatever they
   cost, but not a third-party module they pull in beyond what the four
   packages import themselves: those are listed ("floor A also imports ...")
   and make the floor too high until they are gone.
B. Physics and controller: in a process that has done A, ``make_env`` +
   ``make_controller`` + ``run_episode`` of the command's own spec (body frames
   sampled at 30 Hz, as the recording needs), no recorder. Its metrics are
   checked against those of the command (``--metrics-json``, controller timing
   left out) so both run the same rollout.
C. Writing the recording: after B in the same process, with rerun-sdk already
   imported, ``Recorder(file).record(result, model)``.
D. Importing rerun-sdk (``mecanum_sim.io.recording``), timed between B and C.

Wall floor = A + B + C: D can run on a second core while the physics runs
(MuJoCo releases the GIL in ``mj_step``), so it need not add wall time. CPU
floor = A + B + C + D: CPU work cannot be hidden.

The breakdown prints the parts, and what the command imports beyond floor A
(``python -X importtime``, self times summed per top-level package: an upper
bound, -X importtime adds its own overhead, and an import on a thread also
counts the time it waits for the GIL).

The children cache bytecode under a temporary ``PYTHONPYCACHEPREFIX``
(``PYTHONDONTWRITEBYTECODE`` removed), filled by a warm-up run: an installed
package has its ``.pyc`` files, and compiling the project's ~100 modules on
every run would add ~0.1 s to both sides.

Run: python benchmarks/bench_startup.py [--repeats N]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

#: Third-party packages the default rollout cannot run without (see the docstring).
THIRD_PARTY = ("mujoco", "numpy", "osqp", "gymnasium")
#: The project modules holding the code the default rollout runs.
PROJECT_MODULES = (
    "mecanum_sim.cli",
    "mecanum_sim.runs.experiments",
    "mecanum_sim.task.env",
    "mecanum_sim.runs.runner",
    "controllers.anfis_mpc",
)
#: The command's body-frame rate (``--frame-rate`` default) [Hz].
FRAME_RATE = 30.0
#: Metrics that are timings, not results: left out of the same-rollout check.
TIMING_METRICS = ("controller_time_ms_mean", "controller_time_ms_max")

_IMPORTS = f"import {', '.join(THIRD_PARTY)}\n_floor_before = set(sys.modules)\nimport {', '.join(PROJECT_MODULES)}\n"

# Floor A: the imports, as a whole process; prints the third-party modules the project pulls in beyond
# THIRD_PARTY's own, then exits without the interpreter's teardown (the command skips it too, cli.run).
_FLOOR_A = (
    "import sys\n"
    + _IMPORTS
    + """
import os
_own = ("mecanum_sim", "controllers")
print(" ".join(sorted(m for m in set(sys.modules) - _floor_before
                      if m.split(".")[0] not in sys.stdlib_module_names and m.split(".")[0] not in _own)), flush=True)
os._exit(0)
"""
)

# Floors B, D, C in one process, each timed in-process; prints them and the rollout's metrics as JSON.
_FLOOR_BDC = (
    "import sys\n"
    + _IMPORTS
    + f"""
import json, time
from mecanum_sim.runs.experiments import RolloutSpec, make_controller, make_env
from mecanum_sim.runs.runner import run_episode

def clock():
    return time.perf_counter(), time.process_time()

marks = [clock()]
spec = RolloutSpec(frame_rate={FRAME_RATE!r})
env = make_env(spec)
controller = make_controller(spec, env)
marks.append(clock())
meta = {{"spec": dict(vars(spec)), "controller_label": spec.label(), "command": "mecanum-sim rollout"}}
result = run_episode(env, controller, seed=spec.seed, metadata=meta)
marks.append(clock())
from mecanum_sim.io.recording import Recorder
marks.append(clock())
Recorder(sys.argv[1]).record(result, env.model)
marks.append(clock())
parts = {{}}
for name, (w0, c0), (w1, c1) in zip(("build", "run", "rerun_import", "write"), marks, marks[1:]):
    parts[name] = (w1 - w0, c1 - c0)
print(json.dumps({{"parts": parts, "metrics": result.metrics.to_dict()}}))
"""
)


def child_env(pycache: Path) -> dict[str, str]:
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPYCACHEPREFIX"] = str(pycache)
    return env


def run_child(argv: list[str], cwd: Path, env: dict[str, str]) -> tuple[float, float, str, str]:
    """Run ``argv`` to its end: wall [s], CPU user + sys [s] (``os.wait4``), stdout, stderr; raises on failure."""
    out, err = cwd / "child.out", cwd / "child.err"
    with open(out, "wb") as fo, open(err, "wb") as fe:
        t0 = time.perf_counter()
        proc = subprocess.Popen(argv, cwd=cwd, env=env, stdin=subprocess.DEVNULL, stdout=fo, stderr=fe)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    stdout, stderr = out.read_text(), err.read_text()
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} exited with {proc.returncode}:\n{stderr}")
    return wall, usage.ru_utime + usage.ru_stime, stdout, stderr


def rollout_argv(folder: Path, *extra: str) -> list[str]:
    return [sys.executable, *extra, "-m", "mecanum_sim", "rollout", "--out", str(folder / "rollout.rrd")]


def importtime_by_package(stderr: str) -> dict[str, dict[str, int]]:
    """``-X importtime`` output -> {module: self time [us]}."""
    found = {}
    for line in stderr.splitlines():
        m = re.match(r"import time:\s+(\d+) \|\s+\d+ \|\s*(\S+)", line)
        if m:
            found[m.group(2)] = int(m.group(1))
    return found


def beyond_floor(folder: Path, env: dict[str, str]) -> list[tuple[str, float, int]]:
    """Top-level packages the command imports beyond floor A: (package, self time [ms], modules), largest first."""
    rollout = importtime_by_package(run_child(rollout_argv(folder, "-X", "importtime"), folder, env)[3])
    floor = importtime_by_package(run_child([sys.executable, "-X", "importtime", "-c", _FLOOR_A], folder, env)[3])
    totals: dict[str, list] = defaultdict(lambda: [0, 0])
    for name, us in rollout.items():
        if name not in floor:
            totals[name.split(".")[0]][0] += us
            totals[name.split(".")[0]][1] += 1
    return sorted(((pkg, us / 1e3, n) for pkg, (us, n) in totals.items()), key=lambda x: -x[1])


def top_new_packages(modules: list[str]) -> list[str]:
    """``modules`` as their outermost packages that are themselves in the list, with counts: ``scipy.linalg (45)``."""
    new = set(modules)
    counts: dict[str, int] = defaultdict(int)
    for m in modules:
        parts = m.split(".")
        top = next(".".join(parts[:i]) for i in range(1, len(parts) + 1) if ".".join(parts[:i]) in new)
        counts[top] += 1
    return [f"{top} ({n})" for top, n in sorted(counts.items())]


def measure(folder: Path, env: dict, repeats: int) -> tuple[dict, list[str], list]:
    """Wall and CPU time of every part per repeat, what floor A imports beyond the packages, and the import times."""
    # Warm-up (fills the bytecode cache) and the same-rollout check.
    run_child(rollout_argv(folder) + ["--metrics-json", str(folder / "metrics.json")], folder, env)
    command_metrics = json.loads((folder / "metrics.json").read_text())
    extra = run_child([sys.executable, "-c", _FLOOR_A], folder, env)[2].split()
    floor_metrics = json.loads(
        run_child([sys.executable, "-c", _FLOOR_BDC, str(folder / "floor.rrd")], folder, env)[2]
    )["metrics"]
    same = {k: v for k, v in command_metrics.items() if k in floor_metrics and k not in TIMING_METRICS}
    if not same or any(floor_metrics[k] != v for k, v in same.items()):
        raise SystemExit(f"floor B ran another rollout than the command:\n{floor_metrics}\n{command_metrics}")
    rows: dict[str, list[tuple[float, float]]] = defaultdict(list)
    for _ in range(repeats):
        wall, cpu, _, _ = run_child(rollout_argv(folder), folder, env)
        if not (folder / "rollout.rrd").is_file():
            raise SystemExit("the command wrote no recording")
        rows["rollout"].append((wall, cpu))
        wall, cpu, _, _ = run_child([sys.executable, "-c", _FLOOR_A], folder, env)
        rows["A"].append((wall, cpu))
        parts = json.loads(run_child([sys.executable, "-c", _FLOOR_BDC, str(folder / "floor.rrd")], folder, env)[2])[
            "parts"
        ]
        rows["B build"].append(tuple(parts["build"]))
        rows["B run"].append(tuple(parts["run"]))
        rows["D"].append(tuple(parts["rerun_import"]))
        rows["C"].append(tuple(parts["write"]))
        rows["B"].append(tuple(a + b for a, b in zip(parts["build"], parts["run"])))
        wall_floor = rows["A"][-1][0] + rows["B"][-1][0] + rows["C"][-1][0]
        cpu_floor = rows["A"][-1][1] + rows["B"][-1][1] + rows["C"][-1][1] + rows["D"][-1][1]
        rows["ratio"].append((rows["rollout"][-1][0] / wall_floor, rows["rollout"][-1][1] / cpu_floor))
    return rows, extra, beyond_floor(folder, env)


def report(rows: dict, extra: list[str], beyond: list, load_before: tuple) -> None:
    """Print the medians, the ratios to the floor and what the command imports beyond it."""
    med = {name: (statistics.median(w for w, _ in v), statistics.median(c for _, c in v)) for name, v in rows.items()}
    floor_wall = med["A"][0] + med["B"][0] + med["C"][0]
    floor_cpu = med["A"][1] + med["B"][1] + med["C"][1] + med["D"][1]
    n = len(rows["rollout"])
    lines = [
        ("mecanum-sim rollout (default, fresh interpreter)", med["rollout"]),
        ("floor: A imports (python, 4 packages, project)", med["A"]),
        ("       B physics + controller, no recording", med["B"]),
        ("         of which make_env + make_controller", med["B build"]),
        ("       C writing the recording", med["C"]),
        ("       D importing rerun-sdk (CPU floor only)", med["D"]),
        ("floor (wall A+B+C, CPU A+B+C+D)", (floor_wall, floor_cpu)),
    ]
    load = ", ".join(f"{a:.1f}" for a in (*load_before, *os.getloadavg()))
    print(f"{os.cpu_count()} cores; load average (1, 5, 15 min) before and after: {load}")
    print(f"{f'median of {n} interleaved runs each':50s} {'wall [ms]':>9s} {'CPU [ms]':>9s}")
    for label, (wall, cpu) in lines:
        print(f"{label:50s} {wall * 1e3:9.0f} {cpu * 1e3:9.0f}")
    print(
        f"{'rollout over floor':50s} {(med['rollout'][0] - floor_wall) * 1e3:9.0f} "
        f"{(med['rollout'][1] - floor_cpu) * 1e3:9.0f}"
    )
    print(
        f"{'ratio rollout / floor (of the medians)':50s} {med['rollout'][0] / floor_wall:9.2f} "
        f"{med['rollout'][1] / floor_cpu:9.2f}   (target <= 1.3 wall)"
    )
    serial = floor_wall + med["D"][0]
    print(f"{'wall ratio over A+B+C+D (D not overlapped)':50s} {med['rollout'][0] / serial:9.2f}")
    ratios = rows["ratio"]
    print(
        f"ratio per repeat: wall {min(r[0] for r in ratios):.2f}-{max(r[0] for r in ratios):.2f}, "
        f"CPU {min(r[1] for r in ratios):.2f}-{max(r[1] for r in ratios):.2f}"
    )
    print(
        "floor A also imports (modules): "
        + (", ".join(top_new_packages(extra)) if extra else "nothing beyond the four packages' own imports")
    )
    shown = [f"{pkg} {ms:.0f} ms ({count} modules)" for pkg, ms, count in beyond if ms >= 1.0]
    print(
        "the command imports beyond floor A (-X importtime self times): " + ("; ".join(shown) if shown else "nothing")
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--repeats", type=int, default=7, help="runs of the command and of each floor part, interleaved (default 7)"
    )
    args = parser.parse_args()
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        rows, extra, beyond = measure(folder, child_env(folder / "pycache"), args.repeats)
    report(rows, extra, beyond, load_before)


if __name__ == "__main__":
    main()
