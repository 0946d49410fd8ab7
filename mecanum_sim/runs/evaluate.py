"""Score any controller or policy on the task suite: the paper's metrics, return, success, controller time.

An *agent* is named by a string, so an evaluation is a list of plain-value
jobs the rollout engine can farm out (local pool or Ray):

* ``mpc``, ``anfis-mpc``, ``pid``, ...: a controller of
  :data:`~mecanum_sim.registry.CONTROLLERS` (the path's q and ANFIS file);
* ``CONTROLLER@FILE`` (e.g. ``mpc@tuned.json``): that controller with the
  parameters of a parameter file (:mod:`mecanum_sim.runs.params`);
* ``package.module:factory``: your controller, ``factory(env)`` returning an
  object with ``reset(reference_poses)``, ``step(k, pose)`` and
  ``control_period_s`` / ``name`` (see ``controllers.types.Controller``; build it
  from ``env.robot.wheel_to_body``, ``env.robot.wheel_speed_max``, ``env.dt``);
* ``policy:package.module:function``: an observation policy, ``function(obs)
  -> action`` (wheel speeds [rad/s], the env's action space);
* ``sb3:model.zip``: a stable-baselines3 model (optional extra ``rl``), its
  actions rescaled from [-1, 1] to the wheel-speed limits when its action
  space is the unit box.

Each episode's metrics are measured after its first quarter (the start
transient of the paper tasks' 1 m catch-up), the same window for every agent.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from controllers.types import BasicStep
from mecanum_sim.errors import ConfigError
from mecanum_sim.runs.stats import Summary, summarize

__all__ = [
    "EvalJob",
    "LeaderboardRow",
    "PolicyController",
    "evaluate_episode",
    "leaderboard",
    "make_agent",
    "resolve_tasks",
]

#: Metrics of a leaderboard row (dl in cm, dphi in 0.01 rad; return and success per episode).
LEADERBOARD_METRICS = ("return", "success", "dl_peak", "dl_rms", "dphi_peak", "controller_time_ms_mean")


@dataclass(frozen=True)
class EvalJob:
    """One episode: a task (name or id), an agent string, a seed, and where to record it (or None)."""

    task: str
    agent: str
    seed: int
    record_dir: str | None = None


class PolicyController:
    """An observation policy ``obs -> action`` as a controller the runner can drive.

    Args:
        policy: Callable from the env's observation to its action.
        name: Label for tables and recordings.
        control_period_s: The env's control period [s].
        scale: Factor applied to the policy's action (e.g. the wheel-speed limit for a unit-box policy).
    """

    def __init__(self, policy, name: str, control_period_s: float, scale: float = 1.0) -> None:
        self.policy, self.name, self.control_period_s, self.scale = policy, name, float(control_period_s), float(scale)
        self._obs = None

    def reset(self, reference_poses) -> None:
        self._obs = None

    def observe(self, observation: np.ndarray) -> None:
        self._obs = observation

    def step(self, k: int, pose) -> BasicStep:
        return BasicStep(self.scale * np.asarray(self.policy(self._obs), dtype=float).reshape(-1), status="policy")


def _load(target: str, what: str):
    module, _, attr = target.rpartition(":")
    if not module or not attr:
        raise ConfigError(f"{what} {target!r} must be 'package.module:name'")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"cannot load {what} {target!r}: {exc}") from None


def _sb3_policy(file: str, env):
    try:
        from stable_baselines3.common.base_class import BaseAlgorithm
    except ImportError:
        raise ConfigError(
            "sb3: agents need stable-baselines3: pip install 'mecanum-sim[rl]' (and torch, see the README)"
        ) from None
    if not FilePath(file).is_file():
        raise ConfigError(f"SB3 model file {file!r} does not exist")
    import zipfile

    try:
        with zipfile.ZipFile(file) as z:
            algo = z.read("data").decode()
    except (zipfile.BadZipFile, KeyError):
        raise ConfigError(f"{file!r} is not a stable-baselines3 model (.zip saved by model.save)") from None
    name = next((n for n in ("PPO", "SAC", "TD3", "A2C", "DDPG") if f"stable_baselines3.{n.lower()}" in algo), "PPO")
    model_cls: type[BaseAlgorithm] = getattr(importlib.import_module("stable_baselines3"), name)
    model = model_cls.load(file, device="cpu")
    unit = bool(np.allclose(model.action_space.low, -1.0) and np.allclose(model.action_space.high, 1.0))
    return (lambda obs: model.predict(obs, deterministic=True)[0]), (env.robot.wheel_speed_max if unit else 1.0)


def make_agent(agent: str, env) -> Any:
    """The controller for ``agent`` (see the module docstring) on ``env`` (a ``MecanumTrackEnv``)."""
    from mecanum_sim.registry import CONTROLLERS
    from mecanum_sim.runs.experiments import RolloutSpec, make_controller
    from mecanum_sim.runs.params import agent_params

    tuned = agent_params(agent)
    if tuned is not None:
        return make_controller(RolloutSpec(path=env.path.name, controller=tuned.controller, params=tuned.params), env)
    if agent in CONTROLLERS:
        # The spec names the path only for the defaults it implies (q, q range, ANFIS file: the circle's off the paper's paths).
        return make_controller(RolloutSpec(path=env.path.name, controller=agent), env)
    if agent.startswith("sb3:"):
        policy, scale = _sb3_policy(agent[4:], env)
        return PolicyController(policy, agent, env.control_period, scale)
    if agent.startswith("policy:"):
        return PolicyController(_load(agent[7:], "policy"), agent, env.control_period)
    if ":" in agent:
        return _load(agent, "controller factory")(env)
    raise ConfigError(
        f"Unknown agent {agent!r}. Valid: {', '.join(CONTROLLERS.names())}, 'CONTROLLER@params.json', "
        "'package.module:factory', "
        "'policy:package.module:function' or 'sb3:model.zip'."
    )


def resolve_tasks(text: str) -> list[str]:
    """Task names from ``all``, ``benchmarking`` (the MuJoCo tasks), ``kinematic`` or a comma-separated list."""
    from mecanum_sim.task.suite import BENCHMARKING, TASKS, task

    if text == "all":
        return list(TASKS)
    if text == "benchmarking":
        return list(BENCHMARKING)
    if text == "kinematic":
        return [n for n in TASKS if n.endswith("_kinematic")]
    return [task(n.strip()).name for n in text.split(",") if n.strip()]


def evaluate_episode(job: EvalJob) -> dict:
    """Engine job: one episode of ``job``; JSON values (metrics after the first quarter, return, success)."""
    import gymnasium as gym

    from mecanum_sim.io.recording import Recorder
    from mecanum_sim.runs.runner import run_episode
    from mecanum_sim.task.metrics import SettleRule
    from mecanum_sim.task.suite import task

    t = task(job.task)
    env = gym.make(t.env_id, frame_rate=30.0 if job.record_dir else None)
    base = env.unwrapped
    controller = make_agent(job.agent, base)
    recorder = None
    if job.record_dir:
        safe = job.agent.replace(":", "_").replace("/", "_")
        recorder = Recorder(FilePath(job.record_dir) / f"{t.name}_{safe}_seed{job.seed}.rrd")
    result = run_episode(
        env, controller, seed=job.seed, settle=SettleRule(settle_time_s=base.duration / 4), recorder=recorder
    )
    metrics = result.metrics.to_dict()
    return {
        **{k: metrics[k] for k in ("dl_peak", "dl_rms", "dphi_peak", "dphi_rms", "controller_time_ms_mean")},
        "return": float(np.sum(result.rewards)),
        "success": float(result.termination_reason == "duration" and bool(_last_info_success(result, base))),
        "termination_reason": result.termination_reason,
    }


def _last_info_success(result, base) -> bool:
    """The env's ``is_success`` rule on the finished result (success judged on the last quarter)."""
    tail = result.t >= 0.75 * base.n_steps * base.control_period - 1e-9
    return bool(
        np.max(result.dl[tail]) <= 100 * base.success_distance_m
        and np.max(np.abs(result.dphi[tail])) <= 100 * base.success_heading_rad
    )


@dataclass(frozen=True)
class LeaderboardRow:
    """One agent on one task: N episodes summarised (mean with a 95 % BCa CI)."""

    agent: str
    task: str
    n: int
    summaries: dict[str, Summary]
    failures: int


def leaderboard(jobs: list[EvalJob], results: list[dict]) -> list[LeaderboardRow]:
    """Rows per (agent, task) in job order."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for job, res in zip(jobs, results):
        groups.setdefault((job.agent, job.task), []).append(res)
    rows = []
    for (agent, task_name), runs in groups.items():
        summaries = {m: summarize([r[m] for r in runs]) for m in LEADERBOARD_METRICS}
        failures = sum(r["termination_reason"] != "duration" for r in runs)
        rows.append(LeaderboardRow(agent, task_name, len(runs), summaries, failures))
    return rows
