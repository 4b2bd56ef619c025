"""A DPP cvxpy problem compiled once for one solver, its data re-formed from the Parameters.

Why
---
``Problem.solve`` on a compiled DPP problem still re-applies the parameters through scipy's
sparse constructors, builds a new solver and inverts cvxpy's reduction chain at every call,
which for the small problems of this package takes longer than the solver itself (measured:
docs/design.md, "Facts measured"). A receding-horizon controller solves the same problem
hundreds of times with new numbers only.

How
---
For a DPP problem cvxpy's compilation gives the solver data as an affine function of the
stacked parameter vector ``p``, with a sparsity pattern that does not depend on the values:
``values(P) = T_P [p; 1]``, ``values([A b]) = T_A [p; 1]``, ``[q; d] = T_q [p; 1]``
(``cvxpy.reductions.dcp2cone.cone_matrix_stuffing.ParamConeProg``), for conic and QP solvers
alike: the cone program is ``min 1/2 x'Px + q'x + d`` s.t. ``A x + b`` in ``K``, ``K`` a
product of a zero cone (the first ``dims.zero`` rows), a non-negative orthant and
second-order cones. :class:`CompiledProblem`

1. compiles once through ``Problem.get_problem_data`` and keeps the three tensors;
2. :meth:`~CompiledProblem.form` reads the Parameters' values (they stay the single source
   of truth: whoever sets ``param.value`` is heard) and returns the data with three sparse
   products, on patterns fixed at compilation;
3. :meth:`~CompiledProblem.write` puts a solution ``(x, z)`` of the cone program into the
   cvxpy Variables and the Constraints' dual values, through index maps computed once by
   pushing a coded probe solution through cvxpy's own inversion (the chain without its solver
   step): the mapping is cvxpy's, not a re-implementation of it.

The solver itself is driven by an adapter (:mod:`~contractive_mpc.algorithms.backends.inplace`),
which turns ``(P, q, A, b, dims)`` into the solver's own form and its answer back into
``(x, z)`` in cvxpy's sign conventions.
"""

from __future__ import annotations

from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import scipy.sparse as sp
from cvxpy.constraints import Zero
from cvxpy.reductions.solution import Solution
from cvxpy.reductions.solvers import utilities

from ...errors import ContractiveMPCError

# cvxpy's column id for the constant 1 appended to the parameter vector
# (cvxpy.lin_ops.lin_op.CONSTANT_ID).
_CONSTANT_ID = -1


class CompilationError(ContractiveMPCError, RuntimeError):
    """cvxpy's compiled data cannot be driven in place (use ``backend="cvxpy"``)."""


def _csc_pattern(rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int]):
    """CSC pattern of the entries (rows, cols) and the order in which they appear in it."""
    coded = sp.csc_array((np.arange(1, rows.size + 1, dtype=float), (rows, cols)), shape=shape)
    coded.sum_duplicates()
    if coded.nnz != rows.size:
        raise CompilationError("cvxpy's problem data has repeated entries; use backend='cvxpy'")
    return coded.indices.copy(), coded.indptr.copy(), coded.data.astype(np.int64) - 1


@dataclass
class ProgramData:
    """One instance of the cone program ``min 1/2 x'Px + q'x + offset, A x + b in K``.

    Attributes
    ----------
    P : scipy.sparse.csc_array, shape (n, n)
        The full symmetric quadratic term (both triangles), or None for a linear objective.
    q : numpy.ndarray, shape (n,)
        The linear term of the objective.
    A : scipy.sparse.csc_array, shape (m, n)
        The rows' coefficients.
    b : numpy.ndarray, shape (m,)
        The rows' constants.
    offset : float
        Constant of the objective.
    """

    P: sp.csc_array | None
    q: np.ndarray
    A: sp.csc_array
    b: np.ndarray
    offset: float


