"""The versions a result depends on (a MuJoCo result repeats bit for bit only with the same ones), recorded with
every result, recording and ANFIS file."""

from __future__ import annotations

import functools
import hashlib
import platform
from pathlib import Path

_DISTRIBUTIONS = {
    "mecanum_sim": "mecanum-sim",
    "mujoco": "mujoco",
    "numpy": "numpy",
    "osqp": "osqp",
    "scipy": "scipy",
    "gymnasium": "gymnasium",
}


def _source_digest() -> str:
    """sha256 (16 hex digits) of this project's code and model files as installed: it changes with every edit."""
    from importlib.util import find_spec

    def folder(package: str) -> Path:  # without importing it (controllers imports osqp, the model module mujoco)
        spec = find_spec(package)
        return Path(next(iter(spec.submodule_search_locations)))

    # A source checkout keeps the models beside the package, an installed one as mecanum_sim.models.
    source_models = Path(__file__).resolve().parents[2] / "models"
    models = source_models if (source_models / "scene.xml").is_file() else folder("mecanum_sim.models")
    roots = [
        (Path(__file__).resolve().parents[1], "*.py"),
        (folder("controllers"), "*.py"),
        (models, "*.xml"),
        (models, "*.json"),
    ]
    digest = hashlib.sha256()
    for root, pattern in roots:
        for file in sorted(root.rglob(pattern)):
            if root.name == "mecanum_sim" and file.relative_to(root).parts[0] == "models":
                continue  # an installed package holds the models (and their __init__.py) inside; they count below
            digest.update(f"{root.name}/{file.relative_to(root).as_posix()}\0".encode())
            digest.update(file.read_bytes())
    return digest.hexdigest()[:16]


@functools.lru_cache(maxsize=1)
def versions() -> dict[str, str]:
    """The packages' installed versions, the source digest, python and the platform."""
    from importlib import metadata

    found = {}
    for key, dist in _DISTRIBUTIONS.items():
        try:
            found[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            found[key] = "not installed"
    found["source"] = _source_digest()
    found["python"] = platform.python_version()
    found["platform"] = platform.platform()
    found["machine"] = platform.machine()
    return found
