"""Score any controller or policy on the task suite: the paper's metrics, return, success, controller time.

An *agent* is named by a string (:mod:`mecanum_sim.runs.agents`), so an
evaluation is a list of plain-value jobs the rollout engine can farm out (local
pool or Ray). Each episode's metrics are measured after its first quarter (the
start transient of the paper tasks' 1 m catch-up), the same window for every agent.

An agent that raises, returns an invalid action or exceeds the episode's wall
time limit ends that episode with ``termination_reason``
``"agent_error: <type>: <message>"``: it counts as a failed episode (success 0,
its return so far; no error metrics), the other episodes go on.
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path as FilePath

import gymnasium as gym
import numpy as np

from mecanum_sim.errors import ConfigError
from mecanum_sim.runs.agents import AgentError, PolicyController, make_agent
from mecanum_sim.runs.stats import Interval, Summary, summarize

__all__ = [
    "AGENT_ERROR",
    "DEFAULT_EPISODE_TIMEOUT_S",
    "EpisodeTimeout",
    "EvalJob",
    "LeaderboardRow",
    "PolicyController",
    "evaluate_episode",
    "leaderboard",
    "make_agent",
    "resolve_tasks",
    "wall_time_limit",
]

#: Metrics of a leaderboard row (dl in cm, dphi in 0.01 rad; return and success per episode).
LEADERBOARD_METRICS = ("return", "success", "dl_peak", "dl_rms", "dphi_peak", "controller_time_ms_mean")
#: Prefix of the termination reason of an episode the agent ended.
AGENT_ERROR = "agent_error"
#: Default wall-time limit of one episode [s]: generous for a MuJoCo episode with an MPC.
DEFAULT_EPISODE_TIMEOUT_S = 600.0


@dataclass(frozen=True)
class EvalJob:
    """One episode: a task (name or id), an agent, a seed, where to record it (or None), a wall-time limit [s]."""

    task: str
    agent: str
    seed: int
    record_dir: str | None = None
    timeout_s: float | None = DEFAULT_EPISODE_TIMEOUT_S


def resolve_tasks(text: str) -> list[str]:
    """Task names from ``all``, ``benchmarking`` (the MuJoCo tasks), ``kinematic`` or a comma-separated list.

    Raises:
        ConfigError: No task named, or an unknown one.
    """
    from mecanum_sim.task.suite import BENCHMARKING, TASKS, task

    if text == "all":
        return list(TASKS)
    if text == "benchmarking":
        return list(BENCHMARKING)
    if text == "kinematic":
        return [n for n in TASKS if n.endswith("_kinematic")]
    names = [task(n.strip()).name for n in text.split(",") if n.strip()]
    if not names:
        raise ConfigError(
            f"--tasks {text!r} names no task; give 'benchmarking', 'all', 'kinematic' or task names "
            "(e.g. 'circle,strafe')"
        )
    return names


class EpisodeTimeout(BaseException):  # noqa: N818  (a BaseException: an agent's `except Exception` does not swallow it)
    """The episode's wall-time limit expired."""


@contextlib.contextmanager
def wall_time_limit(seconds: float | None) -> Iterator[None]:
    """Raise :class:`EpisodeTimeout` in this thread once ``seconds`` of wall time have passed (and every 1 s after).

    Uses ``SIGALRM``, so it interrupts a sleeping or looping agent in the main
    thread of the process running the episode (the CLI or a pool worker); in
    another thread, or without ``setitimer``, it does nothing.
    """
    if seconds is None or threading.current_thread() is not threading.main_thread() or not hasattr(signal, "setitimer"):
        yield
        return

    def expired(signum, frame):
        raise EpisodeTimeout(f"the episode took more than {seconds:g} s of wall time (--episode-timeout)")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.setitimer(signal.ITIMER_REAL, seconds, 1.0)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


class _Tally(gym.Wrapper):
    """Sums the rewards, so that an episode an agent ended still has its return so far."""

    total = 0.0

    def reset(self, **kwargs):
        self.total = 0.0
        return self.env.reset(**kwargs)

    def step(self, action):
        out = self.env.step(action)
        self.total += float(out[1])
        return out


def evaluate_episode(job: EvalJob) -> dict:
    """Engine job: one episode of ``job``; JSON values (metrics after the first quarter, return, success)."""
    from mecanum_sim.io.recording import Recorder
    from mecanum_sim.runs.runner import run_episode
    from mecanum_sim.task.metrics import SettleRule
    from mecanum_sim.task.suite import task

    t = task(job.task)
    env = _Tally(gym.make(t.env_id, frame_rate=30.0 if job.record_dir else None))
    base = env.unwrapped
    recorder = None
    if job.record_dir:
        safe = job.agent.replace(":", "_").replace("/", "_")
        recorder = Recorder(FilePath(job.record_dir) / f"{t.name}_{safe}_seed{job.seed}.rrd")
    try:
        with wall_time_limit(job.timeout_s):
            controller = make_agent(job.agent, base)
            result = run_episode(
                env, controller, seed=job.seed, settle=SettleRule(settle_time_s=base.duration / 4), recorder=recorder
            )
    except AgentError as exc:
        return _failed(env.total, exc.reason)
    except EpisodeTimeout as exc:
        return _failed(env.total, f"Timeout: {exc}")
    metrics = result.metrics.to_dict()
    return {
        **{k: metrics[k] for k in ("dl_peak", "dl_rms", "dphi_peak", "dphi_rms", "controller_time_ms_mean")},
        "return": float(np.sum(result.rewards)),
        "success": float(result.termination_reason == "duration" and bool(_last_info_success(result, base))),
        "termination_reason": result.termination_reason,
    }


def _failed(partial_return: float, reason: str) -> dict:
    """The result of an episode the agent ended: its return so far, no success, no error metrics."""
    nan = float("nan")
    return {
        **dict.fromkeys(("dl_peak", "dl_rms", "dphi_peak", "dphi_rms", "controller_time_ms_mean"), nan),
        "return": partial_return,
        "success": 0.0,
        "termination_reason": f"{AGENT_ERROR}: {reason}",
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
    """One agent on one task: N episodes summarised (mean with a 95 % BCa CI over the finite values).

    Attributes:
        failures: Episodes that ended before the task's duration (agent errors included).
        agent_errors: Episodes the agent ended (``agent_error: ...``).
    """

    agent: str
    task: str
    n: int
    summaries: dict[str, Summary]
    failures: int
    agent_errors: int = 0


def _summary(values: list[float]) -> Summary:
    """:func:`summarize` of the finite values; all NaN when there are none."""
    finite = [v for v in values if math.isfinite(v)]
    if finite:
        return summarize(finite)
    nan = float("nan")
    return Summary(0, nan, nan, Interval(nan, nan), nan, 0.95)


def leaderboard(jobs: list[EvalJob], results: list[dict]) -> list[LeaderboardRow]:
    """Rows per (agent, task) in job order."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for job, res in zip(jobs, results):
        groups.setdefault((job.agent, job.task), []).append(res)
    rows = []
    for (agent, task_name), runs in groups.items():
        summaries = {m: _summary([r[m] for r in runs]) for m in LEADERBOARD_METRICS}
        failures = sum(r["termination_reason"] != "duration" for r in runs)
        errors = sum(r["termination_reason"].startswith(AGENT_ERROR) for r in runs)
        rows.append(LeaderboardRow(agent, task_name, len(runs), summaries, failures, errors))
    return rows
