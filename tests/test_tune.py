"""``mecanum-sim tune`` and parameter files: real Optuna studies on the kinematic backend, short episodes."""

from __future__ import annotations

import itertools
import json
import sys

import numpy as np
import optuna
import pytest

from mecanum_sim.cli import main
from mecanum_sim.errors import ConfigError
from mecanum_sim.registry import CONTROLLERS
from mecanum_sim.runs.engine import SerialEngine, make_engine
from mecanum_sim.runs.ensemble import Cell, ensemble_jobs
from mecanum_sim.runs.experiments import RolloutSpec, make_controller, make_env, run_spec
from mecanum_sim.runs.factories import tunable
from mecanum_sim.runs.params import read_params, search_space, tuned_arms, write_params
from mecanum_sim.runs.runner import REFERENCE_MARGIN_STEPS
from mecanum_sim.runs.store import spec_hash
from mecanum_sim.runs.tune import ScoreJob, TuneSetup, _one_writer, score, trial_count, tune

TASK = "paper_circle_nopush_kinematic"
#: Short kinematic episodes: 6 s, scored from 2 s.
QUICK = dict(tasks=(TASK,), seeds=(100, 101), duration_s=6.0, window_start_s=2.0, startup_trials=2)
CLI_QUICK = ["--tasks", TASK, "--seeds", "100:102", "--duration", "6", "--window-start", "2", "--engine", "serial"]
TUNED = [name for name in CONTROLLERS if tunable(name)]


def _setup(controller: str = "pid", **changes) -> TuneSetup:
    return TuneSetup(**{"controller": controller, "space": search_space(controller), **QUICK, **changes})


def _trials(study_file) -> list:
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(study_file)))
    study = optuna.load_study(study_name="mecanum-sim-tune", storage=storage)
    return [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]


def test_the_baselines_are_registered_with_ranges():
    assert {"pid", "fuzzy-pid", "preview", "mpc", "anfis-mpc"} <= set(TUNED)
    assert set(tunable("mpc")) == {"weight_ratio_q", "slack_weight_rho", "prediction_horizon"}
    low, high = tunable("anfis-mpc")["q_low"], tunable("anfis-mpc")["q_high"]
    assert low[1] <= high[0]  # any sampled q_low <= any sampled q_high


@pytest.mark.parametrize("controller", TUNED)
def test_every_tunable_controller_builds_and_steps_at_its_range_corners(controller):
    env = make_env(RolloutSpec(path="circle", controller=controller, backend="kinematic", disturbance=None))
    space = tunable(controller)
    _, info = env.reset(seed=0)
    for corner in itertools.product(*[(low, high) for low, high, _ in space.values()]):
        params = dict(zip(space, corner))
        c = make_controller(RolloutSpec(path="circle", controller=controller, params=params), env)
        c.reset(env.reference_samples(REFERENCE_MARGIN_STEPS))
        u = c.step(0, info["pose"]).u
        assert u.shape == (4,) and np.all(np.isfinite(u)), (params, u)


def test_parameters_reach_the_controller_and_unknown_names_are_refused():
    base = dict(path="circle", controller="pid", backend="kinematic", disturbance=None, duration=6.0)
    default, soft = run_spec(RolloutSpec(**base)), run_spec(RolloutSpec(**base, params={"kp_xy": 0.1}))
    assert default.metrics.dl_rms != soft.metrics.dl_rms
    with pytest.raises(ConfigError, match=r"unknown parameter 'kp' for controller 'pid'; valid: kp_xy, ki_xy"):
        run_spec(RolloutSpec(**base, params={"kp": 1.0}))
    with pytest.raises(ConfigError, match="takes no parameters"):
        run_spec(RolloutSpec(**{**base, "controller": "zero"}, params={"gain": 1.0}))


def test_empty_params_keep_the_store_key_and_set_params_change_it():
    spec = RolloutSpec(controller="pid", backend="kinematic")
    assert spec_hash(spec) == spec_hash(
        {
            k: v
            for k, v in vars(spec).items()
            if k not in ("params", "anfis_sha256", "feedback", "sensors", "actuation_delay")
        }
    )
    assert spec_hash(spec) != spec_hash(RolloutSpec(controller="pid", backend="kinematic", params={"kp_xy": 1.0}))


