"""Where ``mecanum-sim rollout`` puts a run: the recording file, a Rerun viewer, a video; each checked before the run.

:func:`add_output_options` adds the options and :func:`check_outputs` checks
every target before any work (one line and exit 2 on a bad one);
:func:`live_viewer` opens the viewer of ``--connect`` / ``--serve`` before the
run (and closes it after), :func:`recorder` makes the run's recorder and
:func:`write_video_of` its video.
"""

from __future__ import annotations

import argparse
import importlib
import math
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path as FilePath

from mecanum_sim.cli.args import file_name, port, positive
from mecanum_sim.errors import ConfigError, RecordingError
from mecanum_sim.io.files import check_output_file, protect_files
from mecanum_sim.io.recording_live import DEFAULT_CONNECT_URL, DEFAULT_SERVE_PORT, DEFAULT_WEB_PORT

__all__ = [
    "add_output_options",
    "check_outputs",
    "frame_rate",
    "inputs",
    "keep_serving",
    "live_viewer",
    "recorder",
    "records",
    "write_video_of",
]

#: Most video frames per second: a video samples the body frames at this rate at most.
MAX_VIDEO_FPS = 120.0


def add_output_options(r: argparse.ArgumentParser) -> None:
    """The recording, streaming and video options of ``rollout``."""
    r.add_argument(
        "--out",
        type=file_name,
        default=None,
        metavar="FILE.rrd",
        help="recording file (default: out/rollout_<path>_<controller>_<backend>[_<variant>][_mu<friction>][_nopush or "
        "_push<m>m-at<t>s] plus a tag per other option that differs from its default, e.g. _q30_dur12s .rrd; "
        "folder created)",
    )
    r.add_argument(
        "--no-record", action="store_true", help="do not write a recording file (--connect / --serve still stream one)"
    )
    _add_live_options(r)
    r.add_argument(
        "--frame-rate",
        type=positive("frame rate"),
        default=30.0,
        help="rate the chassis and roller poses are recorded at [Hz], rounded to a multiple of the physics step (2 ms; "
        "4 ms with --variant fast) (default: 30)",
    )
    r.add_argument(
        "--video",
        type=file_name,
        default=None,
        metavar="FILE.mp4",
        help="also write an H.264 video of the run as env.render() draws it (camera following the chassis, reference "
        "path drawn); "
        "needs pip install 'mecanum-sim[video]' and headless OpenGL (EGL or OSMesa)",
    )
    r.add_argument(
        "--video-fps",
        type=positive("video fps"),
        default=10.0,
        metavar="HZ",
        help=f"frames per second of --video, at most {MAX_VIDEO_FPS:g} (default: 10)",
    )


def inputs(args: argparse.Namespace) -> dict[str, str | None]:
    """The files a rollout reads: a CSV ``--path``, the ANFIS file, ``--params`` and ``--sensors``."""
    from mecanum_sim.runs.factories import default_anfis_file

    csv = args.path if args.path.lower().endswith(".csv") or FilePath(args.path).is_file() else None
    anfis = args.anfis
    if anfis is None and args.controller == "anfis-mpc":
        anfis = str(default_anfis_file(args.path))
    return {
        "--path": csv,
        "--anfis" if args.anfis else "the default ANFIS file": anfis,
        "--params": getattr(args, "params", None),
        "--sensors": getattr(args, "sensors", None),
    }


