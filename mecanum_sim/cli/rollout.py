"""``mecanum-sim rollout``: one rollout, a Rerun recording (file and / or viewer), a video, the paper's metrics.

With ``--seeds N`` the scenario runs for N seeds and the spread of every
metric is printed instead (:mod:`mecanum_sim.cli.seeds`); the outputs are
chosen and checked in :mod:`mecanum_sim.cli.outputs`. A rollout ended by a
physics fault exits with code 3 after writing its outputs.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
import time
import warnings
from contextlib import nullcontext

from mecanum_sim.cli import outputs
from mecanum_sim.cli.args import (
    EXIT_CODES,
    EXIT_PHYSICS_FAULT,
    add_engine_options,
    add_scenario_options,
    add_sensing_options,
    count,
    file_name,
    mpc_overrides,
    pose,
    positive,
    progress_enabled,
    q_range,
    seed,
    sensing_fields,
)
from mecanum_sim.cli.limits import check_scenario_size
from mecanum_sim.cli.outputs import add_output_options, check_outputs, frame_rate, keep_serving, live_viewer
from mecanum_sim.cli.report import finite_or_none, metrics_table, say_error, stdout_to_stderr, write_json
from mecanum_sim.cli.seeds import run_seeds
from mecanum_sim.io.files import check_output_file
from mecanum_sim.runs.experiments import CONTROLLERS

__all__ = ["MAX_SEEDS", "add_parser", "run"]

#: Most seeds of one ``--seeds`` summary (every run's result is kept until the summary).
MAX_SEEDS = 1000


def add_parser(sub) -> None:
    """Add the ``rollout`` command to the subparsers ``sub``."""
    r = sub.add_parser(
        "rollout",
        help="run one rollout (or one scenario over seeds), write a Rerun recording, print the metrics",
        description=textwrap.fill(
            "Run one rollout, write a Rerun .rrd recording and print the paper's metrics; with --seeds N, run the "
            "scenario for N seeds and print each metric's mean +- sd and 95 % CI. With no options: Path I, "
            "ANFIS-MPC, mujoco backend, the paper's push.",
            79,
        ),
        epilog=EXIT_CODES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_scenario_options(r, single=True)
    _add_controller_options(r)
    add_sensing_options(r)
    r.add_argument(
        "--initial-pose",
        type=pose,
        default=None,
        metavar="X,Y,PHI",
        help="start pose [m, m, rad] (default: the path's, [0,0,0] on circle, [1.1,0.6,0] on infinity, "
        "the first CSV row otherwise)",
    )
    r.add_argument(
        "--randomization",
        default="default",
        choices=["default", "none", "physical"],
        help="what the seed draws: 'default' = a small start-pose noise (+-2 mm, +-2 mrad), 'none' = the paper's "
        "exact start, the same for every seed, 'physical' = the start noise plus floor friction, payload and push "
        "direction (default: default)",
    )
    _add_seed_options(r)
    add_engine_options(r, "runs of --seeds N")
    add_output_options(r)
    r.add_argument(
        "--video-top-down",
        action="store_true",
        help="film --video from straight above the chassis instead of the scene's oblique view",
    )
    r.add_argument(
        "--metrics-json",
        type=file_name,
        default=None,
        metavar="FILE",
        help="also write the metrics (plus termination_reason, end_time_s; with --seeds, every run and the "
        "summary) as JSON to FILE; '-' = stdout, the table then goes to stderr",
    )
    r.set_defaults(run=run)


def _add_seed_options(r: argparse.ArgumentParser) -> None:
    r.add_argument(
        "--seed",
        type=seed,
        default=0,
        help="seed passed to env.reset (it draws the scenario), an integer >= 0 (default: 0)",
    )
    r.add_argument(
        "--seeds",
        type=count("seed count", MAX_SEEDS),
        default=1,
        metavar="N",
        help="run seeds SEED..SEED+N-1 and print each metric's mean +- sd and 95 %% bootstrap CI instead of one "
        f"run's metrics; no recording (at most {MAX_SEEDS}; default: 1)",
    )


def _add_controller_options(r: argparse.ArgumentParser) -> None:
    r.add_argument(
        "--controller",
        default=None,
        choices=CONTROLLERS.names(),
        help="; ".join(f"'{n}': {CONTROLLERS.entry(n).description}" for n in CONTROLLERS)
        + " (default: anfis-mpc, or the controller of --params)",
    )
    r.add_argument(
        "--params",
        type=file_name,
        default=None,
        metavar="FILE",
        help="the controller's parameters from a parameter file of `mecanum-sim tune` (it names its controller)",
    )
    r.add_argument(
        "--q",
        type=positive("q"),
        default=None,
        help="fixed weight ratio q = q_x/q_phi = q_y/q_phi for --controller mpc [-] (default: the path's, 25 on "
        "circle, 15 on infinity)",
    )
    r.add_argument(
        "--anfis",
        type=file_name,
        default=None,
        metavar="FILE",
        help="trained ANFIS JSON for anfis-mpc (default: models/anfis_<path>.json; the circle's for a CSV path)",
    )
    r.add_argument(
        "--q-range",
        type=q_range,
        default=None,
        metavar="LOW,HIGH",
        help="range the ANFIS output q is clipped to (default: the path's, 13,50 on circle, 9,15 on infinity, "
        "13,50 for a CSV path)",
    )


def _spec(args: argparse.Namespace):
    from mecanum_sim.physics.disturbance import parse_disturbance
    from mecanum_sim.runs.experiments import RolloutSpec
    from mecanum_sim.runs.params import controller_and_params

    disturbance = "paper" if args.disturbance.strip().lower() == "paper" else parse_disturbance(args.disturbance)
    args.controller, params = controller_and_params(args.controller, args.params, "anfis-mpc")
    return RolloutSpec(
        path=args.path,
        controller=args.controller,
        params=params,
        q=args.q,
        anfis=args.anfis,
        q_range=args.q_range,
        backend=args.backend,
        variant=args.variant,
        floor_friction=args.floor_friction,
        disturbance=disturbance,
        duration=args.duration,
        control_period=args.control_period,
        seed=args.seed,
        frame_rate=frame_rate(args),
        initial_pose=args.initial_pose,
        mpc=mpc_overrides(args),
        randomization=args.randomization,
        **sensing_fields(args),
    )


def _notes(args: argparse.Namespace, spec, env, say) -> None:
    """Tell the user where the run differs from what was asked (frame rate rounding, CSV time span)."""
    if env.frame_period is not None and abs(env.frame_period * spec.frame_rate - 1.0) > 0.02:
        asked = "--frame-rate" if spec.frame_rate == args.frame_rate else "--video-fps"
        say(
            f"note: frames are recorded every {env.frame_period * 1e3:.0f} ms ({1.0 / env.frame_period:.1f} Hz), "
            f"the nearest multiple of the physics step to {asked} {spec.frame_rate:g}"
        )
    if spec.disturbance == "paper" and env.disturbance is None and env.path.default_disturbance_m:
        say(f"note: no push: the paper's push at t = 10 s is past the {args.duration:g} s episode")
    if env.path.time_span is not None:
        first, last = env.path.time_span
        if first > 0:
            say(f"note: the path's CSV starts at t = {first:g} s; before that the reference holds its first pose")
        if last < args.duration:
            say(
                f"note: the path's CSV ends at t = {last:g} s; after that the reference holds its last pose "
                f"(the run is {args.duration:g} s)"
            )


def run(args: argparse.Namespace) -> int:
    """Run the ``rollout`` command; returns the exit code."""
    spec = _spec(args)
    check_scenario_size(args, spec.frame_rate)
    check_outputs(args)
    json_to_stdout = args.metrics_json == "-"
    if args.metrics_json and not json_to_stdout:
        check_output_file(args.metrics_json, "metrics JSON")
    # Everything for people goes to stderr with --metrics-json -, and so does whatever a library
    # writes to file descriptor 1 meanwhile (OSQP's C code does on a bad QP): stdout is the JSON only.
    say = (lambda *a, **k: print(*a, file=sys.stderr, **k)) if json_to_stdout else print
    if args.seeds > 1:
        with stdout_to_stderr() if json_to_stdout else nullcontext():  # the workers inherit file descriptor 1
            doc, code = run_seeds(args, spec, say)
        if args.metrics_json:
            write_json(args.metrics_json, doc, "metrics JSON")
        return code
    with live_viewer(args, say) as live:
        with stdout_to_stderr() if json_to_stdout else nullcontext():
            metrics, result = _run(args, spec, live, say)
        if args.metrics_json:
            end = {"termination_reason": result.termination_reason, "end_time_s": float(result.t[-1])}
            write_json(args.metrics_json, {**metrics, **end}, "metrics JSON")
        if args.serve is not None:
            keep_serving(live, say)
    if result.termination_reason.startswith("physics_fault"):
        say_error(
            args.command,
            f"{result.termination_reason} at t = {result.t[-1]:g} s (seed {spec.seed}); "
            "the outputs cover the run up to it",
        )
        return EXIT_PHYSICS_FAULT
    return 0


def _run(args: argparse.Namespace, spec, live, say) -> tuple[dict, object]:
    """Build, check and run the rollout of ``spec``; ``say`` prints for people. Returns (metrics, result)."""
    from mecanum_sim.runs.experiments import make_controller, make_env
    from mecanum_sim.runs.runner import run_episode

    with warnings.catch_warnings(record=True) as caught:  # the env's notes (e.g. a duration cut) as notes
        warnings.simplefilter("always", UserWarning)
        env = make_env(spec)
    for w in caught:
        say(f"note: {w.message}")
    controller = make_controller(spec, env)
    recorder, target = outputs.recorder(args, env, live)
    _notes(args, spec, env, say)
    if progress_enabled(args) and args.metrics_json != "-":
        print(f"rollout: {env.path.name}, {spec.label()}, {env.backend} backend, {spec.duration:g} s ...", flush=True)
    t0 = time.perf_counter()
    meta = {
        "spec": {k: v for k, v in vars(spec).items()},
        "controller_label": spec.label(),
        "command": "mecanum-sim " + " ".join(sys.argv[1:]),
    }
    result = run_episode(env, controller, recorder=recorder, seed=spec.seed, metadata=meta)
    wall = time.perf_counter() - t0
    metrics = finite_or_none(result.all_metrics())
    _report(spec, env, result, wall, metrics, say)
    if target is not None:
        say(f"recording: {target}  (open with: rerun {target})")
    if args.connect is not None:
        say(f"recording streamed to the viewer at {live.url}")
    outputs.write_video_of(args, env, result, say)
    return metrics, result


def _report(spec, env, result, wall: float, metrics: dict, say) -> None:
    """The run's summary line, warnings, push, the true metrics and, beside them, what the robot believed."""
    from mecanum_sim.task.belief_metrics import BELIEF_METRIC_LABELS

    say(
        f"path {env.path.name} | controller {spec.label()} | backend {env.backend} | feedback {env.feedback} | "
        f"{result.t[-1]:g} s simulated in {wall:.2f} s wall | end: {result.termination_reason}"
    )
    if result.termination_reason != "duration":
        say(
            f"WARNING: the episode ended early at t = {result.t[-1]:g} s ({result.termination_reason}); "
            "the metrics cover only that part"
        )
    if result.push is not None:
        how = (
            f"peak force {result.push.peak_force_n:.0f} N"
            if result.push.peak_force_n > 0
            else "applied as an instantaneous jump (kinematic backend)"
        )
        say(f"push: {env.disturbance.describe()}, {how}")
    say(metrics_table({k: v for k, v in metrics.items() if k not in BELIEF_METRIC_LABELS}))
    if result.belief_metrics is not None:
        say(f"what the robot believed ({env.feedback} estimate; the true metrics above are what happened):")
        say(metrics_table({k: metrics[k] for k in BELIEF_METRIC_LABELS}, BELIEF_METRIC_LABELS))
