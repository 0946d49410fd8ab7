"""Batched rollouts per second: B worlds on one batched backend against one env at a time, in one run.

For each B in 1, 2, 4, 8, 16, 32, 64 (``--quick``: 1, 2, 4, 8 and 12 s episodes):

* **physics only**: B worlds replay the wheel commands of the sequential
  closed-loop episodes (paper push included) on
  :class:`~mecanum_sim.backends.batched.BatchedMuJoCoBackend` with ``--threads``
  threads, against the same commands on one ``MuJoCoBackend`` after another;
* **closed loop**: :func:`mecanum_sim.batch.run_batch` on B specs (MPC with the
  path's q, the paper's 30 s episodes with the push at 10 s, alternating circle
  and infinity, seeds 0..B-1 drawing the start noise), env and controller
  construction included, against :func:`~mecanum_sim.experiments.run_spec`
  one after another; with the split of the batch's wall time into physics,
  controller and task.

* **push period**: the wall time of the period with the paper push (all B
  worlds pushed in it) per pushed world, batched against sequential, and of
  the planning alone: :func:`mecanum_sim.push_batch.plan_pushes` of the B
  worlds' push start states against :func:`~mecanum_sim.push.plan_push` of
  one world after another, interleaved (``--plan-repeats`` rounds, median).

Each ratio is batched rollouts/s over the sequential rate measured in the same
run (the sequential rates are measured before and after the batches and
averaged, which evens out load changes on a shared machine). With
``mujoco_warp`` and a CUDA device present the physics-only rate of
:class:`~mecanum_sim.backends.batched_warp.BatchedWarpBackend` is printed too;
otherwise the reason it is skipped.

Run: python benchmarks/bench_batch.py [--quick] [--threads N] [--sizes 1,2,4] [--duration S] [--sequential N] [--no-closed-loop] [--plan-repeats N]
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from mecanum_sim.backends import MuJoCoBackend, PushEvent  # noqa: E402
from mecanum_sim.backends.batched import BatchedMuJoCoBackend  # noqa: E402
from mecanum_sim.batch import run_batch  # noqa: E402
from mecanum_sim.experiments import RolloutSpec, make_env, run_spec  # noqa: E402
from mecanum_sim.push import plan_push  # noqa: E402
from mecanum_sim.push_batch import plan_pushes  # noqa: E402
from mecanum_sim.robot import RobotSpec  # noqa: E402
from mecanum_sim.versions import versions  # noqa: E402


def specs(n: int, duration: float) -> list[RolloutSpec]:
    """``n`` MPC rollouts of the paper's episodes with the push, alternating the two paths."""
    return [RolloutSpec(path=("circle", "infinity")[i % 2], controller="mpc", disturbance="paper", duration=duration, seed=i) for i in range(n)]


class Replay:
    """What physics-only runs replay: per stream its model, start pose, push event and commands."""

    def __init__(self, spec: RolloutSpec, commands: np.ndarray):
        env = make_env(spec)
        env.reset(seed=spec.seed)
        self.model, self.robot = env.model, env.robot
        self.pose = np.array(env.scenario.initial_pose)
        d = env.disturbance
        self.push = None if d is None else PushEvent(int(round(d.time_s / env.robot.timestep_s)), d)
        self.commands = commands
        self.n_sub = env.physics.n_sub

    def events(self, k: int) -> tuple:
        if self.push is not None and k * self.n_sub <= self.push.step < (k + 1) * self.n_sub:
            return (self.push,)
        return ()


def physics_sequential(replays: list[Replay]) -> tuple[float, float, float]:
    """Wall and process CPU time [s] of the replays on one MuJoCoBackend after another, and the wall of their push periods [s]."""
    t0, c0 = time.perf_counter(), time.process_time()
    push_wall = 0.0
    for r in replays:
        backend = MuJoCoBackend(r.model, r.robot, 0.5)
        backend.reset(r.pose)
        for k, u in enumerate(r.commands):
            events = r.events(k)
            t = time.perf_counter()
            backend.step(u, events)
            if events:
                push_wall += time.perf_counter() - t
    return time.perf_counter() - t0, time.process_time() - c0, push_wall


def physics_batched(replays: list[Replay], b: int, threads: int) -> tuple[float, float, float]:
    """Wall and process CPU time [s] of ``b`` worlds (replay streams reused in turn) on one batched backend, and the wall of the periods with pushes [s].

    Every stream is pushed in the same period (the paper's push at 10 s), so
    that period plans and applies B pushes at once on the batch's threads:
    the batched push calibration.
    """
    streams = [replays[i % len(replays)] for i in range(b)]
    with BatchedMuJoCoBackend(streams[0].model, streams[0].robot, 0.5, b, nthread=threads) as batch:
        batch.reset(np.array([s.pose for s in streams]))
        n = min(len(s.commands) for s in streams)
        t0, c0 = time.perf_counter(), time.process_time()
        push_wall = 0.0
        for k in range(n):
            events = [s.events(k) for s in streams]
            t = time.perf_counter()
            batch.step(np.array([s.commands[k] for s in streams]), events)
            if any(events):
                push_wall += time.perf_counter() - t
        return time.perf_counter() - t0, time.process_time() - c0, push_wall