def test_the_same_seed_gives_the_same_study(tmp_path):
    with SerialEngine() as engine:
        a, b, other = (
            tune(_setup(seed=s), 8, tmp_path / f"{n}.journal", engine, progress=False) for n, s in enumerate((0, 0, 1))
        )
    assert a.params == b.params and a.value == b.value and a.trials == b.trials == 4
    assert [t.params for t in _trials(tmp_path / "0.journal")] == [t.params for t in _trials(tmp_path / "1.journal")]
    assert other.params != a.params


@pytest.mark.slow
@pytest.mark.parametrize("name", ["local", "ray"])
def test_a_study_does_not_depend_on_the_engine(tmp_path, name):
    with SerialEngine() as engine:
        a = tune(_setup(), 8, tmp_path / "a.journal", engine, progress=False)
    with make_engine(name, workers=2) as engine:
        b = tune(_setup(), 8, tmp_path / "b.journal", engine, progress=False)
    assert a.params == b.params and a.value == b.value
    assert [t.values for t in _trials(tmp_path / "a.journal")] == [t.values for t in _trials(tmp_path / "b.journal")]


def test_resume_continues_the_study_as_if_it_had_not_stopped(tmp_path):
    setup = _setup()
    with SerialEngine() as engine:
        first = tune(setup, 4, tmp_path / "s.journal", engine, progress=False)
        before = [(t.number, t.params, t.value) for t in _trials(tmp_path / "s.journal")]
        resumed = tune(setup, 8, tmp_path / "s.journal", engine, resume=True, progress=False)
        again = tune(setup, 8, tmp_path / "s.journal", engine, resume=True, progress=False)
        through = tune(setup, 8, tmp_path / "t.journal", engine, progress=False)
    assert (first.trials, first.rollouts_run) == (2, 4)
    assert (resumed.trials, resumed.rollouts_run) == (4, 4)  # finished trials are not run again
    assert (again.trials, again.rollouts_run) == (4, 0)
    after = [(t.number, t.params, t.value) for t in _trials(tmp_path / "s.journal")]
    assert after[:2] == before
    assert [t.params for t in _trials(tmp_path / "t.journal")] == [p for _, p, _ in after]
    assert resumed.params == through.params


def test_a_study_refuses_another_setup_a_second_writer_and_an_existing_file(tmp_path):
    with SerialEngine() as engine:
        tune(_setup(), 2, tmp_path / "s.journal", engine, progress=False)
        with pytest.raises(ConfigError, match="another setup .*seed: study 0, now 3"):
            tune(_setup(seed=3), 4, tmp_path / "s.journal", engine, resume=True, progress=False)
        with pytest.raises(ConfigError, match="exists; continue it with --resume"):
            tune(_setup(), 4, tmp_path / "s.journal", engine, progress=False)
        with _one_writer(tmp_path / "s.journal"), pytest.raises(ConfigError, match="in use by another tuner"):
            tune(_setup(), 4, tmp_path / "s.journal", engine, resume=True, progress=False)


@pytest.mark.parametrize("budget, trials", [(4, 2), (5, 2), (6, 3)])
def test_the_budget_counts_rollouts_the_same_for_every_controller(tmp_path, budget, trials):
    with SerialEngine() as engine:
        for controller in TUNED:
            setup = _setup(controller)
            result = tune(setup, budget, tmp_path / f"{controller}.journal", engine, progress=False)
            assert trial_count(budget, setup) == result.trials == trials, controller
            assert result.rollouts_run == trials * 2 == len(_trials(tmp_path / f"{controller}.journal")) * 2
    with pytest.raises(ConfigError, match=r"one trial's 2 \(1 task\(s\) x 2 seed\(s\)\), got 1"):
        trial_count(1, _setup())


def test_a_summed_objective_is_the_sum_of_its_metrics():
    spec = RolloutSpec(path="circle", controller="pid", backend="kinematic", disturbance=None, duration=6.0)
    scores = {o: score(ScoreJob(spec, o, 2.0))["score"] for o in ("dl_peak", "dphi_peak", "dl_peak+dphi_peak")}
    assert scores["dl_peak+dphi_peak"] == pytest.approx(scores["dl_peak"] + scores["dphi_peak"], rel=1e-12)
    assert scores["dphi_peak"] > 0


