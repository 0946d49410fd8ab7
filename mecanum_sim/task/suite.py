"""The task suite: named, registered Gymnasium ids, the way dm_control has ``suite.BENCHMARKING``.

Every task is ``MecanumTrackEnv`` with fixed keyword arguments, a time limit
(``max_episode_steps``) and a ``reward_threshold`` that the project's
fixed-q MPC reaches and the zero action does not (``benchmarks/suite_thresholds.py``
measures both and checks the thresholds). Each task has a kinematic twin
(``...Kinematic-v1``): the same task on the paper's ideal model, a sanity check
that separates control from slip. Each family also has a realistic-sensing twin (``...EKF-v1`` and its
kinematic twin ``...EKFKinematic-v1``: the controller and the observation get the EKF's estimate from the
default :class:`~mecanum_sim.sensing.SensorSpec`, the seed draws physical variation, ``randomization=
"physical"``, unless the family draws its own) and an odometry-only stress task on the low-friction floor
(``...Odometry-v1``: encoders only, so roller slip and pushes go unseen). Use them as::

    import gymnasium as gym
    env = gym.make("mecanum_sim:MecanumStrafe-v1")

Starts: the paper's tasks start where the paper does (1 m off Path I, 0.3 m
off Path II) because their metrics are the paper's; the learning tasks start
on the path at rest, so a policy is scored on tracking, not on a 1 m
catch-up that ends any untrained policy within a few steps.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium

__all__ = ["Task", "TASKS", "BENCHMARKING", "SENSING", "task", "register_suite"]

_ENTRY_POINT = "mecanum_sim.task.env:MecanumTrackEnv"


@dataclass(frozen=True)
class Task:
    """One registered task.

    Attributes:
        name: Short name (``paper_circle``, ``strafe_kinematic``, ...).
        env_id: Gymnasium id.
        kwargs: ``MecanumTrackEnv`` keyword arguments.
        tests: What the task tests, one line.
        reward_threshold: Return the project's MPC reaches and the zero action does not.
        max_episode_steps: Time limit in control periods.
    """

    name: str
    env_id: str
    kwargs: dict[str, Any] = field(default_factory=dict)
    tests: str = ""
    reward_threshold: float | None = None
    max_episode_steps: int = 60

    def make(self, **overrides: Any):
        """``gymnasium.make`` of this task, with keyword overrides."""
        return gymnasium.make(self.env_id, **overrides)


# name -> (id stem, kwargs, what it tests, reward threshold). Thresholds sit between the MPC's worst
# and the zero action's best return (benchmarks/suite_thresholds.py).
_FAMILIES: dict[str, tuple[str, dict, str, float]] = {
    "paper_circle": (
        "MecanumPaperCircle",
        {"path": "circle"},
        "paper Path I with the 0.2 m push at 10 s, 1 m start error",
        45.0,
    ),
    "paper_circle_nopush": (
        "MecanumPaperCircleNoPush",
        {"path": "circle", "disturbance": None},
        "paper Path I without the push",
        45.0,
    ),
    "paper_infinity": ("MecanumPaperInfinity", {"path": "infinity"}, "paper Path II with the 0.1 m push at 10 s", 50.0),
    "paper_infinity_nopush": (
        "MecanumPaperInfinityNoPush",
        {"path": "infinity", "disturbance": None},
        "paper Path II without the push",
        50.0,
    ),
    "circle": (
        "MecanumCircle",
        {"path": "circle", "disturbance": None, "initial_pose": (0.0, 1.0, 0.5)},
        "Path I started on the path (learning task)",
        55.0,
    ),
    "strafe": (
        "MecanumStrafe",
        {"path": "line", "disturbance": None},
        "pure sideways motion: roller slip dominates",
        55.0,
    ),
    "spin": (
        "MecanumSpin",
        {"path": "spin", "disturbance": None},
        "heading turning through +-pi while translating",
        55.0,
    ),
    "tight_turn": (
        "MecanumTightTurn",
        {"path": "tight", "disturbance": None},
        "0.5 m circle near the wheel-speed limit",
        52.0,
    ),
    "low_friction": (
        "MecanumLowFriction",
        {"path": "circle", "disturbance": None, "initial_pose": (0.0, 1.0, 0.5), "variant": "low_friction"},
        "Path I on a 0.3-friction floor",
        55.0,
    ),
    "payload": (
        "MecanumPayload",
        {
            "path": "circle",
            "disturbance": None,
            "initial_pose": (0.0, 1.0, 0.5),
            "randomization": {"payload_kg": (15.0, 25.0), "com_offset_m": 0.08},
        },
        "15-25 kg payload off the centre of mass",
        55.0,
    ),
    "random_push": (
        "MecanumRandomPush",
        {
            "path": "circle",
            "disturbance": 0.2,
            "initial_pose": (0.0, 1.0, 0.5),
            "randomization": {
                "push_magnitude_m": (0.05, 0.3),
                "push_direction_rad": (-3.1416, 3.1416),
                "push_time_s": (5.0, 25.0),
            },
        },
        "a push of random size, direction and time",
        50.0,
    ),
}

# name -> odometry twin's threshold: the midpoint of the MPC's worst and the zero action's best return, rounded
# to 5 (benchmarks/suite_thresholds.py --tasks sensing, the MPC fed the estimate; docs/sensing.md). The EKF
# twins keep their family's threshold, which lies between those returns on them too.
_ODOMETRY_THRESHOLDS: dict[str, float] = {
    "paper_circle": 15.0,
    "paper_circle_nopush": 15.0,
    "paper_infinity": 20.0,
    "paper_infinity_nopush": 20.0,
    "circle": 30.0,
    "strafe": 25.0,
    "spin": 15.0,
    "tight_turn": 38.0,
    "low_friction": 30.0,
    "payload": 30.0,
    "random_push": 20.0,
}

VERSION = "v1"


def _twins(name: str, stem: str, kwargs: dict, tests: str) -> list[tuple[str, str, dict, str]]:
    """(name, id stem, kwargs, what it tests) of a family's MuJoCo task, kinematic twin and sensing twins."""
    ekf = {"feedback": "ekf", "randomization": "physical", **kwargs}
    odometry = {**kwargs, "feedback": "odometry", "variant": "low_friction"}
    return [
        (name, stem, {"backend": "mujoco", **kwargs}, tests),
        (f"{name}_kinematic", f"{stem}Kinematic", {"backend": "kinematic", **kwargs}, f"{tests} (kinematic twin)"),
        (f"{name}_ekf", f"{stem}EKF", {"backend": "mujoco", **ekf}, f"{tests}, seen through the EKF"),
        (f"{name}_ekf_kinematic", f"{stem}EKFKinematic", {"backend": "kinematic", **ekf}, f"{tests}, EKF, kinematic"),
        (f"{name}_odometry", f"{stem}Odometry", {"backend": "mujoco", **odometry}, f"{tests}, odometry, 0.3 floor"),
    ]


