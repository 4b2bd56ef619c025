"""Deprecated alias of :mod:`contractive_mpc.grader.homework.public` (the public checks moved there).

Notebooks handed out before the move import ``from contractive_mpc.grader.public import check``.
Importing it warns (``DeprecationWarning``) and gives the same objects; it will be removed in a
later release. Import ``contractive_mpc.grader.homework.public`` instead. The grader allows this
name in a submission too (:func:`~contractive_mpc.grader.engine.grading.sandbox_job`).
"""

from __future__ import annotations

import warnings

from .homework.public import (
    check,
    collect_answers,
    describe_exception,
    forbidden_uses,
    in_sandbox,
    make_cases,
    public_outcomes,
    run_checks,
)

warnings.warn("contractive_mpc.grader.public is deprecated; import contractive_mpc.grader.homework.public instead",
              DeprecationWarning, stacklevel=2)

__all__ = ["check", "collect_answers", "describe_exception", "forbidden_uses", "in_sandbox", "make_cases",
           "public_outcomes", "run_checks"]