def push_starts(replays: list[Replay]) -> list:
    """Per replay with a push: (model, MjData copy at the physics step where the push starts, disturbance)."""
    out = []
    for r in replays:
        if r.push is None:
            continue
        backend = MuJoCoBackend(r.model, r.robot, 0.5)
        backend.reset(r.pose)
        k = r.push.step // r.n_sub
        for u in r.commands[:k]:
            backend.step(u)
        backend._begin(r.commands[k])
        mujoco.mj_step(backend.model, backend.data, nstep=r.push.step - k * r.n_sub)
        out.append((backend.model, copy.copy(backend.data), r.push.disturbance))
    return out


def planning(starts: list, b: int, threads: int, repeats: int) -> tuple[float, float, float]:
    """Median wall time [s] of planning ``b`` pushes (start states reused in turn) one after another, batched on
    ``threads`` threads and batched on the calling thread only, interleaved."""
    worlds = [starts[i % len(starts)] for i in range(b)]
    datas = [copy.copy(d) for _, d, _ in worlds]
    models = [m for m, _, _ in worlds]
    dists = [x for _, _, x in worlds]
    robot = RobotSpec.from_model(models[0])
    body, qpos = robot.index.body, robot.index.qpos
    seq, bat, one = [], [], []
    for _ in range(repeats):
        t = time.perf_counter()
        for m, d, x in zip(models, datas, dists):
            plan_push(m, d, body, qpos, x)
        seq.append(time.perf_counter() - t)
        t = time.perf_counter()
        plan_pushes(models, datas, body, qpos, dists, nthread=threads)
        bat.append(time.perf_counter() - t)
        t = time.perf_counter()
        plan_pushes(models, datas, body, qpos, dists, nthread=1)
        one.append(time.perf_counter() - t)
    return float(np.median(seq)), float(np.median(bat)), float(np.median(one))


def closed_sequential(items: list[RolloutSpec]) -> tuple[float, float, list]:
    """Wall and process CPU time [s] of ``run_spec`` on each item in turn, and the results."""
    t0, c0 = time.perf_counter(), time.process_time()
    results = [run_spec(s) for s in items]
    return time.perf_counter() - t0, time.process_time() - c0, results


def warp_section(replays: list[Replay], sizes: list[int]) -> None:
    """The GPU rates, or the reason there are none."""
    try:
        import warp as wp

        from mecanum_sim.backends.batched_warp import BatchedWarpBackend
    except ImportError as exc:
        print(f"GPU (MuJoCo Warp): skipped, {exc} (pip install -e '.[warp]')")
        return
    wp.config.log_level = max(wp.config.log_level, wp.LOG_WARNING)
    wp.init()
    if not wp.is_cuda_available():
        print("GPU (MuJoCo Warp): skipped, warp finds no CUDA device on this machine (devices: "
              + ", ".join(str(d) for d in wp.get_devices()) + ")")
        return
    r = replays[0]
    for b in sizes:
        with BatchedWarpBackend(r.model, r.robot, 0.5, b, device="cuda:0") as batch:
            batch.reset(np.tile(r.pose, (b, 1)))
            batch.step(np.tile(r.commands[0], (b, 1)))  # compile and warm up
            t0 = time.perf_counter()
            for u in r.commands:
                batch.step(np.tile(u, (b, 1)))
            wall = time.perf_counter() - t0
        print(f"  GPU B={b:3d}  physics only {b / wall:8.2f} rollouts/s")


