"""Agents named by a string, each call into the agent's code checked: what ``evaluate`` scores.

* ``mpc``, ``anfis-mpc``, ``pid``, ``fuzzy-pid``, ``preview``, ``feedforward``, ``zero``, ...: a controller
  of :data:`~mecanum_sim.registry.CONTROLLERS` (the path's q and ANFIS file);
* ``CONTROLLER@FILE`` (e.g. ``mpc@tuned.json``): that controller with the parameters of a parameter file
  (:mod:`mecanum_sim.runs.params`, written by ``mecanum-sim tune``);
* ``package.module:factory``: ``factory(env)`` returning a controller
  (``reset(reference_poses)``, ``step(k, pose)``, ``name``, ``control_period_s``;
  see ``controllers.types.Controller``);
* ``policy:package.module:function``: an observation policy ``function(obs) -> action``
  (wheel speeds [rad/s], the env's action space);
* ``sb3:model.zip``: a stable-baselines3 model (optional extra ``rl``), with the
  observation normalisation saved beside it (``model.vecnormalize.pkl``, as
  ``examples/train_ppo.py`` saves it) and its actions mapped from the model's
  action box to the env's as ``gymnasium.wrappers.RescaleAction`` does.

Every agent is wrapped in :class:`CheckedAgent`: an exception raised by its code,
or an action that is None, not real numbers (complex, bool, text), of another
shape than the action space's or not finite, raises :class:`AgentError` with a
reason ``"<type>: <message>"``. Nothing is reshaped or cast.
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import Any

import numpy as np

from controllers.types import BasicStep
from mecanum_sim.errors import ConfigError, MecanumSimError

__all__ = ["AgentError", "CheckedAgent", "PolicyController", "agent_files", "check_action", "make_agent"]


class AgentError(MecanumSimError):
    """The agent's code raised, or returned an invalid action.

    Attributes:
        reason: ``"<type>: <message>"`` (the exception's type, or ``InvalidAction``).
    """

    def __init__(self, who: str, reason: str) -> None:
        super().__init__(f"{who} failed: {reason}")
        self.reason = reason


def check_action(value: Any, shape: tuple[int, ...], who: str) -> np.ndarray:
    """``value`` as a float array if it is an action of exactly ``shape``, real and finite; else :class:`AgentError`."""
    if value is None or isinstance(value, (str, bytes)):
        raise AgentError(who, f"InvalidAction: returned {type(value).__name__}, not an action of shape {shape}")
    try:
        arr = np.asarray(value)
    except Exception as exc:  # noqa: BLE001  (whatever the agent returned)
        raise AgentError(who, f"InvalidAction: returned {type(value).__name__} ({exc})") from None
    if arr.dtype.kind not in "iuf":
        raise AgentError(who, f"InvalidAction: returned {arr.dtype} values; an action is real numbers (int or float)")
    if arr.shape != tuple(shape):
        raise AgentError(who, f"InvalidAction: returned shape {arr.shape}; the action space's shape is {tuple(shape)}")
    if not np.all(np.isfinite(arr)):
        raise AgentError(who, f"InvalidAction: returned a non-finite action {arr.tolist()}")
    return arr.astype(float)


class PolicyController:
    """An observation policy ``obs -> action`` as a controller the runner can drive.

    Args:
        policy: Callable from the env's observation to an action of ``action_shape``.
        name: Label for tables and recordings.
        control_period_s: The env's control period [s].
        action_shape: Shape every action must have exactly (checked before ``transform``).
        transform: Maps the policy's action to the env's (e.g. a model's unit box to wheel speeds), or None.
    """

    def __init__(self, policy, name: str, control_period_s: float, action_shape=(4,), transform=None) -> None:
        self.policy, self.name, self.control_period_s = policy, name, float(control_period_s)
        self.action_shape, self.transform = tuple(action_shape), transform
        self.notes: list[str] = []
        self._obs = None

    def reset(self, reference_poses) -> None:
        self._obs = None

    def observe(self, observation: np.ndarray) -> None:
        self._obs = observation

    def step(self, k: int, pose) -> BasicStep:
        action = check_action(self.policy(self._obs), self.action_shape, self.name)
        return BasicStep(action if self.transform is None else self.transform(action), status="policy")


class CheckedAgent:
    """A controller whose every call is checked: an exception or an invalid command becomes :class:`AgentError`."""

    def __init__(self, inner, label: str, action_shape: tuple[int, ...]) -> None:
        self.inner, self.label, self.action_shape = inner, label, tuple(action_shape)
        self.name = str(getattr(inner, "name", label))
        self.control_period_s = inner.control_period_s
        self.config = getattr(inner, "config", None)
        self.notes: list[str] = list(getattr(inner, "notes", []))

    def _call(self, fn, *args):
        try:
            return fn(*args)
        except AgentError:
            raise
        except Exception as exc:  # noqa: BLE001  (the agent's own code)
            raise AgentError(self.label, f"{type(exc).__name__}: {exc}".splitlines()[0]) from exc

    def reset(self, reference_poses) -> None:
        self._call(self.inner.reset, reference_poses)

    def step(self, k: int, pose):
        from mecanum_sim.runs.runner import check_report

        report = self._call(self.inner.step, k, pose)
        try:
            check_report(report, self.inner)
        except ConfigError as exc:
            raise AgentError(self.label, f"InvalidAction: {exc}") from None
        check_action(report.u, self.action_shape, self.label)
        return report


class _CheckedObserver(CheckedAgent):
    """A :class:`CheckedAgent` of a controller that also wants the observation."""

    def observe(self, observation) -> None:
        self._call(self.inner.observe, observation)


def _load(target: str, what: str):
    module, _, attr = target.rpartition(":")
    if not module or not attr:
        raise ConfigError(f"{what} {target!r} must be 'package.module:name'")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"cannot load {what} {target!r}: {exc}") from None
    except Exception as exc:  # noqa: BLE001  (the module's own code failed on import)
        raise ConfigError(f"cannot load {what} {target!r}: importing it raised {type(exc).__name__}: {exc}") from None


def _module_file(target: str) -> str | None:
    """The source file of the module in ``package.module:name``, or None if it cannot be found."""
    try:
        spec = importlib.util.find_spec(target.rpartition(":")[0])
    except (ImportError, ValueError):
        return None
    return spec.origin if spec is not None and spec.has_location else None


def agent_files(agent: str) -> list[str]:
    """The files an agent is read from (its module, its model and normaliser), for the outputs to stay off them."""
    from mecanum_sim.runs.sb3_agent import normaliser_file

    if agent.startswith("sb3:"):
        model = agent[4:]
        return [model] + ([str(normaliser_file(model))] if normaliser_file(model).is_file() else [])
    controller, at, params = agent.partition("@")
    if at and ":" not in controller:  # CONTROLLER@FILE: the parameter file
        return [params]
    target = agent[7:] if agent.startswith("policy:") else agent
    file = _module_file(target) if ":" in target else None
    return [file] if file else []


def _inner(agent: str, env) -> Any:
    from mecanum_sim.registry import CONTROLLERS
    from mecanum_sim.runs.experiments import RolloutSpec, make_controller
    from mecanum_sim.runs.params import agent_params

    tuned = agent_params(agent)
    if tuned is not None:
        return make_controller(RolloutSpec(path=env.path.name, controller=tuned.controller, params=tuned.params), env)
    if agent in CONTROLLERS:
        # The path gives the defaults (q, q range, ANFIS file: the circle's off the paper's paths).
        return make_controller(RolloutSpec(path=env.path.name, controller=agent), env)
    if agent.startswith("sb3:"):
        from mecanum_sim.runs.sb3_agent import sb3_policy

        policy, shape, transform, notes = sb3_policy(agent[4:], env)
        controller = PolicyController(policy, agent, env.control_period, shape, transform)
        controller.notes += notes
        return controller
    if agent.startswith("policy:"):
        policy = _load(agent[7:], "policy")
        if not callable(policy):
            raise ConfigError(f"policy {agent[7:]!r} is a {type(policy).__name__}, not a function obs -> action")
        return PolicyController(policy, agent, env.control_period, env.action_space.shape)
    if ":" in agent:
        factory = _load(agent, "controller factory")
        try:
            return factory(env)
        except Exception as exc:  # noqa: BLE001  (the user's factory)
            raise AgentError(f"controller factory {agent!r}", f"{type(exc).__name__}: {exc}".splitlines()[0]) from exc
    raise ConfigError(
        f"Unknown agent {agent!r}. Valid: {', '.join(CONTROLLERS.names())}, 'CONTROLLER@params.json', "
        "'package.module:factory', "
        "'policy:package.module:function' or 'sb3:model.zip'."
    )


def make_agent(agent: str, env) -> CheckedAgent:
    """The checked controller for ``agent`` (see the module docstring) on ``env`` (a ``MecanumTrackEnv``).

    Raises:
        ConfigError: An unknown agent, a module or model that cannot be loaded.
        AgentError: The factory raised, or returned something that is not a controller for this env.
    """
    from mecanum_sim.runs.runner import check_controller

    inner = _inner(agent, env)
    try:
        check_controller(inner, env)
    except ConfigError as exc:
        raise AgentError(f"agent {agent!r}", f"InvalidController: {exc}") from None
    kind = _CheckedObserver if callable(getattr(inner, "observe", None)) else CheckedAgent
    return kind(inner, agent, env.action_space.shape)