def test_a_space_override_bounds_the_study(tmp_path):
    setup = _setup("preview", space=search_space("preview", {"lookahead": (2, 3), "gain": (0.5, 0.6)}))
    with SerialEngine() as engine:
        tune(setup, 8, tmp_path / "s.journal", engine, progress=False)
    for trial in _trials(tmp_path / "s.journal"):
        assert trial.params["lookahead"] in (2, 3) and 0.5 <= trial.params["gain"] <= 0.6


def _run(argv, capsys) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_the_parameter_file_round_trips_into_rollout_and_evaluate(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, _ = _run(["tune", "pid", "--budget", 4, *CLI_QUICK, "--out", "out/pid.json", "--quiet"], capsys)
    assert code == 0 and "parameter file: out/pid.json" in out
    loaded = read_params("out/pid.json", "pid")
    assert set(loaded.params) == set(tunable("pid")) and (tmp_path / "out" / "pid.journal").is_file()
    tuned = loaded.tuned
    assert (tuned["tasks"], tuned["seeds"], tuned["budget_rollouts"], tuned["trials"]) == ([TASK], [100, 101], 4, 2)
    assert tuned["versions"]["optuna"] == optuna.__version__ and tuned["objective"] == "dl_peak"
    metrics = {}
    for name, extra in (("tuned", ["--params", "out/pid.json"]), ("default", ["--controller", "pid"])):
        argv = ["rollout", "--backend", "kinematic", "--duration", 6, "--no-record", "--metrics-json", f"{name}.json"]
        assert _run([*argv, *extra], capsys)[0] == 0
        metrics[name] = json.loads((tmp_path / f"{name}.json").read_text())
    spec = RolloutSpec(path="circle", controller="pid", backend="kinematic", duration=6.0, params=loaded.params)
    assert metrics["tuned"]["dl_rms"] == run_spec(spec).metrics.dl_rms != metrics["default"]["dl_rms"]
    argv = [
        "evaluate",
        "pid@out/pid.json",
        "pid",
        "--tasks",
        TASK,
        "--seeds",
        1,
        "--engine",
        "serial",
        "--json",
        "e.json",
    ]
    assert _run(argv, capsys)[0] == 0
    rows = {r["agent"]: r for r in json.loads((tmp_path / "e.json").read_text())["rows"]}
    assert set(rows) == {"pid@out/pid.json", "pid"} and rows["pid@out/pid.json"] != rows["pid"]


def test_compare_runs_a_parameter_file_as_an_extra_arm(tmp_path):
    file = tmp_path / "fast.json"
    write_params(file, "preview", {"gain": 0.7, "lookahead": 1}, {"seeds": [1, 50]})
    arms, notes = tuned_arms([str(file)], [0, 1, 2, 3])
    assert [a.label for a in arms] == ["preview@fast"] and len(notes) == 1 and "seeds 1," in notes[0]
    jobs = ensemble_jobs([Cell("kinematic", "circle", False)], [0, 1], 20.0, extra_arms=tuple(arms))
    tuned = [spec for _, arm, _, spec in jobs if arm.label == "preview@fast"]
    assert [s.seed for s in tuned] == [0, 1] and all(s.params == {"gain": 0.7, "lookahead": 1} for s in tuned)
    with pytest.raises(ConfigError, match="two files give the arm 'preview@fast'"):
        tuned_arms([str(file), str(file)], [0])


@pytest.mark.slow
def test_compare_reports_the_tuned_arm_against_anfis_mpc(tmp_path, capsys):
    file = tmp_path / "fast.json"
    write_params(file, "preview", {"gain": 0.7, "lookahead": 1}, None)
    argv = ["compare", "--backend", "kinematic", "--paths", "circle", "--seeds", 4, "--duration", 20]
    assert _run([*argv, "--params", file, "--json", tmp_path / "c.json", "--quiet"], capsys)[0] == 0
    cell = json.loads((tmp_path / "c.json").read_text())["cells"][0]
    assert "preview@fast" in cell["summaries"] and "preview@fast" in cell["anfis_versus"]
    assert cell["summaries"]["preview@fast"]["dl_peak"]["n"] == 4


def _bad_files(folder) -> dict:
    files = {
        "pid.json": {"controller": "pid", "params": {"kp_xy": 0.5}},
        "unknown.json": {"controller": "pid", "params": {"kp": 0.5}},
        "range.json": {"controller": "mpc", "params": {"prediction_horizon": 500}},
        "keys.json": {"controller": "pid", "gains": {}},
    }
    for name, doc in files.items():
        (folder / name).write_text(json.dumps(doc))
    (folder / "broken.json").write_text("{not json")
    return files


BAD = [
    (["tune", "nope", "--budget", "4"], "Unknown controller 'nope'. Available: anfis-mpc, mpc"),
    (["tune", "zero", "--budget", "4"], "controller 'zero' has no tunable parameters; tunable: anfis-mpc, mpc"),
    (["tune", "pid", "--budget", "0"], "budget must be an integer in [1, 1000000], got '0'"),
    (["tune", "pid", "--budget", "-3"], "budget must be an integer in [1, 1000000], got '-3'"),
    (["tune", "pid", "--budget", "1", *CLI_QUICK], "budget must be an integer number of rollouts >= one trial's 2"),
    (["tune", "pid", "--budget", "4", "--tasks", "cirle"], "Unknown task 'cirle'. Available: paper_circle,"),
    (["tune", "pid", "--budget", "4", "--space", "kp=0.1:1"], "unknown parameter 'kp' of 'pid' in the space; valid:"),
    (["tune", "pid", "--budget", "4", "--space", "kp_xy=1:1"], "empty or invalid range 1:1 of kp_xy"),
    (["tune", "pid", "--budget", "4", "--space", "kd_xy=0.3:0"], "empty or invalid range 0.3:0 of kd_xy"),
    (["tune", "preview", "--budget", "4", "--space", "lookahead=0.5:2"], "lookahead is an integer parameter"),
    (["tune", "pid", "--budget", "4", "--seeds", "5:5"], "seeds 'A:B' need 0 <= A < B"),
    (["tune", "pid", "--budget", "4", *CLI_QUICK, "--resume"], "study file 'tuned/pid.journal' does not exist"),
    (["tune", "pid", "--budget", "4", "--out", "x.json", "--study", "x.json"], "are the same file"),
    (["rollout", "--controller", "mpc", "--params", "pid.json"], "'pid.json' is for controller 'pid', not 'mpc'"),
    (["rollout", "--params", "unknown.json"], "unknown parameter 'kp' for controller 'pid'; valid: kp_xy"),
    (["rollout", "--params", "range.json"], "'range.json': prediction_horizon must be an integer in [2, 200]"),
    (["rollout", "--params", "keys.json"], "must be a JSON object with keys controller, params and optionally tuned"),
    (["rollout", "--params", "broken.json"], "'broken.json' is not readable JSON"),
    (["rollout", "--params", "missing.json"], "'missing.json' does not exist"),
    (["evaluate", "mpc@pid.json", "--tasks", TASK], "'pid.json' is for controller 'pid', not 'mpc'"),
    (["compare", "--params", "unknown.json"], "unknown parameter 'kp' for controller 'pid'"),
]


@pytest.mark.parametrize("argv, message", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_is_one_line_exit_2(argv, message, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    files = _bad_files(tmp_path)
    with pytest.raises(SystemExit) as exit_info:
        sys.exit(main(argv))
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and err.count("\n") == 1 and message in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([*files, "broken.json"])  # nothing written


def test_train_anfis_labels_with_a_tuned_mpc(tmp_path):
    """`train-anfis --mpc-params` labels with the file's MPC (its rho and N_p) and records it in the ANFIS file."""
    import json

    from mecanum_sim.cli import main

    params = tmp_path / "mpc.json"
    params.write_text(json.dumps({"controller": "mpc", "params": {"slack_weight_rho": 500.0, "prediction_horizon": 7}}))
    out = tmp_path / "out"
    out.mkdir()
    args = ["train-anfis", "--path", "circle", "--runs", "1", "--candidates", "3", "--lookahead", "2", "--epochs", "2"]
    assert main([*args, "--mpc-params", str(params), "--out-dir", str(out), "--engine", "serial", "--quiet"]) == 0
    meta = json.loads((out / "anfis_circle.json").read_text())["metadata"]
    assert meta["mpc_config"]["slack_weight_rho"] == 500.0 and meta["mpc_config"]["prediction_horizon"] == 7
    other = tmp_path / "pid.json"
    other.write_text(json.dumps({"controller": "pid", "params": {}}))
    assert main([*args, "--mpc-params", str(other), "--out-dir", str(out), "--quiet"]) == 2
