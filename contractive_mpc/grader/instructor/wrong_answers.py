"""The kept wrong answers: plausible mistakes that every hidden check must catch.

A wrong answer is the reference solution with a few exact text replacements (the mistake is
the only difference, and no complete solution is kept anywhere else). They are kept in two
places, both instructor-only:

* ``grader_key/<name>/wrong.py`` (written by ``new-exercise`` for its example), a module
  with ``WRONG = ((name, mistake, ((old, new), ...)), ...)``;
* ``tests/grader_cases/wrong_answers.py`` of the checkout (the course's own, with the checks
  each must fail and pass), when it exists.

``validate`` and the test suite check the same thing with them: every hidden check of an
exercise is failed by at least one of its kept wrong answers (:func:`unfailed_hidden_checks`),
so no hidden check passes whatever it is given.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from dataclasses import dataclass
from pathlib import Path

from ..errors import AnswerKeyError
from .key import AnswerKey

#: The file of an exercise's wrong answers in the key.
WRONG_FILE = "wrong.py"
#: The course's own wrong answers, relative to the checkout.
SUITE_FILE = Path("tests") / "grader_cases" / "wrong_answers.py"


@dataclass(frozen=True)
class KeptWrong:
    """One kept wrong answer: its exercise, a name, the mistake in words, the replacements."""

    assignment: str
    name: str
    mistake: str
    replace: tuple[tuple[str, str], ...]


def _module(path: Path, tag: str):
    spec = importlib.util.spec_from_file_location(tag, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[tag] = module  # dataclasses (the suite's Wrong) look their module up there
    try:
        spec.loader.exec_module(module)
    finally:
        sys.modules.pop(tag, None)
    return module


def kept_wrong_answers(name: str, key: str | os.PathLike | AnswerKey | None = None,
                       repo: str | os.PathLike | None = None) -> list[KeptWrong]:
    """The kept wrong answers of one exercise, from the key and from the checkout's suite.

    Parameters
    ----------
    name : str
        The exercise.
    key : path-like or AnswerKey, optional
        The answer key (located when omitted).
    repo : path-like, optional
        The checkout whose ``tests/grader_cases/wrong_answers.py`` is read; the key's parent
        folder by default (skipped when the file is not there).

    Returns
    -------
    list of KeptWrong

    Raises
    ------
    AnswerKeyError
        If ``wrong.py`` has no ``WRONG`` or an entry of the wrong shape.
    """
    key = AnswerKey.locate(key)
    out: list[KeptWrong] = []
    path = key.root / name / WRONG_FILE
    if path.is_file():
        module = _module(path, f"_contractive_mpc_wrong_{name}")
        entries = getattr(module, "WRONG", None)
        if not isinstance(entries, (tuple, list)):
            raise AnswerKeyError(f"{path}: expected a module-level WRONG = ((name, mistake, ((old, new), ...)), ...)")
        for entry in entries:
            try:
                wrong_name, mistake, replace = entry
                out.append(KeptWrong(name, str(wrong_name), str(mistake), tuple((str(a), str(b)) for a, b in replace)))
            except (TypeError, ValueError):
                raise AnswerKeyError(f"{path}: each WRONG entry is (name, mistake, ((old, new), ...)), "
                                     f"got {entry!r}") from None
    suite = Path(repo if repo is not None else key.root.parent) / SUITE_FILE
    if suite.is_file():
        for w in getattr(_module(suite, "_contractive_mpc_suite_wrong_answers"), "WRONG", ()):
            if getattr(w, "assignment", None) == name:
                out.append(KeptWrong(name, w.name, w.mistake, tuple(w.replace)))
    return out


def wrong_text(wrong: KeptWrong, solution: str) -> str:
    """The solution script with the wrong answer's replacements.

    Raises
    ------
    AnswerKeyError
        If a text to replace is not in the solution (the wrong answer is stale).
    """
    text = solution
    for old, new in wrong.replace:
        if old not in text:
            raise AnswerKeyError(f"wrong answer {wrong.name!r} of {wrong.assignment}: {old[:80]!r} is not in the "
                                 "solution any more (update or remove it)")
        text = text.replace(old, new)
    return text


def unfailed_hidden_checks(name: str, key: str | os.PathLike | AnswerKey | None = None,
                           repo: str | os.PathLike | None = None, *, folder: str | os.PathLike) -> list[str]:
    """The hidden checks of an exercise that none of its kept wrong answers fails.

    Parameters
    ----------
    name : str
        The exercise.
    key : path-like or AnswerKey, optional
        The answer key (located when omitted).
    repo : path-like, optional
        See :func:`kept_wrong_answers`.
    folder : path-like
        A private folder for the wrong answers' files.

    Returns
    -------
    list of str
        Check names; empty when every hidden check is failed by some wrong answer.
    """
    from ..engine.assignment import load_assignment
    from ..engine.grading import grade_submission
    from .build import solution_script

    key = AnswerKey.locate(key)
    a = load_assignment(name, key)
    solution = solution_script(name, key=key)
    failed: set[str] = set()
    for i, wrong in enumerate(kept_wrong_answers(name, key, repo)):
        path = Path(folder) / f"{name}-wrong-{i}.py"
        path.write_text(f"# assignment: {name}\n" + wrong_text(wrong, solution), encoding="utf-8")
        res = grade_submission(path, name, key=key, trusted=True)
        failed |= {t["name"] for t in res["tests"] if t["score"] < t["max_score"]}
    return [c.name for c in a.hidden_checks if f"Hidden: {c.name}" not in failed]
