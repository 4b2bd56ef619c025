"""Helpers shared by the drivers: turning a student's return value into plain data."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Largest number of floats one answer may hold.
MAX_NUMBERS = 200_000


@dataclass(frozen=True)
class Exercise:
    """What the grader needs to know about an exercise besides its checks.

    Attributes
    ----------
    name : str
        Exercise name (the notebook is ``lessons/homework/<name>.ipynb``).
    title : str
        One line.
    functions : tuple of str
        The functions the student writes, in order.
    forbidden : tuple of str
        Package modules that solve the exercise; the sandbox refuses their import.
    """

    name: str
    title: str
    functions: tuple[str, ...]
    forbidden: tuple[str, ...]


def need(fn, name: str):
    """Return ``fn`` if it is a function the submission defined, else raise a helpful error."""
    if fn is None:
        raise NameError(f"`{name}` is not defined: keep the function name and signature of the template")
    if not callable(fn):
        raise TypeError(f"`{name}` is a {type(fn).__name__}, not a function")
    return fn


def floats(value, what: str):
    """``value`` as nested lists of floats (or one float), refusing huge or non-numeric values."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{what} is a {type(value).__name__}, not an array of numbers") from exc
    if arr.size > MAX_NUMBERS:
        raise ValueError(f"{what} has {arr.size} numbers, more than the grader accepts")
    return arr.tolist()


def pair(value, what: str, names: tuple[str, str]):
    """Unpack a returned pair, with a message naming what was expected."""
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        desc = f"a {type(value).__name__}" + (f" of length {len(value)}" if isinstance(value, (tuple, list)) else "")
        raise TypeError(f"{what} must return a pair ({names[0]}, {names[1]}), got {desc}")
    return value[0], value[1]


def arrays(instance: dict, *names: str) -> list[np.ndarray]:
    """Fresh float arrays of instance fields (a submission may modify its inputs)."""
    return [np.array(instance[n], dtype=float) for n in names]
