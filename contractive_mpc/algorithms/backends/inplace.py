"""Solvers driven in place: the compiled data handed to the solver's own API at every solve.

Each adapter takes a :class:`~contractive_mpc.algorithms.backends.compiled.CompiledProblem`
(the cone program ``min 1/2 x'Px + q'x``, ``A x + b`` in ``K``), builds the solver once, and
at every :meth:`~InPlaceSolver.solve` updates its numbers (the sparsity pattern is fixed by
DPP), solves, and returns ``(x, z)`` in cvxpy's sign conventions, so that the compiled
problem's index maps write the Variables and dual values exactly as ``Problem.solve`` would.
The conversions are those of cvxpy's own interfaces for the same solvers
(``cvxpy/reductions/solvers/{conic,qp}_solvers/*``); the tests check the answers against
``Problem.solve``.

* ``CLARABEL`` (interior point, cones): ``A_cl = -A``, ``b_cl = b`` (Clarabel takes
  ``A x + s = b``, ``s`` in ``K``), upper triangle of ``P``; presolve off so that
  ``DefaultSolver.update`` may change the numbers in place.
* ``DAQP`` (dense dual active set, QPs): the rows as ``-b_z <= A_z x <= -b_z`` (equalities)
  and ``-A_n x <= b_n``; dense ``H`` and ``A``, a ``daqp.Model`` workspace reused.
* ``PIQP`` (proximal interior point, QPs; sparse or dense): ``A_z x = -b_z``,
  ``-A_n x <= b_n``, the solver's ``update``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from ...errors import InvalidInputError
from .compiled import CompilationError, CompiledProblem


@dataclass
class RawSolution:
    """What one solve of the cone program gave, in cvxpy's conventions."""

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
    """Base of the adapters: a compiled problem, options checked, the solver built at the first solve."""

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
        """Refuse unknown settings or values of the wrong type, naming them."""

    def reset(self) -> None:
        """Forget the solver's state: the next solve builds it afresh (history independence)."""
        self._solver = None

    def solve(self) -> RawSolution:
        raise NotImplementedError


# ---------------------------------------------------------------------------------------------
# Clarabel
# ---------------------------------------------------------------------------------------------

# Clarabel may update the data in place only without presolve (which removes rows) and with
# the structural zeros kept.
_CLARABEL_UPDATE = {"presolve_enable": False, "input_sparse_dropzeros": False}


