"""The CLI reference of docs/cli.md, generated from the ``mecanum-sim`` parser itself.

As an MkDocs hook (``hooks:`` in mkdocs.yml) it runs on every ``mkdocs build``: the marker
``<!-- cli-reference -->`` in docs/cli.md becomes the ``--help`` text of the command and of every
subcommand, so the page cannot drift from the code and a new subcommand appears without an edit.
As a script, ``python docs/gen_cli.py`` prints the same Markdown.

Help is formatted 100 columns wide whatever the terminal, so the page is the same on every machine.
"""

from __future__ import annotations

import argparse
import os
from contextlib import contextmanager

MARKER = "<!-- cli-reference -->"
PAGE = "cli.md"
COLUMNS = "100"


@contextmanager
def _plain_help(width: str):
    """argparse wraps help to ``$COLUMNS`` (and may colour it): pin the width, no colour, for the duration."""
    pinned = {"COLUMNS": width, "NO_COLOR": "1"}
    old = {k: os.environ.get(k) for k in pinned}
    os.environ.update(pinned)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:  # argparse has no public accessor for subparsers
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def reference() -> str:
    """Markdown: one section per command with its ``--help`` output."""
    from mecanum_sim.cli import PROG, build_parser

    with _plain_help(COLUMNS):
        parser = build_parser()
        sections = [(PROG, parser.format_help())]
        sections += [(f"{PROG} {name}", sub.format_help()) for name, sub in _subcommands(parser).items()]
    out = []
    for title, text in sections:
        out += [f"### `{title}`", "", "```text", text.rstrip(), "```", ""]
    return "\n".join(out)


def on_page_markdown(markdown: str, page, config, files) -> str:
    """MkDocs hook: put the generated reference where docs/cli.md has the marker."""
    if page.file.src_uri != PAGE:
        return markdown
    if MARKER not in markdown:
        raise ValueError(f"docs/{PAGE} lost its {MARKER} line: the CLI reference has nowhere to go")
    return markdown.replace(MARKER, reference())


if __name__ == "__main__":
    print(reference())
