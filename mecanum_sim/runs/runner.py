"""The rollout runner: joins an env, a controller and an optional recorder.

The env never sees the controller. The runner hands the controller what it needs as plain arrays (the
reference sampled every control period, the robot's pose estimate: the truth only with
``feedback="truth"``), applies its command, and keeps every time series (truth and estimate) and the
controller's per-step report in a :class:`RolloutResult`.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from controllers.types import Controller, StepReport
from mecanum_sim.errors import ConfigError
from mecanum_sim.physics.disturbance import PushReport
from mecanum_sim.runs.versions import versions
from mecanum_sim.task.belief_metrics import BeliefMetrics, compute_belief_metrics
from mecanum_sim.task.env import Frames, MecanumTrackEnv
from mecanum_sim.task.metrics import Metrics, SettleRule, compute_metrics

__all__ = [
    "Controller",
    "ObservationPolicy",
    "RolloutResult",
    "StepReport",
    "assemble_result",
    "check_controller",
    "check_report",
    "run_episode",
    "REFERENCE_MARGIN_STEPS",
]

#: Reference rows handed to the controller beyond the episode end (covers any horizon up to this).
REFERENCE_MARGIN_STEPS = 60


@runtime_checkable
class ObservationPolicy(Protocol):
    """A controller that also wants the env's observation: the runner calls ``observe(obs)`` before each ``step``."""

    def observe(self, observation: np.ndarray) -> None: ...


@dataclass
class RolloutResult:
    """Everything one episode produced. Series of length K+1 are sampled at
    ``t`` (the start state included); per-step series have length K.

    Attributes:
        t: Sample times [s], (K+1,).
        pose, reference: True and reference poses [m, m, rad], (K+1, 3).
        dl, dl_signed, dphi: The paper's Eq. 29 errors (cm, cm, 0.01 rad), (K+1,).
        wheel_speeds: Measured wheel speeds [rad/s], (K+1, 4).
        body_twist, slip: Measured body twist and slip [m/s, m/s, rad/s], (K+1, 3).
        commands: Applied (clipped) wheel-speed commands [rad/s], (K, 4).
        rewards: Env rewards, (K,).
        q: Weight ratio q the controller used per step (NaN if it has none), (K,).
        solver_ok, solver_status, iterations, solve_time_s: Solver report per step.
        controller_time_s: Wall time of each controller step [s], (K,).
        predicted_poses: The controller's predicted trajectory per step, (K, N_p, 3) or None.
        push: The realised disturbance, or None.
        frames: Body poses for visualisation (if the env samples them), or None.
        termination_reason: "duration", "off_path" or "physics_fault: ...".
        metrics: The paper's metrics of this run (true errors).
        metadata: Path, controller, backend, parameters and versions.
        estimate: The pose estimate the controller acted on [m, m, rad], (K+1, 3).
        estimate_cov: Its covariance, (K+1, 3, 3).
        belief_dl, belief_dphi: The estimate's Eq. 29 errors (cm, 0.01 rad), (K+1,).
        measurements: Each period's sensor readings (``mecanum_sim.sensing.Measurements``), (K,), or None
            with ``feedback="truth"``.
        belief_metrics: Belief metrics (``mecanum_sim.task.belief_metrics``), None with ``feedback="truth"``.
    """

    t: np.ndarray
    pose: np.ndarray
    reference: np.ndarray
    dl: np.ndarray
    dl_signed: np.ndarray
    dphi: np.ndarray
    wheel_speeds: np.ndarray
    body_twist: np.ndarray
    slip: np.ndarray
    commands: np.ndarray
    rewards: np.ndarray
    q: np.ndarray
    solver_ok: np.ndarray
    solver_status: list[str]
    iterations: np.ndarray
    solve_time_s: np.ndarray
    controller_time_s: np.ndarray
    predicted_poses: np.ndarray | None
    push: PushReport | None
    frames: Frames | None
    termination_reason: str
    metrics: Metrics
    metadata: dict = field(default_factory=dict)
    estimate: np.ndarray | None = None
    estimate_cov: np.ndarray | None = None
    belief_dl: np.ndarray | None = None
    belief_dphi: np.ndarray | None = None
    measurements: list | None = None
    belief_metrics: BeliefMetrics | None = None

    def all_metrics(self) -> dict:
        """The true metrics, then the belief metrics when the robot estimated its pose."""
        belief = {} if self.belief_metrics is None else self.belief_metrics.to_dict()
        return {**self.metrics.to_dict(), **belief}


