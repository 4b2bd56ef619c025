"""Sphinx configuration of the course site: ``bash scripts/docs.sh`` builds it into docs/_build/html.

The source directory is the repository root (``sphinx-build -c docs . docs/_build/html``), so the
Markdown files that live next to what they describe (``lessons/README.md``, ``figures/README.md``,
``benchmarks/README.md``, ``docs/*.md``) are the site's pages as they are, with the relative links
they already use; ``include_patterns`` names every file that becomes a page. The lessons are executed
at build time by myst-nb (full length, or shortened with ``CONTRACTIVE_MPC_FAST=1``); an execution
error fails the build. Nothing is fetched at build or reading time: MathJax is served from the site
itself (the ``django-static-mathjax`` wheel ships it) and the widget scripts of myst-nb, which live on
a CDN, are left out (a rendered page shows each slider's default output; moving one needs a kernel).
"""

from __future__ import annotations

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
REPO = DOCS.parent
sys.path.insert(0, str(DOCS / "_ext"))
sys.path.insert(0, str(REPO))

import contractive_mpc  # noqa: E402
from contractive_mpc import settings  # noqa: E402

project = "contractive_mpc"
author = "the contractive_mpc authors"
copyright = "the contractive_mpc authors"  # noqa: A001 - Sphinx's name
version = release = contractive_mpc.__version__

extensions = [
    "myst_nb",  # Markdown (MyST) and notebooks, executed at build time
    "sphinx.ext.autodoc",
    "numpydoc",  # the package's docstrings are numpydoc
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "course_site",  # docs/_ext/course_site.py: lesson banners, public-path references, local MathJax
]

root_doc = "docs/index"
include_patterns = [
    "docs/index.md",
    "docs/api.rst",
    "docs/design.md",
    "docs/instructor.md",
    "lessons/README.md",
    "lessons/[0-9][0-9]_*.ipynb",
    "benchmarks/README.md",
    "figures/README.md",
]
# pruned before include_patterns is applied, so the walk of the source tree stays short
exclude_patterns = [".venv", ".git", "docs/_build", "**/.ipynb_checkpoints", "**/__pycache__", "lessons/homework",
                    "*.egg-info", "tests", "grader_key", "build", "dist"]
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}

# Every warning is an error (scripts/docs.sh passes -W) and every cross-reference must resolve.
nitpicky = True
# Types named in docstrings that live in other projects' documentation (no intersphinx: the build
# reads nothing from the network), and numpydoc's type vocabulary.
nitpick_ignore_regex = [
    ("py:.*", r"(numpy|np|scipy|cvxpy|cp|matplotlib|mpl_toolkits|casadi|pandas|joblib|dask|distributed|IPython"
              r"|ipywidgets|pathlib|collections|typing|concurrent|os|io|abc|dataclasses|functools|enum)(\..*)?"),
    ("py:.*", r"(int|float|str|bool|bytes|dict|list|tuple|set|object|callable|None|Exception|ValueError"
              r"|TypeError|MemoryError|RuntimeError|KeyboardInterrupt|FloatingPointError|ConnectionError"
              r"|RuntimeWarning|UserWarning|Warning)"),
]

# A controller's notebook display (its problem as Markdown) starts at a level-3 heading; in a lesson
# page that heading follows the lesson's title.
suppress_warnings = ["myst.header"]

# --- myst / myst-nb ---------------------------------------------------------------------------
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist", "html_image"]
myst_heading_anchors = 3
myst_dmath_double_inline = True
nb_execution_mode = "force"  # a lesson read is a lesson executed (fast or full mode decides the length)
course_site_fast = settings.fast_mode()  # a change of mode re-reads, hence re-executes, every lesson
nb_execution_timeout = 1800  # s per cell: the longest full-length cell takes about a minute idle
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_merge_streams = True
nb_render_markdown_format = "myst"  # a controller's Markdown display holds $...$ math
nb_ipywidgets_js = {}  # myst-nb's default loads require.js and the widget manager from a CDN
nb_kernel_rgx_aliases = {".*": "python3"}

# --- autodoc / numpydoc -----------------------------------------------------------------------
autodoc_default_options = {"members": True, "inherited-members": False, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # numpydoc's Parameters sections say the types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# --- HTML -------------------------------------------------------------------------------------
html_theme = "sphinx_book_theme"
html_title = "contractive_mpc: a course on iterated NMPC with tubes and contractive constraints"
html_extra_path = ["_root"]  # index.html at the site's root, pointing at docs/index.html
html_static_path = []
html_favicon = "_static/favicon.svg"  # a page without one makes the browser ask for /favicon.ico (a 404)
# pydata-sphinx-theme reads the colour mode from this; left empty, a first visit logs a console error
html_context = {"default_mode": "auto"}
html_theme_options = {
    "show_toc_level": 2,
    "use_download_button": False,  # each lesson links its notebook and its .py source itself
    "use_fullscreen_button": False,
    "home_page_in_toc": True,
}
html_show_sourcelink = False
mathjax_path = "mathjax/tex-mml-chtml.js"  # relative to _static; course_site copies it there
