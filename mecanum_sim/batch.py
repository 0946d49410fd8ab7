"""Batched rollouts: B closed-loop episodes in lock-step on one batched physics backend.

:func:`run_batch` runs B episodes (MuJoCo envs made with
``backend="mujoco-batched"``, or :class:`~mecanum_sim.experiments.RolloutSpec` s
it builds them from) together. Per control period:

1. **controller**: the B controllers' steps, a plain loop (B OSQP solves for
   the MPC), timed;
2. **physics**: one :meth:`~mecanum_sim.backends.batched.BatchedMuJoCoBackend.step`
   of the live worlds: held periods as ``mujoco.rollout`` calls on a thread
   pool, pushes on the single-world path, timed;
3. **task**: each env's ``step``, which picks up its world's handed-over
   outcome and computes errors, reward, termination and info as always, timed.

The env is the same ``MecanumTrackEnv`` and the results are assembled by the
runner's own code, so each :class:`~mecanum_sim.runner.RolloutResult` is the
one :func:`~mecanum_sim.runner.run_episode` gives for that env, controller and
seed, bit for bit (``tests/test_batched.py``). Episodes that end early leave
the batch; the others go on. ``engine="warp"`` steps the held periods on
:class:`~mecanum_sim.backends.batched_warp.BatchedWarpBackend` instead (float32:
close to, not equal to, the single backend).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace

import numpy as np

from mecanum_sim.backends.batched import BatchedMuJoCoBackend, BatchWorld
from mecanum_sim.errors import ConfigError
from mecanum_sim.experiments import RolloutSpec, make_controller, make_env
from mecanum_sim.metrics import SettleRule
from mecanum_sim.runner import REFERENCE_MARGIN_STEPS, ObservationPolicy, RolloutResult, assemble_result, check_controller, check_report

__all__ = ["BatchRun", "BatchTiming", "run_batch", "BATCHABLE_BACKENDS", "ENGINES"]

#: Spec backends :func:`run_batch` accepts; they run on ``mujoco-batched`` (the same physics, bit for bit).
BATCHABLE_BACKENDS = ("mujoco", "mujoco-batched")


@dataclass(frozen=True)
class BatchTiming:
    """Where the wall time of a batch went.

    Attributes:
        worlds: B, the episodes run together.
        periods: Control periods stepped (the longest episode's).
        controller_s: Wall time of the controller steps, all worlds and periods [s].
        physics_s: Wall time of the batched physics calls [s].
        task_s: Wall time of the envs' ``step`` (errors, reward, info) and resets [s].
        wall_s: Wall time of the whole batch, construction excluded [s].
    """

    worlds: int
    periods: int
    controller_s: float
    physics_s: float
    task_s: float
    wall_s: float

    @property
    def rollouts_per_s(self) -> float:
        """Finished episodes per second of wall time [1/s]."""
        return self.worlds / self.wall_s if self.wall_s > 0 else float("inf")

    def describe(self) -> str:
        """One line: rate and the split of the wall time."""
        w = self.wall_s or 1.0
        return (
            f"{self.worlds} rollouts in {self.wall_s:.2f} s ({self.rollouts_per_s:.2f}/s): physics {self.physics_s:.2f} s "
            f"({100 * self.physics_s / w:.0f} %), controller {self.controller_s:.2f} s ({100 * self.controller_s / w:.0f} %), "
            f"task {self.task_s:.2f} s ({100 * self.task_s / w:.0f} %)"
        )


@dataclass
class BatchRun:
    """The results of :func:`run_batch` in the order given, and its timing."""

    results: list[RolloutResult]
    timing: BatchTiming


class _Episode:
    """One episode's env, controller and growing series (the runner's ``_loop`` state)."""

    def __init__(self, env, controller, seed):
        self.env, self.controller, self.seed = env, controller, seed
        self.infos: list[dict] = []
        self.commands: list = []
        self.rewards: list = []
        self.reports: list = []
        self.ctimes: list = []
        self.obs = None
        self.report = None
        self.done = False

    def start(self) -> None:
        base = self.env.unwrapped
        self.obs, info = self.env.reset(seed=self.seed)
        self.infos.append(info)
        self.controller.reset(base.reference_samples(REFERENCE_MARGIN_STEPS))
        self.done = base.n_steps == 0

    def control(self, k: int) -> None:
        t0 = time.perf_counter()
        if isinstance(self.controller, ObservationPolicy):
            self.controller.observe(self.obs)
        self.report = self.controller.step(k, self.infos[-1]["pose"])
        self.ctimes.append(time.perf_counter() - t0)
        if k == 0:
            check_report(self.report, self.controller)
        self.reports.append(self.report)

    def physics_inputs(self) -> tuple[np.ndarray, tuple]:
        """The command and push events the env's next ``step`` hands its backend (the env's own checks)."""
        base = self.env.unwrapped
        return base.check_action(np.asarray(self.report.u, dtype=float)), base.push_events()

    def finish_step(self) -> None:
        self.obs, reward, terminated, truncated, info = self.env.step(np.asarray(self.report.u, dtype=float))
        self.infos.append(info)
        self.commands.append(info["command"])
        self.rewards.append(reward)
        self.done = bool(terminated or truncated)  # the env truncates at its n_steps

    def result(self, settle: SettleRule, metadata: dict) -> RolloutResult:
        base = self.env.unwrapped
        infos = self.infos
        push = next((i["push"] for i in infos if "push" in i), None)
        reason = infos[-1].get("termination_reason", "duration") if len(infos) > 1 else "duration"
        out = assemble_result(base, self.controller, self.seed, infos, self.commands, self.rewards, self.reports, self.ctimes, push, reason, settle)
        out.metadata.update(metadata)
        return out


def run_batch(
    items: Sequence,
    controllers: Sequence | None = None,
    *,
    seeds: Sequence[int | None] | None = None,
    nthread: int = 2,
    engine: str = "cpu",
    device: str | None = None,
    settle: SettleRule = SettleRule(),
) -> BatchRun:
    """Run B episodes in lock-step on one batched physics backend (CPU threads, or MuJoCo Warp).

    Args:
        items: :class:`~mecanum_sim.experiments.RolloutSpec` s (backend ``mujoco``
            or ``mujoco-batched``; envs and controllers are built from them, seeds
            and metadata as :func:`~mecanum_sim.experiments.run_spec`), or
            ``MecanumTrackEnv`` s made with ``backend="mujoco-batched"`` and no
            ``frame_rate``.
        controllers: One controller per env (only with envs; specs build their own).
        seeds: One reset seed per env (only with envs; default None each).
        nthread: Threads of the batched physics on the CPU, >= 1.
        engine: ``"cpu"`` (:class:`~mecanum_sim.backends.batched.BatchedMuJoCoBackend`,
            bitwise the single backend) or ``"warp"`` (:class:`~mecanum_sim.backends.batched_warp.BatchedWarpBackend`,
            float32, the ``warp`` extra; one set of physical parameters for all worlds).
        device: Warp device for ``engine="warp"`` (``"cuda:0"``, ``"cpu"``; None: Warp's default).
        settle: When the error counts as settled, for the metrics.

    Returns:
        The results in the order of ``items`` and the time split physics / controller / task.

    Raises:
        ConfigError: mixed or unsupported items, a wrong number of controllers
            or seeds, an env on another backend or with frames, a bad controller.
    """
    if engine not in ENGINES:
        raise ConfigError(f"unknown batch engine {engine!r}; valid: {', '.join(ENGINES)}.")
    episodes, metas = _episodes(list(items), controllers, seeds)
    batch = _batch([e.env.unwrapped.physics for e in episodes], engine, nthread, device)
    t_start = time.perf_counter()
    try:
        periods, t_ctrl, t_phys, t_task = _lockstep(batch, episodes)
    finally:
        batch.close()
    timing = BatchTiming(len(episodes), periods, t_ctrl, t_phys, t_task, time.perf_counter() - t_start)
    return BatchRun([e.result(settle, m) for e, m in zip(episodes, metas)], timing)


def _lockstep(batch, episodes: list[_Episode]) -> tuple[int, float, float, float]:
    """Reset, then step every live episode per period; returns (periods, controller, physics, task wall times [s])."""
    t_ctrl = t_phys = 0.0
    t0 = time.perf_counter()
    for e in episodes:
        e.start()
    t_task = time.perf_counter() - t0
    periods = 0
    for k in range(max(e.env.unwrapped.n_steps for e in episodes)):
        live = [e for e in episodes if not e.done]
        if not live:
            break
        t0 = time.perf_counter()
        for e in live:
            e.control(k)
        t1 = time.perf_counter()
        _physics(batch, episodes)
        t2 = time.perf_counter()
        for e in live:
            e.finish_step()
        t_ctrl, t_phys, t_task = t_ctrl + t1 - t0, t_phys + t2 - t1, t_task + time.perf_counter() - t2
        periods = k + 1
    return periods, t_ctrl, t_phys, t_task


#: Batched physics engines of :func:`run_batch`.
ENGINES = ("cpu", "warp")


def _batch(worlds: list[BatchWorld], engine: str, nthread: int, device: str | None):
    if engine == "cpu":
        return BatchedMuJoCoBackend.from_worlds(worlds, nthread=nthread)
    if engine == "warp":
        from mecanum_sim.backends.batched_warp import BatchedWarpBackend

        return BatchedWarpBackend.from_worlds(worlds, device=device)
    raise ConfigError(f"unknown batch engine {engine!r}; valid: {', '.join(ENGINES)}.")  # pragma: no cover (checked up front)


def _physics(batch, episodes: list[_Episode]) -> None:
    """One batched period for the live episodes, handed over to their envs' next step."""
    n_wheels = batch.robot.n_wheels
    commands = np.zeros((len(episodes), n_wheels))
    events: list[tuple] = [()] * len(episodes)
    active = [not e.done for e in episodes]
    for b, e in enumerate(episodes):
        if active[b]:
            commands[b], events[b] = e.physics_inputs()
    batch.step(commands, events, active, hand_over=True)


def _episodes(items: list, controllers, seeds) -> tuple[list[_Episode], list[dict]]:
    """The episodes to run and the metadata of each result."""
    if not items:
        raise ConfigError("run_batch needs at least one spec or env.")
    if all(isinstance(i, RolloutSpec) for i in items):
        if controllers is not None or seeds is not None:
            raise ConfigError("with specs, run_batch builds the controllers and takes the seeds from the specs; pass neither.")
        episodes, metas = [], []
        for spec in items:
            if spec.backend not in BATCHABLE_BACKENDS:
                raise ConfigError(f"run_batch runs MuJoCo rollouts (backend {' or '.join(BATCHABLE_BACKENDS)}), got backend {spec.backend!r}.")
            env = make_env(replace(spec, backend="mujoco-batched", frame_rate=None))
            episodes.append(_Episode(env, make_controller(spec, env), spec.seed))
            spec_dict = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(spec).items()}
            metas.append({"spec": spec_dict, "controller_label": spec.label()})
        return _checked(episodes), metas
    if any(isinstance(i, RolloutSpec) for i in items):
        raise ConfigError("run_batch takes either specs or envs, not both.")
    if controllers is None or len(controllers) != len(items):
        raise ConfigError(f"run_batch needs one controller per env ({len(items)}), got {0 if controllers is None else len(controllers)}.")
    seeds = [None] * len(items) if seeds is None else list(seeds)
    if len(seeds) != len(items):
        raise ConfigError(f"run_batch needs one seed per env ({len(items)}), got {len(seeds)}.")
    return _checked([_Episode(env, c, s) for env, c, s in zip(items, controllers, seeds)]), [{} for _ in items]


def _checked(episodes: list[_Episode]) -> list[_Episode]:
    for e in episodes:
        base = getattr(e.env, "unwrapped", None)
        if not isinstance(getattr(base, "physics", None), BatchWorld):
            raise ConfigError(f"run_batch needs MecanumTrackEnv s made with backend='mujoco-batched', got {type(e.env).__name__} on {getattr(base, 'backend', '?')!r}.")
        if base.frame_period is not None:
            raise ConfigError("run_batch records no body frames: make the envs without frame_rate.")
        check_controller(e.controller, base)
    return episodes
