"""The grader's typed errors: what was wrong with an argument, raised before any work starts.

Every error names the argument (or the file) and what was expected. The command line prints
the message and exits with status 2 (usage) without a traceback; the Python API raises them.
A problem with one *submission* is not an error of the grader: it gives that submission 0
with a message in its results, and a batch goes on.
"""

from __future__ import annotations


class GraderError(Exception):
    """Base class of the grader's own errors (``except GraderError`` catches all of them)."""


class GraderUsageError(GraderError, ValueError):
    """An argument has the wrong value: the message names it and says what was expected."""


class AnswerKeyError(GraderError, FileNotFoundError):
    """The instructor-only answer key (reference solutions, hidden checks) is missing or incomplete."""


class UnsafePathError(GraderError, PermissionError):
    """An output folder is not safe to write into (another owner, writable by others, a symlink)."""


class SubmissionRefusedError(GraderError, ValueError):
    """A submission cannot be graded as given (a symlink, not a regular file, too large, unreadable).

    The grader turns it into results with score 0 and this message; it is raised only by the
    functions that read submissions (:mod:`contractive_mpc.grader.engine.intake`).
    """


class SandboxUnavailableError(GraderError, RuntimeError):
    """The sandbox cannot be made as it must be here (e.g. it would run a submission as root).

    Raised before any submission code runs; the message says what to install or move.
    """
