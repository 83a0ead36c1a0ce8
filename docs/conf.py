"""Sphinx configuration of the pushenv site: ``sphinx-build -W -b html docs docs/_build/html``.

Sphinx with MyST (the pages are Markdown, as on GitHub), myst-nb for the tutorial notebook
(rendered from its stored outputs, never executed at build time), autodoc for the API reference
and the furo theme, as Gymnasium's and the other Farama sites use. Sphinx rather than MkDocs
Material: autodoc reads the docstrings of the installed packages (the env page is ``PushEnv``'s
docstring), MyST takes the existing Markdown pages unchanged, cross-references and anchors are
checked at build time (``-W`` makes a broken one an error), and myst-nb renders a notebook's
stored outputs; the Farama sites are built the same way.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

import pushenv  # noqa: E402  (after the path: the version and the docstrings come from the installed package)

project = "pushenv"
author = "the pushenv developers"
copyright = "2026, the pushenv developers"
release = version = pushenv.__version__

extensions = [
    "myst_nb",  # MyST Markdown pages and .ipynb notebooks (includes myst_parser)
    "sphinx.ext.autodoc",
    "pushenv_docs",  # docs/_ext/pushenv_docs.py: the env page from the PushEnv docstring, results pages
]

source_suffix = {".md": "myst-nb", ".ipynb": "myst-nb"}
root_doc = "index"
exclude_patterns = ["_build", "_ext", "**/.ipynb_checkpoints", "screenshots"]

# MyST: GitHub-style anchors for the pages' "page.md#heading" links, down to ###.
myst_heading_anchors = 4
myst_enable_extensions = ["colon_fence", "deflist", "attrs_inline"]
nb_execution_mode = "off"  # the notebook's outputs are stored; CI executes it in tests/test_docs.py
nb_merge_streams = True

autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_format = "short"
autoclass_content = "class"
# Type hints name classes of numpy, gymnasium, torch and SB3, whose objects this site does not
# document: a hint is text, not a link that must resolve.
nitpicky = False

html_theme = "furo"
html_title = f"pushenv {release}"
html_static_path = ["_static"]
html_css_files = ["pushenv.css"]
html_theme_options = {
    "source_directory": "docs/",
    "navigation_with_keys": True,
}
highlight_language = "none"  # a fence without a language (a diagram, a listing) is plain text
pygments_style = "friendly"
pygments_dark_style = "monokai"
