"""``mecanum-sim evaluate`` scores registered controllers, a user's controller factory and an observation policy."""

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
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


TRAIN_PPO = Path(__file__).resolve().parents[1] / "examples" / "train_ppo.py"


def _train_ppo_module(monkeypatch):
    spec = importlib.util.spec_from_file_location("train_ppo_for_sb3_test", TRAIN_PPO)
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, module)  # its dataclass looks itself up there
    spec.loader.exec_module(module)
    return module


def test_sb3_agent_scores_as_the_training_script_does(tmp_path, capsys, monkeypatch):
    """A model saved with its VecNormalize statistics (as examples/train_ppo.py saves them) scores what the script's
    own evaluation scores: normalised observations, actions rescaled from the unit box. Nothing is trained."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from mecanum_sim.task.suite import task

    example = _train_ppo_module(monkeypatch)
    env_id = task("strafe_kinematic").env_id
    venv = VecNormalize(DummyVecEnv([lambda: example.make_env(env_id)]), norm_obs=True, norm_reward=True)
    rng = np.random.default_rng(0)
    shape = venv.observation_space.shape
    venv.obs_rms.mean, venv.obs_rms.var = rng.normal(0.0, 0.5, shape), rng.uniform(0.05, 4.0, shape)
    model = PPO("MlpPolicy", venv, seed=0, n_steps=64, batch_size=64, policy_kwargs={"net_arch": [16]}, device="cpu")
    file = tmp_path / "tiny.zip"
    model.save(file)
    venv.save(example.vecnormalize_path(file))
    direct = [
        example.run_episode(example.make_env(env_id), example.ppo_policy(model, venv), seed).ret for seed in (0, 1)
    ]

    def evaluated() -> float:
        out = tmp_path / "board.json"
        argv = ["evaluate", f"sb3:{file}", "--tasks", "strafe_kinematic", "--seeds", "2", "--engine", "serial"]
        assert main([*argv, "--json", str(out), "--quiet"]) == 0
        return json.loads(out.read_text())["rows"][0]["return"]["mean"]

    assert evaluated() == pytest.approx(np.mean(direct), rel=1e-9, abs=1e-9)
    assert "vecnormalize" not in capsys.readouterr().err
    example.vecnormalize_path(file).unlink()
    raw = evaluated()
    assert "tiny.vecnormalize.pkl beside the model; it runs on raw observations" in capsys.readouterr().err
    assert raw != pytest.approx(np.mean(direct), rel=1e-6)


def test_agent_errors_end_their_episodes_and_count_as_failed(tmp_path, capsys, monkeypatch):
    """A policy that fails on one seed: that episode is an agent_error, the others run, the command succeeds."""
    (tmp_path / "flaky.py").write_text(
        "import numpy as np\n"
        "calls = []\n"
        "def policy(obs):\n"
        "    calls.append(1)\n"
        "    if len(calls) == 3:\n"
        "        raise RuntimeError('third call')\n"
        "    return np.zeros(4)\n"
    )
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", list(sys.path))
    monkeypatch.delitem(sys.modules, "flaky", raising=False)
    out = tmp_path / "board.json"
    argv = ["evaluate", "policy:flaky:policy", "zero", "zero", "--tasks", "strafe_kinematic,strafe_kinematic"]
    assert main([*argv, "--seeds", "2", "--engine", "serial", "--json", str(out), "--quiet"]) == 0
    rows = {r["agent"]: r for r in json.loads(out.read_text())["rows"]}
    flaky = rows["policy:flaky:policy"]
    assert flaky["n"] == 2 and flaky["agent_errors"] == 1 and flaky["ended_early"] >= 1
    assert rows["zero"]["n"] == 2 and rows["zero"]["agent_errors"] == 0  # given twice, scored once
    err = capsys.readouterr().err
    assert "note: agent 'zero' is given 2 times; it is scored once" in err
    assert "note: task 'strafe_kinematic' is given 2 times" in err
    assert "policy:flaky:policy on strafe_kinematic seed 0: agent_error: RuntimeError: third call" in err


def test_agent_from_a_package_in_the_current_folder_and_record_folder_created(tmp_path, monkeypatch):
    """`evaluate my_pkg.ctrl:make` imports from the current folder (as python -m does); --record creates its folder."""
    (tmp_path / "my_pkg").mkdir()
    (tmp_path / "my_pkg" / "__init__.py").write_text("")
    (tmp_path / "my_pkg" / "ctrl.py").write_text(USER_MODULE)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", str(tmp_path))])
    for name in ("my_pkg", "my_pkg.ctrl"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    argv = ["evaluate", "my_pkg.ctrl:make", "--tasks", "strafe_kinematic", "--seeds", "1", "--engine", "serial"]
    assert main([*argv, "--record", "recs/new", "--quiet"]) == 0
    assert [p.name for p in (tmp_path / "recs" / "new").iterdir()] == ["strafe_kinematic_my_pkg.ctrl_make_seed0.rrd"]


def test_seed_start_scores_other_seeds(tmp_path):
    import json

    def score(start: int) -> float:
        out = tmp_path / f"{start}.json"
        args = ["evaluate", "zero", "--tasks", "circle_kinematic", "--seeds", "2", "--seed-start", str(start)]
        assert main([*args, "--engine", "serial", "--quiet", "--json", str(out)]) == 0
        return json.loads(out.read_text())["rows"][0]["return"]["mean"]

    assert score(0) != score(7)
