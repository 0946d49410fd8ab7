"""The README and the documentation site say what the repository does: its commands, its pages, its layers."""

from __future__ import annotations

import functools
import re
from pathlib import Path

import pytest
from test_layering import LAYERS, _graph, _layer

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")
CI = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
MKDOCS = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")


def _command_after(comment_start: str) -> str:
    """The command line that follows the README comment line starting with ``comment_start``."""
    lines = README.splitlines()
    for i, line in enumerate(lines):
        if line.startswith(comment_start):
            return next(t for t in lines[i + 1 :] if t and not t.startswith("#"))
    raise AssertionError(f"the README has no line starting with {comment_start!r}")


def test_the_readme_test_command_is_what_ci_runs():
    command = _command_after("# install and run the tests")
    assert "pytest" in command and "ruff check ." in command and "ruff format --check ." in command
    assert command in CI.splitlines(), f".ci/run must run the README's test command verbatim:\n{command}"


def test_the_readme_opens_with_the_two_commands():
    main_job = _command_after("# install and run the main job")
    assert main_job == "python3 -m venv .venv && .venv/bin/pip install . && .venv/bin/mecanum-sim rollout"
    first_block = README.index("```bash")
    assert README.index(main_job) > first_block and README.index("# install and run the tests") > first_block
    assert first_block < README.index("\n## "), "the two commands come before the first section"


def test_the_readme_is_short_and_its_results_can_be_replaced():
    assert len(README.splitlines()) <= 200
    begin, end = README.index("<!-- results:begin -->"), README.index("<!-- results:end -->")
    assert begin < end and "docs/gen_results.py" in README[begin:end]


def _nav_pages() -> list[str]:
    nav = MKDOCS[MKDOCS.index("\nnav:") :]
    return re.findall(r"([\w./-]+\.md)\s*$", nav, flags=re.MULTILINE)


def test_every_page_in_the_nav_exists():
    pages = _nav_pages()
    assert len(pages) >= 20 and "index.md" in pages
    missing = [p for p in pages if not (ROOT / "docs" / p).is_file()]
    assert not missing, f"mkdocs.yml lists pages that docs/ does not have: {missing}"


def test_every_markdown_page_is_in_the_nav():
    pages = set(_nav_pages())
    found = {p.relative_to(ROOT / "docs").as_posix() for p in (ROOT / "docs").rglob("*.md")}
    assert found <= pages, f"add {sorted(found - pages)} to the nav of mkdocs.yml"


def test_readme_links_point_at_files():
    targets = re.findall(r"\]\(((?!https?:)[^)#\s]+)", README)
    assert targets, "the README links to the docs pages"
    missing = [t for t in targets if not (ROOT / t).exists()]
    assert not missing, f"README links to missing files: {missing}"


def _documented_layers() -> dict[str, set[str]]:
    text = (ROOT / "docs" / "ARCHITECTURE.md").read_text(encoding="utf-8")
    table = text[text.index("<!-- layers:begin -->") : text.index("<!-- layers:end -->")]
    rows = re.findall(r"^\| (\w+) \| ([\w, -]+) \|$", table, flags=re.MULTILINE)
    return {
        layer: set() if imports.strip() == "-" else {s.strip() for s in imports.split(",")}
        for layer, imports in rows
        if layer != "layer"  # the header row
    }


@functools.cache
def _actual_layers() -> dict[str, set[str]]:
    arrows: dict[str, set[str]] = {layer: set() for layer in LAYERS}
    for module, targets in _graph().items():
        if module in ("mecanum_sim", "mecanum_sim.__main__"):  # the package root: the public surface
            continue
        for target in targets:
            if target != "mecanum_sim" and _layer(target) != _layer(module):
                arrows[_layer(module)].add(_layer(target))
    return arrows


@pytest.mark.parametrize("layer", LAYERS)
def test_architecture_page_lists_the_true_imports(layer):
    documented, actual = _documented_layers(), _actual_layers()
    assert set(documented) == set(LAYERS), "docs/ARCHITECTURE.md has one row per layer of tests/test_layering.py"
    assert documented[layer] == actual[layer], (
        f"docs/ARCHITECTURE.md, 'Who imports whom': the {layer} row must list {sorted(actual[layer]) or '-'}"
    )
