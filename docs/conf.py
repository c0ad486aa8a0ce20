"""Sphinx configuration of the femchute documentation.

Build (warnings are errors):

    python -m sphinx -W --keep-going -b html docs docs/_build/html

``docs/_ext/casekeys.py`` writes ``docs/case-reference.md`` from the case dataclasses
(:func:`femchute.cases.reference_rows`) when the build starts, and fills the "further pages"
toctree of ``index.md`` with the pages other engineers add (reproduction.md, rates.md,
figures/*.md) when they exist.
"""
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE / "_ext"))
sys.path.insert(0, str(ROOT))          # femchute and verification without an install

import femchute  # noqa: E402

project = "femchute"
author = "the femchute developers"
copyright = "the femchute developers"
release = version = femchute.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "casekeys",
    "plaindoc",
]

source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "README.md", "Thumbs.db", ".DS_Store"]

myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

autodoc_member_order = "bysource"
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_typehints = "description"
# the docstrings are written in plain reStructuredText, not Google/NumPy sections: napoleon
# only turns the occasional "Returns"/"Args" block into fields
napoleon_google_docstring = True
napoleon_numpy_docstring = False

html_theme = "alabaster"
html_title = f"femchute {release}"
html_theme_options = {"description": "2-D FEM for rapid granular chute flow",
                      "fixed_sidebar": True}