def _report(n_seq: int, seq_phys_runs, seq_closed_runs, rows, plans) -> None:
    """The table: rollouts/s, ratio to the sequential rate, CPU-s per rollout and CPU use (process CPU / wall)."""
    seq_phys = n_seq / np.mean([w for w, _, _ in seq_phys_runs])
    seq_closed = n_seq / np.mean([w for w, _ in seq_closed_runs])
    cpu_phys = np.mean([c for _, c, _ in seq_phys_runs]) / n_seq
    seq_push = np.mean([p for _, _, p in seq_phys_runs]) / n_seq
    cpu_closed = np.mean([c for _, c in seq_closed_runs]) / n_seq
    print(f"sequential: physics only {seq_phys:.2f} rollouts/s ({cpu_phys:.2f} CPU-s each; runs "
          + ", ".join(f"{n_seq / w:.2f}" for w, _, _ in seq_phys_runs) + f"); closed loop {seq_closed:.2f} rollouts/s ({cpu_closed:.2f} CPU-s each; runs "
          + ", ".join(f"{n_seq / w:.2f}" for w, _ in seq_closed_runs) + ")")
    print(f"{'B':>4} | {'phys/s':>7} {'x seq':>6} {'CPU-s':>6} {'CPU use':>7} | {'closed/s':>8} {'x seq':>6} {'CPU-s':>6} {'CPU use':>7} | batch wall: physics / controller / task")
    for b, (pw, pc, _), closed in rows:
        line = f"{b:4d} | {b / pw:7.2f} {b / pw / seq_phys:6.2f} {pc / b:6.2f} {pc / pw:7.2f}"
        if closed is not None:
            wall, cpu, t = closed
            line += (f" | {b / wall:8.2f} {b / wall / seq_closed:6.2f} {cpu / b:6.2f} {cpu / wall:7.2f} | "
                     f"{100 * t.physics_s / t.wall_s:.0f} / {100 * t.controller_s / t.wall_s:.0f} / {100 * t.task_s / t.wall_s:.0f} % "
                     f"(controller {1e3 * t.controller_s / (t.periods * b):.2f} ms per world-period; build {wall - t.wall_s:.2f} s)")
        print(line)
    print("push period (the B pushes of one period planned together, their pulses applied as rollouts), per pushed world "
          f"[ms]; sequential period {1e3 * seq_push:.1f} ms. Planning alone: plan_push one world after another against "
          "plan_pushes on the batch's threads and on one thread, interleaved, median")
    print(f"{'B':>4} | {'period':>7} {'x seq':>6} | {'plan seq':>8} {'batched':>8} {'x seq':>6} {'1 thread':>8} {'x seq':>6}")
    for (b, (_, _, push), _), (seq_plan, bat_plan, one_plan) in zip(rows, plans):
        print(f"{b:4d} | {1e3 * push / b:7.1f} {seq_push * b / push:6.2f} | {1e3 * seq_plan / b:8.1f} {1e3 * bat_plan / b:8.1f} "
              f"{seq_plan / bat_plan:6.2f} {1e3 * one_plan / b:8.1f} {seq_plan / one_plan:6.2f}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="B = 1, 2, 4, 8; 12 s episodes (the push at 10 s included)")
    parser.add_argument("--threads", type=int, default=2, help="threads of the batched physics (default 2)")
    parser.add_argument("--sizes", default=None, help="comma-separated B values (default 1,2,4,8,16,32,64)")
    parser.add_argument("--duration", type=float, default=None, help="episode length [s] (default 30, --quick 12)")
    parser.add_argument("--sequential", type=int, default=None, help="sequential rollouts per measurement (default 4, --quick 2)")
    parser.add_argument("--no-closed-loop", action="store_true", help="physics only")
    parser.add_argument("--plan-repeats", type=int, default=5, help="interleaved rounds of the planning timing (default 5)")
    args = parser.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")] if args.sizes else ([1, 2, 4, 8] if args.quick else [1, 2, 4, 8, 16, 32, 64])
    duration = args.duration or (12.0 if args.quick else 30.0)
    n_seq = args.sequential or (2 if args.quick else 4)
    v = versions()
    print(f"bench_batch: {duration:g} s MPC episodes with the paper push, {args.threads} threads, {os.cpu_count()} CPUs; "
          f"mujoco {v.get('mujoco')}, numpy {v.get('numpy')}, osqp {v.get('osqp')}; load average {os.getloadavg()[0]:.2f} at the start")

    seq_specs = specs(n_seq, duration)
    wall_a, cpu_a, seq_results = closed_sequential(seq_specs)
    replays = [Replay(s, r.commands) for s, r in zip(seq_specs, seq_results)]
    phys_a = physics_sequential(replays)
    rows, plans = [], []
    starts = push_starts(replays)
    for b in sizes:
        phys = physics_batched(replays, b, args.threads)
        closed = None
        if not args.no_closed_loop:
            t0, c0 = time.perf_counter(), time.process_time()
            run = run_batch(specs(b, duration), nthread=args.threads)
            closed = (time.perf_counter() - t0, time.process_time() - c0, run.timing)
        rows.append((b, phys, closed))
        plans.append(planning(starts, b, args.threads, args.plan_repeats) if starts else (float("nan"),) * 3)
        print(f"  measured B={b}", file=sys.stderr, flush=True)
    wall_b, cpu_b, _ = closed_sequential(seq_specs)
    phys_b = physics_sequential(replays)
    _report(n_seq, (phys_a, phys_b), ((wall_a, cpu_a), (wall_b, cpu_b)), rows, plans)
    print(f"load average {os.getloadavg()[0]:.2f} at the end (other processes share the CPUs: ratios, not absolute rates, carry over)")
    warp_section(replays, sizes)
    return 0


if __name__ == "__main__":
    sys.exit(main())
