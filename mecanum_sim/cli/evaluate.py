"""``mecanum-sim evaluate``: score controllers and policies on the task suite and write a leaderboard."""

from __future__ import annotations

import argparse
import math
import time

from mecanum_sim.cli.args import add_engine_options, file_name, progress_enabled, refuse_same_files
from mecanum_sim.cli.report import write_json, write_text
from mecanum_sim.errors import ConfigError
from mecanum_sim.io.files import check_output_file

__all__ = ["add_parser", "leaderboard_markdown", "run"]


def add_parser(sub) -> None:
    """Add the ``evaluate`` command to the subparsers ``sub``."""
    e = sub.add_parser(
        "evaluate",
        help="score controllers or policies on the task suite over N seeds: leaderboard as Markdown and JSON",
        description=(
            "Run every AGENT on every task for N seeds on the rollout engine and print a leaderboard: per task the "
            "mean [95 % BCa CI] of the return, success rate, dl peak and RMS [cm], dphi peak [0.01 rad] (after the "
            "first quarter of each episode) and the controller time. AGENT: a registered controller (mpc, anfis-mpc, "
            "pid, fuzzy-pid, preview, feedforward, zero), 'CONTROLLER@FILE' (with a parameter file of `mecanum-sim tune`), "
            "'package.module:factory' (factory(env) -> controller), 'policy:package.module:function' "
            "(obs -> action) or 'sb3:model.zip' (stable-baselines3, pip install 'mecanum-sim[rl]')."
        ),
    )
    e.add_argument("agents", nargs="+", metavar="AGENT", help="controllers or policies to score")
    e.add_argument(
        "--tasks",
        default="benchmarking",
        help="'benchmarking' (the MuJoCo tasks, default), 'all', 'kinematic' or comma-separated task names / ids",
    )
    e.add_argument(
        "--seeds", type=int, default=5, metavar="N", help="episodes per agent and task, seeds 0..N-1 (default: 5)"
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


def leaderboard_markdown(rows) -> str:
    """The leaderboard rows as a Markdown table."""
    lines = [
        "| task | agent | N | return | success | dl peak [cm] | dl RMS [cm] | dphi peak [0.01 rad] | controller [ms] | ended early |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in sorted(rows, key=lambda r: (r.task, -r.summaries["return"].mean)):
        s = r.summaries
        lines.append(
            f"| {r.task} | {r.agent} | {r.n} | {_cell(s['return'])} | {_cell(s['success'], True)} | {_cell(s['dl_peak'])} | "
            f"{_cell(s['dl_rms'])} | {_cell(s['dphi_peak'])} | {s['controller_time_ms_mean'].mean:.3g} | {r.failures} |"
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
                **{
                    m: {"mean": plain(s.mean), "sd": plain(s.sd), "ci": [plain(s.ci.low), plain(s.ci.high)]}
                    for m, s in r.summaries.items()
                },
            }
            for r in rows
        ],
    }


def run(args: argparse.Namespace) -> int:
    """Run the ``evaluate`` command; returns the exit code."""
    import gymnasium as gym

    from mecanum_sim.runs.engine import make_engine
    from mecanum_sim.runs.evaluate import EvalJob, evaluate_episode, leaderboard, make_agent, resolve_tasks
    from mecanum_sim.task.suite import task

    if not 1 <= args.seeds <= 10_000:
        raise ConfigError(f"--seeds must be an integer in [1, 10000], got {args.seeds}")
    refuse_same_files({"--json": args.json, "--markdown": args.markdown})
    for file in (args.json, args.markdown):
        if file:
            check_output_file(file, "output")
    tasks = resolve_tasks(args.tasks)
    probe = gym.make(task(tasks[0]).env_id).unwrapped
    for agent in args.agents:  # every agent is resolved once before anything runs
        make_agent(agent, probe)
    jobs = [EvalJob(t, a, s, args.record) for a in args.agents for t in tasks for s in range(args.seeds)]
    start = time.perf_counter()
    with make_engine(args.engine, workers=args.workers, address=args.ray_address) as engine:
        results = engine.map(
            evaluate_episode, jobs, progress=progress_enabled(args) and not args.quiet, desc="episodes"
        )
    rows = leaderboard(jobs, results)
    wall = time.perf_counter() - start
    table = leaderboard_markdown(rows)
    print(table)
    print(
        f"{len(jobs)} episodes in {wall:.1f} s wall ({args.engine} engine); metrics after the first quarter of each episode"
    )
    if args.markdown:
        write_text(args.markdown, table + "\n", "leaderboard")
    if args.json:
        write_json(args.json, _document(rows, wall, args.engine), "leaderboard JSON")
    return 0
