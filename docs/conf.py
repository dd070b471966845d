"""Sphinx configuration of cubecal's documentation (MyST Markdown pages, the PyData theme).

Build: ``bash .ci/docs`` (warnings are errors), then open ``docs/_build/html/index.html``.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the checkout's calib, sim and robots, installed or not
sys.path.insert(0, str(Path(__file__).resolve().parent / "_ext"))  # the site's own extensions

project = "cubecal"
author = "the cubecal developers"
copyright = "cubecal's developers, MIT licence"

extensions = [
    "myst_parser",  # the pages are Markdown
    "sphinx.ext.autodoc",  # the Python API from the docstrings
    "numpydoc",  # ... which are numpydoc
    "sphinxarg.ext",  # the command line from the parsers (sim.cli.commands.build_parser)
    "results_table",  # docs/_ext: the results pages' tables, rendered from the committed study outputs
    "commands_overview",  # docs/_ext: every command's usage line, from the parsers (reference/commands)
    "verdicts",  # docs/_ext: the verdict's limits and defaults, from the code (reference/exit-codes)
]
source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "_ext"]

myst_enable_extensions = ["colon_fence"]
myst_heading_anchors = 3

# The API pages document each package's __all__, in source order, types as the signatures give them.
autodoc_default_options = {"members": True, "member-order": "bysource"}
autodoc_typehints = "signature"
numpydoc_show_class_members = False  # autodoc lists a class's members; numpydoc would list them a second time
numpydoc_validation_checks: set[str] = set()
autosummary_generate = False  # numpydoc loads autosummary; no page here uses it

html_theme = "pydata_sphinx_theme"
html_title = "cubecal"
html_theme_options = {"navigation_with_keys": False, "show_toc_level": 2}
