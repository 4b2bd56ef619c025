"""Docstring coverage of the API the course site documents (docs/api.rst), after python-control's
``docstrings_test``: every public function and class of the documented modules has a docstring, and
every parameter of its signature is described in its numpydoc ``Parameters`` section (for a class, the
parameters of its constructor in the class docstring's ``Parameters``, or its ``Attributes`` for a
dataclass), with a description.

"Public" is a module's ``__all__``; a class's public methods and properties are checked with it. Each
object is checked in the file that defines it, one test per file, so a gap names the file to edit.
Files not yet held to the check are listed in :data:`KNOWN_GAPS` with what they lack: their test is an
expected failure (it shows as XPASS once the gap is closed; then remove the entry).
"""

from __future__ import annotations

import functools
import importlib
import inspect
from collections import defaultdict
from pathlib import Path

import pytest
from numpydoc.docscrape import ClassDoc, FunctionDoc, NumpyDocString

REPO = Path(__file__).resolve().parents[1]

#: The modules whose public names the API page documents (docs/api.rst), by the paths students import.
DOCUMENTED_MODULES = [
    "contractive_mpc", "contractive_mpc.algorithms", "contractive_mpc.simulation", "contractive_mpc.scenarios",
    "contractive_mpc.compare", "contractive_mpc.models", "contractive_mpc.baselines", "contractive_mpc.errors",
    "contractive_mpc.animation", "contractive_mpc.settings", "contractive_mpc.lab",
]

#: Parts of the package not yet held to the check (path prefixes, relative to the repository), with
#: what they lack: a file under one of them is an expected failure, XPASS once it is complete.
KNOWN_GAPS: dict[str, str] = {
    "contractive_mpc/grader/": "not documented on the site; not checked yet",
}


def _doc_names(section) -> dict[str, str]:
    """Names described in a numpydoc section (``a, b : int`` describes both) -> their description."""
    found = {}
    for entry in section:
        for name in entry.name.split(","):
            found[name.strip().lstrip("*")] = " ".join(entry.desc).strip()
    return found


def _signature_parameters(func) -> list[str]:
    try:
        signature = inspect.signature(func)
    except (TypeError, ValueError):
        return []
    # a leading underscore: a private field of a dataclass, not part of the documented constructor
    return [p.name for p in signature.parameters.values()
            if p.name not in ("self", "cls") and not p.name.startswith("_")]


def _check_parameters(where: str, params: list[str], doc: NumpyDocString, sections=("Parameters",)) -> list[str]:
    described = {}
    for section in (*sections, "Other Parameters"):
        described.update(_doc_names(doc[section]))
    problems = []
    for name in params:
        if name not in described:
            problems.append(f"{where}: parameter `{name}` not described")
        elif not described[name]:
            problems.append(f"{where}: parameter `{name}` has no description")
    return problems


def _own_file(obj) -> str | None:
    try:
        return str(Path(inspect.getsourcefile(obj)).resolve().relative_to(REPO))
    except (TypeError, ValueError):
        return None


def _check_function(where: str, func, doc: str | None = None) -> list[str]:
    doc = func.__doc__ if doc is None else doc
    if not (doc or "").strip():
        return [f"{where}: no docstring"]
    return _check_parameters(where, _signature_parameters(func), FunctionDoc(func, doc=inspect.cleandoc(doc)))


def _check_class(where: str, cls) -> list[str]:
    if not (cls.__doc__ or "").strip():
        return [f"{where}: no docstring"]
    problems = []
    init = cls.__dict__.get("__init__")
    if init is not None and _own_file(init) is not None or "__dataclass_fields__" in cls.__dict__:
        doc = ClassDoc(cls, config={"show_class_members": False})
        problems += _check_parameters(where, _signature_parameters(cls), doc, sections=("Parameters", "Attributes"))
    return problems


def _inherited_doc(cls, name: str) -> str:
    """The docstring of ``cls.name``, or of the same name in a base class (what autodoc shows)."""
    for base in cls.__mro__:
        value = vars(base).get(name)
        value = getattr(value, "fget", None) or getattr(value, "func", None) or getattr(value, "__func__", value)
        if value is not None and (getattr(value, "__doc__", None) or "").strip():
            return value.__doc__
    return ""


def _members(cls):
    """Public methods and properties a class defines itself, each with the docstring autodoc shows."""
    for name, value in vars(cls).items():
        if name.startswith("_"):
            continue
        if isinstance(value, (property, functools.cached_property)):
            yield name, getattr(value, "fget", None) or value.func, "property"
        elif isinstance(value, (staticmethod, classmethod)):
            yield name, value.__func__, "method"
        elif inspect.isfunction(value):
            yield name, value, "method"


def _public(module) -> list[str]:
    """``__all__``, or else the names without a leading underscore that the module defines itself."""
    if hasattr(module, "__all__"):
        return list(module.__all__)
    return [name for name, obj in vars(module).items()
            if not name.startswith("_") and getattr(obj, "__module__", None) == module.__name__]


def _gaps_by_file() -> dict[str, list[str]]:
    gaps, seen = defaultdict(list), set()
    for module_name in DOCUMENTED_MODULES:
        module = importlib.import_module(module_name)
        for name in _public(module):
            obj = getattr(module, name)
            if not (inspect.isclass(obj) or inspect.isfunction(obj)) or id(obj) in seen:
                continue
            seen.add(id(obj))
            path = _own_file(obj)
            if path is None or not path.startswith("contractive_mpc/"):
                continue
            where = f"{module_name}.{name}"
            gaps[path] += []  # every file checked gets its test, complete or not
            if inspect.isfunction(obj):
                gaps[path] += _check_function(where, obj)
                continue
            gaps[path] += _check_class(where, obj)
            for member, func, kind in _members(obj):
                member_path = _own_file(func) or path
                doc = _inherited_doc(obj, member)
                if kind == "property":
                    if not doc.strip():
                        gaps[member_path].append(f"{where}.{member}: no docstring")
                else:
                    gaps[member_path] += _check_function(f"{where}.{member}", func, doc)
    return gaps


GAPS = _gaps_by_file()
FILES = sorted(GAPS)


def _param(path: str):
    known = [gap for prefix, gap in KNOWN_GAPS.items() if path.startswith(prefix)]
    marks = [pytest.mark.xfail(reason=f"known gap: {known[0]}", strict=False)] if known else []
    return pytest.param(path, marks=marks, id=path)


@pytest.mark.parametrize("path", [_param(p) for p in FILES])
def test_public_api_is_documented(path):
    problems = GAPS.get(path, [])
    assert not problems, f"{len(problems)} docstring gaps in {path}:\n" + "\n".join(problems)


def test_the_check_sees_the_api():
    """The check is not vacuous: it reaches the problem classes, their methods and the errors."""
    names = {n for m in DOCUMENTED_MODULES for n in _public(importlib.import_module(m))}
    assert {"PlainNMPC", "ContractiveNMPC", "TubeRobustNMPC", "IteratedRobustNMPC", "iterate", "simulate",
            "SimulationResult", "compare", "Comparison", "climb_forward_land", "Quadcopter", "IpoptNMPC",
            "CannonTubeNMPC", "InvalidInputError"} <= names
    bad = FunctionDoc(lambda a, b: None, doc="Summary.\n\nParameters\n----------\na : int\n    Described.\n")
    assert _check_parameters("probe", ["a", "b"], bad) == ["probe: parameter `b` not described"]