def _config_dict(controller) -> dict:
    config = getattr(controller, "config", None)  # optional: a controller need not have settings
    if config is None:
        return {}
    try:
        return dict(asdict(config))
    except TypeError:
        return {"config": repr(config)}


def check_controller(controller, env) -> None:
    """Refuse an object that is not a controller, or one built for another control period than ``env``'s."""
    if not isinstance(controller, Controller):
        raise ConfigError(
            f"{type(controller).__name__} is not a controller: it needs reset(reference_poses), step(k, pose) "
            "and the attributes name and control_period_s (see controllers.types.Controller)."
        )
    period = float(controller.control_period_s)
    if abs(period - env.control_period) > 1e-9:
        raise ConfigError(
            f"the controller's control period ({period:g} s) differs from the env's ({env.control_period:g} s); "
            "build it with the env's, e.g. MPCConfig(control_period_s=env.unwrapped.control_period)."
        )


def check_report(report, controller) -> None:
    """Refuse a step report without the fields of ``controllers.types.StepReport``, naming the missing ones."""
    if not isinstance(report, StepReport):
        missing = [
            f
            for f in ("u", "q", "ok", "status", "iterations", "solve_time_s", "predicted_poses")
            if not hasattr(report, f)
        ]
        raise ConfigError(
            f"{type(controller).__name__}.step returned a {type(report).__name__} without {', '.join(missing)}; "
            "a step report needs the fields of controllers.types.StepReport."
        )


def _loop(env, controller, seed):
    """Reset, then step until the episode ends: the infos, commands, rewards, reports and controller times."""
    base = env.unwrapped
    obs, info = env.reset(seed=seed)
    controller.reset(base.reference_samples(REFERENCE_MARGIN_STEPS))
    wants_obs = isinstance(controller, ObservationPolicy)
    infos, commands, rewards, reports, ctimes = [info], [], [], [], []
    for k in range(base.n_steps):
        t0 = time.perf_counter()
        if wants_obs:
            controller.observe(obs)
        report = controller.step(k, info["estimate"])
        ctimes.append(time.perf_counter() - t0)
        if k == 0:
            check_report(report, controller)
        reports.append(report)
        obs, reward, terminated, truncated, info = env.step(base.action_of_command(np.asarray(report.u, dtype=float)))
        infos.append(info)
        commands.append(info["command"])
        rewards.append(reward)
        if terminated or truncated:
            break
    return infos, commands, rewards, reports, ctimes


def run_episode(
    env,
    controller: Controller,
    *,
    recorder=None,
    seed: int | None = None,
    settle: SettleRule = SettleRule(),
    metadata: dict | None = None,
) -> RolloutResult:
    """Run one episode of ``env`` (a ``MecanumTrackEnv`` or a wrapper of one) under ``controller``.

    Args:
        env: The environment; it is reset here.
        controller: Anything with ``reset(reference_poses)`` and ``step(k, pose)``.
        recorder: Optional :class:`mecanum_sim.io.recording.Recorder`; it receives the
            finished result and writes its file (complete, or not at all).
        seed: Passed to ``env.reset``.
        settle: When the error counts as settled, for the metrics.
        metadata: Extra metadata to store with the result (and the recording).
    """
    base: MecanumTrackEnv = env.unwrapped
    check_controller(controller, base)
    infos, commands, rewards, reports, ctimes = _loop(env, controller, seed)
    push = next((i["push"] for i in infos if "push" in i), None)
    reason = infos[-1].get("termination_reason", "duration") if len(infos) > 1 else "duration"
    result = assemble_result(base, controller, seed, infos, commands, rewards, reports, ctimes, push, reason, settle)
    result.metadata.update(metadata or {})
    if recorder is not None:
        recorder.record(result, base.model)
    return result