class CompiledProblem:
    """One DPP problem compiled by cvxpy for one solver, with its data re-formed on demand.

    Parameters
    ----------
    problem : cvxpy.Problem
        A DPP problem (``problem.is_dcp(dpp=True)``) whose Parameters change between solves.
    solver : str
        The cvxpy solver name the compilation targets (its reduction chain decides the cone
        form; a QP solver gives zero and non-negative rows only).

    Attributes
    ----------
    n, m : int
        Variables and rows of the cone program.
    dims : cvxpy ConeDims
        The cones of the rows: ``dims.zero``, ``dims.nonneg``, ``dims.soc`` (list of sizes).
    lower_bounds, upper_bounds : numpy.ndarray or None, shape (n,)
        Bounds of the program's variables, for solvers that take them natively (cvxpy passes
        the bounds of ``nonneg`` and bounded Variables this way); ``-inf``/``inf`` where none.

    Raises
    ------
    cvxpy.error.SolverError
        When the solver cannot take the problem (from cvxpy's own reductions).
    """

    def __init__(self, problem: cp.Problem, solver: str):
        if not problem.is_dcp(dpp=True):
            raise CompilationError("problem: expected a DPP problem (problem.is_dcp(dpp=True))")
        self.problem = problem
        self.solver = solver
        data, chain, inverse = problem.get_problem_data(solver, enforce_dpp=True)
        prog = data["param_prob"]
        self.dims = prog.cone_dims
        self.n = prog.x.size
        # Solvers that take variable bounds natively (DAQP, PIQP) get the bounds of bounded
        # Variables (nonneg=True, ...) here instead of as rows; None when there are none.
        self.lower_bounds = None if prog.lower_bounds is None else np.asarray(prog.lower_bounds, dtype=float)
        self.upper_bounds = None if prog.upper_bounds is None else np.asarray(prog.upper_bounds, dtype=float)

        # The parameter vector [p; 1] and where each Parameter sits in it.
        self._p = np.zeros(prog.total_param_size + 1)
        self._p[prog.param_id_to_col[_CONSTANT_ID]] = 1.0
        self._param_slices = [(prog.id_to_param[pid], slice(col, col + prog.param_id_to_size[pid]))
                              for pid, col in prog.param_id_to_col.items() if pid != _CONSTANT_ID]

        # [A b]: T_A [p; 1] gives the nonzeros column by column; the last column is b.
        prog.reduced_A.cache()
        self._T_A = sp.csr_array(prog.reduced_A.reduced_mat)
        rows, indptr, (m, _) = prog.reduced_A.problem_data_index
        cols = np.repeat(np.arange(indptr.size - 1), np.diff(indptr))
        in_A = cols < self.n
        self.m = m
        A_entries = np.flatnonzero(in_A)
        A_rows, A_ptr, A_perm = _csc_pattern(rows[in_A], cols[in_A], (m, self.n))
        self.A_pattern = (A_rows, A_ptr)
        self._A_order = A_entries[A_perm]
        self._b_entries, self._b_rows = np.flatnonzero(~in_A), rows[~in_A]

        if prog.P is None:
            self._T_P = None
            self.P_pattern = None
        else:
            prog.reduced_P.cache()
            self._T_P = sp.csr_array(prog.reduced_P.reduced_mat)
            P_rows, P_indptr, _ = prog.reduced_P.problem_data_index
            P_cols = np.repeat(np.arange(self.n), np.diff(P_indptr))
            P_rows_c, P_ptr, P_perm = _csc_pattern(P_rows, P_cols, (self.n, self.n))
            self.P_pattern = (P_rows_c, P_ptr)
            self._P_order = P_perm
        self._T_q = sp.csr_array(prog.q)

        self._chain, self._inverse, self._prog = chain, inverse, prog
        self._check_against(data)
        self._primal_maps, self._dual_maps = self._probe_maps()

    # ------------------------------------------------------------------ data
    def read_parameters(self) -> None:
        """Copy the Parameters' current values into the parameter vector."""
        for param, where in self._param_slices:
            value = param.value
            if value is None:
                raise CompilationError(f"Parameter {param.name()!r} has no value")
            self._p[where] = np.ravel(value, order="F")

    def form_values(self) -> tuple[np.ndarray | None, np.ndarray, np.ndarray, np.ndarray, float]:
        """The nonzeros of ``P`` and ``A`` (in :attr:`P_pattern`, :attr:`A_pattern` order), ``q``, ``b``, offset.

        From the parameter vector as last read by :meth:`read_parameters`.
        """
        Ab = self._T_A @ self._p
        # cvxpy stores A x + b in K with b the last column of [A b].
        A_values = Ab[self._A_order]
        b = np.zeros(self.m)
        b[self._b_rows] = Ab[self._b_entries]
        P_values = None if self._T_P is None else (self._T_P @ self._p)[self._P_order]
        qd = self._T_q @ self._p
        return P_values, qd[: self.n], A_values, b, float(qd[self.n])

    def form(self) -> ProgramData:
        """Read the Parameters and return the program's data as sparse matrices."""
        self.read_parameters()
        P_values, q, A_values, b, offset = self.form_values()
        P = None if P_values is None else sp.csc_array((P_values, *self.P_pattern), shape=(self.n, self.n))
        A = sp.csc_array((A_values, *self.A_pattern), shape=(self.m, self.n))
        return ProgramData(P=P, q=q, A=A, b=b, offset=offset)

    def _check_against(self, data: dict) -> None:
        """The data formed here equal cvxpy's own (a guard against a cvxpy change)."""
        self.read_parameters()
        P_values, q, A_values, b, offset = self.form_values()
        prog = self._prog
        if self._T_P is None:
            q_ref, d_ref, A_ref, b_ref = prog.apply_parameters()
        else:
            P_ref, q_ref, d_ref, A_ref, b_ref = prog.apply_parameters(quad_obj=True)
        A = sp.csc_array((A_values, *self.A_pattern), shape=(self.m, self.n))

        def close(X, Y) -> bool:
            diff, scale = abs(X - sp.csc_array(Y)), abs(X)
            return (diff.max() if diff.nnz else 0.0) <= 1e-12 * (1 + (scale.max() if scale.nnz else 0.0))

        ok = (np.allclose(q, q_ref) and np.isclose(offset, d_ref) and np.allclose(b, b_ref) and close(A, A_ref))
        if self._T_P is not None:
            P = sp.csc_array((P_values, *self.P_pattern), shape=(self.n, self.n))
            ok = ok and close(P, P_ref)
        if not ok:
            raise CompilationError("the data formed from cvxpy's tensors differ from cvxpy's own; use backend='cvxpy'")

    # ------------------------------------------------------------------ solution maps
    def _row_ordered_constraints(self) -> list:
        """The cone program's constraints in the order of their rows (zero cone first)."""
        cons = self._prog.constraints
        return [c for c in cons if type(c) is Zero] + [c for c in cons if type(c) is not Zero]

    def _invert(self, x: np.ndarray, z: np.ndarray) -> Solution:
        """Push ``(x, z)`` of the cone program through cvxpy's inversion, solver step excluded."""
        prog = self._prog
        dual = utilities.get_dual_values(z, utilities.extract_dual_value, self._row_ordered_constraints())
        solution = Solution(cp.OPTIMAL, 0.0, {prog.x.id: x}, dual, {})
        for reduction, inverse in reversed(list(zip(self._chain.reductions[:-1], self._inverse[:-1], strict=True))):
            solution = reduction.invert(solution, inverse)
        return solution

    def _probe_maps(self):
        """Index maps from the program's ``x`` and ``z`` to the Variables and Constraints.

        A probe solution whose entries are their own (1-based) indices goes through cvxpy's
        inversion; every value that comes out is then ``+-(index + 1)``.
        """
        solution = self._invert(np.arange(1.0, self.n + 1), np.arange(1.0, self.m + 1))

        def code(value, what):
            value = np.asarray(value, dtype=float)
            index = np.rint(np.abs(value))
            if not np.array_equal(index, np.abs(value)) or np.any(index < 1):
                raise CompilationError(f"cvxpy's inversion of {what} is not a selection; use backend='cvxpy'")
            return index.astype(np.int64) - 1, np.sign(value)

        primal = [(v, *code(solution.primal_vars[v.id], v.name())) for v in self.problem.variables()]
        dual = [(c, *code(solution.dual_vars[c.id], str(c))) for c in self.problem.constraints
                if c.id in solution.dual_vars]
        return primal, dual

    def write(self, x: np.ndarray, z: np.ndarray | None) -> None:
        """Write a solution of the cone program into the Variables and the dual values.

        Parameters
        ----------
        x : numpy.ndarray, shape (n,)
            The primal point.
        z : numpy.ndarray, shape (m,) or None
            The rows' multipliers in cvxpy's signs (None leaves the dual values as they are).
        """
        for var, index, sign in self._primal_maps:
            var.save_value(sign * x[index])
        if z is not None:
            for con, index, sign in self._dual_maps:
                con.save_dual_value(sign * z[index])

    def clear(self) -> None:
        """Set every Variable's value to None (no solution)."""
        for var, _, _ in self._primal_maps:
            var.save_value(None)
