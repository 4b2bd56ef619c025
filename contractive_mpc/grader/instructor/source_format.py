"""The source of an exercise: one percent-format file, parsed into cells, solutions resolved.

Source format
-------------
Each exercise has one source, ``grader_key/<name>/source.py`` in the answer key (see
:mod:`contractive_mpc.grader.instructor.key`; not part of the package), a Python file in the "percent"
cell format::

    # %% [markdown]
    # # Title
    # Text of a markdown cell, one ``# `` per line.

    # %%
    def f(x):
        <BEGIN marker>
        return 2 * x
        <END marker>

    # %% [check]
    check("name", part="a")

A ``# %%`` line starts a code cell, ``# %% [markdown]`` a markdown cell and
``# %% [check]`` a public-check cell (a code cell tagged ``public-check``). Inside a
code cell, each block between a line ``### BEGIN SOLUTION`` and a line ``### END SOLUTION``
(:data:`~contractive_mpc.grader.instructor.key.BEGIN`, :data:`~contractive_mpc.grader.instructor.key.END`; the
example above shows them as placeholders) is the answer. It must be indented (inside a
function): the student build replaces it with ``raise NotImplementedError("write
<function>: ...")`` at the same indentation; the solution build drops the two marker lines
and keeps the block. Nothing else differs, so the student notebook and the reference
solution cannot drift apart.

:mod:`~contractive_mpc.grader.instructor.build` makes the notebooks from it; the grader
executes :func:`reference_code` as the reference solution.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass

from .key import BEGIN, END, AnswerKey

__all__ = ["BuildError", "SourceCell", "parse_source", "reference_code", "source_text", "strip_solutions"]

_CELL = re.compile(r"^# %%(?:\s+\[(markdown|check)\])?\s*$")
_DEF = re.compile(r"^(\s*)def\s+([A-Za-z_]\w*)")


class BuildError(ValueError):
    """A source does not follow the format (unbalanced markers, a block outside a function, ...)."""


@dataclass(frozen=True)
class SourceCell:
    """One cell of a source: ``kind`` is ``"markdown"``, ``"code"`` or ``"check"``."""

    kind: str
    text: str


def parse_source(text: str) -> list[SourceCell]:
    """Split a percent-format source into cells.

    Parameters
    ----------
    text : str
        The source.

    Returns
    -------
    list of SourceCell
        Markdown cells with their ``# `` prefixes removed; empty cells dropped.
    """
    cells: list[SourceCell] = []
    kind, lines = None, []

    def flush():
        if kind is None:
            if any(line.strip() for line in lines):
                raise BuildError("source: text before the first '# %%' cell marker")
            return
        body = "\n".join(lines).strip("\n")
        if kind == "markdown":
            body = "\n".join(_uncomment(line) for line in body.splitlines())
        if body.strip():
            cells.append(SourceCell(kind, body))

    for line in text.splitlines():
        m = _CELL.match(line)
        if m:
            flush()
            kind, lines = m.group(1) or "code", []
        else:
            lines.append(line)
    flush()
    return cells


def _uncomment(line: str) -> str:
    if line.startswith("# "):
        return line[2:]
    if line.strip() == "#":
        return ""
    raise BuildError(f"markdown cell: every line must start with '# ', got {line!r}")


def strip_solutions(code: str, *, keep: bool) -> str:
    """Resolve the solution blocks of one code cell.

    Parameters
    ----------
    code : str
        Cell text.
    keep : bool
        True: the solution build (marker lines removed, blocks kept). False: the student
        build (each block replaced by a ``raise NotImplementedError`` line).

    Returns
    -------
    str

    Raises
    ------
    BuildError
        For an unbalanced or nested marker, or a block that is not inside a function.
    """
    out: list[str] = []
    lines = code.splitlines()
    in_block = False
    for n, line in enumerate(lines):
        stripped = line.strip()
        if stripped == BEGIN:
            if in_block:
                raise BuildError(f"line {n + 1}: nested {BEGIN}")
            in_block = True
            indent = line[: len(line) - len(line.lstrip())]
            if not indent:
                raise BuildError(f"line {n + 1}: a solution block must be inside a function")
            if not keep:
                name = _enclosing_function(lines[:n], len(indent))
                out.append(f"{indent}# YOUR CODE HERE")
                out.append(f'{indent}raise NotImplementedError("write {name}: replace this line with your code")')
        elif stripped == END:
            if not in_block:
                raise BuildError(f"line {n + 1}: {END} without {BEGIN}")
            in_block = False
        elif BEGIN in line or END in line:
            raise BuildError(f"line {n + 1}: a solution marker must be alone on its line")
        elif not in_block or keep:
            out.append(line)
    if in_block:
        raise BuildError(f"{BEGIN} without {END}")
    return "\n".join(out)


def _enclosing_function(before: list[str], indent: int) -> str:
    for line in reversed(before):
        m = _DEF.match(line)
        if m and len(m.group(1)) < indent:
            return m.group(2)
    raise BuildError("a solution block must be inside a function")


def source_text(name: str, key: str | os.PathLike | AnswerKey | None = None) -> str:
    """The source of an exercise, from the answer key (instructor side)."""
    return AnswerKey.locate(key).source_text(name)


def reference_code(name: str, *, text: str | None = None,
                   key: str | os.PathLike | AnswerKey | None = None) -> list[str]:
    """The code cells of the solution, without the public-check cells, in order."""
    cells = parse_source(source_text(name, key) if text is None else text)
    return [strip_solutions(c.text, keep=True) for c in cells if c.kind == "code"]
