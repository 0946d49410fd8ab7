"""The README's results section is what `python docs/gen_results.py` prints from the committed store."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_readme_results_equal_the_store():
    out = subprocess.run(
        [sys.executable, "docs/gen_results.py", "--check"], cwd=ROOT, capture_output=True, text=True, timeout=1200
    )
    assert out.returncode == 0, out.stderr[-2000:]  # also fails when a table needed a rollout the store lacks
