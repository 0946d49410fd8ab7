"""``mecanum-sim evaluate``: score controllers and policies on the task suite and write a leaderboard."""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path as FilePath

from mecanum_sim.cli.args import add_engine_options, check_engine_options, count, file_name, positive, progress_enabled
from mecanum_sim.cli.report import say_error, write_json, write_text
from mecanum_sim.errors import ConfigError
from mecanum_sim.io.files import check_output_file, probe_folder, protect_files

__all__ = ["add_parser", "leaderboard_markdown", "run"]

#: Most seeds per agent and task.
MAX_SEEDS = 10_000


def add_parser(sub) -> None:
    """Add the ``evaluate`` command to the subparsers ``sub``."""
    from mecanum_sim.runs.evaluate import DEFAULT_EPISODE_TIMEOUT_S

    e = sub.add_parser(
        "evaluate",
        help="score controllers or policies on the task suite over N seeds: leaderboard as Markdown and JSON",
        description=(
            "Run every AGENT on every task for N seeds on the rollout engine and print a leaderboard: per task the "
            "mean [95 % BCa CI] of the return, success rate, dl peak and RMS [cm], dphi peak [0.01 rad] (after the "
            "first quarter of each episode) and the controller time. AGENT: a registered controller (mpc, anfis-mpc, "
            "pid, fuzzy-pid, preview, feedforward, zero), 'CONTROLLER@FILE' (with a parameter file of `mecanum-sim "
            "tune`), 'package.module:factory' (factory(env) -> controller; the current folder is "
            "importable, as with python -m), 'policy:package.module:function' (obs -> action) or 'sb3:model.zip' "
            "(stable-baselines3, pip install 'mecanum-sim[rl]'; its model.vecnormalize.pkl is used when present). "
            "An agent that raises or returns an invalid action ends that episode (agent_error), counted as failed."
        ),
    )
    e.add_argument("agents", nargs="+", metavar="AGENT", help="controllers or policies to score (each once)")
    e.add_argument(
        "--tasks",
        default="benchmarking",
        help="'benchmarking' (the MuJoCo tasks, default), 'all', 'kinematic' or comma-separated task names / ids",
    )
    e.add_argument(
        "--seeds",
        type=count("seed count", MAX_SEEDS),
        default=5,
        metavar="N",
        help="episodes per agent and task, seeds S..S+N-1 (default: 5)",
    )
    e.add_argument(
        "--seed-start",
        type=count("--seed-start", 10**9, minimum=0),
        default=0,
        metavar="S",
        help="first seed (default: 0): check a leaderboard on fresh seeds",
    )
    e.add_argument(
        "--episode-timeout",
        type=positive("episode timeout"),
        default=DEFAULT_EPISODE_TIMEOUT_S,
        metavar="SECONDS",
        help=f"wall time one episode may take; a hung agent's episode ends as agent_error (default: "
        f"{DEFAULT_EPISODE_TIMEOUT_S:g})",
    )
    e.add_argument(
        "--strict", action="store_true", help="stop at the first agent error: one line naming agent, task, seed; exit 2"
    )
    add_engine_options(e, "episodes")
    e.add_argument(
        "--record", type=file_name, default=None, metavar="DIR", help="also write one Rerun .rrd per episode into DIR"
    )
    e.add_argument("--json", type=file_name, default=None, metavar="FILE", help="write the leaderboard as JSON")
    e.add_argument("--markdown", type=file_name, default=None, metavar="FILE", help="write the leaderboard as Markdown")
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    e.set_defaults(run=run)


def _cell(summary, percent: bool = False) -> str:
    if not math.isfinite(summary.mean):
        return "-"
    if percent:
        return f"{summary.mean:.0%}"
    ci = summary.ci
    tail = f" [{ci.low:.3g}, {ci.high:.3g}]" if math.isfinite(ci.low) else ""
    return f"{summary.mean:.3g}{tail}"


def _ms(value: float) -> str:
    return f"{value:.3g}" if math.isfinite(value) else "-"


