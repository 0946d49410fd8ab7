"""``MecanumTrack-v1``: path tracking of the Mecanum chassis as a Gymnasium environment.

The env is the task: reference path, errors, observation, reward and termination. The physics is a backend
from :data:`mecanum_sim.registry.BACKENDS`, the chassis a :class:`~mecanum_sim.physics.robot.RobotSpec` read
from the model, what the robot knows a :class:`~mecanum_sim.task.perception.Perception`; recordings attach
a :class:`~mecanum_sim.physics.frames.FrameSampler`.
"""

from __future__ import annotations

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
from mecanum_sim.task import env_options as opts
from mecanum_sim.task.env_views import ViewsMixin
from mecanum_sim.task.episode import EpisodeJudge
from mecanum_sim.task.paths import Path, get_path
from mecanum_sim.task.perception import Perception
from mecanum_sim.task.reference import ReferenceWindow
from mecanum_sim.task.reward import TrackingReward
from mecanum_sim.task.scenario import Randomization, Scenario, draw_scenario, parse_randomization
from mecanum_sim.task.snapshot import EnvState, SnapshotMixin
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

RESET_OPTIONS = ("initial_pose",)  #: Keys ``reset(options=...)`` accepts.


class MecanumTrackEnv(SnapshotMixin, ViewsMixin, gym.Env):
    """Track a reference path with a Mecanum chassis: the task (errors, observation, reward, termination).

    ## Description
    The chassis of ``models/mecanum.xml`` (four Mecanum wheels with passive rollers, alpha = 45/135/-135/-45
    deg, l = 0.291 m) must follow a time-parametrised reference pose ``[x, y, phi](t)``: the paper's circle
    (Path I, Eq. 33), its infinity figure (Path II, Eq. 34), a callable or a CSV file. One step is one
    control period of physics at a constant wheel-speed command. The physics is a backend
    (``mecanum_sim.physics.backends``): ``"mujoco"`` (contact physics, roller slip) or ``"kinematic"`` (the
    paper's ideal model, Eq. 8 integrated exactly). What the robot knows of its pose is ``feedback``: the
    truth, or an estimate from simulated encoders, gyro and absolute fixes (:mod:`mecanum_sim.task.perception`).

    ## Action Space
    ``action_space="wheel_speed"`` (default): ``Box(low, high, (n_wheels,), float32)`` with the bounds of the
    wheel actuators' ``ctrlrange`` (shipped chassis: +-7 rad/s, the paper's Eq. 31), wheel-speed commands
    [rad/s] in the model's actuator order. ``action_space="normalized"``: ``Box(-1, 1, (n_wheels,))``, mapped
    linearly onto the ctrlrange (-1 -> low, 1 -> high), as Gymnasium recommends for learning. Non-finite
    values or a wrong shape raise ``ValueError``; finite values outside the space are clipped (the applied
    wheel speeds are ``info["command"]``).

    ## Observation Space
    ``Box(-inf, inf, (6 + n_wheels + 3 * preview_steps,), float32)``, built from what the robot knows (the
    estimate; with ``feedback="truth"`` the true pose, twist and mean wheel speeds):

    | index | meaning | unit |
    |---|---|---|
    | 0-1 | reference position minus P, in the chassis frame | m |
    | 2 | reference heading minus phi, wrapped | rad |
    | 3-5 | body twist vx, vy, omega (estimated: the estimate's mean over the period) | m/s, rad/s |
    | 6 .. 5+n | wheel speeds (estimated: from the encoder counts) | rad/s |
    | 6+n+3i .. 8+n+3i | reference at t + (i+1) control periods relative to the robot | m, rad |

    ## Rewards
    ``reward = reward_distance + reward_heading`` (both in ``info``), judged on the true pose. With
    ``reward="tracking"`` (default) each step earns a bounded score in [0, 1] (dm_control-style tolerances of
    the distance and heading errors, :mod:`mecanum_sim.task.reward`); ending early is never better than
    staying. ``reward="error_penalty"`` is the ``-v0`` reward ``-w_d |p_ref - p| - w_h |phi_ref - phi|``.

    ## Starting State
    At rest at the nominal start pose (the path's, ``initial_pose`` or ``reset(options={"initial_pose": ...})``)
    plus the seed's start noise (default uniform +-2 mm on x, y and +-2 mrad on phi). The seed draws the
    whole scenario (``randomization``, :mod:`mecanum_sim.task.scenario`) and the sensor noise: same seed,
    bit-identical episode; what was drawn is ``info["scenario"]`` at reset.

    ## Episode End
    Truncated at ``duration``. Terminated when the true distance error exceeds ``max_distance_error`` [m]
    (``"off_path"``) or the physics faults (``"physics_fault: <kind>"``, details in ``info["fault"]``).

    ## Info
    True values: ``time`` [s], ``pose``, ``reference``, ``dl``, ``dphi`` (Eq. 29: 100 x distance error [m],
    100 x heading error [rad]), ``dl_signed`` (signed by the cross-track side, left positive),
    ``wheel_speeds`` and ``body_twist`` (means over the period), ``slip`` (wheel-implied minus true twist),
    ``command``, ``reward_*``; the robot's view: ``estimate`` (pose), ``estimate_cov`` (3 x 3),
    ``estimate_error`` (estimate minus truth, heading wrapped), ``belief_dl``, ``belief_dphi`` (the errors
    of the estimate), ``measurements`` (the period's sensor readings, when simulated); ``is_success`` at the
    end (the last quarter within ``success_distance_m`` / ``success_heading_rad``), ``scenario`` at reset,
    ``push`` and ``push_heading_kick_rad`` in the step where a push starts.

    ## Arguments
    - ``path``: ``"circle"`` | ``"infinity"`` | callable ``t -> pose`` | CSV file | ``Path``.
    - ``backend``: a name in ``mecanum_sim.registry.BACKENDS``: ``"mujoco"`` (default) or ``"kinematic"``.
    - ``control_period``: seconds per step [s], default 0.5 (the paper's T); a multiple of the physics
      timestep. Every controller supports faster periods, e.g. 0.05 (the reference is then sampled every
      0.05 s and an MPC horizon of N_p periods looks N_p x 0.05 s ahead).
    - ``duration``: episode length [s], default 30 (whole control periods; a remainder is dropped with a warning).
    - ``disturbance``: ``"paper"`` (default: the path's push at 10 s), ``None``, metres in X at 10 s, a dict
      of :class:`~mecanum_sim.physics.disturbance.Disturbance` fields or a ``Disturbance``.
    - ``variant``: model variant in ``mecanum_sim.registry.VARIANTS`` (``"default"``, ``"low_friction"``,
      ``"fast"``: 8 rollers at a 4 ms step, models/README.md); ``xml_file``: a scene file of your own.
    - ``floor_friction``: floor sliding friction [-]; ``initial_pose``: start pose ``[x, y, phi]``.
    - ``max_distance_error``: termination threshold [m], default 2.0 (None: none); ``preview_steps``: 5.
    - ``reward``, ``distance_weight``, ``heading_weight`` (1.0, 0.5): see Rewards; ``success_distance_m``,
      ``success_heading_rad``: success thresholds, default 0.05 m and 0.05 rad.
    - ``randomization``: ``"default"`` (start noise only), ``"none"``, ``"physical"`` (friction, payload,
      push direction) or a dict / :class:`~mecanum_sim.task.scenario.Randomization` of ranges.
    - ``feedback``: ``"truth"`` (default), ``"odometry"``, ``"odometry_gyro"`` or ``"ekf"`` (docs/sensing.md).
    - ``sensors``: a :class:`~mecanum_sim.sensing.SensorSpec`, a dict of its fields or a JSON file; default
      ``SensorSpec()``; only with a feedback other than ``"truth"``.
    - ``actuation_delay``: time from a command to the wheels [s], 0 to 0.1, a multiple of the physics step.
    - ``action_space``: ``"wheel_speed"`` (default) or ``"normalized"``.
    - ``render_mode``: None, ``"rgb_array"``, ``"depth_array"`` or (with a display) ``"human"``; ``width``,
      ``height``: frame size [px], default 480 x 480.
    - ``frame_rate``: if set [Hz], body poses are sampled for recordings (``env.unwrapped.frames``).

    ## Version History
    - v1: bounded tracking reward, ``is_success``, seeded scenarios, ``dt``; feedback, sensors, delay.
    - v0: initial version (reward ``error_penalty`` with heading weight 0.1).
    """

    metadata = {"render_modes": opts.render_modes(), "render_fps": 2}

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
        feedback: str = "truth",
        sensors: object = None,
        actuation_delay: float = 0.0,
        action_space: str = "wheel_speed",
    ):
        self.path = get_path(path)
        self._build_physics(backend, variant, floor_friction, xml_file, control_period)
        self._build_episode(duration, disturbance, randomization, initial_pose, max_distance_error, preview_steps)
        self._build_reward(reward, distance_weight, heading_weight, success_distance_m, success_heading_rad)
        self._build_sensing(feedback, sensors, actuation_delay)
        self._sampler = FrameSampler.for_rate(frame_rate, self.robot.timestep_s)
        self.action_space = opts.action_box(action_space, self.ctrl_low, self.ctrl_high)
        self.action_kind = action_space
        n_obs = 6 + self.robot.n_wheels + 3 * self.preview_steps
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n_obs,), dtype=np.float32)
        self.reference = ReferenceWindow(self.path, self.control_period, self.n_steps, self.preview_steps)
        self._k = 0
        self._done = True  # until reset(): gymnasium's API starts every episode with reset()
        self.frames: Frames | None = None
        self._limits = (self.ctrl_low, self.ctrl_high)
        self.render_mode = opts.check_render_mode(render_mode)
        self.metadata = {**self.metadata, "render_modes": opts.render_modes(), "render_fps": 1.0 / self.control_period}
        self._render_size = (width, height)
        self._renderer = None
        self.physics.reset(self._initial_pose)

    # ------------------------------------------------------------------ construction helpers
    def _build_physics(self, backend: str, variant: str, floor_friction, xml_file, control_period) -> None:
        """The model (through the per-process cache), its RobotSpec and the physics backend."""
        backend_cls = BACKENDS.get(backend)
        self.backend, self.variant, self.floor_friction, self.xml_file = backend, variant, floor_friction, xml_file
        # Compiled once per process and copied (deriving the hull kinematics costs far more than a copy).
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

    def _build_episode(self, duration, disturbance, randomization, initial_pose, max_distance_error, preview_steps):
        """Duration, push, randomisation, start pose, termination threshold and preview of an episode."""
        T = self.control_period
        self.duration = episode_duration(real_number(duration, "duration", "s"), T, self.path)
        self.n_steps = opts.episode_steps(self.duration, T)
        self.nominal_disturbance = self.disturbance = episode_disturbance(
            disturbance, self.path, self.duration, self.n_steps * T, self.robot.timestep_s, T
        )
        pushed = self.nominal_disturbance is not None
        self.randomization = parse_randomization(randomization, opts.floor_friction(self.model), pushed)
        pulse_s = (self.nominal_disturbance or Disturbance(0.2)).duration_s  # drawn pushes keep the nominal pulse_s
        self.randomization.check_push_window(self.n_steps * T, pulse_s)
        opts.check_push_realisable(self.nominal_disturbance, self.randomization, self.robot, self.model)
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

    def _build_reward(self, reward, distance_weight, heading_weight, success_distance_m, success_heading_rad) -> None:
        self.reward = TrackingReward(
            reward,
            real_number(distance_weight, "distance_weight", "1/m"),
            real_number(heading_weight, "heading_weight", "1/rad"),
        )
        self.reward_range = self.reward.bounds
        self.success_distance_m = real_number(success_distance_m, "success_distance_m", "m")
        self.success_heading_rad = real_number(success_heading_rad, "success_heading_rad", "rad")
        self.judge = EpisodeJudge(
            self.n_steps, self.max_distance_error, self.success_distance_m, self.success_heading_rad
        )

    def _build_sensing(self, feedback, sensors, actuation_delay) -> None:
        """The perception (sensors and estimator) and the actuation delay, handed to the backend."""
        self.feedback = opts.check_feedback(feedback)
        dt = self.robot.timestep_s
        self.sensors = opts.sensor_spec(sensors, self.feedback, dt, self.n_steps * self.control_period)
        self.actuation_delay = opts.actuation_delay_steps(actuation_delay, dt) * dt
        self.perception = Perception(self.feedback, self.sensors, self.wheel_to_body, dt, self.control_period)
        for wanted, method, value in (
            (self.perception.simulated, "set_sensor_stream", True),
            (self.actuation_delay > 0.0, "set_actuation_delay", opts.actuation_delay_steps(actuation_delay, dt)),
        ):
            if wanted:
                if not hasattr(self.physics, method):
                    raise ConfigError(
                        f"the {self.backend!r} backend has no {method}(); use feedback='truth' and no delay"
                    )
                getattr(self.physics, method)(value)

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
        state, pose = self.physics.state, self.perception.estimate.pose
        twist, wheel_speeds = self.perception.observed_motion(state)
        return self.reference.observation(self._k, pose, twist, wheel_speeds)

    def _info(self) -> dict:
        state, estimate = self.physics.state, self.perception.estimate
        ref = self.reference.pose(self._k)
        distance, heading, side = self.reference.errors(self._k, state.pose)
        belief_distance, belief_heading, _ = self.reference.errors(self._k, estimate.pose)
        info = {
            "time": self.time,
            "pose": state.pose.copy(),
            "reference": ref.copy(),
            "dl": 100.0 * distance,
            "dl_signed": 100.0 * distance * side,
            "dphi": 100.0 * heading,
            "wheel_speeds": state.wheel_speeds.copy(),
            "body_twist": state.twist.copy(),
            "slip": state.slip.copy(),
            "estimate": estimate.pose.copy(),
            "estimate_cov": estimate.cov.copy(),
            "estimate_error": self.perception.error(state.pose),
            "belief_dl": 100.0 * belief_distance,
            "belief_dphi": 100.0 * belief_heading,
            **self.reward.terms(distance, heading),
        }
        if self.perception.measurements is not None:
            info["measurements"] = self.perception.measurements
        return info

    def push_events(self) -> tuple[PushEvent, ...]:
        """The pushes that start in the coming control period, as backend events."""
        d = self.disturbance
        if d is None:
            return ()
        step = int(round(d.time_s / self.robot.timestep_s))  # the physics step the push starts at
        base = self._k * self._n_sub
        return (PushEvent(step, d),) if base <= step < base + self._n_sub else ()

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        seed = int(seed) if isinstance(seed, np.integer) else seed  # Gymnasium takes Python ints only
        super().reset(seed=seed)
        if options is not None and not isinstance(options, dict):
            raise ConfigError(
                f"reset options must be a dict or None, got {type(options).__name__}; "
                f"valid keys: {', '.join(RESET_OPTIONS)}."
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
        self.judge.reset()
        self.physics.reset(np.array(self.scenario.initial_pose))
        self.perception.reset(self.np_random, 0.0, self.physics.state)
        self._start_frames()
        info = self._info()
        info["scenario"] = {**self.scenario.to_dict(), **self.perception.drawn()}
        if self.render_mode == "human":
            self.render()
        return self._observation(), info

    def check_action(self, action) -> np.ndarray:
        """``action`` as the wheel-speed command this episode applies (checked, clipped to the drawn limits)."""
        if self.action_kind == "normalized":
            a = wheel_command(action, self.robot.n_wheels, -1.0, 1.0)
            action = self.ctrl_low + 0.5 * (a + 1.0) * (self.ctrl_high - self.ctrl_low)
        return wheel_command(action, self.robot.n_wheels, *self._limits)

    def action_of_command(self, command: np.ndarray) -> np.ndarray:
        """The action that applies the wheel-speed ``command`` [rad/s] (itself unless ``action_space="normalized"``)."""
        if self.action_kind != "normalized":
            return command
        return 2.0 * (np.asarray(command, dtype=float) - self.ctrl_low) / (self.ctrl_high - self.ctrl_low) - 1.0

    def step(self, action):
        if self._done:
            raise RuntimeError("No episode is running (not reset yet, or it has ended): call reset() before step().")
        command = self.check_action(action)
        outcome = self.physics.step(command, self.push_events(), self._sampler)
        self._k += 1
        if outcome.fault is None:
            self.perception.update(self.time, self.physics.state, outcome.samples)
        info = self._info()
        info["command"] = command
        if outcome.push is not None:
            info["push"] = outcome.push
            info["push_heading_kick_rad"] = outcome.push.heading_kick_rad
        reward = info["reward_distance"] + info["reward_heading"]
        terminated, truncated = self.judge.judge(self._k, info, outcome)
        if terminated or truncated:
            self._done = True
            self._finish_frames()
        if self.render_mode == "human":
            self.render()
        return self._observation(), float(reward), terminated, truncated, info
