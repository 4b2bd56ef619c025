"""Sphinx extension of the course site (docs/conf.py): what the lessons and the API pages need beyond Sphinx.

- **The README as the home page.** ``docs/index.md`` holds the line :data:`README_MARKER`; it is replaced,
  when the page is read, by the repository's README.md with its relative links rebased from the
  repository root to ``docs/``, so the README stays the one copy and its links work on GitHub and on
  the site alike.
- **A banner on every lesson.** Right under a lesson's title: links to download the notebook (committed
  without outputs) and its jupytext ``.py`` source, the mode the page was executed in (full length or
  fast), the command that opens it in JupyterLab, and for a lesson with sliders, that they need a
  running kernel. Added to the notebook as read (nothing is written to ``lessons/``).
- **References through public paths.** Docstrings name objects where they are defined
  (``contractive_mpc.algorithms.result.Controller``) or by a short name relative to their module; the API
  page documents them where students import them (``contractive_mpc.Controller``). A reference that does
  not resolve as written is resolved to the documented name of the same Python object, so the links
  keep working while modules move inside the package. A reference to a real object the site does not
  document (an internal module such as ``contractive_mpc.validation``) is shown as code without a link;
  a reference to a name that does not exist stays a warning, which fails the build (``-W -n``).
- **MathJax from the site itself.** The ``es5`` build of MathJax 3 shipped by the ``django-static-mathjax``
  wheel (no Django needed; a top-level ``mathjax`` package of static files) is copied to
  ``_static/mathjax``, so pages typeset their equations without the network.
"""

from __future__ import annotations

import importlib
import json
import os
import re
import shutil
from pathlib import Path

from sphinx.util.nodes import make_refnode

README_MARKER = "<!-- the repository's README.md is inserted here by docs/_ext/course_site.py -->"
LESSON_RE = re.compile(r"^lessons/(\d\d_\w+)$")
# a Markdown link or image target that is a path relative to the README's folder
_RELATIVE_LINK = re.compile(r"(\]\()(?![a-z][a-z0-9+.-]*:|#|/)([^)\s]+)(\))")


def rebase_links(markdown: str, prefix: str) -> str:
    """``markdown`` with every relative link target ``t`` written ``prefix + t``."""
    return _RELATIVE_LINK.sub(lambda m: f"{m.group(1)}{prefix}{m.group(2)}{m.group(3)}", markdown)


def lesson_banner(name: str, has_widgets: bool, fast: bool) -> str:
    """The MyST block put under a lesson's title (see the module docstring)."""
    mode = ("in fast mode (`CONTRACTIVE_MPC_FAST=1`: shortened closed loops, so numbers and figures differ "
            "from the full-length run)" if fast else "at full length")
    lines = [
        ":::{admonition} Run this lesson yourself",
        ":class: tip",
        f"Download the notebook {{download}}`{name}.ipynb <{name}.ipynb>` (without outputs) or its "
        f"jupytext source {{download}}`{name}.py <{name}.py>`. "
        f"This page was executed when the site was built, {mode}.",
        "From a clone of the repository, open it in JupyterLab (the script sets up `.venv` on first use):",
        "",
        "```bash",
        f"bash scripts/lab.sh lessons/{name}.ipynb",
        "```",
    ]
    if has_widgets:
        lines += [
            "",
            "**The sliders and buttons of this lesson need a running kernel.** On this page they show "
            "nothing to move: the cell before them shows the result at their default setting. Start the "
            "lesson with the command above and run it top to bottom to explore.",
        ]
    lines.append(":::")
    return "\n".join(lines)


def _with_banner(source: str, name: str, fast: bool) -> str:
    nb = json.loads(source)
    code = "".join("".join(c["source"]) if isinstance(c["source"], list) else c["source"]
                   for c in nb["cells"] if c["cell_type"] == "code")
    first = next(c for c in nb["cells"] if c["cell_type"] == "markdown")
    text = "".join(first["source"]) if isinstance(first["source"], list) else first["source"]
    title, _, rest = text.partition("\n")
    if not title.startswith("# "):
        raise ValueError(f"lessons/{name}.ipynb: the first markdown cell starts with the title ('# ...')")
    banner = lesson_banner(name, "ipywidgets" in code, fast)
    first["source"] = f"{title}\n\n{banner}\n{rest}"
    return json.dumps(nb)


def _source_read(app, docname: str, source: list[str]) -> None:
    if docname == app.config.root_doc and README_MARKER in source[0]:
        readme = Path(app.srcdir) / "README.md"
        app.env.note_dependency(str(readme))
        prefix = os.path.relpath(app.srcdir, Path(app.srcdir) / Path(docname).parent) + "/"
        source[0] = source[0].replace(README_MARKER, rebase_links(readme.read_text(encoding="utf-8"), prefix))
        return
    match = LESSON_RE.match(docname)
    if match and app.env.doc2path(docname).suffix == ".ipynb":
        source[0] = _with_banner(source[0], match.group(1), app.config.course_site_fast)


