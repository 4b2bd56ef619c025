"""A DPP cvxpy problem compiled once for Clarabel and re-solved by updating its data.

Why
---
``Problem.solve`` on a compiled DPP problem still re-applies the parameters through
scipy's sparse constructors, builds a new Clarabel solver and inverts cvxpy's reduction
chain at every call: 1-3 ms per solve for the N = 3 problems of this package, more than
Clarabel's own time (measured in ``benchmarks/bench_algorithms.py``). A receding-horizon
controller solves the same problem hundreds of times with new numbers only.

How
---
For a DPP problem cvxpy's compilation gives the solver data as an affine function of the
stacked parameter vector ``p``, with a sparsity pattern that does not depend on the
values: ``values(P) = T_P [p; 1]``, ``values([A b]) = T_A [p; 1]``, ``[q; d] = T_q [p; 1]``
(``cvxpy.reductions.dcp2cone.cone_matrix_stuffing.ParamConeProg``). This class

1. compiles once through ``Problem.get_problem_data`` and keeps the three tensors;
2. at every :meth:`solve`, reads the Parameters' values (so they stay the single source of
   truth: whoever sets ``param.value`` is heard), forms the data with three sparse
   products and hands the nonzeros to ``clarabel.DefaultSolver.update`` (the pattern is
   fixed, so nothing is re-allocated or re-ordered);
3. writes the primal solution into the cvxpy Variables and the multipliers into the
   Constraints' dual values, through index maps computed once by pushing a coded probe
   solution through cvxpy's own inversion (``SolvingChain.invert``): the mapping is
   cvxpy's, not a re-implementation of it.

What it is not
--------------
It is the same problem, not a hand-written copy: ``Problem.solve`` on the same Parameters
gives the same answer (tested to solver tolerance), and the problem keeps working with
``Problem.solve`` for any solver. The data are checked once against cvxpy's own at
construction. ``problem.status`` and ``problem.value`` are not written (cvxpy keeps them
private); :attr:`status` and :attr:`value` hold them.
"""

from __future__ import annotations

import time
import types

import clarabel
import cvxpy as cp
import numpy as np
import scipy.sparse as sp
from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import CLARABEL, dims_to_solver_cones

# cvxpy's column id for the constant 1 appended to the parameter vector
# (cvxpy.lin_ops.lin_op.CONSTANT_ID).
_CONSTANT_ID = -1

# Clarabel may update the data in place only without presolve (which removes rows) and with
# the structural zeros kept; this package's problems have no rows presolve would remove.
_UPDATE_SETTINGS = {"presolve_enable": False, "input_sparse_dropzeros": False}


def _csc_permutation(values_rows: np.ndarray, values_cols: np.ndarray, shape: tuple[int, int]):
    """Order in which entries given by (row, col) appear in the canonical CSC matrix."""
    coded = sp.csc_array((np.arange(1, values_rows.size + 1, dtype=float), (values_rows, values_cols)), shape=shape)
    coded.sum_duplicates()
    if coded.nnz != values_rows.size:
        raise RuntimeError("cvxpy's problem data has repeated entries; use backend='cvxpy'")
    return coded.indices.copy(), coded.indptr.copy(), coded.data.astype(np.int64) - 1