def _add_live_options(r: argparse.ArgumentParser) -> None:
    """``--connect``, ``--serve`` and ``--web-port``: a Rerun viewer of the run."""
    live = r.add_mutually_exclusive_group()
    live.add_argument(
        "--connect",
        nargs="?",
        const=DEFAULT_CONNECT_URL,
        default=None,
        metavar="URL",
        help="also stream the recording to a running Rerun viewer (start one with `rerun`) at URL (default URL: "
        f"{DEFAULT_CONNECT_URL})",
    )
    live.add_argument(
        "--serve",
        nargs="?",
        type=port,
        const=DEFAULT_SERVE_PORT,
        default=None,
        metavar="PORT",
        help=f"also serve the recording: a gRPC server on 127.0.0.1:PORT (default {DEFAULT_SERVE_PORT}; `rerun "
        "--connect` to it) "
        "and a web viewer on --web-port; after the run it keeps serving until Ctrl-C (exit code 0)",
    )
    r.add_argument(
        "--web-port",
        type=port,
        default=DEFAULT_WEB_PORT,
        metavar="PORT",
        help=f"port of the web viewer of --serve (default: {DEFAULT_WEB_PORT})",
    )


def records(args: argparse.Namespace) -> bool:
    """Whether the run is recorded: into a file, or streamed to a viewer."""
    return args.seeds == 1 and (not args.no_record or args.connect is not None or args.serve is not None)


def frame_rate(args: argparse.Namespace) -> float | None:
    """The body-frame rate the env samples at [Hz]: the recording's, raised to the video's; None for neither."""
    rates = [args.frame_rate] if records(args) else []
    if args.video is not None:
        rates.append(args.video_fps)
    return max(rates) if rates else None


def check_outputs(args: argparse.Namespace) -> None:
    """Refuse, before any work, outputs that cannot be written or do not fit the options.

    Raises:
        ConfigError: An output on an input or on another output, an option the run would ignore,
            ``--seeds N > 1`` with an output of one rollout, or a bad ``--video-fps``.
        RecordingError: The video file or extra, or no headless OpenGL for the video.
    """
    _refuse_ignored(args)
    protect_files({"--out": args.out, "--metrics-json": args.metrics_json, "--video": args.video}, inputs(args))
    single = {"--out": args.out, "--connect": args.connect, "--serve": args.serve, "--video": args.video}
    given = [option for option, value in single.items() if value is not None]
    if args.seeds > 1 and given:
        joined = ", ".join(given)
        raise ConfigError(
            f"{joined} {'is' if len(given) == 1 else 'are'} for one rollout; with --seeds {args.seeds} the output is "
            f"the summary (drop {joined} or use --seeds 1)"
        )
    if args.video is None:
        return
    if not (math.isfinite(args.video_fps) and args.video_fps <= MAX_VIDEO_FPS):
        raise ConfigError(f"--video-fps must be in (0, {MAX_VIDEO_FPS:g}] Hz, got {args.video_fps:g}")
    from mecanum_sim.io.gl_backend import select_gl_backend
    from mecanum_sim.io.video import check_video_file, require_video_extra

    check_video_file(args.video)
    require_video_extra()
    select_gl_backend()


def _refuse_ignored(args: argparse.Namespace) -> None:
    """Refuse options this rollout would ignore: ``--out`` with ``--no-record``, engine options of one rollout."""
    from mecanum_sim.cli.args import check_engine_options

    if args.no_record and args.out is not None:
        raise ConfigError(f"--out {args.out!r} names a recording and --no-record asks for none; drop one of them")
    if args.seeds == 1:
        given = [
            o
            for o, v in (
                ("--engine", args.engine != "local"),
                ("--ray-address", args.ray_address is not None),
                ("--workers", args.workers is not None),
            )
            if v
        ]
        if given:
            verb = "applies" if len(given) == 1 else "apply"
            raise ConfigError(
                f"{', '.join(given)} {verb} to the runs of --seeds N > 1; a single rollout runs in this process "
                "(drop it or give --seeds N)"
            )
    check_engine_options(args)


