"""Argument helpers shared by the commands: the parser class, value types and common options.

A bad value is reported by argparse in one line with exit code 2 (see
:class:`Parser`); the types here say what was given and what is valid.
"""

from __future__ import annotations

import argparse
import math
import sys

import mecanum_sim.physics.backends  # noqa: F401  (registers the backends)
from mecanum_sim.registry import BACKENDS
from mecanum_sim_launch import EXIT_INTERRUPTED, EXIT_TERMINATED

__all__ = [
    "EXIT_CODES",
    "EXIT_INTERRUPTED",
    "EXIT_PHYSICS_FAULT",
    "EXIT_TERMINATED",
    "EXIT_USAGE",
    "EXIT_WORKER_DIED",
    "Parser",
    "check_engine_options",
    "count",
    "add_scenario_options",
    "add_sensing_options",
    "file_name",
    "mpc_overrides",
    "pose",
    "port",
    "positive",
    "progress_enabled",
    "q_range",
    "seed",
    "sensing_fields",
    "workers",
]

#: Exit code when a worker process died (killed, out of memory): one line naming the job.
EXIT_WORKER_DIED = 1
#: Exit code of a bad value or option.
EXIT_USAGE = 2
#: Exit code of a rollout that a physics fault ended (termination_reason "physics_fault: <kind>").
EXIT_PHYSICS_FAULT = 3

#: The exit codes, as ``--help`` shows them (README-ready).
EXIT_CODES = f"""exit codes:
  0    success (also a rollout that left the path: its metrics cover the part before;
       also --serve stopped with Ctrl-C after the run)
  {EXIT_WORKER_DIED}    a worker process died (killed, e.g. out of memory); one line naming the job and how to resume
  {EXIT_USAGE}    bad input: an option, a value or a file; one line on stderr, nothing written
  {EXIT_PHYSICS_FAULT}    a rollout ended in a physics fault (termination_reason "physics_fault: <kind>",
       said on stderr); its outputs are written and cover the run up to the fault
  {EXIT_INTERRUPTED}  interrupted (Ctrl-C); no partial output is left
  {EXIT_TERMINATED}  terminated (SIGTERM); no partial output is left"""


class Parser(argparse.ArgumentParser):
    """argparse that reports a bad option in one line (no usage dump) with exit code 2."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see --help)\n")


def positive(kind: str):
    """An argparse type: a finite number > 0, named ``kind`` in its error message."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{kind} must be a number, got {text!r}") from None
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"{kind} must be a positive number, got {text!r}")
        return value

    return parse


def count(kind: str, maximum: int, minimum: int = 1, why: str = ""):
    """An argparse type: an integer in [``minimum``, ``maximum``], named ``kind`` (and the bound's reason ``why``)."""
    valid = f"{kind} must be an integer in [{minimum}, {maximum}]" + (f" ({why})" if why else "")

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{valid}, got {text!r}") from None
        if not minimum <= value <= maximum:
            raise argparse.ArgumentTypeError(f"{valid}, got {text!r}")
        return value

    return parse


def workers(text: str) -> int:
    """An argparse type: a worker count in [1, the cores here], fewer when the available memory holds fewer."""
    from mecanum_sim.runs.engine.base import worker_limit

    most, why = worker_limit()
    return count("worker count", most, why=why)(text)


def q_range(text: str) -> tuple[float, float]:
    """An argparse type: ``LOW,HIGH`` with 0 < LOW <= HIGH [-]."""
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"q range must be 'LOW,HIGH' (e.g. '13,50'), got {text!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
        raise argparse.ArgumentTypeError(f"q range must satisfy 0 < LOW <= HIGH, got {text!r}")
    return lo, hi


def pose(text: str) -> tuple[float, float, float]:
    """An argparse type: a pose ``X,Y,PHI`` [m, m, rad], all finite."""
    try:
        x, y, phi = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"initial pose must be 'X,Y,PHI' [m, m, rad], got {text!r}") from None
    if not all(math.isfinite(v) for v in (x, y, phi)):
        raise argparse.ArgumentTypeError(f"initial pose must be finite, got {text!r}")
    return x, y, phi


def seed(text: str) -> int:
    """An argparse type: a seed, an integer >= 0 (what ``numpy.random.default_rng`` and Gymnasium accept)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"seed must be an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"seed must be an integer >= 0, got {text!r}")
    return value


def port(text: str) -> int:
    """An argparse type: a TCP port, an integer in [1, 65535]."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"port must be an integer in [1, 65535], got {text!r}") from None
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"port must be an integer in [1, 65535], got {text!r}")
    return value


