"""The interface of a solver driven in place, and what its adapters share.

An adapter (one file per solver: :mod:`.clarabel_solver`, :mod:`.daqp_solver`,
:mod:`.piqp_solver`, :mod:`.condensing`; their registry :mod:`.inplace`) takes a
:class:`~contractive_mpc.algorithms.backends.compiled.CompiledProblem` (the cone program
``min 1/2 x'Px + q'x``, ``A x + b`` in ``K``), builds the solver once, and at every
:meth:`InPlaceSolver.solve` updates its numbers (the sparsity pattern is fixed by DPP), solves,
and returns ``(x, z)`` in cvxpy's sign conventions (:class:`RawSolution`), so that the compiled
problem's index maps write the Variables and dual values exactly as ``Problem.solve`` would.
The conversions are those of cvxpy's own interfaces for the same solvers
(``cvxpy/reductions/solvers/{conic,qp}_solvers/*``); the tests check the answers against
``Problem.solve``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import InvalidInputError
from .compiled import CompiledProblem


@dataclass
class RawSolution:
    """What one solve of the cone program gave, in cvxpy's conventions.

    Parameters
    ----------
    status : str
        cvxpy's status (``"optimal"``, ``"infeasible"``, ...).
    x : numpy.ndarray or None
        The primal point of the cone program, None without one.
    z : numpy.ndarray or None
        The multipliers of its rows, in cvxpy's signs, None without them.
    value : float
        The objective value (nan without a point).
    iterations : int
        The solver's iterations.
    solver_time : float
        Seconds spent in the solver (``time.perf_counter``).
    """

    status: str
    x: np.ndarray | None
    z: np.ndarray | None
    value: float
    iterations: int
    solver_time: float


def _unknown_options(solver: str, options: dict, known) -> None:
    unknown = sorted(set(options) - set(known))
    if unknown:
        raise InvalidInputError(
            f"solver_options: {solver} has no setting {', '.join(map(repr, unknown))}; "
            f"its settings are {', '.join(sorted(known))}")


def _check_settings_object(solver: str, settings, options: dict) -> None:
    """Refuse an option that ``settings`` (a solver's settings object) lacks or cannot take."""
    _unknown_options(solver, options, [a for a in dir(settings) if not a.startswith("_")])
    for key, value in options.items():
        try:
            setattr(settings, key, value)
        except (TypeError, ValueError) as exc:
            raise InvalidInputError(f"solver_options: {solver} setting {key!r} cannot be {value!r}: {exc}") from exc


def _csc_ptr(cols: np.ndarray, n: int) -> np.ndarray:
    """CSC column pointers of entries in column order ``cols`` (n columns)."""
    return np.concatenate([[0], np.cumsum(np.bincount(cols, minlength=n))])


def _upper_triangle(P_pattern, n: int) -> tuple[np.ndarray | None, tuple[np.ndarray, np.ndarray]]:
    """The entries of a CSC pattern on or above the diagonal: ``(selection, (rows, ptr))``.

    Clarabel and PIQP take the upper triangle of ``P``; the selection keeps CSC order. With no
    ``P`` the selection is None and the pattern empty.
    """
    if P_pattern is None:
        return None, (np.zeros(0, dtype=np.int64), np.zeros(n + 1, dtype=np.int64))
    rows, ptr = P_pattern
    cols = np.repeat(np.arange(n), np.diff(ptr))
    upper = np.flatnonzero(rows <= cols)
    return upper, (rows[upper], _csc_ptr(cols[upper], n))


class InPlaceSolver:
    """Base of the adapters: a compiled problem, options checked, the solver built at the first solve.

    Parameters
    ----------
    compiled : CompiledProblem
        The problem compiled for this solver.
    options : dict or None, optional
        The solver's settings by name, over :attr:`defaults` (checked now).
    """

    #: cvxpy's name of the solver.
    name = ""
    #: Package defaults, overridden by the user's options.
    defaults: dict = {}

    def __init__(self, compiled: CompiledProblem, options: dict | None = None):
        self.compiled = compiled
        self.options = {**self.defaults, **(options or {})}
        self.check_options(self.options)
        self._solver = None

    @classmethod
    def check_options(cls, options: dict) -> None:
        """Refuse unknown settings or values of the wrong type, naming them.

        Parameters
        ----------
        options : dict
            The settings by name (the defaults and the user's).

        Raises
        ------
        InvalidInputError
            For a setting the solver does not have or a value it cannot take.
        """

    def reset(self) -> None:
        """Forget the solver's state: the next solve builds it afresh (history independence)."""
        self._solver = None

    def solve(self) -> RawSolution:
        """Update the solver's data from the Parameters now, solve, and return its answer.

        Returns
        -------
        RawSolution
            In cvxpy's sign conventions; :meth:`CompiledProblem.write` writes it back.
        """
        raise NotImplementedError
