"""Sphinx configuration for the API reference (``make docs``; built from the docstrings).

No network: no intersphinx, no remote themes or images; the build reads only this folder and
the installed ``bctscan`` package.
"""

from __future__ import annotations

import bctscan

project = "bctscan"
author = "the bctscan authors"
release = bctscan.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
]

# numpydoc-style sections (Parameters, Returns, Raises, Attributes, ...) as napoleon reads them
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
napoleon_use_ivar = True

autodoc_default_options = {
    "members": True,
    "undoc-members": False,
    "show-inheritance": True,
    "member-order": "bysource",
}
autodoc_typehints = "description"
autodoc_typehints_format = "short"
autodoc_preserve_defaults = True
autodoc_class_signature = "separated"

# Docstring types are words ("(V, 3) float, mm", "path"), not always one object: a word that
# names several attributes (``R``, ``path``) is not a broken link, so ambiguous cross-
# references are not reported; every other warning fails the build (-W).
suppress_warnings = ["ref.python"]

templates_path: list[str] = []
# >>> NOT YET IN THE STRICT BUILD >>> pages whose docstrings do not build without warnings yet
# (none today); add each page back to index.rst's toctree and delete it here once it builds
# cleanly with -W.
exclude_patterns = ["_build"]
# <<< NOT YET IN THE STRICT BUILD <<<
html_theme = "alabaster"
html_static_path: list[str] = []
html_title = f"bctscan {release} API"
