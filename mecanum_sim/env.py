"""``MecanumTrack-v0``: path tracking of the Mecanum chassis as a Gymnasium environment."""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from mecanum_sim.chassis_report import read_state
from mecanum_sim.disturbance import Disturbance, PushReport, calibrate_push, parse_disturbance
from mecanum_sim.errors import ConfigError
from mecanum_sim.kinematics import ChassisKinematics, integrate_pose, rotation, twist_between, wrap_angle
from mecanum_sim.model import ChassisIndex, kinematics_from_model, load_model
from mecanum_sim.paths import Path, get_path

__all__ = ["MecanumTrackEnv", "EnvState", "Frames", "BACKENDS", "PAPER_DISTURBANCE"]

BACKENDS = ("mujoco", "kinematic")
#: Sentinel default of ``disturbance``: the paper's push for the chosen path.
PAPER_DISTURBANCE = "paper"


@dataclass
class Frames:
    """Poses of every body of the model, sampled for visualisation.

    Attributes:
        t: Sample times [s], shape (F,).
        xpos: Body positions in the world [m], shape (F, nbody, 3).
        xquat: Body orientations (w, x, y, z), shape (F, nbody, 4).
    """

    t: np.ndarray
    xpos: np.ndarray
    xquat: np.ndarray


_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


@dataclass(frozen=True)
class EnvState:
    """What :meth:`MecanumTrackEnv.get_state` returns: step index, planar state, MuJoCo integration state."""

    k: int
    pose: np.ndarray
    wheel_speeds: np.ndarray
    wheel_angles: np.ndarray
    twist: np.ndarray
    slip: np.ndarray
    pulse: tuple | None
    done: bool
    physics: np.ndarray | None
    warnings0: np.ndarray


