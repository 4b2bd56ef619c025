"""What each exercise hands out, and how it is graded in the open.

One module per exercise, ``contractive_mpc.grader.homework.handouts.<name>``. Its ``__all__`` lists
the helpers a student may import (they stay importable inside the grading sandbox even when
they come from a module the exercise forbids). Below them, every module has the same
grading interface, shared by the grader and the student-side
:func:`contractive_mpc.grader.homework.public.check`:

``EXERCISE``
    :class:`~contractive_mpc.grader.homework.handouts._driver.Exercise`: title, the student functions,
    the package modules the exercise forbids.
``PUBLIC_INSTANCES``
    ``(kind, seed)`` pairs of the public instances (the seeds students see).
``make_instance(kind, seed, id)``
    A random instance as plain JSON data. The grader draws its hidden ones with its own seeds.
``run_call(call, fn, instance)``
    Call the student's function ``fn`` on an instance and return its answer as plain data
    (the *driver*; inside the sandbox it runs in the submission's process).
``PUBLIC_CHECKS``
    The public :class:`~contractive_mpc.grader.homework.checks.Check` objects.

Nothing here knows a hidden seed, a hidden check or a solution: those are in the answer key
(:mod:`contractive_mpc.grader.instructor.key`), which is not part of the package.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from ._course import NAMES

__all__ = ["NAMES", "load"]


def load(name: str) -> ModuleType:
    """Import the handout module of an exercise.

    Parameters
    ----------
    name : str
        One of :data:`NAMES`.

    Returns
    -------
    module
    """
    if name not in NAMES:
        raise KeyError(f"exercise: expected one of {NAMES}, got {name!r}")
    return importlib.import_module(f"{__name__}.{name}")
