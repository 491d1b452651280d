"""Sphinx configuration of the mrctrl documentation site.

Build it from the repository root (the command the README and docs/contributing.md give):

    pip install ".[docs]" && sphinx-build -W --keep-going -b html docs docs/_build/html

Warnings are errors (``-W``) and every cross-reference must resolve (``nitpicky``), so a renamed function that a
page or a docstring still names fails the build. The gallery (``docs/examples/plot_*.py``) is executed on every
build by sphinx-gallery.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))
os.environ.setdefault("MPLBACKEND", "Agg")

from mrctrl.version import mrctrl_version  # noqa: E402  (after the path set-up above)

project = "mrctrl"
author = "mrctrl contributors"
copyright = "mrctrl contributors, MIT licence"
release = mrctrl_version()
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
    "mrctrl_docs",  # docs/_ext/mrctrl_docs.py: house docstring style, public import paths, API completeness
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "examples", "**.ipynb_checkpoints", "auto_examples/*.md5", "auto_examples/*.py",
                    "auto_examples/*.ipynb", "auto_examples/*.zip"]
templates_path = ["_templates"]
nitpicky = True

# --- MyST: the pages are Markdown; directives use ":::" fences, so every ``` fence is code that tests run.
myst_enable_extensions = ["colon_fence", "deflist", "dollarmath"]
myst_heading_anchors = 3

# --- autodoc / autosummary / napoleon
autosummary_generate = True
autosummary_ignore_module_all = False
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": True,
                           "member-order": "bysource"}
autodoc_typehints = "description"
autodoc_typehints_description_target = "documented_params"
autodoc_typehints_format = "short"
autodoc_preserve_defaults = True
autodoc_class_signature = "mixed"
autoclass_content = "both"
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True
napoleon_use_rtype = False
napoleon_attr_annotations = False
add_module_names = False
python_display_short_literal_types = True

# Third-party types the signatures name. There is no internet at build time (so no intersphinx): these are
# not documented here and are not broken references of ours.
nitpick_ignore_regex = [
    (r"py:.*", r"(numpy|np|casadi|ca|pandas|pd|scipy|control|matplotlib|dask|distributed|pyarrow|qpsolvers"
               r"|tomllib|tomli)(\..*)?"),
    (r"py:.*", r"(NDArray|ArrayLike|DataFrame|Figure|Axes|Client|Series|StateSpace|Future|Path|PathLike|"
               r"TextIO|Enum|IntEnum|Exception|ValueError|RuntimeError|KeyError|TypeError|OSError|Sequence|"
               r"Mapping|Iterable|Iterator|Callable|Any|Self|Literal|Protocol|Generic|TypeVar)"),
    (r"py:.*", r"(os|pathlib|collections\.abc|typing|enum|types|datetime|concurrent\.futures|ctypes|"
               r"subprocess|string|io|threading|multiprocessing)\..*"),
    (r"py:.*", r"(int|float|str|bool|bytes|object|tuple|list|dict|set|frozenset|None|type|complex|slice)"),
]

# --- sphinx-gallery: executes every docs/examples/plot_*.py at build time and captures its figures.
sphinx_gallery_conf = {
    "examples_dirs": "examples",
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",
    "within_subsection_order": "FileNameSortKey",
    "download_all_examples": True,
    "remove_config_comments": True,
    "show_memory": False,
    "image_scrapers": ("mrctrl_docs", "matplotlib"),  # mrctrl_docs.figure_scraper: analysis' Figures
    "reset_modules": ("matplotlib",),
    "min_reported_time": 0,
    "capture_repr": ("_repr_html_", "__repr__"),
    "plot_gallery": "True",
}

# --- HTML
html_theme = "pydata_sphinx_theme"
html_title = f"mrctrl {release}"
html_static_path = ["_static"]
html_css_files = ["mrctrl.css"]
html_theme_options = {
    "navigation_with_keys": False,
    "header_links_before_dropdown": 6,
    "show_toc_level": 2,
    "secondary_sidebar_items": ["page-toc", "sourcelink"],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version", "theme-version"],
}
html_context = {"default_mode": "light"}
html_show_sourcelink = True
