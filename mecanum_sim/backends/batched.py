"""B MuJoCo worlds of one chassis stepped together, one control period at a time (CPU).

:class:`BatchedMuJoCoBackend` holds B :class:`BatchWorld` s, each a full
single-world backend (its own ``MjModel`` copy, so per-world physics
parameters can differ, and its own ``MjData``). One :meth:`BatchedMuJoCoBackend.step`
advances every active world by one control period:

* worlds with the command held over the whole period (no push starting, no
  pulse in progress, no frame observer) run the period's ``n_sub`` physics
  steps in one ``mujoco.rollout`` call each, dispatched on a thread pool of
  ``nthread`` threads. The call runs natively with the GIL released, so the
  worlds step in parallel;
* worlds whose one push starts in the period (no pulse in progress) run up
  to the physics step where it starts, then all their pushes are planned
  together by :func:`mecanum_sim.push_batch.plan_and_hold` (the unpushed runs
  as rollouts, the guided runs in lockstep with the guide's math vectorized
  over the worlds; bit for bit :func:`~mecanum_sim.push.plan_push` of each
  world) on the calling thread while the pool runs the other worlds. The
  command is held to the period's end, so the live push would apply the
  plan's wrenches: the rest of each such period is one ``mujoco.rollout`` on
  the world's data with those wrenches as inputs (on the pool), and a pulse
  that runs on into the next period continues from the
  :class:`~mecanum_sim.push.LivePush` the plan hands over (its shadow and
  integrator where the live push would have them). A push that cannot be
  realised raises its :class:`~mecanum_sim.errors.ConfigError` after the other
  worlds have finished the period (the first such, as the single backend
  raises from its step);
* worlds whose pulse is still running from an earlier period (or with more
  than one push starting in the period) take the single-world path of
  :class:`~mecanum_sim.backends.mujoco_backend.MuJoCoBackend`
  (:mod:`mecanum_sim.push`: plan, then one physics step at a time) on the
  pool, first (each world has its own ``MjModel``, so the push's per-model
  scratch data is never shared). ``mj_step`` holds the GIL in these bindings,
  so these run one after another in effect.

Every world then reads its planar state and checks for faults with the
unchanged code of ``MuJoCoBackend.step`` (pose from the free joint with phi
kept continuous, mean wheel speeds from the hinge-angle change, ``twist_between``,
slip, :class:`~mecanum_sim.backends.faults.FaultMonitor`), so a batch's
trajectories are bitwise those of B single ``MuJoCoBackend`` episodes
(``tests/test_batched.py`` asserts exact equality).

Why one rollout call per world and not one call over all B worlds with one
``MjData`` per thread: a rollout takes and returns mjSTATE_FULLPHYSICS states,
which leave out ``qacc_warmstart``; the constraint solver starts from it, so
restarting each period from a FULLPHYSICS state changes the trajectory
(measured on this chassis under random commands: 2e-13 after one period,
3e-12 after three, metres after 15 s; closed-loop runs are chaotic). A world
that keeps its own ``MjData`` keeps its warmstart, and
``initial_warmstart`` hands it to the rollout.

Differences from ``MuJoCoBackend`` that only show in a faulted period: a
rollout (a held period, or the rest of a period with a push) stops stepping at
the first MuJoCo warning (``mj_step`` would go on);
the warning counters the rollout clears are added back, so the fault reported
is the same ``mujoco_warning``.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace

import mujoco
import numpy as np

from mecanum_sim.backends.base import PhysicsParameters, PlanarState, PushEvent, StepOutcome
from mecanum_sim.backends.faults import FaultLimits
from mecanum_sim.backends.mujoco_backend import MuJoCoBackend
from mecanum_sim.errors import ConfigError
from mecanum_sim.frames import FrameSampler
from mecanum_sim.robot import RobotSpec

__all__ = ["BatchWorld", "BatchedMuJoCoBackend"]

_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS
_CTRL = int(mujoco.mjtState.mjSTATE_CTRL)
_USER = int(mujoco.mjtState.mjSTATE_USER)
_CTRL_QFRC = int(mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_QFRC_APPLIED)


class BatchWorld(MuJoCoBackend):
    """One world of a batch: the ``mujoco`` backend's physics, held-command periods run by ``mujoco.rollout``.

    Used on its own (``MecanumTrackEnv(backend="mujoco-batched")``) it gives
    the ``mujoco`` backend's trajectories bit for bit. In a batch,
    :meth:`BatchedMuJoCoBackend.step` advances it and can hand the outcome over
    (:meth:`hand_over`) to the env's next :meth:`step`, which then returns it
    without stepping again; that is how :func:`mecanum_sim.batch.run_batch`
    keeps the env's task logic while the physics runs batched.

    Args:
        model: The chassis scene (this world's own; ``configure`` edits it).
        robot: The chassis spec of ``model``.
        control_period_s: Length of one :meth:`step` [s], a multiple of the timestep.
        fault_limits: Thresholds of the physics fault checks.
    """

    name = "mujoco-batched"

    def __init__(
        self, model: mujoco.MjModel, robot: RobotSpec, control_period_s: float, fault_limits: FaultLimits = FaultLimits()
    ) -> None:
        super().__init__(model, robot, control_period_s, fault_limits)
        self._state0 = np.empty((1, mujoco.mj_stateSize(model, _FULL)))
        self._warmstart = np.empty((1, model.nv))
        self._control = np.empty((1, self.n_sub, model.nu))
        self._handed: tuple[np.ndarray, tuple, StepOutcome] | None = None
        self._external: Callable[[BatchWorld], None] | None = None
        self._begun: tuple | None = None

    def push_start(self, events: tuple[PushEvent, ...]) -> int | None:
        """The physics step of this period (0 .. n_sub - 1) where its push starts, if the batch can plan it.

        That is: exactly one of ``events`` starts in this period and no pulse
        is in progress; else None (the period takes the single-world path).
        """
        if self._pulse is not None:
            return None
        base = self._period * self.n_sub
        starts = [e.step - base for e in events if 0 <= e.step - base < self.n_sub]
        return starts[0] if len(starts) == 1 else None

    def begin_push(self, command: np.ndarray, start: int) -> None:
        """Begin a period with ``command`` [rad/s] held and run it up to physics step ``start`` (from :meth:`push_start`)."""
        self._begun = (self._begin(command), start)
        if start > 0:
            mujoco.mj_step(self.model, self.data, nstep=start)

    def finish_push(self, events: tuple[PushEvent, ...], report, held=None) -> StepOutcome:
        """The rest of the period begun by :meth:`begin_push`, applying ``report`` (planned from the state now).

        With ``held`` (:class:`~mecanum_sim.push_batch.Held`) the rest of the
        period is one ``mujoco.rollout`` on this world's data with the pulse's
        wrenches as inputs (the commands are held), and the pulse continues
        from ``held.live``; else the single-world path (a live push, one step at a time).
        """
        (begun, start), self._begun = self._begun, None
        if held is None:
            push = MuJoCoBackend._run(self, self._period * self.n_sub, events, None, start=start, planned=report)
            return self._finish(begun, push)
        m, d = self.model, self.data
        nstep = self.n_sub - start
        control = np.empty((1, nstep, mujoco.mj_stateSize(m, _USER)))
        mujoco.mj_getState(m, d, control[0, 0], _USER)
        control[0, 1:] = control[0, 0]
        row = mujoco.mj_stateSize(m, _CTRL_QFRC) + 6 * self.robot.index.body  # the chassis' xfrc_applied in the inputs
        control[0, : held.steps, row : row + 6] = report.wrenches[: held.steps]
        control[0, held.steps :, row : row + 6] = 0.0
        state0 = np.empty((1, mujoco.mj_stateSize(m, _FULL)))
        mujoco.mj_getState(m, d, state0[0], _FULL)
        counts = d.warning.number.copy()
        _rollout_engine().rollout(
            [m], [d], state0, control, control_spec=_USER, skip_checks=True, nstep=nstep,
            initial_warmstart=d.qacc_warmstart.copy()[None], state=None, sensordata=None, chunk_size=None,
        )
        d.warning.number[:] += counts
        self._pulse = held.live
        return self._finish(begun, report)

    @property
    def pulsing(self) -> bool:
        """True while a push pulse started in an earlier period is still being applied."""
        return self._pulse is not None

    def advance(
        self, command: np.ndarray, events: tuple[PushEvent, ...] = (), physics: Callable[[BatchWorld], None] | None = None
    ) -> StepOutcome:
        """One control period (``MuJoCoBackend.step``), ignoring any handed-over outcome.

        Args:
            command: Wheel speeds to hold [rad/s], (n_wheels,).
            events: Push events of this period (they take the single-world path).
            physics: For a held period (no events, no pulse): a function that
                writes the period's final state into ``self.data`` instead of the
                rollout (how a batch stepped elsewhere, e.g. on a GPU, hands its
                result in); the planar state and faults are then read as always.
        """
        self._external = physics
        try:
            return MuJoCoBackend.step(self, command, events, None)
        finally:
            self._external = None

    def hand_over(self, command: np.ndarray, events: tuple[PushEvent, ...], outcome: StepOutcome) -> None:
        """Keep ``outcome`` (of :meth:`advance` with ``command`` [rad/s] and ``events``) for the next :meth:`step`."""
        self._handed = (np.array(command, dtype=float), tuple(events), outcome)

    def step(
        self, command: np.ndarray, events: tuple[PushEvent, ...] = (), observer: FrameSampler | None = None
    ) -> StepOutcome:
        """As ``MuJoCoBackend.step``; returns a handed-over outcome instead if there is one.

        Raises:
            RuntimeError: a handed-over outcome was computed for another command
                or other events, or an observer is attached (the batch fed none).
        """
        handed, self._handed = self._handed, None
        if handed is None:
            return super().step(command, events, observer)
        done_command, done_events, outcome = handed
        if observer is not None or tuple(events) != done_events or not np.array_equal(done_command, np.asarray(command, dtype=float)):
            raise RuntimeError(
                "the batch advanced this world with another command or other push events than the env's step "
                f"(batch {done_command}, {done_events}; env {command}, {tuple(events)}; observer {observer is not None})."
            )
        return outcome

    def _run(self, base: int, events: tuple[PushEvent, ...], observer: FrameSampler | None):
        """The period's physics: one ``mujoco.rollout`` call when the command is simply held, else the single-world path."""
        if events or observer is not None or self._pulse is not None:
            return super()._run(base, events, observer)
        if self._external is not None:
            self._external(self)
            return None
        m, d = self.model, self.data
        mujoco.mj_getState(m, d, self._state0[0], _FULL)
        self._warmstart[0] = d.qacc_warmstart
        self._control[0] = d.ctrl
        counts = d.warning.number.copy()  # a view of the counters: 5 us, against 100 us for a loop over d.warning
        _rollout_engine().rollout(
            [m], [d], self._state0, self._control, control_spec=_CTRL, skip_checks=True, nstep=self.n_sub,
            initial_warmstart=self._warmstart, state=None, sensordata=None, chunk_size=None,
        )
        d.warning.number[:] += counts  # the rollout clears the counters; FaultMonitor counts from the episode start
        return None

    def set_state(self, state) -> None:
        """Restore a snapshot of this backend or of a ``mujoco`` backend on the same model (same physics)."""
        if getattr(state, "backend", None) == MuJoCoBackend.name:
            state = replace(state, backend=self.name)
        super().set_state(state)


class BatchedMuJoCoBackend:
    """B worlds of one chassis model stepped together (see the module docstring).

    Args:
        model: The chassis scene; each world gets its own copy.
        robot: The chassis spec of ``model``.
        control_period_s: Length of one :meth:`step` [s], a multiple of the timestep.
        n_worlds: B, >= 1.
        nthread: Threads that run the worlds' rollouts, >= 1 (1: on the calling thread).
        fault_limits: Thresholds of the physics fault checks.

    Raises:
        ConfigError: ``n_worlds`` or ``nthread`` is not a positive integer, or a bad period.
    """

    name = "mujoco-batched"

    def __init__(
        self,
        model: mujoco.MjModel,
        robot: RobotSpec,
        control_period_s: float,
        n_worlds: int,
        *,
        nthread: int = 2,
        fault_limits: FaultLimits = FaultLimits(),
    ) -> None:
        _positive_int(n_worlds, "n_worlds")
        worlds = [BatchWorld(copy.copy(model), robot, control_period_s, fault_limits) for _ in range(n_worlds)]
        self._init(worlds, nthread)

    @classmethod
    def from_worlds(cls, worlds: Sequence[BatchWorld], *, nthread: int = 2) -> BatchedMuJoCoBackend:
        """A batch of existing worlds (e.g. the backends of envs made with ``backend="mujoco-batched"``).

        Raises:
            ConfigError: no worlds, one that is not a :class:`BatchWorld`, the same
                world twice, or worlds with different periods or wheel counts.
        """
        worlds = list(worlds)
        if not worlds or not all(isinstance(w, BatchWorld) for w in worlds):
            raise ConfigError("a batch needs one or more BatchWorld backends (envs made with backend='mujoco-batched').")
        if len({id(w) for w in worlds}) != len(worlds) or len({id(w.model) for w in worlds}) != len(worlds):
            raise ConfigError("a batch cannot hold the same world twice, nor two worlds on one MjModel (each steps on its own threads).")
        if len({(w.n_sub, w.control_period_s, w.robot.n_wheels) for w in worlds}) != 1:
            raise ConfigError("the worlds of a batch need the same control period, timestep and wheel count.")
        batch = cls.__new__(cls)
        batch._init(worlds, nthread)
        return batch

    def _init(self, worlds: list[BatchWorld], nthread: int) -> None:
        _positive_int(nthread, "nthread")
        self.worlds: tuple[BatchWorld, ...] = tuple(worlds)
        self.robot = worlds[0].robot
        self.n_sub = worlds[0].n_sub
        self.control_period_s = worlds[0].control_period_s
        self.nthread = int(nthread)
        self._pool = ThreadPoolExecutor(self.nthread, thread_name_prefix="batch") if self.nthread > 1 else None

    @property
    def n_worlds(self) -> int:
        """B, the number of worlds."""
        return len(self.worlds)

    @property
    def states(self) -> list[PlanarState]:
        """The planar state of every world after its latest period."""
        return [w.state for w in self.worlds]

    def configure(self, physics: PhysicsParameters | Sequence[PhysicsParameters]) -> None:
        """Apply one set of physical parameters to every world, or one per world (before :meth:`reset`)."""
        for world, p in zip(self.worlds, self._per_world(physics, PhysicsParameters, "physics")):
            world.configure(p)

    def reset(self, poses: np.ndarray) -> None:
        """Put world b at rest at ``poses[b]`` [m, m, rad] (one pose of shape (3,) for all, or shape (B, 3))."""
        for world, pose in zip(self.worlds, batch_poses(poses, self.n_worlds)):
            world.reset(pose)

    def step(
        self,
        commands: np.ndarray,
        events: Sequence[tuple[PushEvent, ...]] | None = None,
        active: Sequence[bool] | None = None,
        *,
        hand_over: bool = False,
    ) -> list[StepOutcome | None]:
        """Advance every active world by one control period with its command held.

        Args:
            commands: Wheel-speed commands [rad/s], shape (B, n_wheels); rows of
                inactive worlds are ignored.
            events: Push events of each world in this period (None: none).
            active: Which worlds to step (None: all).
            hand_over: Keep each outcome for the world's next ``step`` call (how
                an env that owns the world picks it up, see :meth:`BatchWorld.hand_over`).

        Returns:
            The outcome of each world, None for inactive ones.

        Raises:
            ConfigError: wrong shapes or non-finite commands.
        """
        commands, events, active = _check_step(self, commands, events, active)
        starts = {b: self.worlds[b].push_start(events[b]) for b in range(self.n_worlds) if active[b] and events[b]}
        planned = [b for b, start in starts.items() if start is not None]
        batched = [b for b in range(self.n_worlds) if active[b] and not events[b] and not self.worlds[b].pulsing]
        single = [b for b in range(self.n_worlds) if active[b] and b not in batched and b not in planned]
        outcomes: list[StepOutcome | None] = [None] * self.n_worlds
        order = single + batched  # the pulses in progress first: they take longest (one step at a time)
        futures = []
        if self._pool is None or len(order) + bool(planned) == 1:
            for b in order:
                outcomes[b] = self.worlds[b].advance(commands[b], events[b])
        else:  # mujoco.rollout releases the GIL, so held worlds run in parallel
            futures = [(b, self._pool.submit(self.worlds[b].advance, commands[b], events[b])) for b in order]
        errors = self._push_together(planned, starts, commands, events, outcomes) if planned else []
        for b, future in futures:
            outcomes[b] = future.result()
        if errors:
            raise errors[0]
        if hand_over:
            for b in batched + single + planned:
                self.worlds[b].hand_over(commands[b], events[b], outcomes[b])
        return outcomes

    def _push_together(self, planned: list[int], starts: dict, commands, events, outcomes) -> list[ConfigError]:
        """The periods of worlds ``planned``: each up to its push, the pushes planned together, each pulse applied."""
        from mecanum_sim.push_batch import plan_and_hold

        worlds = [self.worlds[b] for b in planned]
        for b, world in zip(planned, worlds):
            world.begin_push(commands[b], starts[b])
        base = [w._period * w.n_sub for w in worlds]
        disturbances = [next(e.disturbance for e in events[b] if e.step - b0 == starts[b]) for b, b0 in zip(planned, base)]
        index = self.robot.index
        held = [self.n_sub - starts[b] for b in planned]  # the commands are held to the period's end
        plans = plan_and_hold([w.model for w in worlds], [w.data for w in worlds], index.body, index.qpos, disturbances, held, nthread=self.nthread)
        errors, futures = [], []
        for b, world, (report, hold) in zip(planned, worlds, plans):
            if isinstance(report, ConfigError):
                world._begun = None
                errors.append(report)
            elif self._pool is None:
                outcomes[b] = world.finish_push(events[b], report, hold)
            else:  # the rest of a held pulse is one rollout: the worlds' run in parallel
                futures.append((b, self._pool.submit(world.finish_push, events[b], report, hold)))
        for b, future in futures:
            outcomes[b] = future.result()
        return errors

    def _per_world(self, value, kind, what: str) -> list:
        if isinstance(value, kind):
            return [value] * self.n_worlds
        values = list(value)
        if len(values) != self.n_worlds or not all(isinstance(v, kind) for v in values):
            raise ConfigError(f"{what} must be one {kind.__name__} or one per world ({self.n_worlds}).")
        return values

    def get_state(self) -> list:
        """A snapshot of every world (see ``MuJoCoBackend.get_state``)."""
        return [w.get_state() for w in self.worlds]

    def set_state(self, states: Sequence) -> None:
        """Restore one snapshot per world (from :meth:`get_state`, a ``BatchWorld`` or a ``mujoco`` backend)."""
        states = list(states)
        if len(states) != self.n_worlds:
            raise ConfigError(f"set_state needs one snapshot per world ({self.n_worlds}), got {len(states)}.")
        for world, state in zip(self.worlds, states):
            world.set_state(state)

    def physics_states(self) -> np.ndarray:
        """The mjSTATE_FULLPHYSICS state of every world, shape (B, nstate) (time, qpos, qvel, act, ...)."""
        out = np.empty((self.n_worlds, mujoco.mj_stateSize(self.worlds[0].model, _FULL)))
        for world, row in zip(self.worlds, out):
            mujoco.mj_getState(world.model, world.data, row, _FULL)
        return out

    def close(self) -> None:
        """Stop the thread pool (the worlds stay usable on the calling thread)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def __enter__(self) -> BatchedMuJoCoBackend:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _check_step(batch, commands, events, active):
    """A batch step's inputs as (commands (B, n_wheels), events per world, active per world).

    Raises:
        ConfigError: wrong shapes or lengths, or non-finite commands of active worlds.
    """
    n, nw = batch.n_worlds, batch.robot.n_wheels
    commands = np.asarray(commands, dtype=float)
    if commands.shape != (n, nw):
        raise ConfigError(f"commands must be wheel speeds [rad/s] of shape ({n}, {nw}), got shape {commands.shape}.")
    active = [True] * n if active is None else [bool(a) for a in active]
    events = [()] * n if events is None else [tuple(e) for e in events]
    if len(active) != n or len(events) != n:
        raise ConfigError(f"events and active need one entry per world ({n}), got {len(events)} and {len(active)}.")
    if not np.all(np.isfinite(commands[np.asarray(active, dtype=bool)])):
        raise ConfigError("commands of active worlds must be finite.")
    return commands, events, active


def _rollout_engine():
    """:func:`mecanum_sim.push_batch.rollout_engine` on the calling thread (imported here: the default rollout never needs it)."""
    from mecanum_sim.push_batch import rollout_engine

    return rollout_engine(1)


def _positive_int(value, what: str) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ConfigError(f"{what} must be a positive integer, got {value!r}.")


def batch_poses(poses: np.ndarray, n_worlds: int) -> np.ndarray:
    """``poses`` as (n_worlds, 3) finite [x, y, phi]: one pose of shape (3,) for all worlds, or one per world."""
    poses = np.asarray(poses, dtype=float)
    if poses.shape == (3,):
        poses = np.tile(poses, (n_worlds, 1))
    if poses.shape != (n_worlds, 3) or not np.all(np.isfinite(poses)):
        raise ConfigError(f"poses must be finite [x, y, phi] of shape (3,) or ({n_worlds}, 3), got shape {poses.shape}.")
    return poses
