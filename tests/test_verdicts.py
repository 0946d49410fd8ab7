"""Holm correction, verdict tables and selection stability on cases with a known answer."""

import numpy as np
import pytest

from mecanum_sim.errors import ConfigError
from mecanum_sim.runs.verdicts import holm, selection_stability, verdicts


def test_holm_matches_the_step_down_by_hand():
    # sorted: 0.005*4 = 0.02, 0.01*3 = 0.03, 0.03*2 = 0.06, 0.04*1 = 0.04 -> monotone 0.06
    np.testing.assert_allclose(holm([0.01, 0.04, 0.03, 0.005]), [0.03, 0.06, 0.06, 0.02])
    assert holm([0.5, 0.9])[1] == 1.0  # capped
    with pytest.raises(ConfigError):
        holm([0.2, 1.5])


def test_holm_controls_the_family_wise_error_under_the_null():
    rng = np.random.default_rng(0)
    families = rng.uniform(size=(2000, 20))  # 20 true null hypotheses per table
    any_raw = np.mean((families < 0.05).any(axis=1))
    any_holm = np.mean([(holm(f) < 0.05).any() for f in families])
    assert any_raw > 0.5 and any_holm <= 0.06


def test_a_clear_difference_survives_the_correction_and_noise_does_not():
    rng = np.random.default_rng(1)
    base = rng.normal(10.0, 1.0, 16)
    values = {}
    for w in ("from 5 s", "whole run"):
        for m in ("dl_peak", "dphi_peak"):
            values[("c", "base", w, m)] = base
            values[("c", "better", w, m)] = base * 0.7
            values[("c", "same", w, m)] = base + rng.normal(0, 0.01, 16)
    rows = verdicts(
        values, [("c", "better", "base"), ("c", "same", "base")], ("dl_peak", "dphi_peak"), ("from 5 s", "whole run")
    )
    assert len(rows) == 8
    assert all(r.significant and r.comparison.p_or == pytest.approx(0.3) for r in rows if r.candidate == "better")
    assert all(r.p_holm >= r.comparison.p_value for r in rows)


def test_selection_stability_finds_a_clear_winner_and_shows_a_coin_toss():
    rng = np.random.default_rng(2)
    clear = np.vstack([rng.normal(5, 0.1, 12), rng.normal(6, 0.1, 12), rng.normal(7, 0.1, 12)])
    out = selection_stability(clear, ["a", "b", "c"], splits=20)
    assert out["wins"] == {"a": 1.0} and len(out["reported"]) == 20
    noise = rng.normal(5, 1.0, (6, 12))
    assert max(selection_stability(noise, list("abcdef"), splits=40)["wins"].values()) < 0.9
    with pytest.raises(ConfigError):
        selection_stability(clear, ["a"], splits=5)


def test_the_command_compares_the_candidate_with_every_arm_and_resumes(tmp_path, capsys):
    from mecanum_sim.cli import main

    args = [
        "verdicts",
        "--backend",
        "kinematic",
        "--paths",
        "circle",
        "--push",
        "no",
        "--feedback",
        "truth,ekf",
        "--arms",
        "anfis-mpc,mpc,pid,q=10,q=40",
        "--seeds",
        "3:7",
        "--duration",
        "20",
        "--quiet",
        "--engine",
        "serial",
        "--store",
        str(tmp_path / "v.jsonl"),
        "--markdown",
        str(tmp_path / "v.md"),
    ]
    assert main(args) == 0
    first = (tmp_path / "v.md").read_text()
    assert "Seeds 3..6 (N = 4" in first and "| kinematic circle no push ekf | pid |" in first
    assert "Holm-Bonferroni over all" in first and "Best fixed q" in first
    capsys.readouterr()
    assert main([*args[:-2], "--resume", "--markdown", str(tmp_path / "w.md")]) == 0
    assert "(0 run)" in capsys.readouterr().out
    assert (tmp_path / "w.md").read_text() == first  # the tables come from the store alone


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--arms", "anfis-mpc"], "at least one arm"),
        (["--arms", "nope,mpc"], "unknown controller"),
        (["--feedback", "gps"], "unknown feedback"),
        (["--seeds", "5:6"], "4 to 1000"),
        (["--paths", "procedural:x"], "procedural:<seed>"),
        (["--window", "from 3 s"], "valid: from 5 s"),
    ],
)
def test_bad_input_is_one_line(extra, message, capsys):
    from mecanum_sim.cli import main

    code = main(["verdicts", "--backend", "kinematic", "--quiet", *extra])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1


def test_an_output_on_an_input_or_another_output_is_refused(tmp_path, capsys):
    from mecanum_sim.cli import main

    params = tmp_path / "pid.json"
    params.write_text('{"controller": "pid", "params": {}}')
    before = params.read_bytes()
    base = ["verdicts", "--backend", "kinematic", "--paths", "circle", "--push", "no", "--seeds", "0:4", "--quiet"]
    assert main([*base, "--arms", f"pid@{params},mpc", "--json", str(params)]) == 2
    assert params.read_bytes() == before
    same = str(tmp_path / "v.out")
    assert main([*base, "--arms", "pid,mpc", "--json", same, "--markdown", same]) == 2
    assert main([*base, "--arms", "pid,mpc", "--store", same, "--json", same]) == 2
    assert "same file" in capsys.readouterr().err