def file_name(text: str) -> str:
    """An argparse type: a file or folder name, not empty (an empty name would silently mean 'none')."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"must be a file name, got {text!r}")
    return text


def _add_rollout_scenario_options(p: argparse.ArgumentParser) -> None:
    """The scenario options of one rollout: path, backend, push."""
    p.add_argument(
        "--path",
        default="circle",
        help="reference: 'circle' (paper Path I, Eq. 33), 'infinity' (Path II, Eq. 34) or a CSV file with columns "
        "t,x,y,phi [s, m, m, rad] (default: circle)",
    )
    p.add_argument(
        "--backend",
        default="mujoco",
        choices=BACKENDS.names(),
        help="; ".join(f"'{n}': {BACKENDS.entry(n).description}" for n in BACKENDS) + " (default: mujoco)",
    )
    p.add_argument(
        "--disturbance",
        default="paper",
        help="push of the chassis: 'paper' (0.2 m on circle, 0.1 m on infinity, in +X at t = 10 s; none on a CSV "
        "path), 'none', "
        "metres in +X at 10 s (e.g. 0.3), or 'METRES,TIME[,DX,DY]' (direction DX,DY in the world frame) (default: "
        "paper)",
    )


def add_scenario_options(p: argparse.ArgumentParser, *, single: bool) -> None:
    """The options that define the simulated scenario; ``single``: those of one rollout too (path, backend, push)."""
    if single:
        _add_rollout_scenario_options(p)
    p.add_argument(
        "--variant",
        default="default",
        help="model variant: 'default' (10 rollers per wheel, 2 ms step, floor friction 1.0), 'low_friction' (the same "
        "on a 0.3 floor) or 'fast' (8 rollers, 4 ms step: cheaper for sweeps and training; its tracking "
        "numbers differ from the default's, see models/README.md) (default: default)",
    )
    p.add_argument(
        "--floor-friction",
        type=positive("floor friction"),
        default=None,
        help="override the floor's sliding friction coefficient [-] (default: the variant's)",
    )
    p.add_argument(
        "--duration",
        type=positive("duration"),
        default=30.0,
        help="simulated time [s], a whole number of control periods (default: 30, the paper's)",
    )
    p.add_argument(
        "--control-period",
        type=positive("control period"),
        default=0.5,
        help="MPC sampling period T [s], a multiple of the physics step (2 ms; 4 ms with --variant fast, which refuses "
        "e.g. 0.25) (default: 0.5, the paper's)",
    )
    p.add_argument(
        "--horizon",
        type=int,
        default=None,
        metavar="N_P",
        help="MPC prediction horizon N_p [control periods] (default: 15)",
    )
    p.add_argument(
        "--control-horizon",
        type=int,
        default=None,
        metavar="N_C",
        help="MPC control horizon N_c [control periods], < N_p (default: 2)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress output (also off when stdout is not a terminal)")


def mpc_overrides(args: argparse.Namespace) -> dict:
    """The :class:`controllers.MPCConfig` fields the user set (horizons)."""
    out = {}
    if args.horizon is not None:
        out["prediction_horizon"] = args.horizon
    if args.control_horizon is not None:
        out["control_horizon"] = args.control_horizon
    return out


def progress_enabled(args: argparse.Namespace) -> bool:
    """Progress lines only for a person: not with ``--quiet``, not when stdout is not a terminal."""
    return not args.quiet and sys.stdout.isatty()


def add_engine_options(p: argparse.ArgumentParser, runs: str) -> None:
    """``--engine``, ``--ray-address`` and ``--workers``: where the command's ``runs`` (e.g. "rollouts") run."""
    from mecanum_sim.runs.engine import ENGINES

    p.add_argument(
        "--engine",
        choices=tuple(ENGINES),
        default="local",
        help=f"where the {runs} run: 'local' process pool (default), 'ray' (pip install 'mecanum-sim[ray]'), 'serial'",
    )
    p.add_argument(
        "--ray-address",
        default=None,
        metavar="auto|HOST:PORT",
        help="join this Ray cluster (--engine ray; default: start Ray locally)",
    )
    p.add_argument(
        "--workers", type=workers, default=None, help=f"parallel {runs}, at most one per core (default: one per core)"
    )


def add_sensing_options(p: argparse.ArgumentParser) -> None:
    """``--feedback``, ``--sensors`` and ``--actuation-delay``: what the controller sees and when the wheels act."""
    from mecanum_sim.sensing import FEEDBACK_MODES

    p.add_argument(
        "--feedback",
        default="truth",
        choices=FEEDBACK_MODES,
        help="what the controller sees: 'truth' (the true pose), 'odometry' (wheel encoders), 'odometry_gyro' "
        "(encoders and the gyro's heading) or 'ekf' (encoders, gyro and late, noisy absolute fixes) "
        "(default: truth; docs/sensing.md)",
    )
    p.add_argument(
        "--sensors",
        type=file_name,
        default=None,
        metavar="FILE.json",
        help="sensor parameters as a JSON object of SensorSpec fields (missing ones keep the defaults); "
        "needs --feedback other than truth",
    )
    p.add_argument(
        "--actuation-delay",
        type=float,
        default=0.0,
        metavar="S",
        help="time from a command to the wheels [s], 0 to 0.1, a multiple of the physics step (default: 0)",
    )


def sensing_fields(args: argparse.Namespace) -> dict:
    """The RolloutSpec fields of the sensing options: ``feedback``, ``sensors`` (the file's fields) and the delay."""
    from mecanum_sim.sensing import SensorSpec
    from mecanum_sim.task.env_options import read_sensor_file

    sensors = None
    if args.sensors is not None:
        sensors = read_sensor_file(args.sensors)
        SensorSpec.from_dict(sensors).validate()  # the field names and ranges, before anything runs
    return {"feedback": args.feedback, "sensors": sensors, "actuation_delay": args.actuation_delay}


def check_engine_options(args: argparse.Namespace) -> None:
    """Refuse engine options that would be ignored: ``--ray-address`` off Ray, ``--workers`` with a cluster's CPUs."""
    from mecanum_sim.errors import ConfigError

    if args.ray_address is not None and args.engine != "ray":
        raise ConfigError(f"--ray-address applies to --engine ray (got --engine {args.engine}); drop it or use ray")
    if args.ray_address is not None and args.workers is not None:
        raise ConfigError(
            "--workers sets the CPUs of a Ray instance started here; with --ray-address the cluster's CPUs are "
            "used: drop --workers"
        )
