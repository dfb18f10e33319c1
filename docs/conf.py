"""Sphinx configuration for sb3-rmaddpg (reStructuredText, as Stable-Baselines3's docs).

Build with ``sphinx-build -W -b html docs docs/_build/html`` from the repository root; warnings are errors.
"""

import sys
from pathlib import Path

from sphinx.application import Sphinx
from sphinx.util.docstrings import prepare_docstring

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # document the checkout, installed or not
sys.path.insert(0, str(ROOT / "docs" / "_ext"))

import sb3_rmaddpg  # noqa: E402

project = "sb3-rmaddpg"
author = "sb3-rmaddpg contributors"
copyright = "2026, sb3-rmaddpg contributors"
version = release = sb3_rmaddpg.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "myst_parser",  # only to include the benchmarks' Markdown reports
    "benchmark_tables",  # docs/_ext: tables of the speed benchmarks' JSON
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}

# No intersphinx: builds must pass offline, and -W would fail on an unreachable inventory.
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_default_options = {"members": True, "undoc-members": True, "show-inheritance": True}
# Only this package's own docstrings: Gymnasium's ``Env.step`` docstring, inherited by the envs' ``step``,
# is not valid reStructuredText and would fail the -W build.
autodoc_inherit_docstrings = False

exclude_patterns = ["_build", "_scripts", "_ext"]
root_doc = "index"
pygments_style = "sphinx"

html_theme = "sphinx_rtd_theme"  # from the docs extra, as SB3's docs
html_static_path = ["_static"]
html_css_files = ["css/custom.css"]
html_title = f"sb3-rmaddpg {release}"


def drop_type_docstrings(
    app: Sphinx, what: str, name: str, obj: object, options: dict, lines: list[str]
) -> None:
    """A constant without a ``#:`` comment would show its type's docstring (``str``, ``tuple``, ...)."""
    type_doc = type(obj).__doc__
    if what == "data" and type_doc and lines == prepare_docstring(type_doc):
        lines.clear()


def setup(app: Sphinx) -> None:
    app.connect("autodoc-process-docstring", drop_type_docstrings)
