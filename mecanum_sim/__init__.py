"""mecanum-sim: path tracking of an omni-directional (Mecanum) chassis in MuJoCo.

Importing the package registers the Gymnasium environment ``MecanumTrack-v0``;
``gymnasium.make("mecanum_sim:MecanumTrack-v0", **kwargs)`` imports it for you.
"""

import gymnasium

from mecanum_sim.errors import ConfigError, MecanumSimError, ModelError, PathError

__version__ = "0.1.0"

ENV_ID = "MecanumTrack-v0"

#: The configurable env with today's reward and seeded scenarios (it truncates itself at ``duration``).
ENV_ID_V1 = "MecanumTrack-v1"

if ENV_ID not in gymnasium.registry:
    # v0 keeps its reward (negative error, heading weight 0.1) and its deterministic start.
    gymnasium.register(
        id=ENV_ID,
        entry_point="mecanum_sim.task.env:MecanumTrackEnv",
        kwargs={"reward": "error_penalty", "heading_weight": 0.1, "randomization": "none"},
    )
    gymnasium.register(id=ENV_ID_V1, entry_point="mecanum_sim.task.env:MecanumTrackEnv")

from mecanum_sim.task import procedural  # noqa: E402, F401  (registers the procedural:<seed> paths)
from mecanum_sim.task.suite import register_suite  # noqa: E402  (after gymnasium is imported)

register_suite()

__all__ = ["ConfigError", "ENV_ID", "ENV_ID_V1", "MecanumSimError", "ModelError", "PathError", "__version__"]
