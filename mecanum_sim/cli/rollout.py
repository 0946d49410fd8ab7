"""``mecanum-sim rollout``: one rollout, a Rerun recording, the paper's metrics."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path as FilePath

from mecanum_sim.cli.args import add_scenario_options, mpc_overrides, pose, positive, progress_enabled, q_range
from mecanum_sim.cli.report import finite_or_none, metrics_table, write_json
from mecanum_sim.errors import ConfigError
from mecanum_sim.files import check_output_file

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    """Add the ``rollout`` command to the subparsers ``sub``."""
    r = sub.add_parser("rollout", help="run one rollout, write a Rerun recording, print the metrics", description="Run one rollout, write a Rerun .rrd recording and print the paper's metrics. With no options: Path I, ANFIS-MPC, mujoco backend, the paper's push.")
    add_scenario_options(r, single=True)
    r.add_argument("--controller", default="anfis-mpc", choices=["anfis-mpc", "mpc", "feedforward"], help="'anfis-mpc' (q picked by the ANFIS), 'mpc' (fixed q), 'feedforward' (open loop, no feedback) (default: anfis-mpc)")
    r.add_argument("--q", type=positive("q"), default=None, help="fixed weight ratio q = q_x/q_phi = q_y/q_phi for --controller mpc [-] (default: the path's, 25 on circle, 15 on infinity)")
    r.add_argument("--anfis", default=None, metavar="FILE", help="trained ANFIS JSON for anfis-mpc (default: models/anfis_<path>.json; the circle's for a CSV path)")
    r.add_argument("--q-range", type=q_range, default=None, metavar="LOW,HIGH", help="range the ANFIS output q is clipped to (default: the path's, 13,50 on circle, 9,15 on infinity, 13,50 for a CSV path)")
    r.add_argument("--initial-pose", type=pose, default=None, metavar="X,Y,PHI", help="start pose [m, m, rad] (default: the path's, [0,0,0] on circle, [1.1,0.6,0] on infinity, the first CSV row otherwise)")
    r.add_argument("--seed", type=int, default=0, help="seed passed to env.reset (the dynamics are deterministic) (default: 0)")
    r.add_argument("--out", default=None, metavar="FILE.rrd", help="recording file (default: out/rollout_<path>_<controller>_<backend>[_<variant>][_nopush].rrd, folder created)")
    r.add_argument("--no-record", action="store_true", help="do not write a recording")
    r.add_argument("--frame-rate", type=positive("frame rate"), default=30.0, help="rate the chassis and roller poses are recorded at [Hz], rounded to a multiple of the 2 ms physics step (default: 30)")
    r.add_argument("--metrics-json", default=None, metavar="FILE", help="also write the metrics (plus termination_reason, end_time_s) as JSON to FILE; '-' = stdout, the table then goes to stderr")
    r.set_defaults(run=run)


def _spec(args: argparse.Namespace):
    from mecanum_sim.disturbance import parse_disturbance
    from mecanum_sim.experiments import RolloutSpec

    disturbance = "paper" if args.disturbance.strip().lower() == "paper" else parse_disturbance(args.disturbance)
    if disturbance not in ("paper", None) and disturbance.time_s >= args.duration:
        raise ConfigError(f"the push at t = {disturbance.time_s:g} s is not within the {args.duration:g} s run; give a time < --duration")
    return RolloutSpec(
        path=args.path,
        controller=args.controller,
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
        frame_rate=None if args.no_record else args.frame_rate,
        initial_pose=args.initial_pose,
        mpc=mpc_overrides(args),
    )


def _default_recording(args: argparse.Namespace, env) -> FilePath:
    """``out/rollout_<path>_<controller>_<backend>[_<variant>][_mu<friction>][_nopush].rrd``, folder created."""
    stem = FilePath(args.path).stem if args.path.lower().endswith(".csv") else args.path
    parts = [stem, args.controller, args.backend]
    if args.variant != "default":
        parts.append(args.variant)
    if args.floor_friction is not None:
        parts.append(f"mu{args.floor_friction:g}")
    if env.disturbance is None:
        parts.append("nopush")
    out = FilePath("out") / ("rollout_" + "_".join(parts) + ".rrd")
    out.parent.mkdir(parents=True, exist_ok=True)
    return out


def _recorder(args: argparse.Namespace, env):
    if args.no_record:
        return None
    from mecanum_sim.recording import Recorder

    if args.out is None:
        return Recorder(_default_recording(args, env))
    out = check_output_file(args.out, "recording")
    if out.suffix != ".rrd":
        raise ConfigError(f"recording file must end in .rrd, got {args.out!r}")
    return Recorder(out)


def _notes(args: argparse.Namespace, env, say) -> None:
    """Tell the user where the run differs from what was asked (frame rate rounding, CSV time span)."""
    if env.frame_period is not None and abs(env.frame_period * args.frame_rate - 1.0) > 0.02:
        say(f"note: frames are recorded every {env.frame_period * 1e3:.0f} ms ({1.0 / env.frame_period:.1f} Hz), the nearest multiple of the physics step to --frame-rate {args.frame_rate:g}")
    if env.path.time_span is not None:
        first, last = env.path.time_span
        if first > 0:
            say(f"note: the path's CSV starts at t = {first:g} s; before that the reference holds its first pose")
        if last < args.duration:
            say(f"note: the path's CSV ends at t = {last:g} s; after that the reference holds its last pose (the run is {args.duration:g} s)")


def run(args: argparse.Namespace) -> int:
    """Run the ``rollout`` command; returns the exit code."""
    from mecanum_sim.experiments import make_controller, make_env
    from mecanum_sim.runner import run_episode

    spec = _spec(args)
    json_to_stdout = args.metrics_json == "-"
    if args.metrics_json and not json_to_stdout:
        check_output_file(args.metrics_json, "metrics JSON")
    # With the JSON on stdout, everything for people goes to stderr, so stdout parses.
    say = (lambda *a, **k: print(*a, file=sys.stderr, **k)) if json_to_stdout else print
    env = make_env(spec)
    controller = make_controller(spec, env)
    _notes(args, env, say)
    recorder = _recorder(args, env)
    if progress_enabled(args) and not json_to_stdout:
        print(f"rollout: {env.path.name}, {spec.label()}, {env.backend} backend, {spec.duration:g} s ...", flush=True)
    t0 = time.perf_counter()
    meta = {"spec": {k: v for k, v in vars(spec).items()}, "controller_label": spec.label(), "command": "mecanum-sim " + " ".join(sys.argv[1:])}
    result = run_episode(env, controller, recorder=recorder, seed=spec.seed, metadata=meta)
    wall = time.perf_counter() - t0
    metrics = finite_or_none(result.metrics.to_dict())
    say(f"path {env.path.name} | controller {spec.label()} | backend {env.backend} | {result.t[-1]:g} s simulated in {wall:.2f} s wall | end: {result.termination_reason}")
    if result.termination_reason != "duration":
        say(f"WARNING: the episode ended early at t = {result.t[-1]:g} s ({result.termination_reason}); the metrics cover only that part")
    if result.push is not None:
        how = f"peak force {result.push.peak_force_n:.0f} N" if result.push.peak_force_n > 0 else "applied as an instantaneous jump (kinematic backend)"
        say(f"push: {env.disturbance.describe()}, {how}")
    say(metrics_table(metrics))
    if recorder is not None:
        say(f"recording: {recorder.path}  (open with: rerun {recorder.path})")
    if args.metrics_json:
        write_json(args.metrics_json, {**metrics, "termination_reason": result.termination_reason, "end_time_s": float(result.t[-1])}, "metrics JSON")
    return 0
