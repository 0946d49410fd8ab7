"""The task suite: named, registered Gymnasium ids, the way dm_control has ``suite.BENCHMARKING``.

Every task is ``MecanumTrackEnv`` with fixed keyword arguments, a time limit
(``max_episode_steps``) and a ``reward_threshold`` that the project's
fixed-q MPC reaches and the zero action does not (``benchmarks/suite_thresholds.py``
measures both and checks the thresholds). Each task has a kinematic twin
(``...Kinematic-v1``): the same task on the paper's ideal model, a sanity check
that separates control from slip. Use them as::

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

__all__ = ["Task", "TASKS", "BENCHMARKING", "task", "register_suite"]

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
# and the zero action's best return (benchmarks/suite_thresholds.py: MPC 52.9-60.0, zero <= 27.0 of 60).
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

VERSION = "v1"


def _build() -> dict[str, Task]:
    tasks: dict[str, Task] = {}
    for name, (stem, kwargs, tests, threshold) in _FAMILIES.items():
        steps = int(round(kwargs.get("duration", 30.0) / kwargs.get("control_period", 0.5)))
        tasks[name] = Task(name, f"{stem}-{VERSION}", {"backend": "mujoco", **kwargs}, tests, threshold, steps)
        tasks[f"{name}_kinematic"] = Task(
            f"{name}_kinematic",
            f"{stem}Kinematic-{VERSION}",
            {"backend": "kinematic", **kwargs},
            f"{tests} (kinematic twin)",
            threshold,
            steps,
        )
    return tasks


#: Every task by name.
TASKS: dict[str, Task] = _build()
#: The MuJoCo tasks a controller is benchmarked on (kinematic twins excluded).
BENCHMARKING: tuple[str, ...] = tuple(n for n in TASKS if not n.endswith("_kinematic"))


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
