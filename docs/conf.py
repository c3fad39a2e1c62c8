"""Sphinx configuration: the guides (Markdown, through MyST) and the API reference (autodoc).

Build (from the repository root; the HTML lands in docs/_build/html, start at index.html):

    python -m sphinx -W --keep-going -b html -c docs . docs/_build/html

The source folder is the repository root, so that README.md and CHANGELOG.md are pages too and
the links between them and docs/ resolve as they do on GitHub; only the files matched by
``include_patterns`` are read.

tests/test_docs.py builds the same way into a temporary folder, with warnings as errors, so a
broken cross-reference, a broken link between the guides or a renamed function fails the tests.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import drake_crane  # noqa: E402

project = "drake-crane"
author = "drake-crane contributors"
copyright = "drake-crane contributors, BSD-3-Clause"
release = version = drake_crane.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "myst_parser",
    "sphinxarg.ext",
]

root_doc = "docs/contents"
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
include_patterns = ["README.md", "CHANGELOG.md", "docs/*.md", "docs/*.rst", "docs/howto/*.md"]
exclude_patterns = ["docs/_build"]

# Google-style docstrings: Args / Returns / Raises.
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_rtype = False
autodoc_typehints = "description"
autodoc_typehints_description_target = "documented_params"
autodoc_member_order = "bysource"

# Every reference must resolve. Our own names are checked; names of other packages (numpy,
# Drake, the standard library's typing aliases) are not looked up: the build runs offline,
# without their inventories.
nitpicky = True
nitpick_ignore_regex = [
    (r"py:.*", r"(numpy|np|pydrake|pathlib|collections|typing|os|dask|distributed|matplotlib|"
               r"argparse|concurrent|io|yaml|meshcat|scipy)(\..*)?"),
    (r"py:class", r"(Path|ndarray|NDArray|ArrayLike|Callable|Iterable|Iterator|Mapping|Sequence|"
                  r"Any|Literal|optional|TypeVar|Diagram|Context|Simulator|Meshcat|Figure)"),
]

# MyST: GitHub's heading anchors, so that [x](FORMAT.md#plan-npz-written-by-drake-crane-plan)
# resolves in the HTML as it does on GitHub.
myst_heading_anchors = 4

# The guides may skip a heading level; ARCHITECTURE.md's diagram is Mermaid, which GitHub
# draws and Sphinx shows as text.
suppress_warnings = ["myst.header", "misc.highlighting_failure"]

html_theme = "alabaster"
html_title = f"drake-crane {release}"


def _landing_page(app, exception):
    """index.html at the top of the output, forwarding to the map of the pages."""
    if exception is None and app.builder.format == "html":
        (Path(app.outdir) / "index.html").write_text(
            '<!DOCTYPE html><meta charset="utf-8"><meta http-equiv="refresh" content="0; url=docs/index.html">'
            '<a href="docs/index.html">drake-crane documentation</a>\n')


def setup(app):
    app.connect("build-finished", _landing_page)
