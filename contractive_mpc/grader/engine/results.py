"""Gradescope's ``results.json``: building, truncating, validating and writing it.

The format (Gradescope autograder specification)::

    {"score": 7.5, "max_score": 10.0, "execution_time": 2.1, "output": "...",
     "visibility": "visible", "stdout_visibility": "hidden", "extra_data": {...},
     "tests": [{"name": "...", "score": 1.0, "max_score": 1.0, "status": "passed",
                "output": "...", "visibility": "visible"}, ...]}

Every text field is truncated (head and tail kept) so that a submission that prints
megabytes still gives a small file. :func:`write_results` writes through
:mod:`contractive_mpc.grader.isolation.safe_io`: atomically (a results file is the old one or the
complete new one), never through a symbolic link (one planted at the target is replaced),
only into folders that nobody else can write, with mode ``0600``.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

from ..homework.checks import VISIBILITIES
from ..isolation.safe_io import FILE_MODE, OutputDir, write_atomic

#: Longest ``output`` of one test, in characters.
MAX_TEST_OUTPUT = 4000
#: Longest top-level ``output``, in characters.
MAX_OUTPUT = 20000


def truncate(text: str, limit: int) -> str:
    """Keep the head and the tail of ``text`` so that it fits in ``limit`` characters.

    Parameters
    ----------
    text : str
        Any text.
    limit : int
        Largest length of the result.

    Returns
    -------
    str
        ``text`` itself when short enough, else its start, a marker saying how much was
        cut, and its end.
    """
    text = str(text)
    if len(text) <= limit:
        return text
    marker = f"\n... [{len(text) - limit} characters truncated] ...\n"
    keep = max(limit - len(marker), 0)
    head = keep * 3 // 4
    return text[:head] + marker + text[len(text) - (keep - head):]


def _points(x: float) -> float:
    return round(float(x), 4)


def test_entry(name: str, score: float, max_score: float, output: str, visibility: str = "visible") -> dict:
    """One entry of ``tests``.

    Parameters
    ----------
    name : str
        Test name.
    score, max_score : float
        Points earned and available.
    output : str
        Message shown with the test (truncated to :data:`MAX_TEST_OUTPUT`).
    visibility : {"visible", "hidden", "after_due_date", "after_published"}
        Gradescope visibility.

    Returns
    -------
    dict
    """
    if visibility not in VISIBILITIES:
        raise ValueError(f"visibility: expected one of {VISIBILITIES}, got {visibility!r}")
    return {
        "name": truncate(name, 300),
        "score": _points(score),
        "max_score": _points(max_score),
        "status": "passed" if score >= max_score else "failed",
        "output": truncate(output, MAX_TEST_OUTPUT),
        "visibility": visibility,
    }


def make_results(tests: list[dict], output: str, *, execution_time: float, extra_data: dict | None = None,
                 max_score: float | None = None, visibility: str = "visible") -> dict:
    """The whole results object.

    Parameters
    ----------
    tests : list of dict
        Entries made by :func:`test_entry`.
    output : str
        Top-level text (truncated to :data:`MAX_OUTPUT`).
    execution_time : float
        Seconds.
    extra_data : dict, optional
        Stored by Gradescope, not shown to students.
    max_score : float, optional
        The assignment's points; the sum of the tests' by default.
    visibility : {"visible", "hidden", "after_due_date", "after_published"}, optional
        Gradescope's top-level visibility: when students see the whole result (score,
        output and tests); ``"visible"`` leaves it to each test's own visibility.

    Returns
    -------
    dict
    """
    if visibility not in VISIBILITIES:
        raise ValueError(f"visibility: expected one of {VISIBILITIES}, got {visibility!r}")
    total = sum(t["max_score"] for t in tests) if max_score is None else max_score
    return {
        "score": _points(sum(t["score"] for t in tests)),
        "max_score": _points(total),
        "execution_time": round(float(execution_time), 3),
        "output": truncate(output, MAX_OUTPUT),
        "visibility": visibility,
        "stdout_visibility": "hidden",  # the grader's own log: for the instructor only
        "extra_data": dict(extra_data or {}),
        "tests": list(tests),
    }


def failure_results(message: str, *, execution_time: float = 0.0, max_score: float = 0.0,
                    extra_data: dict | None = None) -> dict:
    """Results with score 0 and one failed test carrying ``message`` (for a grader error)."""
    tests = [test_entry("Grading", 0.0, max_score, message)]
    return make_results(tests, message, execution_time=execution_time, extra_data=extra_data, max_score=max_score)


def validate_results(results: dict) -> list[str]:
    """Problems with a results object; empty when it follows the format.

    Parameters
    ----------
    results : dict
        A parsed ``results.json``.

    Returns
    -------
    list of str
    """
    problems = []

    def number(obj, key, where):
        v = obj.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            problems.append(f"{where}: {key} must be a finite number, got {v!r}")

    number(results, "score", "results")
    if not isinstance(results.get("tests"), list):
        problems.append("results: tests must be a list")
        return problems
    if len(results.get("output", "")) > MAX_OUTPUT:
        problems.append("results: output longer than MAX_OUTPUT")
    for i, test in enumerate(results["tests"]):
        where = f"tests[{i}]"
        for key in ("score", "max_score"):
            number(test, key, where)
        if not isinstance(test.get("name"), str):
            problems.append(f"{where}: name must be a string")
        if not isinstance(test.get("output", ""), str) or len(test.get("output", "")) > MAX_TEST_OUTPUT:
            problems.append(f"{where}: output must be a string of at most {MAX_TEST_OUTPUT} characters")
        if test.get("visibility", "visible") not in VISIBILITIES:
            problems.append(f"{where}: visibility {test.get('visibility')!r} is not one of {VISIBILITIES}")
    if not problems:
        total = sum(t["score"] for t in results["tests"])
        if abs(total - results["score"]) > 1e-3:
            problems.append(f"results: score {results['score']} is not the sum of the tests' scores {total}")
    return problems


def results_text(results: dict) -> str:
    """The JSON text of a results object (NaN and inf refused: Gradescope cannot read them)."""
    return json.dumps(results, indent=2, allow_nan=False) + "\n"


def write_results(results: dict, path: str | os.PathLike, *, folder: OutputDir | None = None) -> Path:
    """Write ``results`` as JSON to ``path``, safely and atomically.

    Parameters
    ----------
    results : dict
        The results object.
    path : path-like
        Target file; missing folders are created (mode ``0700``). With ``folder``, a file
        name inside it.
    folder : OutputDir, optional
        An already opened output folder (:func:`contractive_mpc.grader.isolation.safe_io.open_output_dir`).

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    contractive_mpc.grader.errors.UnsafePathError
        If the folder is not safe to write into (see :mod:`~contractive_mpc.grader.isolation.safe_io`).
    """
    if folder is not None:
        return folder.write(os.fspath(path), results_text(results), FILE_MODE)
    return write_atomic(path, results_text(results), FILE_MODE)
