"""examples/train_ppo.py without its optional extra: the parser and the install message (no torch needed)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from mecanum_sim.errors import ConfigError

SCRIPT = Path(__file__).resolve().parents[1] / "examples" / "train_ppo.py"


@pytest.fixture
def train_ppo(monkeypatch):
    """The example loaded with stable-baselines3 and torch unimportable (None in sys.modules)."""
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    monkeypatch.setitem(sys.modules, "torch", None)
    spec = importlib.util.spec_from_file_location("train_ppo_example", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, module)  # dataclasses look their module up there
    spec.loader.exec_module(module)  # importing it must not need the extra
    return module


def test_parser_without_the_extra(train_ppo):
    args = train_ppo.build_parser().parse_args(["--timesteps", "1000", "--save", "out/model.zip"])
    assert (args.task, args.timesteps, args.save, args.seed, args.load) == (
        "circle_kinematic",
        1000,
        "out/model.zip",
        0,
        None,
    )


def test_missing_extra_names_it(train_ppo):
    with pytest.raises(SystemExit) as exc:
        train_ppo.main(["--timesteps", "10", "--eval-seeds", "1"])
    message = str(exc.value)
    assert "pip install 'mecanum-sim[rl]'" in message
    assert "download.pytorch.org/whl/cpu" in message and "stable_baselines3" in message


def test_unknown_task_fails_before_the_extra_is_needed(train_ppo):
    with pytest.raises(ConfigError, match="Unknown task"):
        train_ppo.main(["--task", "nope"])
