"""Sphinx configuration: Markdown pages (MyST), API reference from docstrings (autosummary + napoleon), furo theme."""

from __future__ import annotations

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("TORCHRL_IRL_ASSETS", str(ROOT / "assets" / "experts"))

import torchrl_irl  # noqa: E402

project = "torchrl_irl"
author = "torchrl_irl contributors"
copyright = "torchrl_irl contributors"  # noqa: A001 - Sphinx's name
release = torchrl_irl.__version__
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "api/generated/**/*.inc"]
templates_path = ["_templates"]

myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 4

autosummary_generate = True
autosummary_ignore_module_all = False  # document exactly each module's __all__
autosummary_imported_members = False
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_typehints = "description"
autodoc_member_order = "bysource"
autodoc_mock_imports = ["ray"]
napoleon_google_docstring = True
napoleon_numpy_docstring = False

html_theme = "furo"
html_title = f"torchrl_irl {release}"
html_static_path: list[str] = []
