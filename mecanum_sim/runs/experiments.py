"""One rollout described by plain values, the paper's published numbers, and the comparison of Tables 4-11.

A :class:`RolloutSpec` holds everything that defines a rollout (path,
controller, backend, disturbance, ...) as plain, picklable values, so the CLI,
the comparison and the benchmarks build envs and controllers the same way and
can farm rollouts out to worker processes.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path as FilePath
from typing import Any

import numpy as np

from mecanum_sim.errors import ConfigError
from mecanum_sim.physics.disturbance import check_push_fits
from mecanum_sim.sensing import FEEDBACK_MODES

__all__ = [
    "check_push_completes",
    "rescore",
    "run_specs",
    "fixed_q_sweep",
    "CONTROLLERS",
    "PAPER_RESULTS",
    "RolloutSpec",
    "make_env",
    "make_controller",
    "run_spec",
    "paper_cases",
]

import mecanum_sim.runs.factories  # noqa: E402,F401  (registers the project's controllers)
from mecanum_sim.registry import CONTROLLERS  # noqa: E402

#: The paper's Tables 4-11 (dl in cm, dphi in 0.01 rad, "after stabilization"):
#: (path, with disturbance) -> controller -> metric -> value (None: not given).
PAPER_RESULTS: dict[tuple[str, bool], dict[str, dict[str, float | None]]] = {
    ("circle", False): {  # Tables 4, 5
        "mpc": {"dl_peak": 6.887, "dphi_peak": 5.737, "dl_peak_to_peak": 11.199, "dphi_peak_to_peak": 7.802},
        "anfis-mpc": {"dl_peak": 2.826, "dphi_peak": 1.555, "dl_peak_to_peak": 3.6357, "dphi_peak_to_peak": 3.014},
    },
    ("circle", True): {  # Tables 6, 7
        "mpc": {"dl_peak": 6.712, "dphi_peak": 5.670, "dl_peak_to_peak": 10.938, "dphi_peak_to_peak": 7.693},
        "anfis-mpc": {"dl_peak": 2.841, "dphi_peak": 1.569, "dl_peak_to_peak": 3.707, "dphi_peak_to_peak": 3.085},
    },
    ("infinity", False): {  # Tables 8, 9 (dphi "approx 0", its peak-to-peak not given)
        "mpc": {"dl_peak": 3.869, "dphi_peak": 0.0, "dl_peak_to_peak": 3.5915, "dphi_peak_to_peak": None},
        "anfis-mpc": {"dl_peak": 1.045, "dphi_peak": 0.0, "dl_peak_to_peak": 0.798, "dphi_peak_to_peak": None},
    },
    ("infinity", True): {  # Tables 10, 11
        "mpc": {"dl_peak": 3.869, "dphi_peak": 0.0, "dl_peak_to_peak": 3.5923, "dphi_peak_to_peak": None},
        "anfis-mpc": {"dl_peak": 1.032, "dphi_peak": 0.0, "dl_peak_to_peak": 0.785, "dphi_peak_to_peak": None},
    },
}

PAPER_TABLES = {
    ("circle", False): "4-5",
    ("circle", True): "6-7",
    ("infinity", False): "8-9",
    ("infinity", True): "10-11",
}


@dataclass(frozen=True)
class RolloutSpec:
    """Everything that defines one rollout, as plain values.

    Attributes:
        path: ``circle``, ``infinity`` or a CSV file.
        controller: One of :data:`CONTROLLERS`.
        q: Fixed weight ratio for ``mpc`` (default: the path's, 25 / 15).
        anfis: ANFIS file for ``anfis-mpc`` (default ``models/anfis_<path>.json``; the
            circle's for CSV paths).
        q_range: q range for ``anfis-mpc`` (default: the path's).
        backend: ``mujoco`` or ``kinematic``.
        variant, floor_friction: Model variant and floor-friction override.
        disturbance: ``"paper"``, None, metres, or a spec string/dict (see ``parse_disturbance``).
        duration, control_period: [s].
        seed: Passed to ``env.reset``.
        frame_rate: Body-pose sampling rate for recordings [Hz], or None.
        initial_pose: Start pose [m, m, rad] (default: the path's).
        randomization: What the seed draws (``mecanum_sim.task.scenario``): ``"default"``
            (start noise), ``"none"`` (the paper's exact start) or a dict of ranges.
        mpc: Overrides of :class:`controllers.MPCConfig` fields.
        params: The controller's keyword parameters (e.g. a parameter file of ``mecanum-sim tune``);
            its factory refuses names it does not take.
        anfis_sha256: sha256 (hex) of the ANFIS file's bytes, or None. When set,
            the rollout refuses to run if the file now holds something else, and
            the spec's identity in a result store is the file's content, not
            its path: a retrained file never reuses the old file's results, and
            the same file gives the same key wherever it lies.
        feedback: What the controller sees: ``"truth"``, ``"odometry"``, ``"odometry_gyro"`` or ``"ekf"``.
        sensors: Overrides of :class:`mecanum_sim.sensing.SensorSpec` fields (plain values), or None.
        actuation_delay: Time from a command to the wheels [s].
    """

    path: str = "circle"
    controller: str = "anfis-mpc"
    q: float | None = None
    anfis: str | None = None
    q_range: tuple[float, float] | None = None
    backend: str = "mujoco"
    variant: str = "default"
    floor_friction: float | None = None
    disturbance: Any = "paper"
    duration: float = 30.0
    control_period: float = 0.5
    seed: int | None = 0
    frame_rate: float | None = None
    initial_pose: tuple[float, float, float] | None = None
    mpc: dict = field(default_factory=dict)
    randomization: Any = "default"
    anfis_sha256: str | None = None
    params: dict = field(default_factory=dict)
    feedback: str = "truth"
    sensors: dict | None = None
    actuation_delay: float = 0.0

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise ConfigError(f"unknown controller {self.controller!r}; valid: {', '.join(CONTROLLERS.names())}")
        if self.controller != "anfis-mpc":
            for flag, value in (("--anfis", self.anfis), ("--q-range", self.q_range)):
                if value is not None:
                    raise ConfigError(
                        f"{flag} applies to --controller anfis-mpc only (got --controller {self.controller})"
                    )
        if self.q is not None:
            if self.controller != "mpc":
                raise ConfigError(
                    f"a fixed q applies to the 'mpc' controller only (got controller {self.controller!r}); "
                    "anfis-mpc picks q itself"
                )
            if not (isinstance(self.q, numbers.Real) and math.isfinite(self.q) and self.q > 0):
                raise ConfigError(f"q must be a positive weight ratio, got {self.q!r}")
        if self.feedback not in FEEDBACK_MODES:
            raise ConfigError(f"unknown feedback {self.feedback!r}; valid: {', '.join(FEEDBACK_MODES)}")

    def identity_omits(self) -> tuple[str, ...]:
        """Fields left out of the spec's identity in a result store (:func:`mecanum_sim.runs.store.spec_hash`).

        The ANFIS file's path once its sha256 stands for it, so the same file
        gives the same key from a source checkout, an installed package or
        another machine, and a changed file a new key; the unset digest
        otherwise; and empty ``params`` and the sensing fields at their defaults, so records made
        before those fields existed keep their keys.
        """
        omits = ("anfis",) if self.anfis_sha256 is not None else ("anfis_sha256",)
        defaults = {"params": {}, "feedback": "truth", "sensors": None, "actuation_delay": 0.0}
        return omits + tuple(name for name, value in defaults.items() if getattr(self, name) == value)

    def label(self) -> str:
        if self.controller == "mpc":
            return f"mpc(q={self.q:g})" if self.q is not None else "mpc"
        return self.controller


def make_env(spec: RolloutSpec):
    """The ``MecanumTrackEnv`` of ``spec`` (unwrapped; the runner needs no wrappers).

    Raises:
        ConfigError: A bad value, or a push that cannot complete within the
            episode (see :func:`check_push_completes`).
    """
    from mecanum_sim.task.env import PAPER_DISTURBANCE, MecanumTrackEnv

    env = MecanumTrackEnv(
        path=spec.path,
        backend=spec.backend,
        control_period=spec.control_period,
        duration=spec.duration,
        disturbance=PAPER_DISTURBANCE if spec.disturbance == "paper" else spec.disturbance,
        variant=spec.variant,
        floor_friction=spec.floor_friction,
        frame_rate=spec.frame_rate,
        initial_pose=None if spec.initial_pose is None else np.asarray(spec.initial_pose, dtype=float),
        randomization=spec.randomization,
        feedback=spec.feedback,
        sensors=spec.sensors,
        actuation_delay=spec.actuation_delay,
    )
    check_push_completes(env)
    return env


def check_push_completes(env) -> None:
    """Raise :class:`ConfigError` unless the push of ``env`` (if any) ends within the episode.

    A push lasts its force pulse (``Disturbance.pulse_s``; its displacement is
    measured at the pulse's end), a jump no time. The same rule holds on both
    backends (:func:`~mecanum_sim.physics.disturbance.check_push_fits`), although the
    kinematic backend jumps instantly, so that a scenario means the same on both.
    A push that would be cut off by the episode's end (the last control sample,
    ``n_steps`` control periods) is refused rather than realised in part or not at all.
    The env already refuses its nominal push; this checks a scenario's drawn one.

    Args:
        env: A ``MecanumTrackEnv``.
    """
    check_push_fits(env.disturbance, env.n_steps * env.control_period, env.robot.timestep_s, env.control_period)


def make_controller(spec: RolloutSpec, env):
    """The controller of ``spec`` for ``env`` from :data:`~mecanum_sim.registry.CONTROLLERS`."""
    return CONTROLLERS.get(spec.controller)(spec, env)


def run_spec(spec: RolloutSpec, recorder=None):
    """Build env and controller from ``spec`` and run one episode (see :func:`mecanum_sim.runs.runner.run_episode`)."""
    from mecanum_sim.runs.runner import run_episode

    env = make_env(spec)
    controller = make_controller(spec, env)
    meta = {
        "spec": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(spec).items()},
        "controller_label": spec.label(),
    }
    return run_episode(env, controller, recorder=recorder, seed=spec.seed, metadata=meta)


#: Called after each rollout of :func:`run_specs` with (rollouts done, total, spec, result, wall time [s]).
OnResult = Callable[[int, int, RolloutSpec, Any, float], None]


def run_specs(specs: Sequence[RolloutSpec], workers: int = 1, on_result: OnResult | None = None) -> list:
    """Run every spec (without body frames) on ``workers`` processes; results in the order of ``specs``.

    Args:
        specs: The rollouts.
        workers: Worker processes, >= 1 (1: in this process), on a
            :class:`~mecanum_sim.runs.engine.LocalEngine`.
        on_result: Called after each rollout, in the order they finish.
    """
    from mecanum_sim.runs.engine.local import LocalEngine
    from mecanum_sim.runs.engine.serial import SerialEngine

    results: list = [None] * len(specs)
    with SerialEngine() if workers <= 1 else LocalEngine(workers) as engine:
        finished = engine.imap_unordered(_run_without_frames, specs, progress=False)
        for done, item in enumerate(finished, start=1):
            results[item.index] = item.result
            if on_result is not None:
                on_result(done, len(specs), specs[item.index], item.result, item.wall_time_s)
    return results


def _run_without_frames(spec: RolloutSpec):
    result = run_spec(spec)
    result.frames = None
    return result


def rescore(result, settle_time_s: float):
    """The metrics of ``result`` recomputed with a fixed settling time [s] (for a common window)."""
    from mecanum_sim.task.metrics import SettleRule, compute_metrics

    r = result
    return compute_metrics(
        r.t,
        r.dl,
        r.dl_signed,
        r.dphi,
        r.commands,
        r.slip,
        r.solver_ok,
        r.controller_time_s,
        SettleRule(settle_time_s=settle_time_s),
        q=r.q,
        iterations=r.iterations,
    )


def paper_cases(
    backend: str, paths=("circle", "infinity"), anfis_tag: str | None = None, **overrides
) -> list[tuple[tuple[str, bool, str], RolloutSpec]]:
    """The rollouts of the paper's Tables 4-11 on ``backend``: (path, disturbed, controller) -> spec.

    ``anfis_tag``: use ``models/anfis_<path>_<tag>.json`` (e.g. ``mujoco`` for the
    MuJoCo-labelled files) instead of ``models/anfis_<path>.json``.
    """
    from mecanum_sim.physics.model import anfis_file

    cases = []
    for path in paths:
        anfis = None
        if anfis_tag:
            anfis = str(anfis_file(f"{path}_{anfis_tag}"))
            if not FilePath(anfis).is_file():
                raise ConfigError(
                    f"ANFIS file {anfis!r} does not exist; write it with "
                    f"`mecanum-sim train-anfis --backend {anfis_tag}` or choose another --anfis-tag"
                )
        for disturbed in (False, True):
            for controller in ("mpc", "anfis-mpc"):
                extra = {"anfis": anfis} if controller == "anfis-mpc" and anfis else {}
                spec = RolloutSpec(
                    path=path,
                    controller=controller,
                    backend=backend,
                    disturbance="paper" if disturbed else None,
                    **extra,
                    **overrides,
                )
                cases.append(((path, disturbed, controller), spec))
    return cases


def fixed_q_sweep(path: str, backend: str, count: int = 8, disturbed: bool = False, **overrides) -> list[RolloutSpec]:
    """Fixed-weight MPC rollouts over a log grid of the path's q range (the best fixed q to compare with)."""
    from mecanum_sim.task.paths import get_path

    lo, hi = get_path(path).q_range
    return [
        RolloutSpec(
            path=path,
            controller="mpc",
            q=float(q),
            backend=backend,
            disturbance="paper" if disturbed else None,
            **overrides,
        )
        for q in np.geomspace(lo, hi, count)
    ]
