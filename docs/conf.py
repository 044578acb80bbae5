"""Sphinx configuration of the maglev-gym docs (furo theme, MyST Markdown pages, autodoc API).

Build: ``python -m sphinx -W --keep-going -b html docs docs/_build/html`` (offline: no
intersphinx, no remote images); ``tests/test_docs.py`` runs it.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).parent / "_ext"))

import maglev_gym  # noqa: E402

project = "maglev-gym"
author = "the maglev-gym authors"
copyright = "2026, the maglev-gym authors"
release = version = maglev_gym.__version__

extensions = [
    "myst_parser",
    "autodoc2",
    "env_options",
]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "_api/index.rst"]
templates_path = ["_templates"]

html_theme = "furo"
html_title = f"maglev-gym {release}"
html_static_path: list[str] = []

# MyST: heading anchors so that [text](page.md#a-heading) links are checked; every internal
# link that does not resolve is a warning, and -W makes it an error
myst_heading_anchors = 3
myst_enable_extensions = ["colon_fence"]
# (the env docstrings follow Gymnasium's "## Description" sections, which start at H2)
suppress_warnings = ["myst.header"]

# the API reference: sphinx-autodoc2 reads the package's source (no import: the optional extras
# need not be installed) and renders the docstrings as MyST Markdown, the style they are written in
autodoc2_packages = [{"path": "../maglev_gym", "exclude_files": ["__main__.py"]}]
autodoc2_render_plugin = "myst"
autodoc2_docstring_parser_regexes = [(r".*", "myst")]
autodoc2_hidden_objects = ["private", "dunder", "inherited"]
autodoc2_module_all_regexes: list[str] = []
autodoc2_output_dir = "_api"
