"""A stable-baselines3 model as a policy, with the observation normalisation and action rescaling of its training.

``examples/train_ppo.py`` trains through ``gymnasium.wrappers.RescaleAction``
(the model acts in a unit box) and ``VecNormalize`` (the model sees normalised
observations), and saves the statistics beside the model as
``<model>.vecnormalize.pkl``. :func:`sb3_policy` loads both: the statistics
in evaluation mode (``training=False``, ``norm_reward=False``), the actions
mapped from the model's box to the env's with RescaleAction's own function. A
model without statistics runs on raw observations, with a note saying so.
"""

from __future__ import annotations

import importlib
import zipfile
from collections.abc import Callable
from pathlib import Path as FilePath

import gymnasium as gym
import numpy as np

from mecanum_sim.errors import ConfigError

__all__ = ["normaliser_file", "sb3_policy"]

_ALGORITHMS = ("PPO", "SAC", "TD3", "A2C", "DDPG", "DQN")


def normaliser_file(model: str | FilePath) -> FilePath:
    """Where ``examples/train_ppo.py`` saves the VecNormalize statistics of ``model``: ``<stem>.vecnormalize.pkl``."""
    model = FilePath(model)
    return model.with_name(model.stem + ".vecnormalize.pkl")


class _Spaces(gym.Env):
    """An env that only has spaces: what ``VecNormalize.load`` checks the statistics against."""

    def __init__(self, observation_space, action_space) -> None:
        self.observation_space, self.action_space = observation_space, action_space


def _load_model(file: str):
    try:
        import stable_baselines3
    except ImportError:
        raise ConfigError(
            "sb3: agents need stable-baselines3: pip install 'mecanum-sim[rl]' (and torch, see the README)"
        ) from None
    if not FilePath(file).is_file():
        raise ConfigError(f"SB3 model file {file!r} does not exist")
    try:
        with zipfile.ZipFile(file) as z:
            data = z.read("data").decode()
    except (zipfile.BadZipFile, KeyError, OSError, UnicodeDecodeError):
        raise ConfigError(f"{file!r} is not a stable-baselines3 model (.zip saved by model.save)") from None
    name = next((n for n in _ALGORITHMS if f"stable_baselines3.{n.lower()}" in data), "PPO")
    try:
        return getattr(importlib.import_module(stable_baselines3.__name__), name).load(file, device="cpu")
    except Exception as exc:  # noqa: BLE001  (a damaged or incompatible file)
        raise ConfigError(f"cannot load SB3 model {file!r}: {type(exc).__name__}: {exc}".splitlines()[0]) from None


def _normaliser(file: str, model):
    """The VecNormalize statistics beside ``file`` in evaluation mode, or None if there are none."""
    stats = normaliser_file(file)
    if not stats.is_file():
        return None
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = DummyVecEnv([lambda: _Spaces(model.observation_space, model.action_space)])
    try:
        normaliser = VecNormalize.load(str(stats), venv)
    except Exception as exc:  # noqa: BLE001  (a damaged file, or statistics of another observation space)
        raise ConfigError(f"cannot load {str(stats)!r}: {type(exc).__name__}: {exc}".splitlines()[0]) from None
    normaliser.training, normaliser.norm_reward = False, False
    return normaliser


def _rescale(model, env):
    """RescaleAction's map from the model's action box to the env's, or None when they are the same box."""
    from gymnasium.spaces import Box
    from gymnasium.wrappers.utils import rescale_box

    space, mine = model.action_space, env.action_space
    if not isinstance(space, Box) or space.shape != mine.shape:
        raise ConfigError(
            f"the SB3 model acts in {space}; this task's action space is {mine} (train it on a task of this suite)"
        )
    if np.array_equal(space.low, mine.low) and np.array_equal(space.high, mine.high):
        return None
    return rescale_box(mine, space.low, space.high)[2]


def sb3_policy(file: str, env) -> tuple[Callable, tuple[int, ...], Callable | None, list[str]]:
    """The model in ``file`` for ``env`` (a ``MecanumTrackEnv``): policy, action shape, action map and notes.

    Returns:
        ``obs -> action`` in the model's action box, the box's shape, RescaleAction's map
        from that box to the env's (None when they are the same) and notes for the user.
    """
    model = _load_model(file)
    if model.observation_space.shape != env.observation_space.shape:
        raise ConfigError(
            f"the SB3 model {file!r} takes observations of shape {model.observation_space.shape}; "
            f"this task's are {env.observation_space.shape} (train it on a task of this suite)"
        )
    normaliser = _normaliser(file, model)

    def policy(obs):
        if normaliser is None:
            return model.predict(obs, deterministic=True)[0]
        return model.predict(normaliser.normalize_obs(np.asarray(obs)[None]), deterministic=True)[0][0]

    notes = (
        []
        if normaliser is not None
        else [f"note: sb3:{file}: no {normaliser_file(file).name} beside the model; it runs on raw observations"]
    )
    return policy, model.action_space.shape, _rescale(model, env), notes
