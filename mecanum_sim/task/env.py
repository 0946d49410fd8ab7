"""``MecanumTrack-v0``: path tracking of the Mecanum chassis as a Gymnasium environment.

The env is the task: reference path, errors, observation, reward and
termination. The physics is a backend from :data:`mecanum_sim.registry.BACKENDS`
(:mod:`mecanum_sim.physics.backends`) and the chassis a :class:`~mecanum_sim.physics.robot.RobotSpec`
read from the model; recordings attach a :class:`~mecanum_sim.physics.frames.FrameSampler`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

import mecanum_sim.physics.backends  # noqa: F401  (registers the built-in backends)
from mecanum_sim.errors import ConfigError
from mecanum_sim.physics.backends.base import PhysicsBackend, PhysicsParameters, PushEvent
from mecanum_sim.physics.disturbance import Disturbance
from mecanum_sim.physics.frames import Frames, FrameSampler
from mecanum_sim.physics.model_cache import load_chassis
from mecanum_sim.physics.robot import RobotSpec
from mecanum_sim.registry import BACKENDS
from mecanum_sim.task.paths import Path, get_path
from mecanum_sim.task.reference import ReferenceWindow
from mecanum_sim.task.reward import TrackingReward
from mecanum_sim.task.scenario import Randomization, Scenario, draw_scenario, parse_randomization
from mecanum_sim.task.validation import (
    MAX_EPISODE_STEPS,
    PAPER_DISTURBANCE,
    episode_disturbance,
    episode_duration,
    pose3,
    real_number,
    wheel_command,
)

__all__ = ["MecanumTrackEnv", "EnvState", "Frames", "MAX_EPISODE_STEPS", "PAPER_DISTURBANCE"]

#: Keys ``reset(options=...)`` accepts.
RESET_OPTIONS = ("initial_pose",)


@dataclass(frozen=True)
class EnvState:
    """What :meth:`MecanumTrackEnv.get_state` returns: control step, episode flag, the backend's snapshot."""

    k: int
    done: bool
    physics: Any
    scenario: tuple


