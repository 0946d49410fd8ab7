"""Env overhead and vectorised throughput, measured in one run.

1. ``env.step`` (one 0.5 s control period, mujoco backend, no recording)
   over the raw physics of the same period: a Python loop of ``mj_step``
   calls, and one ``mj_step(nstep=...)`` call. Target: <= 1.05x.
2. The kinematic backend: env steps/s, and ``env.step`` over its bare
   integration (``integrate_pose`` of the held twist): what RL throughput rests on.
3. Full-episode throughput of ``gymnasium.make_vec(..., "async")`` with 2
   workers over 1 worker (each worker runs whole 30 s episodes).

Run: python benchmarks/bench_env.py [--episodes N]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import mujoco
import numpy as np

import mecanum_sim  # noqa: F401  (registers the env)


def commands(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-3.0, 3.0, size=(n, 4))


_LONG = dict(duration=5000.0, disturbance=None, max_distance_error=None)


def time_env_steps(n_periods: int, backend: str = "mujoco") -> float:
    env = gym.make("mecanum_sim:MecanumTrack-v1", backend=backend, **_LONG)
    env.reset(seed=0)
    u = commands(n_periods)
    t0 = time.perf_counter()
    for k in range(n_periods):
        env.step(u[k])
    return (time.perf_counter() - t0) / n_periods


def time_raw(n_periods: int, loop: bool) -> float:
    env = gym.make("mecanum_sim:MecanumTrack-v1", **_LONG)
    env.reset(seed=0)
    base = env.unwrapped
    m, d = base.model, base.data
    n_sub = int(round(base.control_period / m.opt.timestep))
    actuators = base.robot.index.actuators
    u = commands(n_periods)
    t0 = time.perf_counter()
    for k in range(n_periods):
        d.ctrl[actuators] = u[k]
        if loop:
            for _ in range(n_sub):
                mujoco.mj_step(m, d)
        else:
            mujoco.mj_step(m, d, nstep=n_sub)
    return (time.perf_counter() - t0) / n_periods


def time_kinematic_bare(n_periods: int) -> float:
    """The closed-form integration the kinematic backend does per step, without the env around it."""
    from mecanum_sim.physics.kinematics import integrate_pose

    env = gym.make("mecanum_sim:MecanumTrack-v1", backend="kinematic", **_LONG)
    M, T = env.unwrapped.wheel_to_body, env.unwrapped.control_period
    u = commands(n_periods)
    pose = np.zeros(3)
    t0 = time.perf_counter()
    for k in range(n_periods):
        pose = integrate_pose(pose, M @ u[k], T)
    return (time.perf_counter() - t0) / n_periods


def vec_throughput(num_envs: int, episodes_per_env: int) -> float:
    """Simulated seconds per wall second over whole episodes."""
    envs = gym.make_vec("mecanum_sim:MecanumTrack-v1", num_envs=num_envs, vectorization_mode="async", disturbance=None)
    envs.reset(seed=0)
    steps = envs.get_attr("n_steps")[0] * episodes_per_env
    u = commands(steps)
    t0 = time.perf_counter()
    for k in range(steps):
        envs.step(np.tile(u[k], (num_envs, 1)))  # autoreset starts the next episode
    wall = time.perf_counter() - t0
    envs.close()
    return num_envs * steps * 0.5 / wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--periods", type=int, default=120, help="control periods per timing (default 120 = 60 s)")
    parser.add_argument("--episodes", type=int, default=2, help="30 s episodes per worker for make_vec (default 2)")
    args = parser.parse_args()

    # Interleave the three measurements and keep the best of three, so load on
    # the shared machine hits them alike.
    env_t, loop_t, nstep_t = [], [], []
    for _ in range(3):
        env_t.append(time_env_steps(args.periods))
        loop_t.append(time_raw(args.periods, loop=True))
        nstep_t.append(time_raw(args.periods, loop=False))
    e, lo, ns = min(env_t), min(loop_t), min(nstep_t)
    print(f"env.step (0.5 s of physics)       {e * 1e3:8.2f} ms  ({0.5 / e:6.1f}x real time)")
    print(f"raw mj_step Python loop            {lo * 1e3:8.2f} ms")
    print(f"raw mj_step(nstep=250)             {ns * 1e3:8.2f} ms")
    print(f"ratio env.step / raw loop          {e / lo:8.3f}   (target <= 1.05)")
    print(f"ratio env.step / raw nstep         {e / ns:8.3f}")
    kin_t, bare_t = [], []
    for _ in range(3):
        kin_t.append(time_env_steps(20 * args.periods, backend="kinematic"))
        bare_t.append(time_kinematic_bare(20 * args.periods))
    ke, kb = min(kin_t), min(bare_t)
    print(f"env steps/s, mujoco backend        {1 / e:8.0f}")
    print(f"env steps/s, kinematic backend     {1 / ke:8.0f}")
    print(
        f"kinematic env.step / bare integration {ke / kb:5.1f}   (observation, reward, info around a ~{kb * 1e6:.0f} "
        "us integration)"
    )

    one = vec_throughput(1, args.episodes)
    two = vec_throughput(2, args.episodes)
    print(f"make_vec async, 1 worker           {one:8.1f} sim-s per wall-s")
    print(f"make_vec async, 2 workers          {two:8.1f} sim-s per wall-s")
    print(f"ratio 2 workers / 1 worker         {two / one:8.2f}   (ideal 2.0 on 2 cores)")


if __name__ == "__main__":
    main()