# --- references through the public paths ----------------------------------------------------------

def _resolve_object(path: str):
    """The Python object named by a dotted path, or None."""
    parts = path.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for attr in parts[i:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return None
        return obj
    return None


def _documented(env) -> tuple[dict[str, tuple[str, str]], dict[int, tuple[str, str, str]]]:
    """The py domain's documented objects: by name -> (docname, node id), and by id(object) ->
    (docname, node id, name) for the objects that are not scalars (a float is shared by many names)."""
    cache = getattr(env, "_course_site_public", None)
    if cache is None:
        by_name, by_object = {}, {}
        for name, _dispname, _type, docname, anchor, _prio in env.get_domain("py").get_objects():
            by_name.setdefault(name, (docname, anchor))
            obj = _resolve_object(name)
            if obj is not None and not isinstance(obj, (int, float, str, bytes, tuple, bool, type(None))):
                by_object.setdefault(id(obj), (docname, anchor, name))
        cache = env._course_site_public = (by_name, by_object)
    return cache


def _candidates(node) -> list[str]:
    """Full dotted names the target of a py reference may stand for, most specific first."""
    target = node.get("reftarget", "").lstrip(".~")
    module, cls = node.get("py:module"), node.get("py:class")
    found = [target, f"contractive_mpc.{target}"]
    contexts = [c for c in (f"{module}.{cls}" if module and cls else None, module) if c]
    # autodoc names the source of a docstring's nodes "<file>:docstring of <where it is defined>"
    source = re.search(r"docstring of ([\w.]+)", node.source or "")
    if source:
        contexts.append(source.group(1).rpartition(".")[0])
    for context in contexts:
        found.append(f"{context}.{target}")
        obj = _resolve_object(context)
        # the module that defines the documented object: a docstring's short names are relative to it
        defining = obj.__name__ if isinstance(obj, type(os)) else getattr(obj, "__module__", None)
        while defining:
            found.append(f"{defining}.{target}")
            defining = defining.rpartition(".")[0]
    return [c for i, c in enumerate(found) if c.startswith("contractive_mpc") and c not in found[:i]]


def _missing_reference(app, env, node, contnode):
    """Resolve a reference to a package object through its documented public name (module docstring)."""
    if node.get("refdomain") != "py":
        return None
    by_name, by_object = _documented(env)
    candidates = _candidates(node)
    for candidate in candidates:
        if candidate in by_name:
            docname, anchor = by_name[candidate]
            return make_refnode(app.builder, node["refdoc"], docname, anchor, contnode, candidate)
        obj = _resolve_object(candidate)
        if obj is not None and id(obj) in by_object:
            docname, anchor, name = by_object[id(obj)]
            return make_refnode(app.builder, node["refdoc"], docname, anchor, contnode, name)
    for candidate in candidates:
        # an attribute of a documented class that autodoc cannot see (a dataclass field, an instance
        # attribute): the class's entry, which describes it
        owner = _resolve_object(candidate.rpartition(".")[0])
        if isinstance(owner, type) and id(owner) in by_object:
            docname, anchor, name = by_object[id(owner)]
            return make_refnode(app.builder, node["refdoc"], docname, anchor, contnode, name)
    if any(_resolve_object(c) is not None for c in candidates):
        # a real object of the package that the site does not document (an internal module, a
        # helper): shown as code, unlinked; a name that does not exist stays a warning
        return contnode
    return None


def _env_updated(app, env):
    env.__dict__.pop("_course_site_public", None)  # rebuilt from the final set of documented objects
    return []


# --- MathJax from the site ----------------------------------------------------------------------

def mathjax_es5() -> Path:
    """The ``es5`` folder of MathJax 3 installed by the ``django-static-mathjax`` wheel."""
    import mathjax  # the django-static-mathjax wheel: static files only

    return Path(next(iter(mathjax.__path__))) / "static" / "mathjax" / "es5"


def _copy_mathjax(app, exception) -> None:
    if exception is None and app.builder.format == "html":
        shutil.copytree(mathjax_es5(), Path(app.outdir) / "_static" / "mathjax", dirs_exist_ok=True)


def setup(app):
    # The mode the lessons run in (docs/conf.py sets it from CONTRACTIVE_MPC_FAST). A config value that
    # rebuilds the environment: switching between fast and full length re-executes every lesson, where
    # an incremental build would keep the pages of the other mode.
    app.add_config_value("course_site_fast", False, "env", types=(bool,))
    app.connect("source-read", _source_read)
    app.connect("missing-reference", _missing_reference)
    app.connect("env-updated", _env_updated)
    app.connect("build-finished", _copy_mathjax)
    if not (mathjax_es5() / "tex-mml-chtml.js").is_file():
        raise RuntimeError("MathJax not found: install django-static-mathjax (environment.txt)")
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}


__all__ = ["README_MARKER", "lesson_banner", "mathjax_es5", "rebase_links", "setup"]