class ClarabelInPlace(InPlaceSolver):
    """Clarabel's ``DefaultSolver``, its data updated with ``update`` at every solve."""

    name = "CLARABEL"
    # Clarabel's defaults (1e-8) declare "AlmostSolved" (cvxpy: optimal_inaccurate) on about
    # 1 % of the Sec. 5.2 steps of the tube problem, whose residuals stall near 5e-8: measured
    # on this package. 1e-7 is still far below anything the closed loop can feel.
    # One step of iterative refinement instead of Clarabel's 10: 1.2-1.35x per cone solve with the
    # same status on all 2359 recorded tube solves of both maneuvers (benchmarks/bench_clarabel.py,
    # bench_cone_forms.py); in closed loop (contractive, tube, iterated; Sec. 5.1, Sec. 5.2 with and
    # without gusts) the inputs moved by at most 5e-6 rad/s and the RMS error by less than 1e-9 m.
    # None (refinement off) gave 35-49 inaccurate solves: not acceptable.
    defaults = {"tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7, "tol_feas": 1e-7, "iterative_refinement_max_iter": 1}

    def __init__(self, compiled, options=None):
        super().__init__(compiled, options)
        import clarabel
        from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import CLARABEL, dims_to_solver_cones

        self._clarabel = clarabel
        self._status_map = CLARABEL.STATUS_MAP
        self._settings = CLARABEL.parse_solver_opts(False, {**self.options, **_CLARABEL_UPDATE})
        self._cones = dims_to_solver_cones(compiled.dims)
        if compiled.lower_bounds is not None or compiled.upper_bounds is not None:
            raise CompilationError("CLARABEL: cvxpy passed variable bounds, which Clarabel takes as rows")
        self._upper, self._P_upper_pattern = _upper_triangle(compiled.P_pattern, compiled.n)

    @classmethod
    def check_options(cls, options):
        import clarabel

        _check_settings_object("CLARABEL", clarabel.DefaultSettings(), options)

    @property
    def cones(self) -> list:
        """Clarabel's cone list of the rows."""
        return self._cones

    @property
    def settings(self):
        """Clarabel's settings object (the package's defaults, your options, presolve off)."""
        return self._settings

    def clarabel_data(self) -> tuple:
        """``(P_values, q, A_values, b, offset)`` as Clarabel takes them, from the Parameters now.

        ``P_values`` are the nonzeros of the upper triangle and ``A_values`` those of ``-A``
        (Clarabel's ``A x + s = b``), in the fixed patterns of :meth:`matrices`.
        """
        c = self.compiled
        c.read_parameters()
        P_values, q, A_values, b, offset = c.form_values()
        P_values = np.zeros(0) if P_values is None else P_values[self._upper]
        return P_values, q, -A_values, b, offset

    def matrices(self, P_values, A_values) -> tuple[sp.csc_array, sp.csc_array]:
        """Clarabel's ``P`` (upper triangle) and ``A`` as sparse matrices from their nonzeros."""
        c = self.compiled
        return (sp.csc_array((P_values, *self._P_upper_pattern), shape=(c.n, c.n)),
                sp.csc_array((A_values, *c.A_pattern), shape=(c.m, c.n)))

    def solve(self) -> RawSolution:
        P_values, q, A_values, b, offset = self.clarabel_data()
        start = time.perf_counter()
        if self._solver is None:
            P, A = self.matrices(P_values, A_values)
            self._solver = self._clarabel.DefaultSolver(P, q, A, b, self._cones, self._settings)
        else:
            self._solver.update(P=P_values, q=q, A=A_values, b=b)
        sol = self._solver.solve()
        elapsed = time.perf_counter() - start
        status = self._status_map.get(str(sol.status), cp.SOLVER_ERROR)
        present = status in cp.settings.SOLUTION_PRESENT
        return RawSolution(status=status, x=np.asarray(sol.x) if present else None,
                           z=np.asarray(sol.z) if present else None,
                           value=float(sol.obj_val) + offset if present else float("nan"),
                           iterations=int(sol.iterations), solver_time=elapsed)


# ---------------------------------------------------------------------------------------------
# DAQP
# ---------------------------------------------------------------------------------------------

# DAQP exit flags (https://darnstrom.github.io/daqp/parameters), as cvxpy's interface maps them.
#: DAQP exit flags after which a warm-started solve is repeated once from a cold start: -2
#: (cycling) and -4 (iteration limit). With soft constraints (slacks with a linear penalty, a
#: singular cost in their directions) the working set carried over from the last solve made
#: DAQP cycle on the whole QP at 26 of 400 instants of Sec. 5.1 (roll bound 0.05 rad, w = 1e3,
#: ``condense=False``); from a cold start 25 of them solved (measured; tests/test_daqp_retry.py).
DAQP_RETRY_COLD = (-2, -4)

_DAQP_STATUS = {1: cp.OPTIMAL, 2: cp.OPTIMAL, -1: cp.INFEASIBLE, -6: cp.INFEASIBLE, -3: cp.UNBOUNDED,
                -4: cp.USER_LIMIT}


class DaqpInPlace(InPlaceSolver):
    """DAQP's ``Model`` workspace, set up once and updated at every solve (dense data)."""

    name = "DAQP"
    # Primal tolerance 1e-9 instead of DAQP's 1e-6 (a bound may otherwise be violated by
    # 1e-6 rad/s, and the screening compares costs to 1e-9 relative); the cost matrix of these
    # problems is singular (states with zero weight), which DAQP regularizes itself
    # (eps_prox < 0: automatic).
    defaults = {"primal_tol": 1e-9, "eq_reduction": 1}

    def __init__(self, compiled, options=None):
        super().__init__(compiled, options)
        import daqp

        self._daqp = daqp
        c = compiled
        zero = c.dims.zero
        self._zero = zero
        rows, ptr = c.A_pattern
        cols = np.repeat(np.arange(c.n), np.diff(ptr))
        self._A_flat = rows * c.n + cols  # CSC entries into the row-major dense A
        self._A_sign = np.where(rows < zero, 1.0, -1.0)  # -A_n x <= b_n
        if c.P_pattern is None:
            self._P_flat = None
        else:
            P_rows, P_ptr = c.P_pattern
            self._P_flat = P_rows * c.n + np.repeat(np.arange(c.n), np.diff(P_ptr))
        self._H = np.zeros((c.n, c.n))
        self._A = np.zeros((c.m, c.n))
        # Simple bounds on the variables come first in DAQP's bound vectors (daqp.solve docstring).
        bounded = c.lower_bounds is not None or c.upper_bounds is not None
        self._nb = c.n if bounded else 0
        big = 1e30  # DAQP's infinity
        lb = np.full(c.n, -big) if c.lower_bounds is None else np.maximum(c.lower_bounds, -big)
        ub = np.full(c.n, big) if c.upper_bounds is None else np.minimum(c.upper_bounds, big)
        self._var_lower, self._var_upper = (lb, ub) if bounded else (np.zeros(0), np.zeros(0))
        self._lower = np.empty(self._nb + c.m)
        self._lower[: self._nb] = self._var_lower
        self._lower[self._nb + zero:] = -big
        self._upper = np.empty(self._nb + c.m)
        self._upper[: self._nb] = self._var_upper
        self._sense = np.zeros(self._nb + c.m, dtype=np.int32)
        self._sense[self._nb: self._nb + zero] = 5

    def _daqp_solve(self, q):
        """One solve of the workspace (set up on first use): DAQP's ``(x, fval, exitflag, info)``."""
        if self._solver is None:
            self._solver = self._daqp.Model()
            self._solver.settings = dict(self.options)
            self._solver.setup(self._H, q, self._A, self._upper, self._lower, self._sense)
        else:
            self._solver.update(H=self._H, f=q, A=self._A, bupper=self._upper, blower=self._lower)
        return self._solver.solve()

    @classmethod
    def check_options(cls, options):
        import daqp

        known = daqp.Model().settings
        _unknown_options("DAQP", options, known)
        for key, value in options.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise InvalidInputError(f"solver_options: DAQP setting {key!r} must be a number, got {value!r}")

    def solve(self) -> RawSolution:
        c = self.compiled
        c.read_parameters()
        P_values, q, A_values, b, offset = c.form_values()
        if P_values is not None:
            self._H.flat[self._P_flat] = P_values
        self._A.flat[self._A_flat] = self._A_sign * A_values
        nb, zero = self._nb, self._zero
        self._upper[nb: nb + zero] = -b[:zero]
        self._upper[nb + zero:] = b[zero:]
        self._lower[nb: nb + zero] = -b[:zero]
        start = time.perf_counter()
        warm = self._solver is not None
        x, fval, exitflag, info = self._daqp_solve(q)
        if warm and int(exitflag) in DAQP_RETRY_COLD:
            self._solver = None  # the working set carried over is what cycled: start afresh, once
            x, fval, exitflag, info = self._daqp_solve(q)
        elapsed = time.perf_counter() - start
        status = _DAQP_STATUS.get(int(exitflag), cp.SOLVER_ERROR)
        present = status in cp.settings.SOLUTION_PRESENT
        lam = np.asarray(info["lam"], dtype=float)
        return RawSolution(status=status, x=np.asarray(x, dtype=float) if present else None,
                           z=lam[-c.m:] if present and c.m else (np.zeros(0) if present else None),
                           value=float(fval) + offset if present else float("nan"),
                           iterations=int(info["iterations"]), solver_time=elapsed)


# ---------------------------------------------------------------------------------------------
# PIQP
# ---------------------------------------------------------------------------------------------


class PiqpInPlace(InPlaceSolver):
    """PIQP's sparse solver, set up once and updated at every solve."""

    name = "PIQP"
    defaults = {"eps_abs": 1e-9, "eps_rel": 1e-9}

    def __init__(self, compiled, options=None):
        super().__init__(compiled, options)
        import piqp

        self._piqp = piqp
        c = compiled
        zero = c.dims.zero
        rows, ptr = c.A_pattern
        self._zero = zero
        self._eq_sel = np.flatnonzero(rows < zero)
        self._in_sel = np.flatnonzero(rows >= zero)
        cols = np.repeat(np.arange(c.n), np.diff(ptr))
        self._eq_pattern = (rows[self._eq_sel], _csc_ptr(cols[self._eq_sel], c.n))
        self._in_pattern = (rows[self._in_sel] - zero, _csc_ptr(cols[self._in_sel], c.n))
        self._upper, self._P_pattern = _upper_triangle(c.P_pattern, c.n)

    @classmethod
    def check_options(cls, options):
        import piqp

        _check_settings_object("PIQP", piqp.SparseSolver().settings, options)

    def _matrices(self, P_values, A_values):
        c = self.compiled
        n, zero = c.n, self._zero
        P = sp.csc_matrix((np.zeros(0) if self._upper is None else P_values[self._upper], *self._P_pattern),
                          shape=(n, n))
        A = sp.csc_matrix((A_values[self._eq_sel], *self._eq_pattern), shape=(zero, n))
        G = sp.csc_matrix((-A_values[self._in_sel], *self._in_pattern), shape=(c.m - zero, n))
        return P, A, G

    def solve(self) -> RawSolution:
        c = self.compiled
        c.read_parameters()
        P_values, q, A_values, b, offset = c.form_values()
        P, A, G = self._matrices(P_values, A_values)
        beq, h = -b[: self._zero], b[self._zero:]
        start = time.perf_counter()
        if self._solver is None:
            self._solver = self._piqp.SparseSolver()
            for key, value in self.options.items():
                setattr(self._solver.settings, key, value)
            self._solver.setup(P, q, A, beq, G, None, h, c.lower_bounds, c.upper_bounds)
        else:
            self._solver.update(P=P, c=q, A=A, b=beq, G=G, h_u=h)
        status_code = self._solver.solve()
        elapsed = time.perf_counter() - start
        result = self._solver.result
        status = cp.OPTIMAL if status_code == self._piqp.PIQP_SOLVED else (
            cp.INFEASIBLE if status_code == self._piqp.PIQP_PRIMAL_INFEASIBLE else
            cp.UNBOUNDED if status_code == self._piqp.PIQP_DUAL_INFEASIBLE else
            cp.USER_LIMIT if status_code == self._piqp.PIQP_MAX_ITER_REACHED else cp.SOLVER_ERROR)
        present = status in cp.settings.SOLUTION_PRESENT
        z = np.concatenate([np.asarray(result.y), np.asarray(result.z_u)]) if present else None
        return RawSolution(status=status, x=np.asarray(result.x) if present else None, z=z,
                           value=float(result.info.primal_obj) + offset if present else float("nan"),
                           iterations=int(result.info.iter), solver_time=elapsed)


# DAQP on the QP condensed to its free variables (DaqpInPlace when it cannot be condensed,
# or with solver_options={"condense": False}); it builds on the classes above.
from .condensing import DaqpCondensed  # noqa: E402

#: The solvers this package drives in place, by cvxpy name; any other installed cvxpy solver
#: runs through ``Problem.solve`` (:mod:`~contractive_mpc.algorithms.backends.cvxpy_solve`).
IN_PLACE_SOLVERS: dict[str, type[InPlaceSolver]] = {
    "CLARABEL": ClarabelInPlace,
    "DAQP": DaqpCondensed,
    "PIQP": PiqpInPlace,
}
