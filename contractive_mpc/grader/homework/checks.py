"""Checks: a comparison of a submission's answers with the reference's, worth some points.

A :class:`Check` reads the answers one student function gave on a set of instances and
compares each with the reference's answer on the same instance. It passes when every
instance passes; its message then says how many instances were tried, and on failure it
names the first failing instance, what was expected and what came back, and adds a hint.
Parts of an exercise are separate checks, which is where partial credit comes from.

This module is public: the student-side :func:`contractive_mpc.grader.homework.public.check` uses
it with the public checks of a handout, and the grader with the public and the hidden ones.
It only ever sees plain data (numbers, lists, strings, booleans) that came back from the
submission; nothing in it calls code of the submission.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Visibilities Gradescope knows for a test.
VISIBILITIES = ("visible", "hidden", "after_due_date", "after_published")

#: A comparison: ``(got, expected, instance) -> None`` when they agree, else a failure message.
Compare = Callable[[Any, Any, dict], "str | None"]


class AnswerError(ValueError):
    """An answer has the wrong type or shape; its message is shown to the student."""


@dataclass(frozen=True)
class Case:
    """One call of one student function on one instance, as the grader saw it.

    Attributes
    ----------
    id : str
        Instance id: ``p<i>`` for public instances, ``h<i>`` for hidden ones.
    kind : str
        Kind of instance (which situation it tests).
    call : str
        Name of the student function called.
    instance : dict
        The instance data (inputs), plain JSON-like values.
    answer : dict or None
        ``{"ok": True, "value": ...}``, ``{"ok": False, "error": "..."}`` or None when
        no answer came back (time limit, the process ended, ...).
    expected : Any
        The reference's answer (plain data).
    missing : str
        Why there is no answer, when ``answer`` is None.
    """

    id: str
    kind: str
    call: str
    instance: dict
    answer: dict | None
    expected: Any
    missing: str = ""


@dataclass(frozen=True)
class Check:
    """One graded check.

    Parameters
    ----------
    name : str
        Shown as the test name; starts with the part, e.g. ``"(a) ..."``.
    points : float
        Points for passing.
    call : str
        The student function whose answers it reads.
    compare : callable
        ``compare(got, expected, instance) -> None | str``; may raise :class:`AnswerError`.
    kinds : tuple of str, optional
        Instance kinds it looks at; all instances with this call by default.
    hint : str, optional
        Added to the message on failure: what to look at.
    hidden : bool, optional
        A hidden check runs on grader-side instances only and is not in the handout.
    """

    name: str
    points: float
    call: str
    compare: Compare
    kinds: tuple[str, ...] | None = None
    hint: str = ""
    hidden: bool = False

    @property
    def part(self) -> str:
        """The part letter of the name, ``"a"`` for ``"(a) ..."``; empty when none."""
        m = re.match(r"\s*\(([a-z])\)", self.name)
        return m.group(1) if m else ""

    def selects(self, case: Case) -> bool:
        """Whether this check looks at ``case``."""
        return case.call == self.call and (self.kinds is None or case.kind in self.kinds)


@dataclass(frozen=True)
class Outcome:
    """The result of one check."""

    check: Check
    score: float
    message: str
    n_cases: int

    @property
    def passed(self) -> bool:
        """Whether the check earned its points."""
        return self.score >= self.check.points


def evaluate(check: Check, cases: Sequence[Case]) -> Outcome:
    """Run one check on the cases it selects.

    Parameters
    ----------
    check : Check
        The check.
    cases : sequence of Case
        All cases of the grading; the check picks its own.

    Returns
    -------
    Outcome
        Full points when every selected case agrees with the reference, zero otherwise.
    """
    mine = [c for c in cases if check.selects(c)]
    if not mine:
        return Outcome(check, 0.0, "No instance of this check was run (grader configuration).", 0)
    for n_ok, case in enumerate(mine):
        failure = _case_failure(check, case)
        if failure is not None:
            lines = [f"Failed on instance {case.id} ({n_ok} of {len(mine)} instances passed before it).", failure]
            if check.hint:
                lines.append(f"Hint: {check.hint}")
            unwritten = case.answer is not None and str(case.answer.get("error", "")).startswith("NotImplementedError")
            if case.answer is not None and not unwritten:
                lines.append(f"Inputs of instance {case.id}: {describe_inputs(case.instance)}")
            return Outcome(check, 0.0, "\n".join(lines), len(mine))
    return Outcome(check, float(check.points), f"Passed on {counted(len(mine), 'instance')}.", len(mine))


def counted(n: float, noun: str) -> str:
    """``"1 check"``, ``"3 checks"``, ``"0.5 points"``: a number and its noun, agreeing.

    Parameters
    ----------
    n : float
        The number (printed with ``:g``).
    noun : str
        The singular; the plural adds an ``s``.

    Returns
    -------
    str
    """
    return f"{n:g} {noun}" + ("" if n == 1 else "s")


def _case_failure(check: Check, case: Case) -> str | None:
    if case.answer is None:
        return f"No answer from `{case.call}`: {case.missing or 'it was not reached'}."
    if not case.answer.get("ok"):
        return f"`{case.call}` raised {case.answer.get('error', 'an error')}"
    try:
        return check.compare(case.answer.get("value"), case.expected, case.instance)
    except AnswerError as exc:
        return f"`{case.call}` returned {exc}"
    except Exception as exc:  # a malformed answer must fail the check, never the grader
        return f"`{case.call}` returned something the check cannot read ({type(exc).__name__}: {exc})."


# ----------------------------------------------------------------------------- helpers for comparisons
def array(value, shape: tuple[int, ...] | None, what: str) -> np.ndarray:
    """Read an answer as a float array of a given shape.

    Parameters
    ----------
    value : Any
        Plain data from the submission.
    shape : tuple of int or None
        Expected shape; None accepts any.
    what : str
        Name used in the message.

    Returns
    -------
    numpy.ndarray

    Raises
    ------
    AnswerError
        If ``value`` is not numeric or has another shape.
    """
    if value is None:
        raise AnswerError(f"nothing (None) for {what}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise AnswerError(f"a {what} that is not an array of numbers") from exc
    if shape is not None and arr.shape != tuple(shape):
        raise AnswerError(f"{what} of shape {arr.shape}; expected shape {tuple(shape)}")
    return arr


def scalar(value, what: str) -> float:
    """Read an answer as one float (a 0-d or one-element array is accepted)."""
    arr = array(value, None, what)
    if arr.size != 1:
        raise AnswerError(f"{what} with {arr.size} numbers (shape {arr.shape}); expected a single number")
    return float(arr.reshape(()))


def mismatch(got, want, *, rtol: float, atol: float, what: str) -> str | None:
    """Compare two arrays element-wise: ``|got - want| <= atol + rtol * |want|``.

    Returns
    -------
    str or None
        None when they agree; otherwise a message with the worst entry.
    """
    got = np.asarray(got, dtype=float)
    want = np.asarray(want, dtype=float)
    if got.shape != want.shape:
        return f"{what} has shape {got.shape}; expected {want.shape}."
    if not np.all(np.isfinite(got)):
        return f"{what} contains NaN or inf:\n{_fmt(got)}"
    err = np.abs(got - want)
    bad = err > atol + rtol * np.abs(want)
    if not np.any(bad):
        return None
    idx = np.unravel_index(np.argmax(np.where(bad, err, -1.0)), err.shape) if err.ndim else ()
    where = f" at index {tuple(int(i) for i in idx)}" if err.ndim else ""
    return (f"{what} differs from the reference{where} (tolerance: atol={atol:g}, rtol={rtol:g}).\n"
            f"expected:\n{_fmt(want)}\ngot:\n{_fmt(got)}")


def _fmt(arr: np.ndarray) -> str:
    with np.printoptions(precision=10, suppress=False, linewidth=100, threshold=60):
        return np.array2string(np.asarray(arr, dtype=float))


def arrays_close(fields: dict[str, tuple[int, ...] | None], *, rtol: float, atol: float) -> Compare:
    """A comparison of answers that are dicts of arrays (``{"A": ..., "B": ...}``).

    Parameters
    ----------
    fields : dict of str to shape
        The fields compared and their shapes (None: the reference's shape).
    rtol, atol : float
        Tolerances of :func:`mismatch`.
    """

    def compare(got, want, instance):
        if not isinstance(got, dict):
            raise AnswerError(f"{type(got).__name__}; expected the fields {', '.join(fields)}")
        for name, shape in fields.items():
            ref = np.asarray(want[name], dtype=float)
            arr = array(got.get(name), ref.shape if shape is None else shape, name)
            msg = mismatch(arr, ref, rtol=rtol, atol=atol, what=name)
            if msg:
                return msg
        return None

    return compare


def shapes(fields: dict[str, tuple[int, ...]]) -> Compare:
    """A comparison that only checks the shapes of a dict of arrays."""

    def compare(got, want, instance):
        if not isinstance(got, dict):
            raise AnswerError(f"{type(got).__name__}; expected the fields {', '.join(fields)}")
        for name, shape in fields.items():
            array(got.get(name), shape, name)
        return None

    return compare


def array_close(*, rtol: float, atol: float, what: str = "the result") -> Compare:
    """A comparison of answers that are one array (shape taken from the reference)."""

    def compare(got, want, instance):
        ref = np.asarray(want, dtype=float)
        return mismatch(array(got, ref.shape, what), ref, rtol=rtol, atol=atol, what=what)

    return compare


def scalar_close(*, rtol: float, atol: float, what: str = "the value") -> Compare:
    """A comparison of answers that are one number."""

    def compare(got, want, instance):
        return mismatch(scalar(got, what), float(want), rtol=rtol, atol=atol, what=what)

    return compare


def describe_inputs(instance: dict, limit: int = 1500) -> str:
    """A compact, rounded rendering of an instance's inputs for a message."""
    shown = {k: v for k, v in instance.items() if k not in ("id", "calls")}
    text = json.dumps(_round(shown), separators=(", ", ": "))
    return text if len(text) <= limit else text[: limit - 20] + " ... (truncated)"


def _round(value):
    if isinstance(value, float):
        return float(f"{value:.6g}")
    if isinstance(value, list):
        return [_round(v) for v in value]
    if isinstance(value, dict):
        return {k: _round(v) for k, v in value.items()}
    return value