class ClarabelProgram:
    """One DPP problem compiled for Clarabel, re-solved by updating its data.

    Parameters
    ----------
    problem : cvxpy.Problem
        A DPP problem (``problem.is_dcp(dpp=True)``) whose objective and constraints use
        the Parameters to be changed between solves.
    solver_options : dict, optional
        Clarabel settings by name (as for ``Problem.solve(solver="CLARABEL", ...)``).

    Attributes
    ----------
    status : str or None
        cvxpy's status name of the last solve (``"optimal"``, ``"optimal_inaccurate"``,
        ``"infeasible"``, ``"solver_error"``, ...).
    value : float
        Objective value of the last solve (NaN without a solution).
    iterations : int
        Clarabel's iterations at the last solve.
    solve_time : float
        Clarabel's own time of the last solve, in seconds.
    call_time : float
        Wall time of the last solve spent inside Clarabel (data update and solve), in
        seconds; the rest of :meth:`solve` is this class's own overhead.
    """

    def __init__(self, problem: cp.Problem, solver_options: dict | None = None):
        if not problem.is_dcp(dpp=True):
            raise ValueError("problem: expected a DPP problem (problem.is_dcp(dpp=True))")
        self.problem = problem
        options = {**(solver_options or {}), **_UPDATE_SETTINGS}
        self._settings = CLARABEL.parse_solver_opts(False, options)
        data, chain, inverse = problem.get_problem_data(cp.CLARABEL, enforce_dpp=True, solver_opts=options)
        prog = data["param_prob"]
        self._chain, self._inverse = chain, inverse
        self._cones = dims_to_solver_cones(data["dims"])
        self._n = prog.x.size

        # The parameter vector [p; 1] and where each Parameter sits in it.
        self._p = np.zeros(prog.total_param_size + 1)
        self._p[prog.param_id_to_col[_CONSTANT_ID]] = 1.0
        self._param_slices = [(prog.id_to_param[pid], slice(col, col + prog.param_id_to_size[pid]))
                              for pid, col in prog.param_id_to_col.items() if pid != _CONSTANT_ID]
        self._read_parameters()

        # [A b]: T_A [p; 1] gives the nonzeros column by column; the last column is b.
        prog.reduced_A.cache()
        self._T_A = sp.csr_array(prog.reduced_A.reduced_mat)
        rows, indptr, (m, _) = prog.reduced_A.problem_data_index
        cols = np.repeat(np.arange(indptr.size - 1), np.diff(indptr))
        in_A = cols < self._n
        self._m = m
        self._A_entries = np.flatnonzero(in_A)
        A_rows, A_ptr, A_perm = _csc_permutation(rows[in_A], cols[in_A], (m, self._n))
        self._A_pattern = (A_rows, A_ptr)
        self._A_order = self._A_entries[A_perm]
        self._b_entries, self._b_rows = np.flatnonzero(~in_A), rows[~in_A]

        # P: only its upper triangle goes to Clarabel.
        if prog.P is None:
            self._T_P = None
            self._P_pattern = (np.zeros(0, dtype=np.int64), np.zeros(self._n + 1, dtype=np.int64))
        else:
            prog.reduced_P.cache()
            self._T_P = sp.csr_array(prog.reduced_P.reduced_mat)
            P_rows, P_indptr, _ = prog.reduced_P.problem_data_index
            P_cols = np.repeat(np.arange(self._n), np.diff(P_indptr))
            upper = np.flatnonzero(P_rows <= P_cols)
            P_rows_u, P_ptr_u, P_perm = _csc_permutation(P_rows[upper], P_cols[upper], (self._n, self._n))
            self._P_pattern = (P_rows_u, P_ptr_u)
            self._P_order = upper[P_perm]
        self._T_q = sp.csr_array(prog.q)

        self._check_against(data)
        self._primal_maps, self._dual_maps = self._probe_maps()
        self._solver = None
        self.status: str | None = None
        self.value = float("nan")
        self.iterations = 0
        self.solve_time = 0.0
        self.call_time = 0.0

    # ------------------------------------------------------------------ data
    def _read_parameters(self) -> None:
        for param, where in self._param_slices:
            value = param.value
            if value is None:
                raise ValueError(f"Parameter {param.name()!r} has no value")
            self._p[where] = np.ravel(value, order="F")

    def _data(self):
        """Clarabel's ``P`` (upper triangle, nonzeros), ``q``, ``A`` (nonzeros), ``b`` and the offset."""
        Ab = self._T_A @ self._p
        A_values = -Ab[self._A_order]  # cvxpy stores A x + b in K; Clarabel takes A x + s = b, s in K
        b = np.zeros(self._m)
        b[self._b_rows] = Ab[self._b_entries]
        P_values = np.zeros(0) if self._T_P is None else (self._T_P @ self._p)[self._P_order]
        qd = self._T_q @ self._p
        return P_values, qd[:self._n], A_values, b, float(qd[self._n])

    def _matrices(self, P_values, A_values):
        P = sp.csc_array((P_values, *self._P_pattern), shape=(self._n, self._n))
        A = sp.csc_array((A_values, *self._A_pattern), shape=(self._m, self._n))
        return P, A

    def _check_against(self, data: dict) -> None:
        """The data formed here equal cvxpy's own (a guard against a cvxpy change)."""
        P_values, q, A_values, b, _ = self._data()
        P, A = self._matrices(P_values, A_values)
        P_cvxpy = sp.triu(data[cp.settings.P]) if cp.settings.P in data else sp.csc_array((self._n, self._n))
        ok = (np.allclose(q, data[cp.settings.C]) and np.allclose(b, data[cp.settings.B])
              and abs(A - data[cp.settings.A]).max() <= 1e-12 * (1 + abs(A).max())
              and (P.nnz == 0 or abs(P - P_cvxpy).max() <= 1e-12 * (1 + abs(P).max())))
        if not ok:
            raise RuntimeError("ClarabelProgram: the data formed from cvxpy's tensors differ from cvxpy's own; "
                               "use backend='cvxpy'")

    # ------------------------------------------------------------------ solution maps
    def _probe_maps(self):
        """Index maps from Clarabel's ``x`` and ``z`` to the Variables and Constraints.

        A probe solution whose entries are their own (1-based) indices goes through
        cvxpy's inversion; every value that comes out is then ``+-(index + 1)``.
        """
        probe = types.SimpleNamespace(status="Solved", x=np.arange(1.0, self._n + 1), z=np.arange(1.0, self._m + 1),
                                      s=np.zeros(self._m), obj_val=0.0, solve_time=0.0, iterations=0)
        solution = self._chain.invert(probe, self._inverse)

        def code(value, what):
            value = np.asarray(value, dtype=float)
            index = np.rint(np.abs(value))
            if not np.array_equal(index, np.abs(value)) or np.any(index < 1):
                raise RuntimeError(f"ClarabelProgram: cvxpy's inversion of {what} is not a selection; "
                                   "use backend='cvxpy'")
            return index.astype(np.int64) - 1, np.sign(value)

        primal = [(v, *code(solution.primal_vars[v.id], v.name())) for v in self.problem.variables()]
        dual = [(c, *code(solution.dual_vars[c.id], str(c))) for c in self.problem.constraints
                if c.id in solution.dual_vars]
        return primal, dual

    # ------------------------------------------------------------------ solve
    def solve(self) -> str:
        """Solve with the Parameters' current values; return cvxpy's status name.

        On a status with a solution the Variables' values and the Constraints' dual values
        are written; otherwise the Variables' values are set to ``None``.
        """
        self._read_parameters()
        P_values, q, A_values, b, offset = self._data()
        start = time.perf_counter()
        if self._solver is None:
            P, A = self._matrices(P_values, A_values)
            self._solver = clarabel.DefaultSolver(P, q, A, b, self._cones, self._settings)
        else:
            self._solver.update(P=P_values, q=q, A=A_values, b=b)
        sol = self._solver.solve()
        self.call_time = time.perf_counter() - start
        self.status = CLARABEL.STATUS_MAP.get(str(sol.status), cp.SOLVER_ERROR)
        self.iterations, self.solve_time = int(sol.iterations), float(sol.solve_time)
        if self.status in cp.settings.SOLUTION_PRESENT:
            x, z = np.asarray(sol.x), np.asarray(sol.z)
            for var, index, sign in self._primal_maps:
                var.save_value(sign * x[index])
            for con, index, sign in self._dual_maps:
                con.save_dual_value(sign * z[index])
            self.value = float(sol.obj_val) + offset
        else:
            for var, _, _ in self._primal_maps:
                var.save_value(None)
            self.value = float("nan")
        return self.status
