"""Sphinx configuration of lemsim's documentation site (built offline, warnings as errors).

Tooling, the PyData convention: pydata-sphinx-theme, numpydoc for the API reference (the
docstrings are numpydoc), MyST for the Markdown pages, myst-nb to execute the tutorial at
every build (so that it cannot rot), sphinx-argparse for the command-line reference from
lemsim's own parser.
"""

import lemsim

project = "lemsim"
author = "the lemsim developers"
copyright = "2026, the lemsim developers"
release = lemsim.__version__

extensions = [
    "myst_nb",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinxarg.ext",
]
source_suffix = {".md": "myst-nb", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "figures/README*"]
root_doc = "index"

# MyST: headings get anchors for the pages' "page.md#section" links.
myst_enable_extensions = ["colon_fence"]
myst_heading_anchors = 4
# The tutorial runs at every build; a failing cell fails the build.
nb_execution_mode = "force"
nb_execution_raise_on_error = True
nb_execution_timeout = 600
nb_execution_in_temp = True

# The API reference: numpydoc sections, no class member tables (autodoc lists them).
numpydoc_show_class_members = False
numpydoc_validation_checks: set[str] = set()
autodoc_default_options = {"members": True, "show-inheritance": False}
autodoc_typehints = "none"
autosummary_generate = False

html_theme = "pydata_sphinx_theme"
html_title = "lemsim"
html_static_path: list[str] = []
# A mode given, so that the theme does not log one as invalid on a page opened from disk.
html_context = {"default_mode": "light"}
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "secondary_sidebar_items": ["page-toc"],
}
