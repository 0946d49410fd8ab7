"""The default MuJoCo case's ensemble mean lies in its measured band: a dependency or model change
that moves the physics fails here, not silently in the README's tables.

Band: measured 2026-12-16 (mujoco 4.1.0, this repository's default chassis) over seeds 0-11 of
``mecanum-sim compare`` (ANFIS-MPC, Path I, the paper's push, window t >= 15 s): dl peak
1.365 cm (sd 0.044), dl RMS 0.940 cm (sd 0.027). The test runs seeds 0-5 and accepts +-12 %
around those means: ~9 standard errors of a 6-seed mean, so noise never trips it, while the
tens-of-percent shifts a MuJoCo release or a model edit causes do.
"""

import numpy as np
import pytest

from mecanum_sim.runs.engine import make_engine
from mecanum_sim.runs.ensemble import Cell, ensemble_jobs, window_metrics

pytestmark = pytest.mark.slow

BANDS = {"dl_peak": (1.365, 0.12), "dl_rms": (0.940, 0.12)}


@pytest.fixture(scope="module")
def default_case() -> list[dict]:
    jobs = [
        spec
        for _, arm, _, spec in ensemble_jobs([Cell("mujoco", "circle", True)], list(range(6)))
        if arm.label == "anfis-mpc"
    ]
    with make_engine("local", workers=2) as engine:
        return engine.map(window_metrics, jobs, progress=False)


@pytest.mark.parametrize("metric", sorted(BANDS))
def test_default_case_ensemble_mean_in_band(default_case, metric):
    centre, rel = BANDS[metric]
    mean = float(np.mean([m[metric] for m in default_case]))
    assert abs(mean - centre) <= rel * centre, f"{metric} mean {mean:.3f} left the band {centre} +- {rel:.0%}"
    assert all(m["termination_reason"] == "duration" for m in default_case)
