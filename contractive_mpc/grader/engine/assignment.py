"""An exercise as the grader loads it: its handout, its hidden checks and its reference solution.

The handout (public, :mod:`contractive_mpc.grader.homework.handouts`) and the hidden checks
(the answer key, :mod:`contractive_mpc.grader.instructor.key`) are loaded once per key folder;
the reference solution is the key's source with the solutions kept
(:func:`contractive_mpc.grader.instructor.source_format.reference_code`), executed in this process.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from types import ModuleType

from ..errors import GraderUsageError
from ..homework.checks import Check
from ..homework.public import collect_answers
from ..instructor.key import AnswerKey

__all__ = ["Assignment", "check_name", "exercise_names", "load_assignment", "reference_namespace", "run_reference"]


@dataclass(frozen=True)
class Assignment:
    """An exercise as the grader sees it: its handout (public) and its hidden checks (from the key)."""

    name: str
    handout: ModuleType
    hidden: ModuleType
    key: AnswerKey

    @property
    def public_checks(self) -> tuple[Check, ...]:
        """Checks run on the public instances."""
        return tuple(self.handout.PUBLIC_CHECKS)

    @property
    def hidden_checks(self) -> tuple[Check, ...]:
        """Checks run on the hidden instances."""
        return tuple(self.hidden.CHECKS)

    @property
    def public_points(self) -> float:
        """Points of the public checks."""
        return float(sum(c.points for c in self.public_checks))

    @property
    def hidden_points(self) -> float:
        """Points of the hidden checks."""
        return float(sum(c.points for c in self.hidden_checks))

    @property
    def max_score(self) -> float:
        """Points of all checks: the exercise's points (there is no other place that states them)."""
        return self.public_points + self.hidden_points


def exercise_names() -> tuple[str, ...]:
    """The exercises of the course (:data:`contractive_mpc.grader.homework.handouts.NAMES`)."""
    from ..homework.handouts import NAMES

    return NAMES


def check_name(name: str) -> str:
    """``name`` if it is an exercise of the course.

    Raises
    ------
    GraderUsageError
        Naming the exercises there are.
    """
    names = exercise_names()
    if name not in names:
        raise GraderUsageError(f"assignment: expected one of {', '.join(names)}, got {name!r}")
    return name


def load_assignment(name: str, key: str | os.PathLike | AnswerKey | None = None) -> Assignment:
    """The handout and hidden modules of an exercise (cached per key folder).

    Parameters
    ----------
    name : str
        One of :data:`contractive_mpc.grader.homework.handouts.NAMES`.
    key : path-like or AnswerKey, optional
        The answer key; found as :meth:`AnswerKey.locate` says when omitted.

    Returns
    -------
    Assignment

    Raises
    ------
    GraderUsageError
        For an unknown exercise.
    contractive_mpc.grader.errors.AnswerKeyError
        If there is no key, or it lacks the exercise.
    """
    check_name(name)
    return _load_assignment(name, str(AnswerKey.locate(key).root))


@cache
def _load_assignment(name: str, root: str) -> Assignment:
    from ..homework import handouts

    key = AnswerKey(Path(root))
    return Assignment(name, handouts.load(name), key.hidden(name), key)


def reference_namespace(name: str, key: str | os.PathLike | AnswerKey | None = None) -> dict:
    """Execute the reference solution's code cells in a fresh namespace (cached per key folder).

    The reference is trusted instructor code; it runs in the grader's process, with a
    ``print`` that prints nothing (no global redirection: the grader may run threads).
    """
    check_name(name)
    return _reference_namespace(name, str(AnswerKey.locate(key).root))


@cache
def _reference_namespace(name: str, root: str) -> dict:
    from ..instructor.source_format import reference_code

    ns: dict = {"__name__": f"contractive_mpc_reference_{name}", "print": lambda *args, **kwargs: None}
    for i, code in enumerate(reference_code(name, key=AnswerKey(Path(root)))):
        exec(compile(code, f"<reference {name} cell {i}>", "exec"), ns)
    return ns


def run_reference(assignment: Assignment, instances: list[dict]) -> dict[str, dict]:
    """The reference's answers on ``instances`` (plain data, as a submission's)."""
    return collect_answers(assignment.handout, reference_namespace(assignment.name, assignment.key), instances)