def _default_recording(args: argparse.Namespace, env) -> FilePath:
    """``out/rollout_<path>_<controller>_<backend>`` plus a tag for everything that makes this scenario differ.

    Two runs that differ in any option but the frame rate get different names
    (a CSV path and an ANFIS file count by their file names), so a default
    recording is not overwritten by another scenario's.
    """
    from mecanum_sim.runs.experiments import RolloutSpec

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
        ("params-", args.params, lambda f: FilePath(f).stem),
        ("start", args.initial_pose, lambda p: ",".join(f"{v:g}" for v in p)),
        ("dur", None if args.duration == RolloutSpec.duration else args.duration, lambda d: f"{d:g}s"),
        ("T", None if args.control_period == RolloutSpec.control_period else args.control_period, lambda t: f"{t:g}s"),
        ("Np", args.horizon, str),
        ("Nc", args.control_horizon, str),
        ("seed", None if args.seed == RolloutSpec.seed else args.seed, str),
        ("rand", None if args.randomization == RolloutSpec.randomization else args.randomization, str),
    )
    parts += [f"{tag}{show(value)}" for tag, value, show in tags if value is not None]
    return FilePath("out") / ("rollout_" + "_".join(parts) + ".rrd")


def _push_tags(env) -> list[str]:
    """``[]`` for the path's paper push, ``["nopush"]`` without one, else the push's size, time and direction."""
    from mecanum_sim.physics.disturbance import Disturbance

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


@contextmanager
def live_viewer(args: argparse.Namespace, say) -> Iterator[object]:
    """The viewer of ``--connect`` / ``--serve`` (opened before the run, closed after), or None."""
    if args.connect is None and args.serve is None:
        yield None
        return
    from mecanum_sim.io.recording_live import LiveViewer

    live = LiveViewer.connect(args.connect) if args.connect is not None else LiveViewer.serve(args.serve, args.web_port)
    try:
        if args.serve is not None:
            say(
                f"serving the recording at {live.url} (`rerun --connect {live.url}`, or open {live.web_url} in a "
                "browser)"
            )
        yield live
    finally:
        live.close()


def keep_serving(live, say) -> None:
    """Block until Ctrl-C or SIGTERM: a served recording disappears with this process."""
    say(f"serving until Ctrl-C: {live.web_url}")
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        say("stopped serving")


def recorder(args: argparse.Namespace, env, live):
    """The run's recorder (file and / or viewer; the file checked, its folder created) and its file, or (None, None).

    Raises:
        ConfigError: Two outputs name one file, or the file cannot be written.
    """
    target = _recording_target(args, env)
    outputs = {"--out" if args.out else "the default recording": target, "--metrics-json": args.metrics_json}
    protect_files({**outputs, "--video": args.video}, inputs(args))
    if target is None and live is None:
        return None, None
    if target is not None:
        target.parent.mkdir(parents=True, exist_ok=True)
        if target.suffix != ".rrd":
            raise RecordingError(f"Recording file {str(target)!r} must end in .rrd.")
        check_output_file(target, "recording", RecordingError)  # before the run, as the Recorder would
    return _DeferredRecorder(target, live), target


class _DeferredRecorder:
    """A recorder whose Rerun import runs on a thread while the physics runs (MuJoCo releases the GIL in mj_step).

    :meth:`record` waits for the import and writes as ``Recorder`` does.
    """

    def __init__(self, target, live) -> None:
        self.target, self.live = target, live
        self._imported = threading.Thread(
            target=importlib.import_module, args=("mecanum_sim.io.recording",), daemon=True
        )
        self._imported.start()

    def record(self, result, model):
        self._imported.join()
        from mecanum_sim.io.recording import Recorder

        return Recorder(self.target, live=self.live).record(result, model)


def write_video_of(args: argparse.Namespace, env, result, say) -> None:
    """Render the run's body frames at ``--video-fps`` and write ``--video`` (if given)."""
    if args.video is None:
        return
    from mecanum_sim.io.rollout_video import write_result_video

    t0 = time.perf_counter()
    count = write_result_video(args.video, env, result, args.video_fps, top_down=getattr(args, "video_top_down", False))
    say(f"video: {args.video} ({count} frames at {args.video_fps:g} fps, rendered in {time.perf_counter() - t0:.1f} s)")
