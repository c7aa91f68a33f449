"""Sphinx's configuration of the documentation site: ``make docs`` (``sphinx-build -W`` into
out/docs). Markdown pages through MyST (myst-nb, which also renders the notebooks), the API
reference by autodoc and napoleon (Google-style docstrings), the furo theme; the extension
``docs/_ext/partial_servo_docs.py`` writes the scenario reference and copies the notebooks into
``docs/_generated/`` (git-ignored) before the pages are read."""

import os
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
# The checkout's own code, whatever else is installed; then the docs' extension.
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "docs" / "_ext"))

import partial_servo  # noqa: E402

project = "partial-servo"
author = "the partial-servo authors"
copyright = "the partial-servo authors (BSD-3-Clause)"
release = version = partial_servo.__version__

extensions = [
    "myst_nb",  # Markdown (MyST) pages and the notebooks
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "partial_servo_docs",
]
exclude_patterns = ["_build", "_ext"]
root_doc = "index"
html_theme = "furo"
html_title = f"partial-servo {release}"
highlight_language = "none"  # unlabelled blocks are shell commands and file layouts

# MyST: "$...$" maths and "#"-anchors of the headings, so that pages can link to sections.
myst_enable_extensions = ["dollarmath"]
myst_heading_anchors = 3

# The notebooks are committed without outputs and executed at each build, in their short mode
# (PARTIAL_SERVO_SHORT=1, as tests/test_notebooks.py runs them), so that the site shows their
# figures: about 100 s on 2 cores. A cell that raises fails the build.
os.environ.setdefault("PARTIAL_SERVO_SHORT", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
nb_execution_mode = "force"
nb_execution_timeout = 600
nb_execution_raise_on_error = True

# autodoc: members in source order; Google-style sections (Args, Returns, Attributes) only.
autodoc_member_order = "bysource"
autodoc_typehints = "none"
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True

# The extension's CSS: the systems' pictures (their ports).
html_static_path = ["_static"]
