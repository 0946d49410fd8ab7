"""ANFIS training data by an automatic labelling rule (replacing the paper's by-hand tuning, Sec. 3.2.2).

At every control step, from the MPC's current state, each candidate q of a log grid over the path's q range is held
for ``lookahead_steps`` periods (on the ideal model by default) and scored ``J(q) = sum_i dl_i^2 + heading_weight
dphi_i^2`` (Eq. 29 units); the label is the geometric mean of the candidates with ``J <= J_min (1 + rel) + abs``, and
the run continues with it. Runs start from random offsets and half get a random push, all from ``seed``.
``docs/anfis.md`` gives the reasons.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, replace

import numpy as np

from controllers.anfis_mpc import paper_errors
from controllers.mpc import MPCConfig, MPCController
from mecanum_sim.errors import ConfigError
from mecanum_sim.io.files import atomic_output
from mecanum_sim.physics.kinematics import integrate_pose
from mecanum_sim.runs.store import job
from mecanum_sim.task.paths import PAPER_PATHS, get_path


@dataclass(frozen=True)
class LabelConfig:
    """How training data is collected (see the module docstring)."""

    runs: int = 20
    candidates: int = 12
    lookahead_steps: int = 6
    heading_weight: float = 1.0
    tie_relative: float = 0.02
    tie_absolute: float = 0.05
    start_offset_m: float = 0.5
    start_heading_rad: float = 0.5
    disturbance_max_m: float = 0.3
    duration_s: float = 30.0
    control_period_s: float = 0.5
    seed: int = 0
    backend: str = "kinematic"

    def identity_omits(self) -> tuple[str, ...]:
        """Not part of a labelled run's identity in a store: run r's data do not depend on the number of runs."""
        return ("runs",)

    def __post_init__(self) -> None:
        for name in ("runs", "candidates", "lookahead_steps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < (2 if name == "candidates" else 1):
                raise ConfigError(f"{name} must be an integer >= {2 if name == 'candidates' else 1}, got {v!r}")
        for name in (
            "heading_weight",
            "tie_relative",
            "tie_absolute",
            "start_offset_m",
            "start_heading_rad",
            "disturbance_max_m",
        ):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"{name} must be a finite number >= 0, got {v!r}")
        if self.backend not in ("kinematic", "mujoco"):
            raise ConfigError(f"backend must be 'kinematic' or 'mujoco', got {self.backend!r}")
        for name in ("duration_s", "control_period_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be a positive time [s], got {v!r}")
        if self.runs > 1 and self.disturbance_max_m > 0 and self.duration_s - self.control_period_s < 5.0:
            raise ConfigError(
                f"duration_s must be >= 5 s + control_period_s ({5.0 + self.control_period_s:g} s) for the pushed runs "
                f"(their push comes at a random time in [5, 20] s), got {self.duration_s!r}; or set disturbance_max_m=0"
            )


@dataclass
class TrainingData:
    """Labelled samples: inputs ``X = [dl, dphi]`` (n, 2), labels ``q`` (n,), and the run each came from (n,)."""

    X: np.ndarray
    q: np.ndarray
    run: np.ndarray

    def save_csv(self, file: str | os.PathLike) -> None:
        """Write the samples as CSV with columns run, dl, dphi, q (complete or not at all)."""
        with atomic_output(file, "training data") as tmp, open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["run", "dl", "dphi", "q"])
            for r, (dl, dphi), q in zip(self.run, self.X, self.q):
                w.writerow([int(r), f"{dl:.10g}", f"{dphi:.10g}", f"{q:.10g}"])


def candidate_grid(q_range: tuple[float, float], count: int) -> np.ndarray:
    lo, hi = q_range
    return np.geomspace(lo, hi, count) if hi > lo else np.array([lo])


class KinematicPlant:
    """The lookahead plant of the labelling rule on the ideal model: Eq. 8 integrated exactly over T."""

    def __init__(self, wheel_to_body: np.ndarray, period: float) -> None:
        self.M, self.period = wheel_to_body, period
        self._pose = None

    def begin(self, pose: np.ndarray) -> None:
        self._pose = np.asarray(pose, dtype=float).copy()

    def advance(self, u: np.ndarray) -> np.ndarray | None:
        self._pose = integrate_pose(self._pose, self.M @ u, self.period)
        return self._pose


class MuJoCoPlant:
    """The lookahead plant in MuJoCo: a second backend on the real env's model, set to its state per candidate.

    A push in progress continues in the lookahead, one not started is never seen; it stops at the episode's end.
    """

    def __init__(self, real_env) -> None:
        from mecanum_sim.physics.backends import MuJoCoBackend

        self.real = real_env
        self.world = MuJoCoBackend(
            real_env.model, real_env.robot, real_env.control_period, real_env.physics.faults.limits
        )
        self.end_step = real_env.n_steps

    def begin(self, pose: np.ndarray) -> None:
        self.world.set_state(self.real.physics.get_state())

    def advance(self, u: np.ndarray) -> np.ndarray | None:
        if self.world.step(u).fault is not None:
            return None
        return self.world.state.pose


def label_step(
    mpc: MPCController,
    reference: np.ndarray,
    k: int,
    pose: np.ndarray,
    candidates: np.ndarray,
    lookahead: int,
    wheel_to_body: np.ndarray,
    period: float,
    heading_weight: float = 1.0,
    tie_relative: float = 0.02,
    tie_absolute: float = 0.05,
    plant=None,
) -> tuple[float, np.ndarray]:
    """The labelling rule at step ``k``: ``(label q, cost per candidate)``; the MPC's state is left unchanged.

    ``plant`` runs the lookahead (default :class:`KinematicPlant`); a fault at its first step costs infinity.
    """
    plant = plant if plant is not None else KinematicPlant(wheel_to_body, period)
    state = mpc.snapshot()
    costs = np.empty(len(candidates))
    last = min(reference.shape[0] - 1, getattr(plant, "end_step", reference.shape[0]))
    for j, q in enumerate(candidates):
        mpc.restore(state)
        plant.begin(pose)
        p = np.asarray(pose, dtype=float).copy()
        cost = 0.0
        for i in range(lookahead):
            if k + i >= last:
                break
            s = mpc.step(k + i, p, q=float(q))
            p = plant.advance(s.u)
            if p is None:
                if i == 0:
                    cost = math.inf
                break
            cost += period_cost(p, reference[k + i + 1], heading_weight)
        costs[j] = cost
    mpc.restore(state)
    return tie_label(candidates, costs, tie_relative, tie_absolute), costs


def period_cost(pose: np.ndarray, reference_pose: np.ndarray, heading_weight: float) -> float:
    """One lookahead period's term of ``J(q)``: ``dl^2 + heading_weight * dphi^2`` in the paper's Eq. 29 units."""
    dl, dphi = paper_errors(pose, reference_pose)
    return dl * dl + heading_weight * dphi * dphi


def tie_label(candidates: np.ndarray, costs: np.ndarray, tie_relative: float, tie_absolute: float) -> float:
    """The label: geometric mean of the candidates within tie tolerance of the lowest cost (all if none is finite)."""
    if not np.isfinite(costs.min()):
        return float(np.exp(np.mean(np.log(candidates))))
    tied = costs <= costs.min() * (1.0 + tie_relative) + tie_absolute
    return float(np.exp(np.mean(np.log(candidates[tied]))))


def _run_variation(cfg: LabelConfig, path_name: str, run: int) -> tuple[np.ndarray, dict]:
    rng = np.random.default_rng([cfg.seed, run, sum(map(ord, path_name))])
    offset = rng.uniform(-1, 1, 3) * [cfg.start_offset_m, cfg.start_offset_m, cfg.start_heading_rad]
    disturbance = None
    if run % 2 == 1 and cfg.disturbance_max_m > 0:
        angle = rng.uniform(-np.pi, np.pi)
        disturbance = {
            "displacement_m": float(rng.uniform(0.05, 1.0) * cfg.disturbance_max_m),
            "time_s": float(rng.uniform(5.0, min(20.0, cfg.duration_s - cfg.control_period_s))),
            "direction": (float(np.cos(angle)), float(np.sin(angle))),
        }
    return offset, {"disturbance": disturbance}


@dataclass(frozen=True)
class LabelJob:
    """One labelled run as an engine job: settings, paper path, run index (drawing its start offset and push), MPC."""

    config: LabelConfig
    path: str
    run: int
    mpc: MPCConfig


@job("mecanum_sim.labelling.label_run")
def label_run(job: LabelJob) -> dict:
    """Engine job: one labelled run as JSON values, ``{"X": [[dl, dphi], ...], "q": [...]}`` (exact floats)."""
    X, q = _collect_run(job)
    return {"X": X.tolist(), "q": q.tolist()}


def _collect_run(job: LabelJob) -> tuple[np.ndarray, np.ndarray]:
    """One labelled run: ``(X (n, 2), q (n,))``."""
    cfg, path_name, run, mpc_config = job.config, job.path, job.run, job.mpc
    from mecanum_sim.runs.runner import REFERENCE_MARGIN_STEPS
    from mecanum_sim.task.env import MecanumTrackEnv

    path = get_path(path_name)
    offset, extra = _run_variation(cfg, path_name, run)
    # The labelling runs set their own start variations: no seeded randomisation on top.
    common = dict(
        path=path,
        backend=cfg.backend,
        control_period=cfg.control_period_s,
        duration=cfg.duration_s,
        max_distance_error=None,
        randomization="none",
    )
    env = MecanumTrackEnv(initial_pose=np.asarray(path.start_pose) + offset, **common, **extra)
    M = env.wheel_to_body
    mpc = MPCController(M, replace(mpc_config, control_period_s=cfg.control_period_s))
    reference = env.reference_samples(REFERENCE_MARGIN_STEPS)
    mpc.reset(reference)
    candidates = candidate_grid(path.q_range, cfg.candidates)
    rule = (cfg.heading_weight, cfg.tie_relative, cfg.tie_absolute)
    if cfg.backend == "mujoco":
        plant = MuJoCoPlant(env)
    else:
        plant = KinematicPlant(M, cfg.control_period_s)
    _, info = env.reset()
    X, y = [], []
    for k in range(env.n_steps):
        pose = info["pose"]
        q, _ = label_step(
            mpc, reference, k, pose, candidates, cfg.lookahead_steps, M, cfg.control_period_s, *rule, plant
        )
        X.append(paper_errors(pose, reference[k]))
        y.append(q)
        s = mpc.step(k, pose, q=q)
        _, _, terminated, truncated, info = env.step(s.u)
        if terminated or truncated:
            break
    return np.array(X), np.array(y)


def collect(
    path_name: str,
    cfg: LabelConfig = LabelConfig(),
    mpc_config: MPCConfig = MPCConfig(),
    engine=None,
    progress: bool = False,
    store=None,
) -> TrainingData:
    """Collect labelled (dl, dphi) -> q samples on a paper path (deterministic for a given ``cfg.seed``).

    Args:
        engine: The :class:`~mecanum_sim.runs.engine.Engine` of the runs, one job per run (None: this process).
        progress: Draw a progress bar of the runs (on a terminal).
        store: A :class:`~mecanum_sim.runs.store.ResultStore`: runs it holds are not run again (resumable).
    """
    from mecanum_sim.runs.engine.serial import SerialEngine

    if path_name not in PAPER_PATHS:
        raise ConfigError(
            f"training data is collected on the paper's paths; got {path_name!r}, valid: {', '.join(PAPER_PATHS)}"
        )
    engine = engine if engine is not None else SerialEngine()
    jobs = [LabelJob(cfg, path_name, run, mpc_config) for run in range(cfg.runs)]
    results = engine.map(label_run, jobs, progress=progress, desc=f"{path_name} labelled runs", store=store)
    X = np.concatenate([np.asarray(r["X"], dtype=float).reshape(-1, 2) for r in results])
    q = np.concatenate([np.asarray(r["q"], dtype=float) for r in results])
    run = np.concatenate([np.full(len(r["q"]), i) for i, r in enumerate(results)])
    return TrainingData(X, q, run)
