"""``mecanum-sim evaluate`` scores registered controllers, a user's controller factory and an observation policy."""

import importlib.util
import json
import sys

import pytest

from mecanum_sim.cli import main

USER_MODULE = '''
import numpy as np
from controllers import MPCConfig, MPCController


def make(env):
    """A user's controller: the project's MPC with another q, built from plain values of the env."""
    config = MPCConfig(control_period_s=env.dt, u_max=env.robot.wheel_speed_max, weight_ratio_q=40.0)
    return MPCController(env.robot.wheel_to_body, config)


def drive_forward(obs):
    """An observation policy: always 2 rad/s on every wheel."""
    return np.full(4, 2.0)
'''


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "my_agents.py").write_text(USER_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "my_agents"
    sys.modules.pop("my_agents", None)


def test_evaluate_writes_a_leaderboard_for_every_kind_of_agent(tmp_path, user_module, capsys):
    out = tmp_path / "board.json"
    argv = [
        "evaluate",
        "mpc",
        "zero",
        f"{user_module}:make",
        f"policy:{user_module}:drive_forward",
        "--tasks",
        "strafe_kinematic",
        "--seeds",
        "2",
        "--engine",
        "serial",
        "--json",
        str(out),
        "--quiet",
    ]
    assert main(argv) == 0
    rows = {r["agent"]: r for r in json.loads(out.read_text())["rows"]}
    assert set(rows) == {"mpc", "zero", f"{user_module}:make", f"policy:{user_module}:drive_forward"}
    assert all(r["n"] == 2 and r["task"] == "strafe_kinematic" for r in rows.values())
    assert rows["mpc"]["return"]["mean"] > rows["zero"]["return"]["mean"]
    assert rows[f"{user_module}:make"]["success"]["mean"] == 1.0 and rows["zero"]["success"]["mean"] == 0.0
    assert "| strafe_kinematic | mpc | 2 |" in capsys.readouterr().out


@pytest.mark.parametrize(
    "agent, fragment",
    [
        ("mcp", "Unknown agent 'mcp'"),
        ("no_such_module:make", "cannot load controller factory"),
        ("sb3:/nonexistent.zip", "SB3 model file '/nonexistent.zip' does not exist"),
    ],
)
def test_bad_agent_is_one_line(agent, fragment, capsys):
    if agent.startswith("sb3:") and importlib.util.find_spec("stable_baselines3") is None:
        fragment = "sb3: agents need stable-baselines3"
    assert main(["evaluate", agent, "--tasks", "strafe_kinematic", "--seeds", "1", "--engine", "serial"]) == 2
    err = capsys.readouterr().err
    assert fragment in err and err.count("\n") == 1


def test_unknown_task_is_one_line(capsys):
    assert main(["evaluate", "mpc", "--tasks", "strafing"]) == 2
    assert "Unknown task 'strafing'" in capsys.readouterr().err