def assemble_result(
    base, controller, seed, infos, commands, rewards, reports, ctimes, push, reason, settle
) -> RolloutResult:
    """The :class:`RolloutResult` of one finished episode."""

    def series(key: str) -> np.ndarray:
        return np.array([i[key] for i in infos])

    def report_field(name: str) -> np.ndarray:
        return np.array([getattr(r, name) for r in reports])

    t = series("time")
    dl, dl_signed, dphi, slip = series("dl"), series("dl_signed"), series("dphi"), series("slip")
    commands_arr = np.array(commands).reshape(-1, base.robot.n_wheels)
    q = report_field("q").astype(float)
    iterations = report_field("iterations").astype(int)
    solver_ok = report_field("ok").astype(bool)
    ctime_arr = np.array(ctimes)
    predicted = [r.predicted_poses for r in reports]
    predicted_arr = np.array(predicted) if predicted and all(p is not None for p in predicted) else None
    return RolloutResult(
        t=t,
        pose=series("pose"),
        reference=series("reference"),
        dl=dl,
        dl_signed=dl_signed,
        dphi=dphi,
        wheel_speeds=series("wheel_speeds"),
        body_twist=series("body_twist"),
        slip=slip,
        commands=commands_arr,
        rewards=np.array(rewards),
        q=q,
        solver_ok=solver_ok,
        solver_status=[str(r.status) for r in reports],
        iterations=iterations,
        solve_time_s=report_field("solve_time_s").astype(float),
        controller_time_s=ctime_arr,
        predicted_poses=predicted_arr,
        push=push,
        frames=base.frames,
        termination_reason=reason,
        metrics=compute_metrics(
            t, dl, dl_signed, dphi, commands_arr, slip, solver_ok, ctime_arr, settle, q=q, iterations=iterations
        ),
        metadata=_metadata(base, controller, seed, infos),
        **_belief(base, infos, t, dl, dphi, settle),
    )


def _metadata(base, controller, seed, infos: list[dict]) -> dict:
    """Path, controller, backend, scenario, sensing and versions of a result."""
    return {
        "path": base.path.name,
        "controller": controller.name,
        "controller_config": _config_dict(controller),
        "backend": base.backend,
        "control_period_s": base.control_period,
        "duration_s": base.duration,
        "disturbance": base.disturbance.describe() if base.disturbance else "none",
        "model_variant": base.variant,
        "floor_friction": base.floor_friction,
        "initial_pose": infos[0]["pose"].tolist(),
        "seed": seed,
        "scenario": infos[0].get("scenario"),
        "feedback": base.feedback,
        "sensors": base.sensors.to_dict() if base.perception.simulated else None,
        "actuation_delay_s": base.actuation_delay,
        "versions": versions(),
    }


def _belief(base, infos: list[dict], t, dl, dphi, settle: SettleRule) -> dict:
    """The estimate series of a result and, when the pose was estimated, its measurements and belief metrics."""
    out = {
        "estimate": np.array([i["estimate"] for i in infos]),
        "estimate_cov": np.array([i["estimate_cov"] for i in infos]),
        "belief_dl": np.array([i["belief_dl"] for i in infos]),
        "belief_dphi": np.array([i["belief_dphi"] for i in infos]),
    }
    if base.perception.simulated:
        error = np.array([i["estimate_error"] for i in infos])
        out["measurements"] = [i["measurements"] for i in infos[1:] if "measurements" in i]
        out["belief_metrics"] = compute_belief_metrics(t, dl, dphi, out["belief_dl"], out["belief_dphi"], error, settle)
    return out