def _build() -> dict[str, Task]:
    tasks: dict[str, Task] = {}
    for name, (stem, kwargs, tests, threshold) in _FAMILIES.items():
        steps = int(round(kwargs.get("duration", 30.0) / kwargs.get("control_period", 0.5)))
        thresholds = (threshold, threshold, threshold, threshold, _ODOMETRY_THRESHOLDS[name])
        for (twin, twin_stem, twin_kwargs, twin_tests), limit in zip(_twins(name, stem, kwargs, tests), thresholds):
            tasks[twin] = Task(twin, f"{twin_stem}-{VERSION}", twin_kwargs, twin_tests, limit, steps)
    return tasks


#: Every task by name.
TASKS: dict[str, Task] = _build()
#: The MuJoCo tasks a controller is benchmarked on (kinematic twins excluded).
BENCHMARKING: tuple[str, ...] = tuple(n for n in TASKS if not n.endswith("_kinematic"))
#: The tasks whose controller sees an estimate, not the truth.
SENSING: tuple[str, ...] = tuple(n for n, t in TASKS.items() if t.kwargs.get("feedback", "truth") != "truth")


def task(name: str) -> Task:
    """The task named ``name`` (its short name or its Gymnasium id)."""
    from mecanum_sim.errors import ConfigError

    for t in TASKS.values():
        if name in (t.name, t.env_id):
            return t
    raise ConfigError(f"Unknown task {name!r}. Available: {', '.join(TASKS)}.")


def register_suite() -> None:
    """Register every task's id with Gymnasium (idempotent; done on ``import mecanum_sim``)."""
    for t in TASKS.values():
        if t.env_id not in gymnasium.registry:
            gymnasium.register(
                id=t.env_id,
                entry_point=_ENTRY_POINT,
                kwargs=dict(t.kwargs),
                max_episode_steps=t.max_episode_steps,
                reward_threshold=t.reward_threshold,
            )
