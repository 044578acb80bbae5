"""A Sphinx directive, ``env-options``: the table of ``MaglevEMS-v0``'s options, generated from
``maglev_gym.envs.options.EnvOptions`` (its fields, their defaults and their docstrings)."""

from __future__ import annotations

from dataclasses import MISSING, fields
from typing import Any

from docutils import nodes
from sphinx.application import Sphinx
from sphinx.pycode import ModuleAnalyzer
from sphinx.util.docutils import SphinxDirective


def option_rows() -> list[tuple[str, str, str, str]]:
    """(name, type, default, description) of every ``EnvOptions`` field, in order; a field
    without a docstring is an error (the table would have an empty cell)."""
    from maglev_gym.envs.options import EnvOptions

    docs = ModuleAnalyzer.for_module("maglev_gym.envs.options").find_attr_docs()
    rows = []
    for f in fields(EnvOptions):
        doc = docs.get(("EnvOptions", f.name))
        if not doc or not "".join(doc).strip():
            raise ValueError(f"EnvOptions.{f.name} has no docstring (the options table needs one)")
        default = "" if f.default is MISSING else repr(f.default)
        rows.append((f.name, str(f.type), default, " ".join(line.strip() for line in doc).strip()))
    return rows


def _cell(text: str, literal: bool, state: Any, lineno: int) -> nodes.entry:
    entry = nodes.entry()
    if literal:
        entry += nodes.paragraph("", "", nodes.literal(text, text))
    else:  # the docstring's inline markup (``literals``) is parsed as reStructuredText
        inline, _ = state.inline_text(text, lineno)
        entry += nodes.paragraph("", "", *inline)
    return entry


class EnvOptionsTable(SphinxDirective):
    """``{env-options}``: the options table."""

    has_content = False

    def run(self) -> list[nodes.Node]:
        """The table node."""
        table = nodes.table(classes=["colwidths-given"])  # the widths below, not equal columns
        group = nodes.tgroup(cols=4)
        table += group
        for width in (17, 17, 12, 54):
            group += nodes.colspec(colwidth=width)
        head = nodes.thead()
        row = nodes.row()
        for title in ("option", "type", "default", "what"):
            row += nodes.entry("", nodes.paragraph(text=title))
        head += row
        group += head
        body = nodes.tbody()
        for name, typ, default, doc in option_rows():
            row = nodes.row()
            row += _cell(name, True, self.state, self.lineno)
            row += _cell(typ, True, self.state, self.lineno)
            row += _cell(default, True, self.state, self.lineno)
            row += _cell(doc, False, self.state, self.lineno)
            body += row
        group += body
        return [table]


def setup(app: Sphinx) -> dict[str, Any]:
    """Register the directive."""
    app.add_directive("env-options", EnvOptionsTable)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
