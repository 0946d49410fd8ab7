"""``mecanum-sim rollout``: one rollout, a Rerun recording, the paper's metrics."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path as FilePath

from mecanum_sim.cli.args import add_scenario_options, file_name, mpc_overrides, pose, port, positive, progress_enabled, q_range, refuse_same_files, seed
from mecanum_sim.cli.limits import check_scenario_size
from mecanum_sim.cli.report import finite_or_none, metrics_table, stdout_to_stderr, write_json
from mecanum_sim.errors import ConfigError
from mecanum_sim.files import check_output_file
from mecanum_sim.recording_live import DEFAULT_CONNECT_URL, DEFAULT_SERVE_PORT, DEFAULT_WEB_PORT

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    """Add the ``rollout`` command to the subparsers ``sub``."""
    r = sub.add_parser("rollout", help="run one rollout, write a Rerun recording, print the metrics", description="Run one rollout, write a Rerun .rrd recording and print the paper's metrics. With no options: Path I, ANFIS-MPC, mujoco backend, the paper's push.")
    add_scenario_options(r, single=True)
    r.add_argument("--controller", default="anfis-mpc", choices=["anfis-mpc", "mpc", "feedforward"], help="'anfis-mpc' (q picked by the ANFIS), 'mpc' (fixed q), 'feedforward' (open loop, no feedback) (default: anfis-mpc)")
    r.add_argument("--q", type=positive("q"), default=None, help="fixed weight ratio q = q_x/q_phi = q_y/q_phi for --controller mpc [-] (default: the path's, 25 on circle, 15 on infinity)")
    r.add_argument("--anfis", type=file_name, default=None, metavar="FILE", help="trained ANFIS JSON for anfis-mpc (default: models/anfis_<path>.json; the circle's for a CSV path)")
    r.add_argument("--q-range", type=q_range, default=None, metavar="LOW,HIGH", help="range the ANFIS output q is clipped to (default: the path's, 13,50 on circle, 9,15 on infinity, 13,50 for a CSV path)")
    r.add_argument("--initial-pose", type=pose, default=None, metavar="X,Y,PHI", help="start pose [m, m, rad] (default: the path's, [0,0,0] on circle, [1.1,0.6,0] on infinity, the first CSV row otherwise)")
    r.add_argument("--seed", type=seed, default=0, help="seed passed to env.reset, an integer >= 0 (the dynamics are deterministic) (default: 0)")
    r.add_argument("--out", type=file_name, default=None, metavar="FILE.rrd", help="recording file (default: out/rollout_<path>_<controller>_<backend>[_<variant>][_mu<friction>][_nopush or _push<m>m-at<t>s] plus a tag per other option that differs from its default, e.g. _q30_dur12s .rrd; folder created)")
    r.add_argument("--no-record", action="store_true", help="do not write a recording file (--connect / --serve still stream one)")
    live = r.add_mutually_exclusive_group()
    live.add_argument("--connect", nargs="?", const=DEFAULT_CONNECT_URL, default=None, metavar="URL",
                      help=f"also stream the recording to a running Rerun viewer (start one with `rerun`) at URL (default URL: {DEFAULT_CONNECT_URL})")
    live.add_argument("--serve", nargs="?", type=port, const=DEFAULT_SERVE_PORT, default=None, metavar="PORT",
                      help=f"also serve the recording: a gRPC server on 127.0.0.1:PORT (default {DEFAULT_SERVE_PORT}; `rerun --connect` to it) "
                      "and a web viewer on --web-port; after the run it keeps serving until Ctrl-C (exit code 0)")
    r.add_argument("--web-port", type=port, default=DEFAULT_WEB_PORT, metavar="PORT", help=f"port of the web viewer of --serve (default: {DEFAULT_WEB_PORT})")
    r.add_argument("--frame-rate", type=positive("frame rate"), default=30.0, help="rate the chassis and roller poses are recorded at [Hz], rounded to a multiple of the 2 ms physics step (default: 30)")
    r.add_argument("--metrics-json", type=file_name, default=None, metavar="FILE", help="also write the metrics (plus termination_reason, end_time_s) as JSON to FILE; '-' = stdout, the table then goes to stderr")
    r.set_defaults(run=run)


def _spec(args: argparse.Namespace):
    from mecanum_sim.disturbance import parse_disturbance
    from mecanum_sim.experiments import RolloutSpec

    disturbance = "paper" if args.disturbance.strip().lower() == "paper" else parse_disturbance(args.disturbance)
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
        frame_rate=args.frame_rate if _records(args) else None,
        initial_pose=args.initial_pose,
        mpc=mpc_overrides(args),
    )


def _default_recording(args: argparse.Namespace, env) -> FilePath:
    """``out/rollout_<path>_<controller>_<backend>`` plus a tag for everything that makes this scenario differ.

    Two runs that differ in any option but the frame rate get different names
    (a CSV path and an ANFIS file count by their file names), so a default
    recording is not overwritten by another scenario's.
    """
    from mecanum_sim.experiments import RolloutSpec

    stem = FilePath(args.path).stem if args.path.lower().endswith(".csv") else args.path
    parts = [stem, args.controller, args.backend]
    if args.variant != "default":
        parts.append(args.variant)
    if args.floor_friction is not None:
        parts.append(f"mu{args.floor_friction:g}")
    parts += _push_tags(env)
    tags = (
        ("q", args.q, lambda q: f"{q:g}"),
        ("qrange", args.q_range, lambda r: f"{r[0]:g}-{r[1]:g}"),
        ("anfis-", args.anfis, lambda f: FilePath(f).stem),
        ("start", args.initial_pose, lambda p: ",".join(f"{v:g}" for v in p)),
        ("dur", None if args.duration == RolloutSpec.duration else args.duration, lambda d: f"{d:g}s"),
        ("T", None if args.control_period == RolloutSpec.control_period else args.control_period, lambda t: f"{t:g}s"),
        ("Np", args.horizon, str),
        ("Nc", args.control_horizon, str),
        ("seed", None if args.seed == RolloutSpec.seed else args.seed, str),
    )
    parts += [f"{tag}{show(value)}" for tag, value, show in tags if value is not None]
    return FilePath("out") / ("rollout_" + "_".join(parts) + ".rrd")


def _push_tags(env) -> list[str]:
    """``[]`` for the path's paper push, ``["nopush"]`` without one, else the push's size, time and direction."""
    from mecanum_sim.disturbance import Disturbance

    d = env.disturbance
    if d is None:
        return ["nopush"]
    paper_m = env.path.default_disturbance_m
    if paper_m and d == Disturbance(paper_m):
        return []
    dx, dy = d.direction
    direction = "" if (dx, dy) == (1.0, 0.0) else f"-dir{dx:.3g},{dy:.3g}"
    return [f"push{d.displacement_m:g}m-at{d.time_s:g}s{direction}"]


def _recording_target(args: argparse.Namespace, env) -> FilePath | None:
    """The recording file (checked, not yet created), or None with ``--no-record``."""
    if args.no_record:
        return None
    if args.out is None:
        return _default_recording(args, env)
    out = check_output_file(args.out, "recording")
    if out.suffix != ".rrd":
        raise ConfigError(f"recording file must end in .rrd, got {args.out!r}")
    return out


def _records(args: argparse.Namespace) -> bool:
    """Whether the run is recorded: into a file, or streamed to a viewer."""
    return not args.no_record or args.connect is not None or args.serve is not None


@contextmanager
def _live_viewer(args: argparse.Namespace, say) -> Iterator[object]:
    """The viewer of ``--connect`` / ``--serve`` (opened before the run: a bad address fails first), or None; closed after."""
    if args.connect is None and args.serve is None:
        yield None
        return
    from mecanum_sim.recording_live import LiveViewer

    live = LiveViewer.connect(args.connect) if args.connect is not None else LiveViewer.serve(args.serve, args.web_port)
    try:
        if args.serve is not None:
            say(f"serving the recording at {live.url} (`rerun --connect {live.url}`, or open {live.web_url} in a browser)")
        yield live
    finally:
        live.close()


def _keep_serving(live, say) -> None:
    """Block until Ctrl-C or SIGTERM: a served recording disappears with this process."""
    say(f"serving until Ctrl-C: {live.web_url}")
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        say("stopped serving")


def _recorder(target: FilePath | None, live):
    if target is None and live is None:
        return None
    from mecanum_sim.recording import Recorder

    if target is not None:
        target.parent.mkdir(parents=True, exist_ok=True)
    return Recorder(target, live=live)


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
    spec = _spec(args)
    check_scenario_size(args, spec.frame_rate)
    json_to_stdout = args.metrics_json == "-"
    if args.metrics_json and not json_to_stdout:
        check_output_file(args.metrics_json, "metrics JSON")
    # Everything for people goes to stderr with --metrics-json -, and so does whatever a library
    # writes to file descriptor 1 meanwhile (OSQP's C code does on a bad QP): stdout is the JSON only.
    say = (lambda *a, **k: print(*a, file=sys.stderr, **k)) if json_to_stdout else print
    with _live_viewer(args, say) as live:
        if json_to_stdout:
            with stdout_to_stderr():
                metrics, result = _run(args, spec, live, say)
        else:
            metrics, result = _run(args, spec, live, say)
        if args.metrics_json:
            write_json(args.metrics_json, {**metrics, "termination_reason": result.termination_reason, "end_time_s": float(result.t[-1])}, "metrics JSON")
        if args.serve is not None:
            _keep_serving(live, say)
    return 0


def _run(args: argparse.Namespace, spec, live, say) -> tuple[dict, object]:
    """Build, check and run the rollout of ``spec``; ``say`` prints for people. Returns (metrics, result)."""
    from mecanum_sim.experiments import make_controller, make_env
    from mecanum_sim.runner import run_episode

    env = make_env(spec)
    controller = make_controller(spec, env)
    target = _recording_target(args, env)
    refuse_same_files({"--out" if args.out else "the default recording": target, "--metrics-json": args.metrics_json})
    recorder = _recorder(target, live)
    _notes(args, env, say)
    if progress_enabled(args) and args.metrics_json != "-":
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
    if target is not None:
        say(f"recording: {target}  (open with: rerun {target})")
    if args.connect is not None:
        say(f"recording streamed to the viewer at {live.url}")
    return metrics, result
