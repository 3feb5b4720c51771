"""Sphinx configuration of robotmpc's documentation (`make docs`; CI builds it with -W)."""

from pathlib import Path

import robotmpc
from robotmpc.report import write_fragments

# Every measured table in these pages is made from the JSON records in docs/measured/ by
# robotmpc.report (what `robotmpc report` prints), at each build: the pages include
# _generated/<set>/<record>.md, never a table typed by hand.
_HERE = Path(__file__).resolve().parent
write_fragments(_HERE / "measured", _HERE / "_generated")

project = "robotmpc"
author = "the robotmpc developers"
release = version = robotmpc._version.__version__
extensions = ["sphinx.ext.autodoc", "numpydoc", "myst_parser"]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "_generated", "measured"]
html_theme = "alabaster"
# The README's sections are included as pages: their headings start at level 2.
suppress_warnings = ["myst.header"]
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": True}
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
# An undocumented or misnamed parameter is a warning, and -W makes it an error.
numpydoc_validation_checks = {"PR01", "PR02"}
numpydoc_xref_param_type = False
# Returned, not constructed: their fields are Attributes, not parameters.
numpydoc_validation_exclude = {r"\.ControlResult$", r"\.ControlStatus$", r"\.Summary$", r"\.Path$"}
