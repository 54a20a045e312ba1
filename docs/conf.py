"""Sphinx configuration: the API reference from the docstrings, and the derivations in docs/.

Build with ``python -m sphinx -W -b html docs docs/_build/html`` (``pip install .[docs]``).
The API pages under ``api/generated/`` are written by autosummary at build time.
"""

from __future__ import annotations

from importlib import metadata

project = "fixedtime-robot"
author = "fixedtime-robot developers"
try:
    release = metadata.version("fixedtime-robot")
except metadata.PackageNotFoundError:
    release = "0+unknown"
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "myst_parser",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "figures/README*"]
templates_path = ["_templates"]

autosummary_generate = True
autosummary_imported_members = False
# Each name once, in the module that defines it: packages that re-export (fixedtime_robot,
# fixedtime_robot.bounds) would otherwise document a second target for the same object.
autodoc_default_options = {"members": True, "show-inheritance": True, "ignore-module-all": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_description_target = "documented"
autoclass_content = "class"
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True  # dataclass "Attributes:" as fields, not duplicate object entries
napoleon_use_rtype = False

myst_heading_anchors = 3
# The derivations are written for GitHub first: links to source files and headings GitHub
# resolves are fine there. Docstring problems (autodoc, napoleon, docutils) still fail -W.
suppress_warnings = ["myst.xref_missing", "myst.header"]

html_theme = "alabaster"
html_title = f"fixedtime-robot {release}"


def _skip_foreign_members(app, what, name, obj, skip, options):  # noqa: ANN001, ANN202
    """Leave out what a class inherits from other libraries (e.g. matplotlib's Figure.set)."""
    module = getattr(obj, "__module__", None)
    if what == "class" and isinstance(module, str) and not module.startswith("fixedtime_robot"):
        return True
    return None


def setup(app):  # noqa: ANN001, ANN201
    app.connect("autodoc-skip-member", _skip_foreign_members)
