"""Rollout-engine throughput, measured in one run on the same scenarios.

1. Local pool, 2 workers over 1 worker (wall of the same rollouts). Target: >= 1.8x.
2. Ray (a local instance, ``ray.init(num_cpus=2)``) over the 2-worker pool's wall.
   Target: <= 1.15x. Ray's fixed start cost (``ray.init`` plus one warm-up task
   per CPU) is reported separately, as is the pool's.
3. Rollouts/s against the rate before this round's work ("today's pool rate"
   of issue #11: the default model compiled afresh for every rollout), on
   2 workers: with the per-process model cache (:mod:`mecanum_sim.physics.model_cache`),
   and with the cache plus the ``fast`` physics variant (8 rollers, 4 ms,
   sparse Jacobian; see models/README.md). Target: >= 2x. Also each backend's
   mean CPU time per rollout in the workers (independent of other load).
4. Whether every run on the default model gave bit-identical metrics
   (wall-clock metrics aside); the ``fast`` variant is other physics, so its
   metrics differ by design.

Each run also prints the cores it used: the jobs' CPU time over the wall. On
a quiet 2-core machine the 2-worker runs use ~2; less means other load, and
then the wall ratios say little. With ``sched_autogroup`` on (Linux's default
for desktops; printed in the header) CPU is shared per session, not per
process: the pool's workers share the session of this script, while Ray's
run in the session of its raylet, so under other load Ray looks faster than
the pool and 2 workers no faster than 1.

The scenarios: half kinematic, half MuJoCo; circle and infinity; fixed-q MPC
and ANFIS-MPC; with and without the paper's push; each start moved by
N(0, 2 mm) in x and y and N(0, 2 mrad) in heading, drawn from the scenario's index.

Run: python benchmarks/bench_engine.py [--quick] [--scenarios N] [--duration S] [--no-ray]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import replace

import numpy as np

from mecanum_sim.runs.engine import LocalEngine, make_engine
from mecanum_sim.runs.engine.jobs import reproducible, rollout_metrics
from mecanum_sim.runs.experiments import RolloutSpec
from mecanum_sim.task.paths import get_path


def scenarios(n: int, duration: float) -> list[RolloutSpec]:
    """``n`` distinct rollouts that cover the backends, paths, controllers and push (see the module docstring)."""
    specs = []
    for i in range(n):
        path = ("circle", "infinity")[(i // 2) % 2]
        start = np.asarray(get_path(path).start_pose, dtype=float)
        offset = np.random.default_rng(i).normal(0.0, [0.002, 0.002, 0.002])
        specs.append(
            RolloutSpec(
                path=path,
                backend=("kinematic", "mujoco")[i % 2],
                controller=("mpc", "anfis-mpc")[(i // 4) % 2],
                disturbance="paper" if (i // 8) % 2 else None,
                duration=duration,
                seed=i,
                initial_pose=tuple(float(v) for v in start + offset),
            )
        )
    return specs


def bench_job(job: tuple[RolloutSpec, bool]) -> dict:
    """One rollout's metrics, with (True) or without (False: compiled afresh, as before the cache) the model cache."""
    spec, cached = job
    if not cached:
        from mecanum_sim.physics import model_cache

        model_cache.cache_clear()
    return rollout_metrics(spec)


def timed(engine, jobs: list) -> tuple[float, list[dict], np.ndarray]:
    """Wall time of the jobs on a started engine [s], their results in job order, each job's worker CPU time [s]."""
    engine.start()
    results, job_cpu = [None] * len(jobs), np.zeros(len(jobs))
    t0 = time.perf_counter()
    for done in engine.imap_unordered(bench_job, jobs, progress=True, desc=f"{engine.name} x{engine.workers}"):
        results[done.index], job_cpu[done.index] = done.result, done.cpu_time_s
    return time.perf_counter() - t0, results, job_cpu


def run(specs: list[RolloutSpec], use_ray: bool) -> None:
    cached = [(s, True) for s in specs]
    uncached = [(s, False) for s in specs]
    fast = [(replace(s, variant="fast"), True) for s in specs]
    runs = {}
    for label, workers, jobs in (
        ("pool2", 2, cached),
        ("pool1", 1, cached),
        ("pool2_nocache", 2, uncached),
        ("pool2_fast", 2, fast),
    ):
        with LocalEngine(workers=workers) as engine:
            wall, results, job_cpu = timed(engine, jobs)
            runs[label] = (wall, results, job_cpu, engine.start_cost_s)
    if use_ray:
        with make_engine("ray", workers=2) as engine:
            wall, results, job_cpu = timed(engine, cached)
            runs["ray2"] = (wall, results, job_cpu, engine.start_cost_s)
    report(runs, specs, use_ray)


