"""``validate``: is the answer key ready to grade students with?

For every exercise of the course (:data:`contractive_mpc.grader.homework.handouts.NAMES`):

* the key has its source and hidden checks, and loads;
* the checks are well formed: public checks in the handout and hidden ones in the key (each
  marked as such), unique names, positive points, each reading a function the exercise
  asks for, each selecting at least one instance;
* the reference solution (the source with its solutions) gets full marks;
* the committed student notebook (the template, ``lessons/homework/<name>.ipynb``) gets 0;
* every hidden check is failed by at least one kept wrong answer
  (:mod:`~contractive_mpc.grader.instructor.wrong_answers`), as the test suite checks;
* nothing built from the sources is stale: the notebooks, the public data, the README's
  points table (:func:`contractive_mpc.grader.instructor.build.build` with ``check=True``).

By default the references and templates are graded in the grader's process (``trusted``:
milliseconds per file, the same instances and checks as the sandbox); ``sandbox=True``
grades them in the sandbox too, exactly as a student's file. Any problem makes the command
exit with status 1.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from ..homework.checks import counted
from .key import AnswerKey
from .wrong_answers import WRONG_FILE, unfailed_hidden_checks


@dataclass
class ValidationReport:
    """What :func:`validate` found.

    Attributes
    ----------
    lines : list of str
        One line per exercise (and per finding), for the terminal.
    problems : list of str
        Everything that must be fixed; empty when the key is ready.
    """

    lines: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """No problem."""
        return not self.problems


def _failed(res: dict) -> str:
    trace = str(res.get("extra_data", {}).get("traceback", "")).strip().splitlines()
    if trace:  # the grader failed: the reason is the last line of its traceback
        return f"the grader failed: {trace[-1][:300]}"
    bad = [t for t in res["tests"] if t["score"] < t["max_score"]]
    return "; ".join(f"{t['name']}: {t['output'].splitlines()[0] if t['output'] else ''}"[:200] for t in bad[:3])


def check_structure(a) -> list[str]:
    """Problems with the checks of one exercise (see the module docstring)."""
    from ..engine.grading import hidden_instances, public_instances

    problems = []
    functions = set(a.handout.EXERCISE.functions)
    names = [c.name for c in a.public_checks + a.hidden_checks]
    for dup in sorted({n for n in names if names.count(n) > 1}):
        problems.append(f"two checks are named {dup!r}")
    groups = (("public", a.public_checks, public_instances(a), False),
              ("hidden", a.hidden_checks, hidden_instances(a, b"\0" * 32), True))
    for label, checks, instances, hidden in groups:
        if not checks:
            problems.append(f"no {label} checks")
        for c in checks:
            if c.hidden is not hidden:
                problems.append(f"{label} check {c.name!r} has hidden={c.hidden}")
            if isinstance(c.points, bool) or not isinstance(c.points, (int, float)) or not (
                    math.isfinite(c.points) and c.points > 0):
                problems.append(f"{label} check {c.name!r}: points must be a positive number, got {c.points!r}")
            if c.call not in functions:
                problems.append(f"{label} check {c.name!r} reads {c.call!r}, not one of {sorted(functions)}")
            if not any(c.call in i["calls"] and (c.kinds is None or i["kind"] in c.kinds) for i in instances):
                problems.append(f"{label} check {c.name!r} selects none of the {label} instances")
    return problems


def validate(key: str | os.PathLike | AnswerKey | None = None, homework: str | os.PathLike | None = None, *,
             sandbox: bool = False, config=None) -> ValidationReport:
    """Check the answer key, the checks and the handouts (see the module docstring).

    Parameters
    ----------
    key : path-like or AnswerKey, optional
        The answer key (located when omitted).
    homework : path-like, optional
        Folder of the committed student notebooks; ``lessons/homework`` of the checkout by default.
    sandbox : bool, optional
        Also grade the references and templates in the sandbox.
    config : SandboxConfig, optional
        Limits of those sandbox runs.

    Returns
    -------
    ValidationReport
    """
    from ..engine.assignment import load_assignment
    from ..engine.grading import grade_submission
    from ..homework.handouts import NAMES
    from . import build

    key = AnswerKey.locate(key)
    homework = build.HOMEWORK_DIR if homework is None else Path(homework)
    report = ValidationReport()
    extra = sorted(set(key.names()) - set(NAMES))
    if extra:
        report.problems.append(f"the key {key.root} has exercises that are not in the course: {', '.join(extra)} "
                               "(add them with new-exercise, or remove them)")
    with tempfile.TemporaryDirectory(prefix="cmpc-validate-") as tmp:
        for name in NAMES:
            try:
                a = load_assignment(name, key)
            except Exception as exc:
                report.problems.append(f"{name}: cannot be loaded: {type(exc).__name__}: {exc}")
                continue
            problems = [f"{name}: {p}" for p in check_structure(a)]
            ref_path = Path(tmp) / f"{name}.solution.ipynb"
            ref_path.write_text(build.notebook_text(build.solution_notebook(name, key)), encoding="utf-8")
            template = homework / f"{name}.ipynb"
            modes = [("trusted", True)] + ([("sandbox", False)] if sandbox else [])
            summary = []
            for mode, trusted in modes:
                ref = grade_submission(ref_path, name, key=key, trusted=trusted, config=config)
                if ref["score"] != a.max_score or ref["extra_data"].get("grader_error"):
                    problems.append(f"{name}: the reference scores {ref['score']:g} / {a.max_score:g} ({mode}): "
                                    + _failed(ref))
                if not template.is_file():
                    problems.append(f"{name}: no committed template {template} (run build-homework)")
                    summary.append(f"reference {ref['score']:g}/{a.max_score:g} ({mode})")
                    continue
                tpl = grade_submission(template, name, key=key, trusted=trusted, config=config)
                if tpl["score"] != 0 or tpl["extra_data"].get("grader_error"):
                    problems.append(f"{name}: the template {template.name} scores {tpl['score']:g} (expected 0, "
                                    f"{mode}): the handout gives part of the answer away")
                summary.append(f"reference {ref['score']:g}/{a.max_score:g}, template {tpl['score']:g} ({mode})")
            try:
                unfailed = unfailed_hidden_checks(name, key, folder=tmp)
            except Exception as exc:
                unfailed = None
                problems.append(f"{name}: the kept wrong answers cannot be graded: {type(exc).__name__}: {exc}")
            for check in unfailed or ():
                problems.append(f"{name}: the hidden check {check!r} is failed by no kept wrong answer: it may pass "
                                f"whatever it is given (add a wrong answer that it catches to "
                                f"{key.root / name / WRONG_FILE})")
            report.problems += problems
            report.lines.append(f"{name}: {'ok' if not problems else 'PROBLEMS'}: {'; '.join(summary)}; "
                                f"{counted(len(a.public_checks), 'public check')} "
                                f"({counted(a.public_points, 'point')}), "
                                f"{counted(len(a.hidden_checks), 'hidden check')} "
                                f"({counted(a.hidden_points, 'point')})")
    try:
        stale = build.build(homework, check=True, key=key)
    except Exception as exc:
        report.problems.append(f"the handouts could not be built: {type(exc).__name__}: {exc}")
    else:
        for path in stale:
            report.problems.append(f"stale: {path} differs from a fresh build (run build-homework)")
        report.lines.append(f"handouts: {'up to date' if not stale else f'{len(stale)} stale file(s)'}")
    return report
