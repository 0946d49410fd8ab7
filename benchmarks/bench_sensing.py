"""CPU cost of simulated sensing and estimation in a default rollout (``mecanum-sim rollout``'s defaults).

Runs the same rollout with ``feedback="truth"`` and ``feedback="ekf"`` interleaved, ``--repeats`` times each,
and prints the median process CPU time of each, their ratio, and the CPU spent inside the sensing path itself:
the sensor models and the estimator and the stream's assembly, timed around those calls, plus the backend's
per-step sensordata copies and end-of-period ``mj_forward`` (each timed on the real model, times their
count). The issue's target: sensing plus estimation <= 10 % of a default rollout's CPU.

Run: ``python benchmarks/bench_sensing.py [--repeats 5] [--feedback ekf] [--duration 30]``.
"""

from __future__ import annotations

import argparse
import statistics
import time
import timeit

import numpy as np

from mecanum_sim.physics.robot import SensorIndex
from mecanum_sim.runs.experiments import RolloutSpec, run_spec
from mecanum_sim.task.perception import Perception


class _Timer:
    """Accumulates the process CPU time spent in wrapped functions."""

    def __init__(self) -> None:
        self.total = 0.0

    def wrap(self, owner, name: str) -> None:
        original = getattr(owner, name)

        def timed(*args, **kwargs):
            t0 = time.process_time()
            try:
                return original(*args, **kwargs)
            finally:
                self.total += time.process_time() - t0

        setattr(owner, name, timed)


def collection_cpu(duration_s: float, repeats: int = 2000) -> float:
    """Process CPU [s] the backend's stream adds to a ``duration_s`` run: a sensordata row copy per physics step
    and an ``mj_forward`` per control period, each timed on the real model (min of several timings)."""
    import mujoco

    from mecanum_sim.task.env import MecanumTrackEnv

    env = MecanumTrackEnv(duration=duration_s, disturbance=None, randomization="none")
    m, d = env.model, env.data
    env.reset(seed=0)
    rows, sensordata = np.empty((env.physics.n_sub + 1, m.nsensordata)), d.sensordata

    def copy():
        rows[3] = sensordata

    per_copy = min(timeit.repeat(copy, number=repeats, repeat=5)) / repeats
    per_forward = min(timeit.repeat(lambda: mujoco.mj_forward(m, d), number=50, repeat=5)) / 50
    return env.n_steps * (env.physics.n_sub * per_copy + per_forward)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--feedback", default="ekf", choices=("odometry", "odometry_gyro", "ekf"))
    parser.add_argument("--duration", type=float, default=30.0)
    args = parser.parse_args(argv)
    timer = _Timer()
    timer.wrap(Perception, "update")  # sensor models + estimator
    timer.wrap(SensorIndex, "stream")  # sensordata rows -> RawStream
    specs = {fb: RolloutSpec(duration=args.duration, feedback=fb) for fb in ("truth", args.feedback)}
    run_spec(specs["truth"])  # compile and cache the model, load the ANFIS file
    cpu: dict[str, list[float]] = {fb: [] for fb in specs}
    inside: list[float] = []
    for _ in range(args.repeats):
        for fb, spec in specs.items():
            timer.total = 0.0
            t0 = time.process_time()
            run_spec(spec)
            cpu[fb].append(time.process_time() - t0)
            if fb != "truth":
                inside.append(timer.total)
    collect = collection_cpu(args.duration)
    truth, sensed = statistics.median(cpu["truth"]), statistics.median(cpu[args.feedback])
    sensing = statistics.median(inside) + collect
    share = sensing / truth
    print(f"default rollout, {args.duration:g} s, {args.repeats} interleaved repeats (median process CPU):")
    print(f"  feedback=truth            {truth:.3f} s")
    print(f"  feedback={args.feedback:<16s} {sensed:.3f} s   ratio {sensed / truth:.3f}")
    print(f"  sensor models, estimator  {statistics.median(inside):.3f} s")
    print(f"  backend stream collection {collect:.3f} s")
    print(f"  sensing + estimation      {sensing:.3f} s   = {100 * share:.1f} % of the truth rollout")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
