"""Sphinx configuration of pinftc's documentation site.

Build (offline, output in docs/_build/html)::

    python -m sphinx -W --keep-going -b html docs docs/_build/html

Why Sphinx: the scientific-Python libraries pinftc's users already read (Pinocchio, MuJoCo,
matplotlib, scikit-learn) ship Sphinx sites; sphinx-gallery turns ``examples/`` into
tutorial pages by running them, autodoc + napoleon read the Google docstrings as written,
and MyST lets the Markdown pages (method, scenario format) stay plain Markdown that reads
well on GitHub too. Every generated page comes from ``_ext/pinftc_docs.py``.
"""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))
sys.path.insert(0, str(DOCS.parent))  # the checkout's pinftc, not another installed one

import pinftc_docs  # noqa: E402

import pinftc  # noqa: E402

# The examples run during the build; pinftc's INFO records (the MuJoCo plant's notes, also
# kept in result.scenario["plant"]["notes"]) are not build output. Warnings still show.
logging.getLogger("pinftc").setLevel(logging.WARNING)

pinftc_docs.generate()

project = "pinftc"
author = "pinftc developers"
copyright = "pinftc developers"  # noqa: A001
release = version = pinftc.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",  # MathJax served from _static: the math renders offline
    "sphinx_autodoc_typehints",
    "sphinx_gallery.gen_gallery",
    "pinftc_docs",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = [
    "_build",
    "_generated/gallery_src",
    "_generated/example_figures",
    "tutorials/*.ipynb",
    "tutorials/*.py",
    "tutorials/*.zip",
    "tutorials/*.codeobj.json",
    "tutorials/*.md5",
    "tutorials_header.rst",
]

# Broken cross-references are errors (with -W): every pinftc name must resolve.
nitpicky = True

myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence"]
myst_heading_anchors = 3
myst_dmath_double_inline = True

autodoc_default_options = {"member-order": "bysource"}
autodoc_typehints = "description"
autodoc_class_signature = "separated"
autosummary_generate = False
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_rtype = False
napoleon_use_ivar = True
napoleon_attr_annotations = True
typehints_fully_qualified = False
always_document_param_types = False
typehints_document_rtype = True

sphinx_gallery_conf = {
    "examples_dirs": str(pinftc_docs.GALLERY_SRC),
    "gallery_dirs": "tutorials",
    "filename_pattern": r".*\.py$",
    "ignore_pattern": r"__init__\.py",
    "reset_argv": "pinftc_docs.example_argv",
    "image_scrapers": ("pinftc_docs.png_scraper",),
    "within_subsection_order": "FileNameSortKey",
    "download_all_examples": False,
    "write_computation_times": False,
    "show_signature": False,
    "abort_on_example_error": True,
    "run_stale_examples": True,  # every build runs every example: outputs never go stale
    "min_reported_time": 0,
    "remove_config_comments": True,
}

html_theme = "furo"
html_title = f"pinftc {release}"
html_static_path: list[str] = []
html_show_sourcelink = False
# Equations carry their own tags, (S1)...(S27), as numbered in method.md.
mathjax3_config = {"tex": {"tags": "none"}}

os.environ.setdefault("MPLBACKEND", "Agg")
