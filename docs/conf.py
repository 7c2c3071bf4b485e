"""Sphinx configuration of flapfsi's documentation (``make docs``: HTML in build/docs)."""
from __future__ import annotations

import os

project = "flapfsi"
author = "the flapfsi developers"
copyright = "2026, the flapfsi developers"

extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinx.ext.autosummary", "numpydoc",
              "sphinx.ext.mathjax", "sphinx_gallery.gen_gallery"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["examples/README.rst", "gallery/*.ipynb", "gallery/*.py", "gallery/*.zip", "gallery/*.md5",
                    "gallery/*.json"]
myst_heading_anchors = 3
# The pages' TOML and JSON excerpts elide with "...": shown as written, without colours.
suppress_warnings = ["misc.highlighting_failure"]
myst_enable_extensions = ["dollarmath"]
# Furo: a maintained theme whose content column is wide enough for the code and tables (alabaster's
# narrow default scrolled the examples sideways), and which works on a phone.
html_theme = "furo"
html_title = "flapfsi: FMI co-simulation of flapping, flexible insect wings"
html_static_path: list[str] = []

numpydoc_show_class_members = False
# Every public parameter documented, none documented that is not there.
numpydoc_validation_checks = {"PR01", "PR02"}
# What a script gets, not makes: these classes' constructors are flapfsi's own.
numpydoc_validation_exclude = {r"^flapfsi\.(Scenario|Run|SweepTable|Study|WingCheck)$", r"Error$", r"^flapfsi\.RunInterrupted$",
                               r"^flapfsi\.StepNotFound$", r"^flapfsi\.RunDiverged$", r"^flapfsi\.NotOneWayScenario$"}
autodoc_typehints = "none"
autodoc_member_order = "bysource"

# The gallery: each docs/examples/plot_*.py runs and its figures join the page. FLAPFSI_QUICK=1
# (what make test sets) runs them with a few wingbeats; make docs runs them as written.
sphinx_gallery_conf = {
    "examples_dirs": "examples",
    "gallery_dirs": "gallery",
    "filename_pattern": r"/plot_",
    "within_subsection_order": "FileNameSortKey",
    "download_all_examples": False,
    "remove_config_comments": True,
    "abort_on_example_error": True,
    "plot_gallery": os.environ.get("FLAPFSI_DOCS_PLOT", "True"),
    "matplotlib_animations": False,
    "show_memory": False,
    "show_signature": False,
    # the value of a block's last line (a Legend, a Text) is no output a reader wants printed
    "capture_repr": (),
}
