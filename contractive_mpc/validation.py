"""Argument checks shared by every public function.

The rule (library-wide; docs/design.md, "Argument checking")
-------------------------------------------------------------
Bad input raises :class:`~contractive_mpc.errors.InvalidInputError` (a ``ValueError``)
whose message starts with the argument's name and says what was expected, e.g.
``x: expected shape (12,), got (3,)``, and it does so *before any work starts*: a
student reads the mistake, not a broadcasting error three calls deeper, and a sweep
refuses a bad value before its first case, not after a day of runs. Nothing is coerced
silently:

- **Numbers are real numbers**: ``int``, ``float`` and the numpy integer and floating
  types (or a 0-d array of them). A string (``"0.1"``), a ``bool`` (``True`` is not 1 here),
  a complex number (its imaginary part would be dropped), ``None`` and anything else are
  refused, never parsed or converted.
- **Integers are integers**: ``2.7`` is refused rather than truncated to 2, and so is the
  float ``3.0``; numpy integers are accepted.
- **Arrays** have a real numeric dtype (bool, complex, string and object arrays are
  refused: an object array is what numpy makes of ``[1, "a"]`` or of ``2**70``), the
  documented shape, and finite entries.
- **Seeds** are integers in ``[0, 2**63)``: a log stores its seed as an int64
  (:meth:`~contractive_mpc.simulation.SimulationResult.save`), so a seed it could not
  store back is refused where it is given.
- **Flags** are ``True`` or ``False`` (``"no"`` would be true).
- **Choices** are one of the listed strings, compared exactly.
- **Mappings** (solver options) are dicts with string keys.

The checks below implement the rule; every public function calls them on its arguments.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Mapping

import numpy as np

from .errors import InvalidInputError

__all__ = [
    "MAX_SEED", "all_finite", "as_array", "choice", "flag", "integer", "integers", "mapping", "nonnegative_float",
    "nonnegative_int", "number", "numbers_list", "positive_float", "positive_int", "seed", "weight_matrix",
]

#: Seeds are stored as int64 in the logs: the largest accepted seed is ``MAX_SEED - 1``.
MAX_SEED = 2**63

_REAL_KINDS = "iuf"
_FLOAT64 = np.dtype(np.float64)


def _describe(value) -> str:
    """``repr`` of a value, shortened, with its type when the repr does not show it."""
    text = repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    if isinstance(value, (str, bool, int, float, type(None))):
        return text
    return f"{text} ({type(value).__name__})"


def _real(name: str, value, expected: str) -> float | int:
    """``value`` as a Python int or float if it is a real number (not bool, str, complex), else raise."""
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in _REAL_KINDS:
        value = value.item()
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise InvalidInputError(f"{name}: expected {expected}, got {_describe(value)}")
    return value.item() if isinstance(value, np.generic) else value


def number(name: str, value, *, minimum: float | None = None, maximum: float | None = None,
           exclusive_minimum: bool = False, finite: bool = True, expected: str | None = None) -> float:
    """Return ``value`` as a float after checking that it is a real number in range.

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : int or float
        The value to check (a str, bool, complex or None is refused).
    minimum, maximum : float, optional
        Inclusive bounds (``minimum`` exclusive with ``exclusive_minimum``).
    exclusive_minimum : bool, optional
        Require ``value > minimum``.
    finite : bool, optional
        Refuse NaN and inf (default).
    expected : str, optional
        What the message says was expected.

    Returns
    -------
    float

    Raises
    ------
    InvalidInputError
        If ``value`` is not a real number or is out of range; the message names ``name``.
    """
    if type(value) is float and math.isfinite(value) and (minimum is None or value > minimum or (
            value == minimum and not exclusive_minimum)) and (maximum is None or value <= maximum):
        return value  # the common case, before the message is composed (a step checks its options)
    if expected is None:
        parts = ["a finite number" if finite else "a number"]
        if minimum is not None:
            parts.append(f"{'>' if exclusive_minimum else '>='} {minimum:g}")
        if maximum is not None:
            parts.append(f"<= {maximum:g}")
        expected = " ".join(parts)
    v = _real(name, value, expected)
    try:
        v = float(v)
    except OverflowError as exc:  # an int beyond the float range
        raise InvalidInputError(f"{name}: expected {expected}, got {_describe(value)}") from exc
    if (finite and not math.isfinite(v)) or math.isnan(v):
        raise InvalidInputError(f"{name}: expected {expected}, got {_describe(value)}")
    if minimum is not None and (v < minimum or (exclusive_minimum and v == minimum)):
        raise InvalidInputError(f"{name}: expected {expected}, got {_describe(value)}")
    if maximum is not None and v > maximum:
        raise InvalidInputError(f"{name}: expected {expected}, got {_describe(value)}")
    return v


def positive_float(name: str, value) -> float:
    """Return ``value`` as a float after checking that it is a finite real number > 0."""
    return number(name, value, minimum=0.0, exclusive_minimum=True, expected="a positive finite number")


def nonnegative_float(name: str, value) -> float:
    """Return ``value`` as a float after checking that it is a finite real number >= 0."""
    return number(name, value, minimum=0.0, expected="a finite number >= 0")


def integer(name: str, value, *, minimum: int | None = None, maximum: int | None = None,
            expected: str | None = None) -> int:
    """Return ``value`` as an int after checking that it is an integer in range.

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : int or numpy integer
        The value to check; a float (even ``3.0``), a bool or a str is refused.
    minimum, maximum : int, optional
        Inclusive bounds.
    expected : str, optional
        What the message says was expected.

    Returns
    -------
    int
    """
    if type(value) is int and (minimum is None or value >= minimum) and (maximum is None or value <= maximum):
        return value  # the common case, before the message is composed (a step checks its options)
    if expected is None:
        expected = "an integer"
        if minimum is not None and maximum is not None:
            expected += f" in [{minimum}, {maximum}]"
        elif minimum is not None:
            expected += f" >= {minimum}"
        elif maximum is not None:
            expected += f" <= {maximum}"
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iu":
        value = value.item()
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise InvalidInputError(f"{name}: expected {expected}, got {_describe(value)}")
    v = int(value)
    if (minimum is not None and v < minimum) or (maximum is not None and v > maximum):
        raise InvalidInputError(f"{name}: expected {expected}, got {_describe(value)}")
    return v


def positive_int(name: str, value) -> int:
    """Return ``value`` as an int after checking that it is an integer >= 1."""
    return integer(name, value, minimum=1)


def nonnegative_int(name: str, value) -> int:
    """Return ``value`` as an int after checking that it is an integer >= 0."""
    return integer(name, value, minimum=0)


def seed(name: str, value) -> int:
    """Return a seed: an integer in ``[0, 2**63)``, what an int64 log can store (:data:`MAX_SEED`)."""
    return integer(name, value, minimum=0, maximum=MAX_SEED - 1,
                   expected="an integer in [0, 2**63) (seeds are stored as int64)")


def flag(name: str, value) -> bool:
    """Return ``value`` after checking that it is ``True`` or ``False`` (or a numpy bool)."""
    if not isinstance(value, (bool, np.bool_)):
        raise InvalidInputError(f"{name}: expected True or False, got {_describe(value)}")
    return bool(value)


def choice(name: str, value, options: Iterable[str]) -> str:
    """Return ``value`` after checking that it is one of the strings ``options`` (exactly)."""
    options = tuple(options)
    if not isinstance(value, str) or value not in options:
        raise InvalidInputError(f"{name}: expected one of {', '.join(map(repr, options))}, got {_describe(value)}")
    return value


def mapping(name: str, value) -> dict:
    """Return a copy of ``value`` after checking that it is a mapping with string keys; ``None`` gives ``{}``."""
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise InvalidInputError(f"{name}: expected a dict of option names to values, got {_describe(value)}")
    bad = [k for k in value if not isinstance(k, str)]
    if bad:
        raise InvalidInputError(f"{name}: expected string keys, got {bad[0]!r}")
    return dict(value)


def _sequence(name: str, values, what: str) -> list:
    if isinstance(values, (str, bytes, Mapping)) or not isinstance(values, Iterable):
        raise InvalidInputError(f"{name}: expected a list of {what}, got {_describe(values)}")
    values = list(values)
    if not values:
        raise InvalidInputError(f"{name}: expected at least one value")
    return values


def integers(name: str, values, *, minimum: int | None = None, maximum: int | None = None,
             expected: str | None = None) -> list[int]:
    """A non-empty list of integers, each checked by :func:`integer` (the message names ``name[i]``)."""
    values = _sequence(name, values, "integers")
    return [integer(f"{name}[{i}]", v, minimum=minimum, maximum=maximum, expected=expected)
            for i, v in enumerate(values)]


def numbers_list(name: str, values, **kwargs) -> list[float]:
    """A non-empty list of real numbers, each checked by :func:`number` with ``kwargs``."""
    values = _sequence(name, values, "numbers")
    return [number(f"{name}[{i}]", v, **kwargs) for i, v in enumerate(values)]


_ZEROS: dict[int, np.ndarray] = {}


def all_finite(a: np.ndarray) -> bool:
    """Whether every entry of a 1-D float array is finite, in one dot product.

    ``a @ 0`` is NaN exactly when ``a`` holds a NaN or an infinity (``inf * 0`` is NaN) and 0
    otherwise, whatever the magnitudes: one BLAS call, a third of ``np.isfinite(a).all()``'s time
    on the few hundred numbers of a rollout or a step's arguments.

    Parameters
    ----------
    a : numpy.ndarray, shape (n,)

    Returns
    -------
    bool
    """
    zeros = _ZEROS.get(a.size)
    if zeros is None:
        zeros = _ZEROS[a.size] = np.zeros(a.size)
    return not math.isnan(a.dot(zeros))  # the method: half the dispatch of `@`


def as_array(name: str, value, shape: tuple[int | None, ...]) -> np.ndarray:
    """Return ``value`` as a finite float array of the given shape.

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : array_like
        The value to check: real numbers (ints or floats), nested to the shape.
    shape : tuple of int or None
        Expected shape; ``None`` accepts any length along that axis.

    Returns
    -------
    numpy.ndarray
        A float64 array (a copy only when a conversion was needed).

    Raises
    ------
    InvalidInputError
        If ``value`` is not an array of real numbers (strings, bools, complex numbers and
        objects are refused), has another shape, or contains NaN or inf.
    """
    if type(value) is np.ndarray and value.dtype == _FLOAT64 and value.shape == shape and value.flags.c_contiguous:
        # The per-step path (a float array of the exact shape, no None in it): nothing to convert.
        if not all_finite(value.reshape(-1)):
            raise InvalidInputError(f"{name}: contains NaN or inf")
        return value
    if isinstance(value, (str, bytes)):
        raise InvalidInputError(f"{name}: expected a numeric array, got {_describe(value)}")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged nesting
        raise InvalidInputError(f"{name}: expected a numeric array, got {type(value).__name__}") from exc
    if arr.dtype.kind not in _REAL_KINDS:
        kind = {"b": "bool", "c": "complex", "U": "str", "S": "bytes", "O": "object"}.get(arr.dtype.kind,
                                                                                          str(arr.dtype))
        raise InvalidInputError(f"{name}: expected a numeric array of real numbers, got a {kind} array "
                                f"(from {type(value).__name__})")
    arr = arr.astype(float, copy=False)
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape, strict=True)):
        dims = ", ".join("any" if s is None else str(s) for s in shape)
        expected = f"({dims},)" if len(shape) == 1 else f"({dims})"
        raise InvalidInputError(f"{name}: expected shape {expected}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name}: contains NaN or inf")
    return arr


def weight_matrix(name: str, value, size: int, *, definite: bool) -> np.ndarray:
    """Check a cost weight: square, symmetric, and semidefinite (or definite).

    Parameters
    ----------
    name : str
        Argument name used in the error message.
    value : array_like
        A ``(size, size)`` matrix, or a length-``size`` vector taken as its diagonal.
    size : int
        Expected dimension.
    definite : bool
        Require positive definite (``R``, ``P``) rather than semidefinite (``Q``).

    Returns
    -------
    numpy.ndarray
        The ``(size, size)`` matrix.
    """
    if isinstance(value, (str, bytes)) or value is None:
        raise InvalidInputError(f"{name}: expected a numeric ({size}, {size}) matrix or ({size},) diagonal, "
                                f"got {_describe(value)}")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged nesting
        raise InvalidInputError(f"{name}: expected a numeric ({size}, {size}) matrix or ({size},) diagonal") from exc
    if arr.ndim == 1:
        arr = np.diag(as_array(name, arr, (size,)))
    arr = as_array(name, arr, (size, size))
    if not np.allclose(arr, arr.T, rtol=1e-10, atol=1e-12):
        raise InvalidInputError(f"{name}: expected a symmetric matrix")
    eig_min = float(np.linalg.eigvalsh(arr).min())
    scale = max(1.0, float(np.abs(arr).max()))
    if definite and eig_min <= 1e-12 * scale:
        raise InvalidInputError(f"{name}: expected a positive definite matrix, smallest eigenvalue {eig_min:.3g}")
    if not definite and eig_min < -1e-10 * scale:
        raise InvalidInputError(f"{name}: expected a positive semidefinite matrix, smallest eigenvalue {eig_min:.3g}")
    return arr
