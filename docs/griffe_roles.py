"""Griffe extension for the API reference: the reST habits of the docstrings, read as Markdown.

The package's docstrings are Google style with a few reST habits that Markdown reads otherwise:

- Sphinx roles (``:class:`~mecanum_sim.task.env.MecanumTrackEnv```, ``:func:`plan_push```) become
  optional autorefs links: a link where the target is documented on the site, plain code where it
  is not (no warning either way);
- units after a bracketed name (``pose [x, y, phi] [m, m, rad]``) would be a Markdown reference
  link ``[text] [label]``; the second bracket is escaped;
- a paragraph ending in ``::`` (a reST literal block follows) ends in ``:``.

The source keeps what ``help()`` and an IDE show; only the site's rendering changes.

Loaded by ``mkdocs.yml`` (``plugins.mkdocstrings.handlers.python.options.extensions``).
"""

from __future__ import annotations

import html
import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|data|attr|exc|obj):`(?P<target>[^`]+)`")
#: Inline code spans (``x`` or `x`), left as they are.
CODE = re.compile(r"(``.+?``|`[^`]+`)")
#: "] [" outside code: Markdown would take it for a reference link.
REFERENCE_LIKE = re.compile(r"\](\s+)\[")
#: A reST "::" at the end of a line, before the literal block.
LITERAL_MARK = re.compile(r"(\S)\s*::$", flags=re.MULTILINE)


def _absolute(target: str, obj: griffe.Object) -> str:
    """The full dotted path of a role's target, resolved against the object the docstring belongs to."""
    target = target.lstrip(".")
    if "." in target:
        return target
    scope = obj if obj.is_class or obj.is_module else (obj.parent or obj)
    return f"{scope.path}.{target}"


def rewrite(text: str, obj: griffe.Object) -> str:
    """``text`` as Markdown: roles as optional links in code style, "] [" escaped, "::" as ":"."""

    def link(match: re.Match) -> str:
        target = match["target"]
        shown = target.lstrip("~.").split(".")[-1] if target.startswith("~") else target.lstrip(".")
        identifier = _absolute(target.lstrip("~"), obj)
        return f'<autoref identifier="{html.escape(identifier)}" optional><code>{html.escape(shown)}</code></autoref>'

    text = ROLE.sub(link, text)
    parts = CODE.split(text)
    parts[::2] = [REFERENCE_LIKE.sub(r"]\1\\[", part) for part in parts[::2]]
    return LITERAL_MARK.sub(r"\1:", "".join(parts))


class RestHabits(griffe.Extension):
    """Rewrite every docstring as it is loaded (before it is parsed into sections)."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = rewrite(obj.docstring.value, obj)