class MecanumTrackEnv(gym.Env):
    """Track a reference path with a 4-wheel Mecanum chassis.

    ## Description
    The chassis of ``models/mecanum.xml`` (four Mecanum wheels with passive
    rollers, alpha = 45/135/-135/-45 deg, l = 0.291 m) must follow a
    time-parametrised reference pose ``[x, y, phi](t)``: the paper's circle
    (Path I, Eq. 33), its infinity figure (Path II, Eq. 34), a callable or a CSV
    file. One step is one control period of physics at a constant wheel-speed
    command. Backends: ``"mujoco"`` (contact physics, roller slip) or
    ``"kinematic"`` (the paper's ideal model, Eq. 8 integrated exactly).

    ## Action Space
    ``Box(-7, 7, (4,), float32)``: wheel-speed commands [rad/s] for wheels
    1..4 (alpha = 45, 135, -135, -45 deg). Non-finite values or a wrong shape
    raise ``ValueError``; finite values outside the actuator range are clipped
    to it (the clipped command is ``info["command"]``).

    ## Observation Space
    ``Box(-inf, inf, (10 + 3 * preview_steps,), float32)``:

    | index | meaning | unit |
    |---|---|---|
    | 0-1 | reference position minus P, in the chassis frame | m |
    | 2 | reference heading minus phi, wrapped | rad |
    | 3-5 | measured body twist vx, vy, omega | m/s, rad/s |
    | 6-9 | measured wheel speeds | rad/s |
    | 10+3i .. 12+3i | reference at t + (i+1) control periods relative to the robot (x, y in the chassis frame, wrapped heading) | m, rad |

    ## Rewards
    ``reward = reward_distance + reward_heading`` with ``reward_distance =
    -distance_weight * |p_ref - p|`` [m] and ``reward_heading = -heading_weight *
    |phi_ref - phi|`` [rad], both in ``info``.

    ## Starting State
    The path's start pose (the paper's: [0, 0, 0] on Path I, [1.1, 0.6, 0] on
    Path II) or ``initial_pose``, at rest. ``reset(options={"initial_pose": ...})``
    overrides it for one episode. The dynamics are deterministic; the seed only
    seeds ``np_random`` for wrappers and agents.

    ## Episode End
    Truncated when ``duration`` is reached (the env's own time limit, so it is
    right for any ``duration``). Terminated when the distance error exceeds
    ``max_distance_error`` [m] (``info["termination_reason"] = "off_path"``) or
    the physics faults (a MuJoCo warning or a non-finite state:
    ``"physics_fault: ..."``).

    ## Info
    ``time`` [s], ``pose``, ``reference`` (pose at this time), ``dl`` and
    ``dphi`` (the paper's Eq. 29: 100 x distance error [m], 100 x heading error
    [rad]), ``dl_signed`` (dl with the sign of the cross-track side, left of the
    reference direction positive), ``wheel_speeds`` (measured, mean over the
    period on the mujoco backend), ``body_twist`` (mean over the period),
    ``slip`` (body twist implied by the mean wheel speeds through the no-slip
    kinematics minus the measured mean body twist), ``command``, ``reward_*``,
    and ``push`` (a :class:`~mecanum_sim.disturbance.PushReport`) in the step
    where the disturbance starts.

    ## Arguments
    - ``path``: ``"circle"`` | ``"infinity"`` | callable ``t -> pose`` | CSV file | ``Path``.
    - ``backend``: ``"mujoco"`` (default) or ``"kinematic"``.
    - ``control_period``: seconds per step [s], default 0.5 (the paper's T);
      a multiple of the physics timestep.
    - ``duration``: episode length [s], default 30.
    - ``disturbance``: ``"paper"`` (default: the path's push, 0.2 m / 0.1 m in X
      at 10 s; none on user paths or episodes that end before 10 s), ``None``
      for none, metres in X at 10 s, a dict of
      :class:`~mecanum_sim.disturbance.Disturbance` fields or a ``Disturbance``
      (its time must lie within the episode).
    - ``variant``: model variant (``"default"``, ``"low_friction"``).
    - ``floor_friction``: override of the floor's sliding friction [-].
    - ``initial_pose``: start pose ``[x, y, phi]``; default the path's.
    - ``max_distance_error``: termination threshold [m], default 2.0; None disables.
    - ``preview_steps``: reference poses ahead in the observation, default 5.
    - ``distance_weight``, ``heading_weight``: reward weights, default 1.0 and 0.1.
    - ``frame_rate``: if set [Hz], body poses are sampled for recordings
      (``env.unwrapped.frames``); default None.

    ## Version History
    - v0: initial version.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        path: str | Path | object = "circle",
        backend: str = "mujoco",
        control_period: float = 0.5,
        duration: float = 30.0,
        disturbance: object = PAPER_DISTURBANCE,
        variant: str = "default",
        floor_friction: float | None = None,
        initial_pose: np.ndarray | None = None,
        max_distance_error: float | None = 2.0,
        preview_steps: int = 5,
        distance_weight: float = 1.0,
        heading_weight: float = 0.1,
        frame_rate: float | None = None,
    ):
        if backend not in BACKENDS:
            raise ConfigError(f"Unknown backend {backend!r}. Available: {', '.join(BACKENDS)}.")
        self.backend = backend
        self.path = get_path(path)
        self.variant = variant
        self.floor_friction = floor_friction
        self.model = load_model(variant, floor_friction=floor_friction)
        self.data = mujoco.MjData(self.model)
        self.index = ChassisIndex(self.model)
        self.kinematics: ChassisKinematics = kinematics_from_model(self.model)[0]
        #: The 3x4 wheel-to-body matrix of the loaded model (body twist = M @ u).
        self.wheel_to_body = self.kinematics.body_from_wheel
        self.ctrl_low = self.index.ctrl_range[:, 0].copy()
        self.ctrl_high = self.index.ctrl_range[:, 1].copy()

        if not np.isfinite(control_period) or control_period <= 0.0:
            raise ConfigError(f"control_period must be a positive time [s], got {control_period!r}.")
        dt = self.model.opt.timestep
        n_sub = int(round(control_period / dt))
        if n_sub < 1 or abs(n_sub * dt - control_period) > 1e-9:
            raise ConfigError(
                f"control_period {control_period!r} s must be a positive multiple of the physics timestep {dt} s."
            )
        self.control_period = float(control_period)
        self._n_sub = n_sub
        if not np.isfinite(duration) or duration < control_period:
            raise ConfigError(f"duration must be at least one control period ({control_period} s), got {duration!r}.")
        self.duration = float(duration)
        self.n_steps = int(np.floor(duration / control_period + 1e-9))

        paper = isinstance(disturbance, str) and disturbance == PAPER_DISTURBANCE
        if paper:
            disturbance = self.path.default_disturbance_m or None
        self.disturbance: Disturbance | None = parse_disturbance(disturbance)
        if paper and self.disturbance is not None and self.disturbance.time_s >= self.duration:
            self.disturbance = None  # the paper's push (t = 10 s) is not part of a shorter episode
        if self.disturbance is not None and self.disturbance.time_s >= self.duration:
            raise ConfigError(
                f"disturbance at t = {self.disturbance.time_s:g} s is not within the {self.duration:g} s episode; "
                "give a time < duration or disturbance=None."
            )

        self._initial_pose = self._check_pose(self.path.start_pose if initial_pose is None else initial_pose, "initial_pose")
        if max_distance_error is not None and not (np.isfinite(max_distance_error) and max_distance_error > 0):
            raise ConfigError(f"max_distance_error must be a positive distance [m] or None, got {max_distance_error!r}.")
        self.max_distance_error = max_distance_error
        if not isinstance(preview_steps, (int, np.integer)) or preview_steps < 0:
            raise ConfigError(f"preview_steps must be an integer >= 0, got {preview_steps!r}.")
        self.preview_steps = int(preview_steps)
        self.distance_weight = float(distance_weight)
        self.heading_weight = float(heading_weight)
        if frame_rate is not None:
            if not np.isfinite(frame_rate) or frame_rate <= 0 or frame_rate > 1.0 / dt + 1e-9:
                raise ConfigError(f"frame_rate must be a rate in (0, {1.0 / dt:g}] Hz (at most one frame per physics step) or None, got {frame_rate!r}.")
            self._frame_every = max(1, int(round(1.0 / (frame_rate * dt))))
        else:
            self._frame_every = None

        self.action_space = spaces.Box(
            low=self.ctrl_low.astype(np.float32), high=self.ctrl_high.astype(np.float32), dtype=np.float32
        )
        n_obs = 10 + 3 * self.preview_steps
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n_obs,), dtype=np.float32)

        self._qpos0 = self.model.qpos0.copy()
        cache_times = self.control_period * np.arange(self.n_steps + self.preview_steps + 1)
        self._ref_cache = self.path.sample(cache_times)
        # Direction of travel at the samples, for the cross-track sign of dl (once, not every step).
        self._ref_vel_cache = self.path.velocity(cache_times)[:, :2]
        self._k = 0
        self._pose = self._initial_pose.copy()
        self._wheel_speeds = np.zeros(4)
        self._wheel_angles = np.zeros(4)
        self._twist = np.zeros(3)
        self._slip = np.zeros(3)
        self._done = True  # until reset(): gymnasium's API starts every episode with reset()
        self.frames: Frames | None = None
        self._frame_buf: tuple[list, list, list] | None = None
        self._pulse: tuple[int, int, np.ndarray] | None = None
        self._warnings0 = np.zeros(len(self.data.warning), dtype=int)

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _check_pose(pose, name: str) -> np.ndarray:
        arr = np.asarray(pose, dtype=float)
        if arr.shape != (3,) or not np.all(np.isfinite(arr)):
            raise ConfigError(f"{name} must be 3 finite numbers [x m, y m, phi rad], got {pose!r}.")
        return arr.copy()

    @property
    def frame_period(self) -> float | None:
        """Time between recorded frames [s] (a multiple of the physics step), or None without frames."""
        return None if self._frame_every is None else self._frame_every * self.model.opt.timestep

    @property
    def done(self) -> bool:
        """True before the first reset and after the episode has ended (step() then raises)."""
        return self._done

    @property
    def time(self) -> float:
        """Simulated time of the current state [s]."""
        return self._k * self.control_period

    def reference_samples(self, extra_steps: int = 0) -> np.ndarray:
        """The reference sampled every control period from t = 0, shape (n_steps + 1 + extra_steps, 3).

        This is what a controller is handed (row k = reference at t = k T).
        """
        if extra_steps <= self.preview_steps:
            return self._ref_cache[: self.n_steps + 1 + extra_steps].copy()
        return self.path.sample(self.control_period * np.arange(self.n_steps + 1 + extra_steps))

    def _reference(self, k: int) -> np.ndarray:
        if k < len(self._ref_cache):
            return self._ref_cache[k]
        return self.path.sample(np.array([k * self.control_period]))[0]

    def _place_chassis(self, pose: np.ndarray) -> None:
        q = self.index.qpos
        self.data.qpos[q] = pose[0]
        self.data.qpos[q + 1] = pose[1]
        self.data.qpos[q + 3 : q + 7] = [np.cos(pose[2] / 2), 0.0, 0.0, np.sin(pose[2] / 2)]

    def _start_frames(self) -> None:
        if self._frame_every is None:
            return
        self._frame_buf = ([], [], [])
        self._append_frame(0.0)

    def _append_frame(self, t: float) -> None:
        if self.backend == "kinematic":
            self._place_chassis(self._pose)
            self.data.qpos[self.model.jnt_qposadr[self.index.wheel_joints]] = self._wheel_angles
        # After mj_step the body poses lag qpos by one step; refresh them.
        mujoco.mj_kinematics(self.model, self.data)
        ts, xpos, xquat = self._frame_buf
        ts.append(t)
        xpos.append(self.data.xpos.copy())
        xquat.append(self.data.xquat.copy())

    def _finish_frames(self) -> None:
        if self._frame_buf is not None:
            ts, xpos, xquat = self._frame_buf
            if ts[-1] < self.time - 1e-9:  # the episode's end is always a frame
                self._append_frame(self.time)
            self.frames = Frames(np.array(ts), np.array(xpos), np.array(xquat))

    def _errors(self, pose: np.ndarray, ref: np.ndarray) -> tuple[float, float, float]:
        delta = ref[:2] - pose[:2]
        distance = float(np.hypot(*delta))
        heading = float(wrap_angle(ref[2] - pose[2]))
        # Cross-track side: positive when the robot is left of the reference's direction of travel.
        vel = self._ref_vel_cache[self._k]
        side = float(np.sign(vel[0] * (-delta[1]) - vel[1] * (-delta[0]))) or 1.0
        return distance, heading, side

    def _observation(self) -> np.ndarray:
        pose = self._pose
        R = rotation(pose[2])
        ref = self._reference(self._k)
        parts = [
            (R @ np.array([ref[0] - pose[0], ref[1] - pose[1], 0.0]))[:2],
            [wrap_angle(ref[2] - pose[2])],
            self._twist,
            self._wheel_speeds,
        ]
        for i in range(1, self.preview_steps + 1):
            r = self._reference(self._k + i)
            parts.append((R @ np.array([r[0] - pose[0], r[1] - pose[1], 0.0]))[:2])
            parts.append([wrap_angle(r[2] - pose[2])])
        return np.concatenate(parts).astype(np.float32)

    def _info(self) -> dict:
        ref = self._reference(self._k)
        distance, heading, side = self._errors(self._pose, ref)
        reward_distance = -self.distance_weight * distance
        reward_heading = -self.heading_weight * abs(heading)
        return {
            "time": self.time,
            "pose": self._pose.copy(),
            "reference": ref.copy(),
            "dl": 100.0 * distance,
            "dl_signed": 100.0 * distance * side,
            "dphi": 100.0 * heading,
            "wheel_speeds": self._wheel_speeds.copy(),
            "body_twist": self._twist.copy(),
            "slip": self._slip.copy(),
            "reward_distance": reward_distance,
            "reward_heading": reward_heading,
        }

    # ------------------------------------------------------------------ API
    def get_state(self) -> EnvState:
        """Snapshot of the episode (physics and bookkeeping) for what-if rollouts.

        ``set_state`` on this env, or on another env made with the same
        arguments, continues bit-identically. Recorded frames are not part of it.
        """
        physics = None
        if self.backend == "mujoco":
            physics = np.empty(mujoco.mj_stateSize(self.model, _STATE_SPEC))
            mujoco.mj_getState(self.model, self.data, physics, _STATE_SPEC)
        return EnvState(
            self._k, self._pose.copy(), self._wheel_speeds.copy(), self._wheel_angles.copy(), self._twist.copy(),
            self._slip.copy(), self._pulse, self._done, physics, self._warnings0.copy(),
        )

    def set_state(self, state: EnvState) -> None:
        """Restore a :meth:`get_state` snapshot (frame sampling restarts empty)."""
        if not isinstance(state, EnvState):
            raise TypeError(f"set_state() needs an EnvState from get_state(), got {type(state).__name__}")
        if (state.physics is None) != (self.backend != "mujoco") or (
            state.physics is not None and state.physics.shape != (mujoco.mj_stateSize(self.model, _STATE_SPEC),)
        ):
            raise ConfigError("this EnvState comes from an env with another backend or model")
        self._k = state.k
        self._pose = state.pose.copy()
        self._wheel_speeds = state.wheel_speeds.copy()
        self._wheel_angles = state.wheel_angles.copy()
        self._twist = state.twist.copy()
        self._slip = state.slip.copy()
        self._pulse = state.pulse
        self._done = state.done
        self._warnings0 = state.warnings0.copy()
        if state.physics is not None:
            mujoco.mj_setState(self.model, self.data, state.physics, _STATE_SPEC)
        self.frames = None
        self._frame_buf = None
        if self._frame_every is not None:
            self._frame_buf = ([], [], [])
            self._append_frame(self.time)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        pose = self._initial_pose
        if options and "initial_pose" in options:
            pose = self._check_pose(options["initial_pose"], "options['initial_pose']")
        self._k = 0
        self._pose = pose.copy()
        self._wheel_speeds = np.zeros(4)
        self._wheel_angles = np.zeros(4)
        self._twist = np.zeros(3)
        self._slip = np.zeros(3)
        self._done = False
        self.frames = None
        self._frame_buf = None
        self._pulse = None
        mujoco.mj_resetData(self.model, self.data)
        if self.backend == "mujoco":
            self.data.qpos[:] = self._qpos0
            self._place_chassis(pose)
            mujoco.mj_forward(self.model, self.data)
            self._warnings0 = np.array([w.number for w in self.data.warning])
        self._start_frames()
        return self._observation(), self._info()

    def _check_action(self, action) -> np.ndarray:
        try:
            a = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"Action must be 4 wheel speeds [rad/s], got {action!r}.") from None
        if a.shape != (4,):
            raise ValueError(f"Action must have shape (4,) (wheel speeds [rad/s]), got shape {a.shape}.")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"Action must be finite, got {a}.")
        return np.clip(a, self.ctrl_low, self.ctrl_high)

    def step(self, action):
        if self._done:
            raise RuntimeError("No episode is running (not reset yet, or it has ended): call reset() before step().")
        command = self._check_action(action)
        t0 = self.time
        push = None
        if self.backend == "mujoco":
            push, fault = self._step_mujoco(command, t0)
        else:
            push, fault = self._step_kinematic(command, t0)
        self._k += 1
        info = self._info()
        info["command"] = command
        if push is not None:
            info["push"] = push
        reward = info["reward_distance"] + info["reward_heading"]
        terminated = False
        if fault is not None:
            terminated = True
            info["termination_reason"] = f"physics_fault: {fault}"
        elif self.max_distance_error is not None and info["dl"] / 100.0 > self.max_distance_error:
            terminated = True
            info["termination_reason"] = "off_path"
        truncated = (not terminated) and self._k >= self.n_steps
        if truncated:
            info["termination_reason"] = "duration"
        if terminated or truncated:
            self._done = True
            self._finish_frames()
        return self._observation(), float(reward), terminated, truncated, info

    def _push_starts_in(self, t0: float) -> bool:
        d = self.disturbance
        return d is not None and t0 - 1e-9 <= d.time_s < t0 + self.control_period - 1e-9

    def _step_kinematic(self, command: np.ndarray, t0: float):
        twist = self.wheel_to_body @ command
        dt = self.model.opt.timestep
        # Integrate piecewise between frame samples and the push, exactly (closed form).
        cuts = {self._n_sub}
        base = self._k * self._n_sub  # global index of this period's first physics step
        fe = self._frame_every
        if fe is not None:
            # Frames sit on a global grid of physics steps, so their spacing is uniform across periods.
            cuts.update(g - base for g in range((base // fe + 1) * fe, base + self._n_sub + 1, fe))
        push = None
        push_at = None
        if self._push_starts_in(t0):
            push_at = int(round((self.disturbance.time_s - t0) / dt))
            cuts.add(push_at)
        done = 0
        for cut in sorted(cuts):
            self._pose = integrate_pose(self._pose, twist, (cut - done) * dt)
            self._wheel_angles = self._wheel_angles + command * (cut - done) * dt
            done = cut
            if cut == push_at:
                self._pose[:2] += self.disturbance.offset
                d = self.disturbance
                push = PushReport(d.time_s, 0.0, d.displacement_m, d.displacement_m, np.zeros(3), tuple(d.direction))
            if fe is not None and (base + cut) % fe == 0:
                self._append_frame(t0 + cut * dt)
        self._wheel_speeds = command.copy()
        self._twist = twist
        self._slip = np.zeros(3)
        return push, None

    def _step_mujoco(self, command: np.ndarray, t0: float):
        m, d = self.model, self.data
        d.ctrl[self.index.actuators] = command
        wheel_q = m.jnt_qposadr[self.index.wheel_joints]
        angles0 = d.qpos[wheel_q].copy()
        pose0 = self._pose.copy()
        dt = m.opt.timestep
        n = self._n_sub
        base = self._k * n  # global index of this period's first physics step
        push = None
        if self._push_starts_in(t0):
            dist = self.disturbance
            push = calibrate_push(m, d, self.index.body, dist)
            first = base + int(round((dist.time_s - t0) / dt))
            self._pulse = (first, first + max(1, int(round(dist.pulse_s / dt))), push.force)
        i = 0
        while i < n:
            # Physics in chunks: one step at a time during the push pulse, up to the next frame otherwise.
            stop = n
            if self._frame_every is not None:
                fe = self._frame_every
                stop = min(n, ((base + i) // fe + 1) * fe - base)
            if self._pulse is not None:
                first, last, force = self._pulse
                g = base + i
                if g < first:
                    stop = min(stop, first - base)
                elif g < last:
                    # Half-sine profile sampled at mid-step (the same as the calibration).
                    d.xfrc_applied[self.index.body, :3] = force * np.sin(np.pi * (g - first + 0.5) / (last - first))
                    stop = i + 1
            mujoco.mj_step(m, d, nstep=stop - i)
            i = stop
            if self._pulse is not None and base + i >= self._pulse[1]:
                d.xfrc_applied[self.index.body, :3] = 0.0
                self._pulse = None
            if self._frame_every is not None and (base + i) % self._frame_every == 0:
                self._append_frame(t0 + i * dt)
        fault = self._physics_fault()
        if fault is not None:
            return push, fault
        state = read_state(self.index, d)
        # Keep phi continuous across +-pi (the kinematic backend never wraps it either).
        pose = state.pose
        pose[2] = pose0[2] + wrap_angle(pose[2] - pose0[2])
        self._pose = pose
        self._wheel_speeds = (d.qpos[wheel_q] - angles0) / self.control_period
        self._twist = twist_between(pose0, pose, self.control_period)
        self._slip = self.wheel_to_body @ self._wheel_speeds - self._twist
        return push, None

    def _physics_fault(self) -> str | None:
        counts = np.array([w.number for w in self.data.warning])
        new = np.nonzero(counts > self._warnings0)[0]
        if len(new):
            return ", ".join(mujoco.mjtWarning(i).name for i in new)
        if not (np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel))):
            return "non-finite state"
        return None
