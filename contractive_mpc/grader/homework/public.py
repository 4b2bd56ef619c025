"""Public checks a student runs while working: ``check("exercise", part="a")`` in a notebook.

:func:`check` calls the student's functions (found in the caller's namespace) on the public
instances of the exercise, compares the answers with the reference answers stored in
:mod:`contractive_mpc.grader.homework.handouts.public_expected`, and prints one line per public
check with its points and, on failure, the message. It never raises because of the
student's code, so a notebook with unfinished parts still runs top to bottom.

Inside the grading sandbox :func:`check` does nothing (the grader runs the same public
checks itself, and the hidden ones).
"""

from __future__ import annotations

import json
import os
import sys
import traceback
from collections.abc import Mapping, Sequence
from types import ModuleType

from ..isolation import SANDBOX_ENV  # "1" in the environment of a submission being graded
from .checks import Case, Check, Outcome, evaluate

_SANDBOX = False
_WARNED: set[tuple[str, str]] = set()


def in_sandbox() -> bool:
    """Whether this process is a submission being graded."""
    return _SANDBOX or os.environ.get(SANDBOX_ENV) == "1"


def describe_exception(exc: BaseException, *, files: Sequence[str] = ()) -> str:
    """``"TypeError: message (in f, code cell 2 (cell 4), line 3)"``: an exception in a few words.

    Parameters
    ----------
    exc : BaseException
        The exception.
    files : sequence of str, optional
        Code file names of the submission; the last traceback frame in one of them is named.

    Returns
    -------
    str
    """
    text = f"{type(exc).__name__}: {exc}"[:800]
    # lookup_lines=False: no source file is read (inside the sandbox the package's files are closed).
    summary = traceback.StackSummary.extract(traceback.walk_tb(exc.__traceback__), lookup_lines=False)
    frames = [f for f in summary if not files or f.filename in files]
    if frames:
        last = frames[-1]
        text += f" (in {last.name}, {last.filename.strip('<>')}, line {last.lineno})"
    return text


def collect_answers(handout: ModuleType, namespace: Mapping, instances: Sequence[dict]) -> dict[str, dict]:
    """Call the functions of ``namespace`` on every instance, in this process.

    For the reference (trusted code, in the grader's process) and for a student's own
    kernel; a submission being graded goes through the sandbox instead.

    Parameters
    ----------
    handout : module
        The handout module (its ``run_call`` is the driver).
    namespace : mapping
        Where the functions are looked up by name.
    instances : sequence of dict
        Instances; each lists its ``calls``.

    Returns
    -------
    dict
        ``answers[instance_id][call] = {"ok": True, "value": ...}`` or ``{"ok": False, "error": ...}``,
        values as plain JSON data.
    """
    answers: dict[str, dict] = {}
    for inst in instances:
        for call in inst["calls"]:
            try:
                value = handout.run_call(call, namespace.get(call), json.loads(json.dumps(inst)))
                answer = {"ok": True, "value": json.loads(json.dumps(value))}
            except Exception as exc:
                answer = {"ok": False, "error": describe_exception(exc)}
            answers.setdefault(inst["id"], {})[call] = answer
    return answers


def make_cases(instances: Sequence[dict], answers: Mapping[str, Mapping], expected: Mapping[str, Mapping],
               missing: Mapping[tuple[str, str], str] | None = None) -> list[Case]:
    """Pair each (instance, call) with the submission's answer and the reference's."""
    cases = []
    for inst in instances:
        for call in inst["calls"]:
            ref = expected[inst["id"]][call]
            if not ref.get("ok"):
                raise RuntimeError(f"the reference failed on instance {inst['id']} ({call}): {ref.get('error')}")
            answer = answers.get(inst["id"], {}).get(call)
            why = "" if answer is not None else (missing or {}).get((inst["id"], call), "it was not reached")
            cases.append(Case(inst["id"], inst["kind"], call, inst, answer, ref["value"], why))
    return cases


def run_checks(checks: Sequence[Check], cases: Sequence[Case]) -> list[Outcome]:
    """Evaluate every check on the cases."""
    return [evaluate(c, cases) for c in checks]


def public_outcomes(exercise: str, namespace: Mapping, *, part: str | None = None) -> list[Outcome]:
    """The outcomes of the public checks of an exercise for the functions in ``namespace``.

    Parameters
    ----------
    exercise : str
        The exercise name.
    namespace : mapping
        Where the functions are.
    part : str, optional
        Only the checks of this part.

    Returns
    -------
    list of Outcome
    """
    from .handouts import load
    from .handouts.public_expected import PUBLIC

    handout = load(exercise)
    checks = [c for c in handout.PUBLIC_CHECKS if part is None or c.part == part]
    data = PUBLIC[exercise]
    calls = {c.call for c in checks}
    instances = [dict(i, calls=[c for c in i["calls"] if c in calls]) for i in data["instances"]]
    instances = [i for i in instances if i["calls"]]
    answers = collect_answers(handout, namespace, instances)
    return run_checks(checks, make_cases(instances, answers, data["expected"]))


def check(exercise: str, namespace: Mapping | None = None, *, part: str | None = None) -> None:
    """Run the public checks of an exercise on the functions you wrote, and print the result.

    Parameters
    ----------
    exercise : str
        The exercise name, e.g. ``"pendulum_jacobians"``.
    namespace : mapping, optional
        Where your functions are; the caller's globals (the notebook) by default.
    part : str, optional
        Only the checks of this part (``"a"``, ``"b"``, ...); all by default.
    """
    if in_sandbox():
        return
    from .handouts import load

    if namespace is None:
        namespace = sys._getframe(1).f_globals
    outcomes = public_outcomes(exercise, namespace, part=part)
    got, total = sum(o.score for o in outcomes), sum(o.check.points for o in outcomes)
    title = f"Public checks of {exercise!r}" + (f", part ({part})" if part else "")
    print(f"{title}: {got:g} / {total:g} points")
    for o in outcomes:
        print(f"  [{'pass' if o.passed else 'FAIL'}] {o.check.name}  ({o.score:g}/{o.check.points:g})")
        if not o.passed:
            print("         " + o.message.replace("\n", "\n         "))
    for warning in forbidden_uses(load(exercise), namespace):
        if (exercise, warning) not in _WARNED:  # once per kernel, not once per check cell
            _WARNED.add((exercise, warning))
            print(f"  Warning: {warning}")
    if part is None:
        from .handouts.public_expected import POINTS

        p = POINTS.get(exercise, {})
        more = f" worth {p['hidden']:g} more points ({p['total']:g} in all)" if p else ""
        print(f"The grader runs these checks and hidden ones{more} on other instances.")


def forbidden_uses(handout: ModuleType, namespace: Mapping) -> list[str]:
    """Names of ``namespace`` that come from a module the exercise forbids (refused when grading).

    What the handout hands out (its ``__all__``) is not one of them, under any name, and
    neither is an object of a handed-out class (``params = PendulumParameters()``).
    """
    forbidden = handout.EXERCISE.forbidden
    handed = set(getattr(handout, "__all__", ()))
    handed_objects = [getattr(handout, n, None) for n in handed]
    out = []
    for name, value in list(namespace.items()):
        if name.startswith("_") or name in handed:
            continue
        try:
            if any(value is h or type(value) is h for h in handed_objects):
                continue
            owner = value.__name__ if isinstance(value, ModuleType) else getattr(value, "__module__", None)
        except Exception:
            continue
        if isinstance(owner, str) and any(owner == f or owner.startswith(f + ".") for f in forbidden):
            out.append(f"`{name}` comes from {owner}, which cannot be imported while grading this exercise.")
    return out