def report(runs: dict, specs: list[RolloutSpec], use_ray: bool) -> None:
    """Print the rates, the speed-ups, the CPU time per rollout and whether the metrics are the same everywhere."""
    n = len(specs)

    def line(label: str, name: str) -> None:
        wall, _, cpu, start = runs[label]
        print(
            f"  {name:<34} wall {wall:6.1f} s  {n / wall:5.2f} rollouts/s  cores used {cpu.sum() / wall:4.2f}  "
            f"(start cost {start:.2f} s, not in the wall)"
        )

    print(f"rollouts: {n}")
    line("pool1", "local pool, 1 worker")
    line("pool2", "local pool, 2 workers")
    print(f"  -> 2 workers over 1: {runs['pool1'][0] / runs['pool2'][0]:.2f}x   (target >= 1.8)")
    if use_ray:
        line("ray2", "ray, num_cpus=2")
        print(
            f"  -> ray wall / pool wall: {runs['ray2'][0] / runs['pool2'][0]:.2f}x   (target <= 1.15); ray start "
            f"cost {runs['ray2'][3]:.2f} s"
        )
    line("pool2_nocache", "local pool, 2, no cache (before)")
    line("pool2_fast", "local pool, 2, cache + fast variant")
    before = runs["pool2_nocache"][0]
    print(
        f"  -> model cache: {before / runs['pool2'][0]:.2f}x rollouts/s ({n / before:.2f} -> "
        f"{n / runs['pool2'][0]:.2f})"
    )
    print(
        f"  -> model cache + fast variant: {before / runs['pool2_fast'][0]:.2f}x rollouts/s ({n / before:.2f} -> "
        f"{n / runs['pool2_fast'][0]:.2f})   (target >= 2)"
    )
    print("     CPU time per rollout in the workers, no cache -> cache -> cache + fast (independent of other load):")
    kinematic = np.array([s.backend == "kinematic" for s in specs])
    for backend, mask in (("all", np.ones(n, bool)), ("kinematic", kinematic), ("mujoco", ~kinematic)):
        b, c, f = (runs[k][2][mask].mean() for k in ("pool2_nocache", "pool2", "pool2_fast"))
        print(f"     {backend:<9} {b * 1e3:6.0f} -> {c * 1e3:6.0f} -> {f * 1e3:6.0f} ms  ({b / c:.2f}x, {b / f:.2f}x)")
    cpu_ratio = runs["pool2_nocache"][2].sum() / runs["pool2_fast"][2].sum()
    print(
        f"     CPU per rollout, before over cache + fast: {cpu_ratio:.2f}x (the rate ratio a quiet machine would show)"
    )
    reference = [reproducible(r) for r in runs["pool2"][1]]
    same = {
        label: [reproducible(r) for r in res] == reference
        for label, (_, res, _, _) in runs.items()
        if label != "pool2_fast"
    }
    print(
        f"bit-identical metrics (wall-clock metrics aside) across {', '.join(same)}: "
        f"{'yes' if all(same.values()) else same}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="16 scenarios of 12 s (the push at 10 s included)")
    parser.add_argument("--scenarios", type=int, default=None, help="number of scenarios (default 64, --quick 16)")
    parser.add_argument("--duration", type=float, default=None, help="episode length [s] (default 30, --quick 12)")
    parser.add_argument("--no-ray", action="store_true", help="skip the Ray run")
    args = parser.parse_args()
    n = args.scenarios or (16 if args.quick else 64)
    duration = args.duration or (12.0 if args.quick else 30.0)
    use_ray = not args.no_ray
    if use_ray:
        try:
            import ray  # noqa: F401
        except ImportError:
            print("ray is not installed (pip install 'mecanum-sim[ray]'): skipping the Ray run", file=sys.stderr)
            use_ray = False
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    try:
        with open("/proc/sys/kernel/sched_autogroup_enabled") as fh:
            autogroup = "on" if fh.read().strip() == "1" else "off"
    except OSError:
        autogroup = "n/a"
    print(
        f"bench_engine: {n} scenarios of {duration:g} s, {os.cpu_count()} cores, 1-min load average before: "
        f"{load:.2f}, sched_autogroup {autogroup}"
    )
    run(scenarios(n, duration), use_ray)
    if hasattr(os, "getloadavg"):
        print(
            f"1-min load average after: {os.getloadavg()[0]:.2f} (ratios of wall times need a machine without other "
            "load)"
        )


if __name__ == "__main__":
    main()
