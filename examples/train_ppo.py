"""Train PPO (stable-baselines3) on a learning task of the suite and score it against baselines.

Default task: ``MecanumCircleKinematic-v1``, Path I (2.5 m circle, heading held
at 0.5 rad) started on the path, on the kinematic twin: it steps far faster
than the MuJoCo one, and the circle needs wheel speeds that turn with the path,
read off the observation's reference preview. ``--task`` picks any other task.

What it does: PPO with ``RescaleAction`` to [-1, 1] and running observation
normalisation (``VecNormalize``; the reward, already in [0, 1] per step, is
normalised only for the value function), a fixed seed, torch on one thread
(``--torch-threads``: more threads oversubscribe a small machine). It saves the
model to ``--save`` (``.zip``) and the normalisation statistics beside it
(``<name>.vecnormalize.pkl``, which ``mecanum-sim evaluate sb3:<name>.zip`` loads
too), then scores the trained policy, the zero action, a uniform-random policy
and the project's MPC over ``--eval-seeds`` held-out seeds on the task's return,
``is_success`` rate and the paper's distance error dl (``info["dl"]``, cm).

Needs the optional extra: ``pip install 'mecanum-sim[rl]'`` (stable-baselines3;
on a CPU-only machine install torch's CPU build first, see ``_RL_MISSING``)::

    python examples/train_ppo.py --timesteps 500000 --save ppo_circle.zip
    python examples/train_ppo.py --load ppo_circle.zip --eval-task MecanumCircle-v1 --eval-seeds 5
        # evaluate only, here on the MuJoCo twin (roller slip) of the kinematic task it was trained on
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

# Small MLPs and tiny matrices: extra BLAS threads only fight each other on small machines.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import mecanum_sim  # noqa: E402, F401  (registers the suite)
from mecanum_sim.runs.sb3_agent import normaliser_file as vecnormalize_path  # noqa: E402  (where evaluate looks)
from mecanum_sim.task.suite import task as suite_task  # noqa: E402

DEFAULT_TASK = "circle_kinematic"

_RL_MISSING = (
    "examples/train_ppo.py needs stable-baselines3 and torch ({missing}).\n"
    "Install the optional extra:  pip install 'mecanum-sim[rl]'\n"
    "Torch note: a plain 'pip install torch' (or letting stable-baselines3 pull it) downloads the CUDA\n"
    "build, several GB. On a CPU-only machine install the CPU build first:\n"
    "  pip install torch --index-url https://download.pytorch.org/whl/cpu\n"
    "then  pip install 'mecanum-sim[rl]'  (it keeps the torch already installed)."
)


def require_rl():
    """Import stable-baselines3 and torch, or exit with the install instructions."""
    try:
        import stable_baselines3
        import torch
    except ImportError as exc:
        raise SystemExit(_RL_MISSING.format(missing=exc)) from None
    return torch, stable_baselines3


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--task", default=DEFAULT_TASK, help=f"suite task name or id (default {DEFAULT_TASK})")
    p.add_argument("--timesteps", type=int, default=500_000, help="PPO environment steps (default 500000)")
    p.add_argument("--seed", type=int, default=0, help="seed of PPO, its envs and torch (default 0)")
    p.add_argument("--n-envs", type=int, default=4, help="parallel envs in one process (DummyVecEnv, default 4)")
    p.add_argument("--save", default="ppo_mecanum.zip", help="where to save the model (.zip; default ppo_mecanum.zip)")
    p.add_argument("--load", default=None, help="evaluate this saved model instead of training")
    p.add_argument(
        "--torch-threads", type=int, default=1, help="torch threads (default 1: more oversubscribe small machines)"
    )
    p.add_argument(
        "--eval-task",
        default=None,
        help="score the policies on this task instead (same observation and action "
        "spaces, e.g. the MuJoCo twin MecanumCircle-v1 of the default task; ~80x slower to step)",
    )
    p.add_argument("--eval-seeds", type=int, default=20, help="evaluation episodes per policy (default 20)")
    p.add_argument("--eval-seed-base", type=int, default=1000, help="first evaluation seed (held out from training)")
    p.add_argument("--no-mpc", action="store_true", help="skip the MPC baseline")
    p.add_argument("--json", default=None, help="also write the results table as JSON here")
    return p


@dataclass
class Episode:
    ret: float
    success: bool
    steps: int
    dl_mean: float  # mean dl over the episode [cm]
    dl_mean_tail: float  # mean dl from the first quarter of the full episode on [cm]; nan if it ended before
    dl_max_tail: float  # max dl from the first quarter on [cm]; nan if it ended before
    du_first: float  # largest wheel-speed command change in the first step, from rest [rad/s]
    du_after: float  # largest wheel-speed command change between later steps [rad/s]
    u_null_rms: float  # RMS wheel speed in the null space of the wheel-to-body matrix (wheels fighting) [rad/s]


def run_episode(env, act, seed: int) -> Episode:
    """One episode of ``act(obs, info, k) -> action`` (in ``env``'s action space) and its metrics."""
    base = env.unwrapped
    obs, info = env.reset(seed=seed)
    quarter = int(np.ceil(0.25 * base.n_steps))
    total, k, dls = 0.0, 0, []
    commands = [np.zeros(base.robot.n_wheels)]  # at rest after reset
    while True:
        obs, reward, terminated, truncated, info = env.step(act(obs, info, k))
        total += reward
        k += 1
        dls.append(info["dl"])
        commands.append(info["command"])  # the command the env applied [rad/s]
        if terminated or truncated:
            tail = dls[quarter:]
            nan = float("nan")
            u = np.array(commands)
            du = np.abs(np.diff(u, axis=0)).max(axis=1)
            m = base.wheel_to_body
            null = u[1:] - (np.linalg.pinv(m) @ (m @ u[1:].T)).T  # the part of the command that moves nothing
            tail_mean, tail_max = (float(np.mean(tail)), float(max(tail))) if tail else (nan, nan)
            later, rms = float(du[1:].max()) if len(du) > 1 else nan, float(np.sqrt(np.mean(null**2)))
            success = bool(info.get("is_success", False))
            return Episode(total, success, k, float(np.mean(dls)), tail_mean, tail_max, float(du[0]), later, rms)


def zero_policy(env, seed):
    n = env.action_space.shape[0]
    return lambda obs, info, k: np.zeros(n)


def random_policy(env, seed):
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    return lambda obs, info, k: rng.uniform(low, high)


def mpc_policy(env, seed):
    """The project's fixed-q MPC (as benchmarks/suite_thresholds.py runs it)."""
    from controllers import MPCConfig, MPCController
    from mecanum_sim.runs.runner import REFERENCE_MARGIN_STEPS

    base = env.unwrapped
    mpc = MPCController(
        base.wheel_to_body, MPCConfig(control_period_s=base.control_period, weight_ratio_q=base.path.default_q)
    )
    state = {"reset": False}

    def act(obs, info, k):
        if not state["reset"]:  # after env.reset(): the reference is the task's
            mpc.reset(base.reference_samples(REFERENCE_MARGIN_STEPS))
            state["reset"] = True
        return mpc.step(k, info["pose"]).u

    return act


def summarise(name: str, episodes: list[Episode]) -> dict:
    past = [e for e in episodes if np.isfinite(e.dl_max_tail)]
    rets = np.array([e.ret for e in episodes])
    return {
        "policy": name,
        "episodes": len(episodes),
        "return_mean": float(rets.mean()),
        "return_std": float(rets.std()),
        "success_rate": float(np.mean([e.success for e in episodes])),
        "steps_mean": float(np.mean([e.steps for e in episodes])),
        "dl_mean_cm": float(np.mean([e.dl_mean for e in episodes])),
        "dl_mean_after_quarter_cm": float(np.mean([e.dl_mean_tail for e in past])) if past else None,
        "dl_max_after_quarter_cm": float(max(e.dl_max_tail for e in past)) if past else None,
        "episodes_past_quarter": len(past),
        "du_first_step_max_rad_s": float(max(e.du_first for e in episodes)),
        "du_later_max_rad_s": float(np.nanmax([e.du_after for e in episodes])),
        "u_null_rms_rad_s": float(np.mean([e.u_null_rms for e in episodes])),
    }


def print_table(rows: list[dict], n_steps: int) -> None:
    """Return and success per episode; dl [cm]: mean over the episode, mean and max (worst episode) from T/4 on."""
    print(
        f"\n{'policy':8s} {'return':>14s} {'success':>8s} {'steps':>8s} {'dl mean':>8s} {'dl mean t>T/4':>14s} "
        f"{'dl max t>T/4':>13s} {'max |du|':>11s} {'u_null':>7s}"
    )
    for r in rows:
        tail = (
            ("off path", "-")
            if r["dl_max_after_quarter_cm"] is None
            else (f"{r['dl_mean_after_quarter_cm']:.2f}", f"{r['dl_max_after_quarter_cm']:.2f}")
        )
        ret = f"{r['return_mean']:.2f} +- {r['return_std']:.2f}"
        steps = f"{r['steps_mean']:.1f}/{n_steps}"
        du = f"{r['du_first_step_max_rad_s']:.2f}/{r['du_later_max_rad_s']:.2f}"
        print(
            f"{r['policy']:8s} {ret:>14s} {r['success_rate']:>8.0%} {steps:>8s} {r['dl_mean_cm']:>8.2f} {tail[0]:>14s} "
            f"{tail[1]:>13s} {du:>11s} {r['u_null_rms_rad_s']:>7.2f}"
        )
    print(
        "(return: mean +- std over seeds; dl = 100 x distance error [cm]; max: worst step of the worst episode; 'off "
        "path': every episode left the path before T/4; max |du|: largest wheel-speed command change [rad/s] in the "
        "first step / later steps (the MPC's limit: 3, Eq. 31); u_null: RMS wheel speed [rad/s] in the null space of "
        "the wheel-to-body matrix (wheels working against each other))"
    )


def make_env(env_id: str):
    """The task with actions rescaled to [-1, 1] (PPO's Gaussian policy starts at std 1 around 0)."""
    env = gym.make(env_id)
    n = env.action_space.shape
    ones = np.ones(n, dtype=env.action_space.dtype)  # typed bounds: no float64 -> float32 warning
    return gym.wrappers.RescaleAction(env, min_action=-ones, max_action=ones)


def progress_callback(timesteps: int, t0: float):
    """A callback printing one line every ~10 % of ``timesteps``: steps, wall time, mean training-episode return."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Progress(BaseCallback):
        """One line every ~10 % of the budget: steps, wall time, mean training-episode return."""

        def __init__(self):
            super().__init__()
            self.every, self.next = max(1, timesteps // 10), max(1, timesteps // 10)

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next:
                self.next += self.every
                rets = [e["r"] for e in self.model.ep_info_buffer]
                mean = f"{np.mean(rets):.2f}" if rets else "n/a"
                print(
                    f"  {self.num_timesteps:>8d} steps  {time.perf_counter() - t0:6.1f} s  episode return {mean}",
                    flush=True,
                )
            return True

    return Progress()


def train(args, env_id: str, torch, sb3) -> tuple[object, object, dict]:
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(args.torch_threads)
    venv = make_vec_env(lambda: make_env(env_id), n_envs=args.n_envs, seed=args.seed)
    venv = VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=10.0, gamma=0.99)
    model = PPO(
        "MlpPolicy",
        venv,
        seed=args.seed,
        n_steps=512,
        batch_size=128,
        n_epochs=10,
        learning_rate=3e-4,
        gamma=0.99,
        gae_lambda=0.95,
        clip_range=0.2,
        ent_coef=0.0,
        device="cpu",
        verbose=0,
    )

    t0 = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, callback=progress_callback(args.timesteps, t0), progress_bar=False)
    wall = time.perf_counter() - t0
    save = Path(args.save)
    if save.suffix != ".zip":
        save = save.with_name(save.name + ".zip")
    save.parent.mkdir(parents=True, exist_ok=True)
    model.save(save)
    venv.save(vecnormalize_path(save))
    stats = {
        "timesteps": int(model.num_timesteps),
        "train_wall_s": wall,
        "steps_per_s": model.num_timesteps / wall,
        "model": str(save),
    }
    print(
        f"trained {model.num_timesteps} steps in {wall:.1f} s ({stats['steps_per_s']:.0f} steps/s); saved {save} and "
        f"{vecnormalize_path(save).name}"
    )
    return model, venv, stats


def load(path: str, env_id: str, torch, threads: int):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.set_num_threads(threads)
    path = Path(path)
    model = PPO.load(path, device="cpu")
    venv = VecNormalize.load(str(vecnormalize_path(path)), DummyVecEnv([lambda: make_env(env_id)]))
    return model, venv


def ppo_policy(model, vecnorm):
    vecnorm.training = False

    def act(obs, info, k):
        action, _ = model.predict(vecnorm.normalize_obs(obs[None]), deterministic=True)
        return action[0]

    return act


def score(args, ev, model, vecnorm, seeds) -> list[dict]:
    """The summary row of PPO, zero, random (and MPC) over ``seeds`` on task ``ev``."""
    policies = {"ppo": None, "zero": zero_policy, "random": random_policy}
    if not args.no_mpc:
        policies["mpc"] = mpc_policy
    rows = []
    for name, factory in policies.items():
        if name == "ppo":
            env = make_env(ev.env_id)
            episodes = [run_episode(env, ppo_policy(model, vecnorm), s) for s in seeds]
        else:
            env = gym.make(ev.env_id)
            episodes = [run_episode(env, factory(env, s), s) for s in seeds]
        env.close()
        rows.append(summarise(name, episodes))
    return rows


def write_json(file, t, ev, seed, seeds, stats, rows, torch, sb3) -> None:
    out = {
        "task": t.env_id,
        "eval_task": ev.env_id,
        "seed": seed,
        "eval_seeds": list(seeds),
        **stats,
        "versions": {
            "stable_baselines3": sb3.__version__,
            "torch": torch.__version__,
            "gymnasium": gym.__version__,
            "mecanum_sim": mecanum_sim.__version__,
            "numpy": np.__version__,
        },
        "results": rows,
    }
    Path(file).write_text(json.dumps(out, indent=2))


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    t = suite_task(args.task)  # fails with the list of tasks before anything heavy is imported
    torch, sb3 = require_rl()
    print(f"task {t.env_id} ({t.tests}); reward_threshold {t.reward_threshold}, {t.max_episode_steps} steps/episode")
    print(
        f"stable-baselines3 {sb3.__version__}, torch {torch.__version__}, gymnasium {gym.__version__}, mecanum-sim "
        f"{mecanum_sim.__version__}"
    )
    stats: dict = {}
    if args.load:
        model, vecnorm = load(args.load, t.env_id, torch, args.torch_threads)
        stats["model"] = args.load
    else:
        model, vecnorm, stats = train(args, t.env_id, torch, sb3)

    ev = suite_task(args.eval_task) if args.eval_task else t
    probe, trained = gym.make(ev.env_id), gym.make(t.env_id)
    if (probe.observation_space.shape, probe.action_space) != (trained.observation_space.shape, trained.action_space):
        raise SystemExit(
            f"--eval-task {ev.env_id} has other observation or action spaces than {t.env_id}; pick a twin of it."
        )
    n_steps = probe.unwrapped.n_steps
    if ev is not t:
        print(f"scoring on {ev.env_id} ({ev.tests})")

    seeds = range(args.eval_seed_base, args.eval_seed_base + args.eval_seeds)
    t0 = time.perf_counter()
    rows = score(args, ev, model, vecnorm, seeds)
    stats["eval_wall_s"] = time.perf_counter() - t0
    print_table(rows, n_steps)
    ppo, zero, rnd = rows[0], rows[1], rows[2]
    beats = all(ppo["return_mean"] > r["return_mean"] and ppo["dl_mean_cm"] < r["dl_mean_cm"] for r in (zero, rnd))
    print(
        f"\nPPO beats the zero and random policies on return and mean dl: {'yes' if beats else 'NO'}; "
        f"reward_threshold {ev.reward_threshold}: "
        f"{'reached' if ppo['return_mean'] >= (ev.reward_threshold or np.inf) else 'not reached'}"
    )
    if "train_wall_s" in stats:
        print(
            f"training: {stats['timesteps']} steps, {stats['train_wall_s']:.1f} s wall ({stats['steps_per_s']:.0f} "
            "steps/s); "
            f"evaluation {stats['eval_wall_s']:.1f} s"
        )
    if args.json:
        write_json(args.json, t, ev, args.seed, seeds, stats, rows, torch, sb3)
    return 0 if beats else 1


if __name__ == "__main__":
    sys.exit(main())