class MecanumTrackEnv(gym.Env):
    """Track a reference path with a Mecanum chassis: the task (errors, observation, reward, termination).

    ## Description
    The chassis of ``models/mecanum.xml`` (four Mecanum wheels with passive
    rollers, alpha = 45/135/-135/-45 deg, l = 0.291 m) must follow a
    time-parametrised reference pose ``[x, y, phi](t)``: the paper's circle
    (Path I, Eq. 33), its infinity figure (Path II, Eq. 34), a callable or a CSV
    file. One step is one control period of physics at a constant wheel-speed
    command. The physics is a backend (``mecanum_sim.physics.backends``): ``"mujoco"``
    (contact physics, roller slip) or ``"kinematic"`` (the paper's ideal model,
    Eq. 8 integrated exactly); the env itself holds only the task.

    ## Action Space
    ``Box(low, high, (n_wheels,), float32)`` with the bounds of the wheel
    actuators' ``ctrlrange`` (shipped chassis: 4 wheels, +-7 rad/s, the paper's
    Eq. 31): wheel-speed commands [rad/s] in the model's actuator order (shipped
    chassis: alpha = 45, 135, -135, -45 deg). Non-finite values or a wrong shape
    raise ``ValueError``; finite values outside the actuator range are clipped
    to it (the clipped command is ``info["command"]``).

    ## Observation Space
    ``Box(-inf, inf, (6 + n_wheels + 3 * preview_steps,), float32)``:

    | index | meaning | unit |
    |---|---|---|
    | 0-1 | reference position minus P, in the chassis frame | m |
    | 2 | reference heading minus phi, wrapped | rad |
    | 3-5 | measured body twist vx, vy, omega | m/s, rad/s |
    | 6 .. 5+n | measured wheel speeds (n = n_wheels, 4 for the shipped chassis) | rad/s |
    | 6+n+3i .. 8+n+3i | reference at t + (i+1) control periods relative to the robot (x, y in the chassis frame, wrapped heading) | m, rad |

    ## Rewards
    ``reward = reward_distance + reward_heading`` (both in ``info``). With
    ``reward="tracking"`` (default) each step earns a bounded score in [0, 1]:
    the weighted mean of dm_control-style tolerances of the distance error
    (1 within 1 cm, 0.1 at 51 cm) and of the heading error (1 within 0.01 rad,
    0.1 at 0.51 rad), weights ``distance_weight`` and ``heading_weight``; ending
    an episode early is never better than staying (see :mod:`mecanum_sim.task.reward`).
    ``reward="error_penalty"`` is the ``-v0`` reward ``-w_d |p_ref - p| - w_h
    |phi_ref - phi|`` [m, rad].

    ## Starting State
    At rest at the nominal start pose (the path's: the paper's [0, 0, 0] on
    Path I, [1.1, 0.6, 0] on Path II; or ``initial_pose``; or
    ``reset(options={"initial_pose": ...})`` for one episode) plus the seed's
    start noise: by default uniform +-2 mm on x, y and +-2 mrad on phi. The
    seed draws the whole scenario (``randomization``, see
    :mod:`mecanum_sim.task.scenario`): same seed, bit-identical episode; what was
    drawn is ``info["scenario"]`` at reset. ``randomization="none"`` gives the
    paper's exact start for every seed.

    ## Episode End
    Truncated when ``duration`` is reached (the env's own time limit, so it is
    right for any ``duration``). Terminated when the distance error exceeds
    ``max_distance_error`` [m] (``info["termination_reason"] = "off_path"``) or
    the physics faults: ``"physics_fault: <kind>"`` with ``kind`` one of
    ``mujoco_warning``, ``non_finite``, ``below_floor``, ``airborne``,
    ``tilted``, ``overspeed`` (see ``mecanum_sim.physics.backends.faults``) and the
    measured values in ``info["fault"]``.

    ## Info
    ``is_success`` at the episode's end (it reached ``duration`` and over its last
    quarter the distance error stayed <= ``success_distance_m`` and the heading
    error <= ``success_heading_rad``), ``scenario`` at reset, ``time`` [s], ``pose``, ``reference`` (pose at this time), ``dl`` and
    ``dphi`` (the paper's Eq. 29: 100 x distance error [m], 100 x heading error
    [rad]), ``dl_signed`` (dl with the sign of the cross-track side, left of the
    reference direction positive), ``wheel_speeds`` (measured, mean over the
    period on the mujoco backend), ``body_twist`` (mean over the period),
    ``slip`` (body twist implied by the mean wheel speeds through the no-slip
    kinematics minus the measured mean body twist), ``command``, ``reward_*``,
    and ``push`` (a :class:`~mecanum_sim.physics.disturbance.PushReport`) and
    ``push_heading_kick_rad`` in the step where the disturbance starts.

    ## Arguments
    - ``path``: ``"circle"`` | ``"infinity"`` | callable ``t -> pose`` | CSV file | ``Path``.
    - ``backend``: a name registered in ``mecanum_sim.registry.BACKENDS``:
      ``"mujoco"`` (default) or ``"kinematic"``.
    - ``control_period``: seconds per step [s], default 0.5 (the paper's T);
      a multiple of the physics timestep.
    - ``duration``: episode length [s], default 30.
    - ``disturbance``: ``"paper"`` (default: the path's push, 0.2 m / 0.1 m in X
      at 10 s; none on user paths or episodes that end before 10 s), ``None``
      for none, metres in X at 10 s, a dict of
      :class:`~mecanum_sim.physics.disturbance.Disturbance` fields or a ``Disturbance``
      (it must complete within the episode: a pulse must end by its end).
    - ``variant``: model variant registered in ``mecanum_sim.registry.VARIANTS``
      (``"default"``, ``"low_friction"``, ``"fast"``: 8 rollers at a 4 ms step,
      2.4x cheaper, for throughput; its control period must be a multiple of
      4 ms and its tracking numbers differ from the default's, models/README.md).
    - ``xml_file``: a scene file of your own (a chassis body and free joint
      named ``chassis`` with wheel actuators); overrides ``variant``.
    - ``floor_friction``: override of the floor's sliding friction [-].
    - ``initial_pose``: start pose ``[x, y, phi]``; default the path's.
    - ``max_distance_error``: termination threshold [m], default 2.0; None disables.
    - ``preview_steps``: reference poses ahead in the observation, default 5.
    - ``reward``: ``"tracking"`` (default) or ``"error_penalty"`` (``-v0``).
    - ``distance_weight``, ``heading_weight``: reward weights, default 1.0 and 0.5.
    - ``success_distance_m``, ``success_heading_rad``: success thresholds, default 0.05 m and 0.05 rad.
    - ``randomization``: ``"default"`` (start noise only), ``"none"``, or a
      dict / :class:`~mecanum_sim.task.scenario.Randomization` of ranges (start
      noise, push magnitude / direction / time, floor friction, payload and
      centre of mass, wheel-speed limits).
    - ``render_mode``: None, ``"rgb_array"``, ``"depth_array"`` or ``"human"``;
      ``width``, ``height``: frame size [px], default 480 x 480 (``render_fps`` =
      1 / control period). Headless via EGL, else OSMesa (``mecanum_sim.io.gl_backend``).
    - ``frame_rate``: if set [Hz], body poses are sampled for recordings
      (``env.unwrapped.frames``); default None.

    ## Version History
    - v1: bounded tracking reward, ``is_success``, seeded scenarios, ``dt``.
    - v0: initial version (reward ``error_penalty`` with heading weight 0.1).
    """

    metadata = {"render_modes": ["rgb_array", "depth_array", "human"], "render_fps": 2}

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
        reward: str = "tracking",
        distance_weight: float = 1.0,
        heading_weight: float = 0.5,
        success_distance_m: float = 0.05,
        success_heading_rad: float = 0.05,
        frame_rate: float | None = None,
        xml_file: str | None = None,
        randomization: Randomization | dict | str | None = "default",
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
    ):
        self.path = get_path(path)
        self._build_physics(backend, variant, floor_friction, xml_file, control_period)
        control_period = self.control_period
        self.duration = episode_duration(real_number(duration, "duration", "s"), control_period, self.path)
        self.n_steps = int(np.floor(self.duration / control_period + 1e-9))
        self.nominal_disturbance = episode_disturbance(
            disturbance, self.path, self.duration, self.n_steps * control_period, self.robot.timestep_s, control_period
        )
        self.disturbance = self.nominal_disturbance
        self.randomization = parse_randomization(randomization)
        self.randomization.check_push_window(
            self.n_steps * control_period,
            (self.nominal_disturbance or Disturbance(0.2)).duration_s,  # drawn pushes keep the nominal pulse_s
        )
        self.scenario: Scenario | None = None

        self._initial_pose = pose3(self.path.start_pose if initial_pose is None else initial_pose, "initial_pose")
        if max_distance_error is not None and not real_number(max_distance_error, "max_distance_error", "m") > 0:
            raise ConfigError(
                f"max_distance_error must be a positive distance [m] or None, got {max_distance_error!r}."
            )
        self.max_distance_error = max_distance_error
        if not isinstance(preview_steps, (int, np.integer)) or preview_steps < 0:
            raise ConfigError(f"preview_steps must be an integer >= 0, got {preview_steps!r}.")
        self.preview_steps = int(preview_steps)
        self._build_reward(reward, distance_weight, heading_weight, success_distance_m, success_heading_rad)
        self._sampler = FrameSampler.for_rate(frame_rate, self.robot.timestep_s)

        self.action_space = spaces.Box(
            low=self.ctrl_low.astype(np.float32), high=self.ctrl_high.astype(np.float32), dtype=np.float32
        )
        n_obs = 6 + self.robot.n_wheels + 3 * self.preview_steps
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n_obs,), dtype=np.float32)

        self.reference = ReferenceWindow(self.path, self.control_period, self.n_steps, self.preview_steps)
        self._k = 0
        self._done = True  # until reset(): gymnasium's API starts every episode with reset()
        self.frames: Frames | None = None
        self._limits = (self.ctrl_low, self.ctrl_high)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(
                f"Unknown render_mode {render_mode!r}. Available: None, {', '.join(self.metadata['render_modes'])}."
            )
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.control_period}
        self._render_size = (width, height)
        self._renderer = None
        self.physics.reset(self._initial_pose)

    # ------------------------------------------------------------------ construction helpers
    def _build_physics(self, backend: str, variant: str, floor_friction, xml_file, control_period) -> None:
        """The model (through the per-process cache), its RobotSpec and the physics backend."""
        backend_cls = BACKENDS.get(backend)
        self.backend, self.variant, self.floor_friction, self.xml_file = backend, variant, floor_friction, xml_file
        # Compiled once per process and copied (the hull kinematics cost ~50 ms; a copy ~1.5 ms).
        chassis = load_chassis(variant, xml_path=xml_file, floor_friction=floor_friction)
        self.model = chassis.model
        self.robot = RobotSpec.from_derived(chassis.model, chassis.kinematics, chassis.geometry)
        self.kinematics = self.robot.kinematics
        #: The 3 x n_wheels wheel-to-body matrix of the loaded model (body twist = M @ u).
        self.wheel_to_body = self.robot.wheel_to_body
        self.ctrl_low = self.robot.wheel_speed_low.copy()
        self.ctrl_high = self.robot.wheel_speed_high.copy()
        control_period = real_number(control_period, "control_period", "s")
        if control_period <= 0.0:
            raise ConfigError(f"control_period must be a positive time [s], got {control_period!r}.")
        self.physics: PhysicsBackend = backend_cls(self.model, self.robot, control_period)
        self.data = self.physics.data
        self.control_period = control_period
        self._n_sub = self.physics.n_sub

    def _build_reward(self, reward, distance_weight, heading_weight, success_distance_m, success_heading_rad) -> None:
        self.reward = TrackingReward(
            reward,
            real_number(distance_weight, "distance_weight", "1/m"),
            real_number(heading_weight, "heading_weight", "1/rad"),
        )
        self.reward_range = self.reward.bounds
        self.success_distance_m = real_number(success_distance_m, "success_distance_m", "m")
        self.success_heading_rad = real_number(success_heading_rad, "success_heading_rad", "rad")
        #: Success is judged on the last quarter of the episode (after any start transient or push).
        self._success_from = int(np.ceil(0.75 * self.n_steps))
        self._tail_error = (0.0, 0.0)

    # ------------------------------------------------------------------ properties
    @property
    def frame_period(self) -> float | None:
        """Time between recorded frames [s] (a multiple of the physics step), or None without frames."""
        return None if self._sampler is None else self._sampler.every * self.robot.timestep_s

    @property
    def dt(self) -> float:
        """Time of one env step, the control period [s] (Gymnasium's MuJoCo-env convention)."""
        return self.control_period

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
        return self.reference.samples(extra_steps)

    # ------------------------------------------------------------------ task
    def _observation(self) -> np.ndarray:
        state = self.physics.state
        return self.reference.observation(self._k, state.pose, state.twist, state.wheel_speeds)

    def _info(self) -> dict:
        state = self.physics.state
        ref = self.reference.pose(self._k)
        distance, heading, side = self.reference.errors(self._k, state.pose)
        return {
            "time": self.time,
            "pose": state.pose.copy(),
            "reference": ref.copy(),
            "dl": 100.0 * distance,
            "dl_signed": 100.0 * distance * side,
            "dphi": 100.0 * heading,
            "wheel_speeds": state.wheel_speeds.copy(),
            "body_twist": state.twist.copy(),
            "slip": state.slip.copy(),
            **self.reward.terms(distance, heading),
        }

    def push_events(self) -> tuple[PushEvent, ...]:
        """The pushes that start in the coming control period, as backend events."""
        d = self.disturbance
        if d is None:
            return ()
        step = int(round(d.time_s / self.robot.timestep_s))  # the physics step the push starts at
        base = self._k * self._n_sub
        return (PushEvent(step, d),) if base <= step < base + self._n_sub else ()

    # ------------------------------------------------------------------ frames
    def _start_frames(self) -> None:
        self.frames = None
        if self._sampler is not None:
            self._sampler.clear()
            self._sampler.sample(self.time, self.physics)

    def _finish_frames(self) -> None:
        s = self._sampler
        if s is not None:
            if s.last_time < self.time - 1e-9:  # the episode's end is always a frame
                s.sample(self.time, self.physics)
            self.frames = s.frames()

    # ------------------------------------------------------------------ rendering
    def render(self):
        """A frame of the current state in ``render_mode`` (RGB uint8 or metric depth), or None for ``"human"``.

        The camera follows the chassis; the reference path and the current
        reference pose are drawn (``mecanum_sim.io.render.ChassisRenderer``).
        """
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' to the env.")
            return None
        if self._renderer is None:
            from mecanum_sim.io.render import ChassisRenderer

            width, height = self._render_size
            self._renderer = ChassisRenderer(
                self.model, mode=self.render_mode, width=width, height=height, reference_path=self.reference.samples()
            )
        self.physics.body_poses()  # make the body poses current (the kinematic backend places them)
        return self._renderer.render(self.data, reference_pose=self.reference.pose(self._k))

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()

    # ------------------------------------------------------------------ API
    def get_state(self) -> EnvState:
        """Snapshot of the episode (physics and bookkeeping) for what-if rollouts.

        ``set_state`` on this env, or on another env made with the same
        arguments, continues bit-identically. Recorded frames are not part of it.
        """
        return EnvState(self._k, self._done, self.physics.get_state(), self._scenario())

    def _scenario(self) -> tuple:
        """What must match for a snapshot to be restored here."""
        return (
            self.backend,
            self.path.name,
            self.path.description,
            self.variant,
            self.xml_file,
            self.floor_friction,
            self.control_period,
            self.n_steps,
            self.nominal_disturbance,
            self.randomization,
        )

    def set_state(self, state: EnvState) -> None:
        """Restore a :meth:`get_state` snapshot (frame sampling restarts empty)."""
        if not isinstance(state, EnvState):
            raise TypeError(f"set_state() needs an EnvState from get_state(), got {type(state).__name__}")
        if state.scenario != self._scenario():
            raise ConfigError(
                "this EnvState comes from an env with other arguments (backend, path, model, period, duration or push); "
                "restore it on an env made with the same arguments."
            )
        if not (isinstance(state.k, int) and 0 <= state.k <= self.n_steps):
            raise ConfigError(f"EnvState step {state.k!r} is outside this episode's 0..{self.n_steps}.")
        self.physics.set_state(state.physics)
        self._k = state.k
        self._done = state.done
        self._start_frames()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options is not None and not isinstance(options, dict):
            raise ConfigError(
                f"reset options must be a dict or None, got {type(options).__name__}; valid keys: {', '.join(RESET_OPTIONS)}."
            )
        unknown = sorted(set(options or {}) - set(RESET_OPTIONS), key=str)
        if unknown:
            raise ConfigError(f"unknown reset option(s) {unknown}; valid keys: {', '.join(RESET_OPTIONS)}.")
        pose = self._initial_pose
        if options and "initial_pose" in options:
            pose = pose3(options["initial_pose"], "options['initial_pose']")
        self.scenario = draw_scenario(self.randomization, self.np_random, seed, pose, self.nominal_disturbance)
        self.disturbance = self.scenario.disturbance
        scale = self.scenario.wheel_speed_limit_scale
        self._limits = (self.ctrl_low * scale, self.ctrl_high * scale)
        self.physics.configure(
            PhysicsParameters(self.scenario.floor_friction, self.scenario.payload_kg, self.scenario.com_offset_m)
        )
        self._k = 0
        self._done = False
        self._tail_error = (0.0, 0.0)
        self.physics.reset(np.array(self.scenario.initial_pose))
        self._start_frames()
        info = self._info()
        info["scenario"] = self.scenario.to_dict()
        if self.render_mode == "human":
            self.render()
        return self._observation(), info

    def check_action(self, action) -> np.ndarray:
        """``action`` as the wheel-speed command this episode applies (checked, clipped to the drawn limits)."""
        return wheel_command(action, self.robot.n_wheels, *self._limits)

    def step(self, action):
        if self._done:
            raise RuntimeError("No episode is running (not reset yet, or it has ended): call reset() before step().")
        command = self.check_action(action)
        outcome = self.physics.step(command, self.push_events(), self._sampler)
        self._k += 1
        info = self._info()
        info["command"] = command
        if outcome.push is not None:
            info["push"] = outcome.push
            info["push_heading_kick_rad"] = outcome.push.heading_kick_rad
        reward = info["reward_distance"] + info["reward_heading"]
        terminated = False
        if outcome.fault is not None:
            terminated = True
            info["termination_reason"] = f"physics_fault: {outcome.fault.kind}"
            info["fault"] = outcome.fault.detail
        elif self.max_distance_error is not None and info["dl"] / 100.0 > self.max_distance_error:
            terminated = True
            info["termination_reason"] = "off_path"
        truncated = (not terminated) and self._k >= self.n_steps
        if truncated:
            info["termination_reason"] = "duration"
        if self._k >= self._success_from:
            self._tail_error = (
                max(self._tail_error[0], info["dl"] / 100.0),
                max(self._tail_error[1], abs(info["dphi"]) / 100.0),
            )
        if terminated or truncated:
            self._done = True
            self._finish_frames()
            info["is_success"] = bool(
                truncated
                and self._tail_error[0] <= self.success_distance_m
                and self._tail_error[1] <= self.success_heading_rad
            )
        if self.render_mode == "human":
            self.render()
        return self._observation(), float(reward), terminated, truncated, info
