"""Packaging: one version string, every package installed, and a non-editable install that works from another folder."""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import os
import shutil
import site
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import mecanum_sim
from mecanum_sim.cli import main

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_every_source_package_is_installed():
    """A sub-package missing from ``[tool.setuptools] packages`` imports in a checkout, not after ``pip install .``."""
    listed = set(PYPROJECT["tool"]["setuptools"]["packages"])
    found = {
        ".".join(init.parent.relative_to(ROOT).parts)
        for top in ("mecanum_sim", "controllers")
        for init in (ROOT / top).rglob("__init__.py")
    }
    assert found <= listed, f"add {sorted(found - listed)} to [tool.setuptools] packages in pyproject.toml"


def test_one_version_string(capsys):
    assert "version" not in PYPROJECT["project"] and PYPROJECT["project"]["dynamic"] == ["version"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "mecanum_sim.__version__"}
    assert importlib.metadata.version("mecanum-sim") == mecanum_sim.__version__
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0
    assert capsys.readouterr().out == f"mecanum-sim {mecanum_sim.__version__}\n"


def test_train_anfis_writes_to_anfis_out_by_default(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["train-anfis", "--path", "infinity", "--runs", "1", "--epochs", "2", "--workers", "1", "--quiet"]) == 0
    assert [p.name for p in (tmp_path / "anfis_out").iterdir()] == ["anfis_infinity.json"]
    assert (
        "use it: mecanum-sim rollout --path infinity --anfis anfis_out/anfis_infinity.json" in capsys.readouterr().out
    )
    assert (
        main(
            [
                "rollout",
                "--path",
                "infinity",
                "--backend",
                "kinematic",
                "--duration",
                "2",
                "--no-record",
                "--anfis",
                "anfis_out/anfis_infinity.json",
            ]
        )
        == 0
    )


def test_train_anfis_refuses_a_file_named_anfis_out(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)  # a missing --out-dir is created (tests/test_cli.py)
    (tmp_path / "anfis_out").write_text("")
    assert main(["train-anfis", "--path", "infinity"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert "is not a folder; pass --out-dir DIR" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["anfis_out"]


def _source_copy(folder: Path) -> Path:
    """The checkout's files without the virtual environments, caches and build output."""
    skip = shutil.ignore_patterns(
        ".git", ".venv*", "__pycache__", "*.egg-info", "build", "dist", "out", ".pytest_cache", "*.rrd"
    )
    return Path(shutil.copytree(ROOT, folder / "src", ignore=skip))


def _digests(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir()) if p.is_file()}


def test_non_editable_install_works_from_another_folder(tmp_path):
    """``pip install .`` (a wheel, not a link to the checkout) runs, types, licenses, never writes site-packages."""
    src = _source_copy(tmp_path)
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    # The dependencies come from this environment (no second download); the package itself is built and installed.
    target_site = Path(
        subprocess.run(
            [py, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    )
    (target_site / "deps.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    subprocess.run([py, "-m", "pip", "install", "-q", "--no-deps", str(src)], check=True, capture_output=True)
    shutil.rmtree(src)

    work = tmp_path / "work"
    work.mkdir()
    env = {**os.environ, "PYTHONPATH": "", "PYTHONNOUSERSITE": "1"}

    def run(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [str(venv / "bin" / "mecanum-sim"), *args], capture_output=True, text=True, cwd=work, env=env, timeout=300
        )

    probe = (
        "import mecanum_sim, pathlib; p = pathlib.Path(mecanum_sim.__file__).parent; "
        "print(p, (p / 'py.typed').is_file())"
    )
    where, typed = subprocess.run(
        [py, "-c", probe], capture_output=True, text=True, cwd=work, env=env, check=True
    ).stdout.split()
    package = Path(where)
    assert package.is_relative_to(target_site) and typed == "True"
    dist = importlib.metadata.Distribution.at(next(target_site.glob("mecanum_sim-*.dist-info")))
    assert dist.version == mecanum_sim.__version__ and "MIT" in (dist.metadata["License-Expression"] or "")
    assert any(Path(f).name == "LICENSE" for f in dist.files)

    assert run("--version").stdout == f"mecanum-sim {mecanum_sim.__version__}\n"
    rollout = run(
        "rollout",
        "--backend",
        "kinematic",
        "--controller",
        "mpc",
        "--duration",
        "2",
        "--no-record",
        "--metrics-json",
        "-",
    )
    assert rollout.returncode == 0, rollout.stderr
    assert json.loads(rollout.stdout)["end_time_s"] == 2.0
    # Spawned workers import the installed package too.
    seeds = run(
        "rollout",
        "--backend",
        "kinematic",
        "--controller",
        "mpc",
        "--duration",
        "2",
        "--seeds",
        "2",
        "--workers",
        "2",
        "--metrics-json",
        "-",
    )
    assert seeds.returncode == 0, seeds.stderr
    assert json.loads(seeds.stdout)["seeds"] == [0, 1]

    shipped = _digests(package / "models")
    trained = run("train-anfis", "--path", "infinity", "--runs", "1", "--epochs", "2", "--workers", "1")
    assert trained.returncode == 0, trained.stderr
    assert _digests(package / "models") == shipped
    assert "--anfis anfis_out/anfis_infinity.json" in trained.stdout
    used = run(
        "rollout",
        "--path",
        "infinity",
        "--backend",
        "kinematic",
        "--duration",
        "2",
        "--no-record",
        "--anfis",
        "anfis_out/anfis_infinity.json",
    )
    assert used.returncode == 0, used.stderr
    assert sorted(p.name for p in work.iterdir()) == ["anfis_out"]