def leaderboard_markdown(rows) -> str:
    """The leaderboard rows as a Markdown table."""
    lines = [
        "| task | agent | N | return | success | dl peak [cm] | dl RMS [cm] | dphi peak [0.01 rad] | controller [ms] "
        "| ended early |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in sorted(rows, key=lambda r: (r.task, -r.summaries["return"].mean)):
        s = r.summaries
        lines.append(
            f"| {r.task} | {r.agent} | {r.n} | {_cell(s['return'])} | {_cell(s['success'], True)} | "
            f"{_cell(s['dl_peak'])} | {_cell(s['dl_rms'])} | {_cell(s['dphi_peak'])} | "
            f"{_ms(s['controller_time_ms_mean'].mean)} | {r.failures} |"
        )
    return "\n".join(lines)


def _document(rows, wall: float, engine: str) -> dict:
    from mecanum_sim.runs.versions import versions

    def plain(v: float):
        return v if math.isfinite(v) else None

    return {
        "versions": versions(),
        "engine": engine,
        "wall_time_s": wall,
        "rows": [
            {
                "task": r.task,
                "agent": r.agent,
                "n": r.n,
                "ended_early": r.failures,
                "agent_errors": r.agent_errors,
                **{
                    m: {"mean": plain(s.mean), "sd": plain(s.sd), "ci": [plain(s.ci.low), plain(s.ci.high)]}
                    for m, s in r.summaries.items()
                },
            }
            for r in rows
        ],
    }


def _once(names: list[str], what: str, say) -> list[str]:
    """``names`` without repeats (first order kept), with a note for each one given more than once."""
    unique = list(dict.fromkeys(names))
    for name in unique:
        if names.count(name) > 1:
            say(f"note: {what} {name!r} is given {names.count(name)} times; it is scored once")
    return unique


def _prepare(args: argparse.Namespace, say) -> tuple[list[str], list[str]]:
    """The agents and tasks, each once, every agent built once and every file checked, before anything runs."""
    import gymnasium as gym

    from mecanum_sim.runs.agents import agent_files, make_agent
    from mecanum_sim.runs.evaluate import resolve_tasks
    from mecanum_sim.task.suite import task

    check_engine_options(args)
    if os.getcwd() not in sys.path:  # 'package.module:factory' from the current folder, as `python -m` does
        sys.path.insert(0, os.getcwd())
    tasks = _once(resolve_tasks(args.tasks), "task", say)
    agents = _once(args.agents, "agent", say)
    protect_files(
        {"--json": args.json, "--markdown": args.markdown},
        {f"the agent {a!r}": agent_files(a) for a in agents},
    )
    for file in (args.json, args.markdown):
        if file:
            check_output_file(file, "output")
    if args.record:
        _record_folder(args.record)
    probe = gym.make(task(tasks[0]).env_id).unwrapped
    for agent in agents:  # every agent is built once before anything runs
        for note in make_agent(agent, probe).notes:
            say(note)
    return agents, tasks


def _record_folder(folder: str) -> None:
    try:
        FilePath(folder).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create --record folder {folder!r}: {exc.strerror or exc}") from None
    probe_folder(folder, f"recordings into {folder!r}")


def _results(args: argparse.Namespace, jobs: list) -> list[dict]:
    """Every job's result in job order; with ``--strict`` the first agent error ends the command."""
    from mecanum_sim.runs.engine import make_engine
    from mecanum_sim.runs.evaluate import AGENT_ERROR, evaluate_episode

    results: list = [None] * len(jobs)
    progress = progress_enabled(args) and not args.quiet
    with make_engine(args.engine, workers=args.workers, address=args.ray_address) as engine:
        for done in engine.imap_unordered(evaluate_episode, jobs, progress=progress, desc="episodes"):
            results[done.index] = done.result
            reason = done.result["termination_reason"]
            if args.strict and reason.startswith(AGENT_ERROR):
                job = jobs[done.index]
                raise ConfigError(f"agent {job.agent!r} on task {job.task} seed {job.seed}: {reason} (--strict)")
    return results


def run(args: argparse.Namespace) -> int:
    """Run the ``evaluate`` command; returns the exit code."""
    from mecanum_sim.runs.evaluate import AGENT_ERROR, EvalJob, leaderboard

    def say(text: str) -> None:
        print(text, file=sys.stderr)

    agents, tasks = _prepare(args, say)
    jobs = [
        EvalJob(t, a, s, args.record, args.episode_timeout)
        for a in agents
        for t in tasks
        for s in range(args.seed_start, args.seed_start + args.seeds)
    ]
    start = time.perf_counter()
    results = _results(args, jobs)
    rows = leaderboard(jobs, results)
    wall = time.perf_counter() - start
    for job, result in zip(jobs, results):
        if result["termination_reason"].startswith(AGENT_ERROR):
            say_error(args.command, f"{job.agent} on {job.task} seed {job.seed}: {result['termination_reason']}")
    table = leaderboard_markdown(rows)
    print(table)
    print(
        f"{len(jobs)} episodes in {wall:.1f} s wall ({args.engine} engine); "
        "metrics after the first quarter of each episode"
    )
    if args.markdown:
        write_text(args.markdown, table + "\n", "leaderboard")
    if args.json:
        write_json(args.json, _document(rows, wall, args.engine), "leaderboard JSON")
    return 0
