"""Where the points are written, and the listing the ``points`` command prints.

Points have one source: the ``points`` argument of each
:class:`~contractive_mpc.grader.homework.checks.Check`. Public checks are in the handout
(``contractive_mpc/grader/homework/handouts/<name>.py``, ``PUBLIC_CHECKS``), hidden ones in the answer
key (``grader_key/<name>/hidden.py``, ``CHECKS``). An exercise's points are their sum
(:attr:`~contractive_mpc.grader.engine.grading.Assignment.max_score`); the homework README's table,
``public_expected.POINTS``, the results files and the tests all read that sum. To change
points: edit the numbers at the places :func:`points_listing` names, then run
``build-homework`` (it regenerates the README table and the public data) and ``validate``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from ..instructor.key import AnswerKey


@dataclass(frozen=True)
class CheckPoints:
    """One check's points and where they are written."""

    exercise: str
    kind: str  # "public" or "hidden"
    name: str
    points: float
    where: str  # "path:line"


def _line_of(path: Path, check_name: str) -> int:
    """The line of ``path`` where the check named ``check_name`` starts (0 when not found)."""
    probe = check_name[:40]
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        if probe in line:
            return n
    return 0


def check_points(name: str, key: str | os.PathLike | AnswerKey | None = None) -> list[CheckPoints]:
    """Every check of one exercise with its points and location.

    Parameters
    ----------
    name : str
        The exercise.
    key : path-like or AnswerKey, optional
        The answer key (located when omitted).

    Returns
    -------
    list of CheckPoints
        Public checks first, in their order.
    """
    from .assignment import load_assignment

    a = load_assignment(name, key)
    out = []
    for kind, checks, path in (("public", a.public_checks, Path(a.handout.__file__)),
                               ("hidden", a.hidden_checks, a.key.folder(name) / "hidden.py")):
        for c in checks:
            out.append(CheckPoints(name, kind, c.name, float(c.points), f"{path}:{_line_of(path, c.name)}"))
    return out


def points_listing(key: str | os.PathLike | AnswerKey | None = None, names: list[str] | None = None) -> str:
    """The text of the ``points`` command: per exercise, its total, and each check with its location."""
    from ..homework.handouts import NAMES

    lines = []
    for name in names or NAMES:
        rows = check_points(name, key)
        pub = sum(r.points for r in rows if r.kind == "public")
        hid = sum(r.points for r in rows if r.kind == "hidden")
        lines.append(f"{name}: {pub + hid:g} points ({pub:g} public, {hid:g} hidden)")
        for r in rows:
            lines.append(f"  {r.points:>5g}  {r.kind:<6}  {r.name[:70]}  [{r.where}]")
    return "\n".join(lines)
