"""B worlds of one chassis stepped together by MuJoCo Warp (``mujoco-warp``; a GPU, or Warp's CPU device).

The same interface as :class:`~mecanum_sim.backends.batched.BatchedMuJoCoBackend`
(``configure``, ``reset``, ``step(commands, events, active, hand_over=...)``,
``states``, ``worlds``, ``close``). Each world keeps a host mirror, a
:class:`~mecanum_sim.backends.batched.BatchWorld` with its own C ``MjData``,
which holds the world's state between periods. One :meth:`BatchedWarpBackend.step`:

1. uploads every mirror's state (time, qpos, qvel, act, qacc_warmstart) and the
   held commands to the device (``mjw.put_data`` made the B-world arrays once,
   with ``nconmax`` contacts and ``njmax`` constraints per world);
2. runs the period's ``n_sub`` ``mjw.step`` calls for all B worlds (captured
   once as a CUDA graph on a GPU);
3. downloads the final states into the mirrors of the held worlds and reads
   their planar state and faults with ``MuJoCoBackend``'s code (plus a fault
   ``mujoco_warning`` naming any Warp capacity overflow, e.g. ``NEFC`` when a
   world needs more than ``njmax`` constraints);
4. steps the worlds whose push starts in the period, or whose pulse runs on,
   on the host with C MuJoCo and the single-world path of :mod:`mecanum_sim.push`
   (their device result is discarded; the next upload carries their state).

Accuracy: Warp computes in float32 (solver tolerance at least 1e-6), C MuJoCo
in float64, so trajectories are close, not equal. Measured against single
``MuJoCoBackend`` episodes on Warp's CPU device (``tests/test_batched.py``
asserts these with margin): under random wheel commands <= 1e-6 m in pose
over 1.5 s; closed loop (MPC, 1.5 s) 4e-7 m and 1.2e-6 rad; but in the 0.5 s
after a 0.1 m push the pushed world drifted 2.5 mm from C MuJoCo (which
itself moves by only 1e-7 m for a 1e-7 m change of that state), and a
violent push (0.1 m in a 0.1 s pulse) gave 4-5 mm. Use it for ensembles
whose statistics matter, not for bitwise replays.

What was measured where: nothing here has a GPU. On Warp's CPU device
(warp-lang 1.20.1, mujoco-warp 4.0.0, mujoco 4.1.0) this backend was run and
tested for correctness; its speed there (~200-600 world-steps/s for 2-4
worlds, against ~20k steps/s of C MuJoCo on one core; kernel compilation
~30 s on first use, cached after) says nothing about a GPU. The CUDA path (device arrays on ``cuda:N``, the graph capture) has not
been run; ``benchmarks/bench_batch.py`` prints the GPU rates when a CUDA
device is present and says why it skips otherwise.

Per-world physical parameters are not batched on the device: :meth:`configure`
takes one set for all worlds.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import mujoco
import numpy as np

from mecanum_sim.backends.base import PhysicsParameters, PlanarState, PushEvent, StepOutcome
from mecanum_sim.backends.batched import BatchedMuJoCoBackend, BatchWorld, _check_step, _positive_int, batch_poses
from mecanum_sim.backends.faults import Fault, FaultLimits
from mecanum_sim.errors import ConfigError
from mecanum_sim.robot import RobotSpec

__all__ = ["BatchedWarpBackend", "CAPACITY_OVERFLOWS"]

#: Warp overflow flags that mean a world's physics is wrong (buffers too small), by name.
CAPACITY_OVERFLOWS = ("NEFC", "NJMAX_NNZ", "BROADPHASE", "NARROWPHASE", "CCD", "NVMAX", "EPA_HORIZON")
_FIELDS = ("qpos", "qvel", "act", "qacc_warmstart")


def _warp():
    """The ``warp`` and ``mujoco_warp`` modules, or a ConfigError saying how to install them."""
    try:
        import mujoco_warp as mjw
        import warp as wp
    except ImportError as exc:
        raise ConfigError(f"the Warp backend needs the optional extra: pip install -e '.[warp]' ({exc}).") from None
    return wp, mjw


class BatchedWarpBackend:
    """B worlds of one chassis model stepped by MuJoCo Warp (see the module docstring).

    Args:
        model: The chassis scene; each host mirror gets its own copy.
        robot: The chassis spec of ``model``.
        control_period_s: Length of one :meth:`step` [s], a multiple of the timestep.
        n_worlds: B, >= 1.
        device: Warp device (``"cpu"``, ``"cuda:0"``; None: Warp's default).
        nconmax: Contacts allocated per world (16 suffice for this chassis).
        njmax: Constraint rows allocated per world (64 suffice for this chassis).
        fault_limits: Thresholds of the physics fault checks.

    Raises:
        ConfigError: the extra is not installed, bad sizes, or a model MJWarp refuses.
    """

    name = "mujoco-warp"

    def __init__(
        self,
        model: mujoco.MjModel,
        robot: RobotSpec,
        control_period_s: float,
        n_worlds: int,
        *,
        device: str | None = None,
        nconmax: int = 16,
        njmax: int = 64,
        fault_limits: FaultLimits = FaultLimits(),
    ) -> None:
        _positive_int(n_worlds, "n_worlds")
        worlds = [BatchWorld(copy.copy(model), robot, control_period_s, fault_limits) for _ in range(n_worlds)]
        self._init(worlds, device, nconmax, njmax)

    @classmethod
    def from_worlds(cls, worlds: Sequence[BatchWorld], *, device: str | None = None, nconmax: int = 16, njmax: int = 64) -> BatchedWarpBackend:
        """A Warp batch of existing worlds (the backends of envs made with ``backend="mujoco-batched"``).

        Raises:
            ConfigError: as :meth:`BatchedMuJoCoBackend.from_worlds`, or worlds whose
                floor friction, chassis mass or centre of mass differ (one model on the device).
        """
        worlds = list(BatchedMuJoCoBackend.from_worlds(worlds, nthread=1).worlds)
        first = worlds[0].model
        for w in worlds[1:]:
            if not all(np.array_equal(getattr(w.model, f), getattr(first, f)) for f in ("geom_friction", "body_mass", "body_ipos")):
                raise ConfigError("the worlds of a Warp batch need the same physical parameters (one model on the device); randomize none of friction, payload or centre of mass.")
        batch = cls.__new__(cls)
        batch._init(worlds, device, nconmax, njmax)
        return batch

    def _init(self, worlds: list[BatchWorld], device: str | None, nconmax: int, njmax: int) -> None:
        for value, what in ((nconmax, "nconmax"), (njmax, "njmax")):
            _positive_int(value, what)
        self._wp, self._mjw = _warp()
        if self._wp.config.log_level < self._wp.LOG_WARNING:  # no line per loaded kernel module
            self._wp.config.log_level = self._wp.LOG_WARNING
        self._wp.init()
        self.device = self._wp.get_device(device)
        self.worlds: tuple[BatchWorld, ...] = tuple(worlds)
        self.robot = worlds[0].robot
        self.n_sub = worlds[0].n_sub
        self.control_period_s = worlds[0].control_period_s
        self._sizes = (int(nconmax), int(njmax))
        self._graph = None
        self._put_model()

    def _put_model(self) -> None:
        wp, mjw = self._wp, self._mjw
        host = self.worlds[0]
        with wp.ScopedDevice(self.device):
            try:
                self._m = mjw.put_model(host.model)
            except (NotImplementedError, ValueError) as exc:
                raise ConfigError(f"MuJoCo Warp refuses this model: {exc}") from None
            self._d = mjw.put_data(host.model, host.data, nworld=self.n_worlds, nconmax=self._sizes[0], njmax=self._sizes[1])
        self._graph = None

    @property
    def n_worlds(self) -> int:
        """B, the number of worlds."""
        return len(self.worlds)

    @property
    def states(self) -> list[PlanarState]:
        """The planar state of every world after its latest period."""
        return [w.state for w in self.worlds]

    def configure(self, physics: PhysicsParameters | Sequence[PhysicsParameters]) -> None:
        """Apply one set of physical parameters to every world (before :meth:`reset`).

        Raises:
            ConfigError: different parameters per world (not batched on the device).
        """
        if not isinstance(physics, PhysicsParameters):
            physics = list(physics)
            if len(physics) != self.n_worlds or any(p != physics[0] for p in physics):
                raise ConfigError("the Warp backend takes one PhysicsParameters for all worlds (per-world parameters are not batched on the device).")
            physics = physics[0]
        for world in self.worlds:
            world.configure(physics)
        self._put_model()

    def reset(self, poses: np.ndarray) -> None:
        """Put world b at rest at ``poses[b]`` [m, m, rad] (shape (3,) for all, or (B, 3))."""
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
        """Advance every active world by one control period (as ``BatchedMuJoCoBackend.step``)."""
        commands, events, active = _check_step(self, commands, events, active)
        held = [b for b in range(self.n_worlds) if active[b] and not events[b] and not self.worlds[b].pulsing]
        single = [b for b in range(self.n_worlds) if active[b] and b not in held]
        outcomes: list[StepOutcome | None] = [None] * self.n_worlds
        if held:
            result = self._device_period(commands)
            for b in held:
                outcomes[b] = self.worlds[b].advance(commands[b], physics=lambda w, b=b: _load(w, result, b))
                overflow = _overflow_names(int(result["overflow"][b]), self._mjw)
                if overflow and outcomes[b].fault is None:
                    outcomes[b] = StepOutcome(push=None, fault=Fault("mujoco_warning", f"MuJoCo Warp overflow: {overflow}"))
        for b in single:
            outcomes[b] = self.worlds[b].advance(commands[b], events[b])
        if hand_over:
            for b in held + single:
                self.worlds[b].hand_over(commands[b], events[b], outcomes[b])
        return outcomes

    def _device_period(self, commands: np.ndarray) -> dict[str, np.ndarray]:
        """Upload the mirrors and commands, run ``n_sub`` steps on the device, download the states."""
        wp, d = self._wp, self._d
        datas = [w.data for w in self.worlds]
        with wp.ScopedDevice(self.device):
            for field in _FIELDS:
                getattr(d, field).assign(np.array([getattr(x, field) for x in datas], dtype=np.float32))
            d.time.assign(np.array([x.time for x in datas], dtype=np.float32))
            d.ctrl.assign(commands.astype(np.float32))
            d.overflow.zero_()
            self._run_steps()
            out = {field: getattr(d, field).numpy().astype(float) for field in _FIELDS}
            out["time"] = np.array([x.time for x in datas]) + self.n_sub * self.robot.timestep_s
            out["overflow"] = d.overflow.numpy()
        return out

    def _run_steps(self) -> None:
        wp, mjw = self._wp, self._mjw
        if not self.device.is_cuda:
            for _ in range(self.n_sub):
                mjw.step(self._m, self._d)
            return
        if self._graph is None:  # not run here: no GPU on the machines this was written on
            with wp.ScopedCapture() as capture:
                for _ in range(self.n_sub):
                    mjw.step(self._m, self._d)
            self._graph = capture.graph
        wp.capture_launch(self._graph)

    def close(self) -> None:
        """Drop the device arrays."""
        self._m = self._d = self._graph = None

    def __enter__(self) -> BatchedWarpBackend:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _load(world: BatchWorld, result: dict[str, np.ndarray], b: int) -> None:
    """Write world ``b``'s downloaded state into its mirror's ``MjData`` (the time in float64 on the host)."""
    d = world.data
    for field in _FIELDS:
        getattr(d, field)[:] = result[field][b]
    d.time = result["time"][b]


def _overflow_names(flags: int, mjw) -> str:
    names = [n for n in CAPACITY_OVERFLOWS if flags & int(getattr(mjw.OverflowType, n))]
    return ", ".join(names)
