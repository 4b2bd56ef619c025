"""CLARABEL (interior point, cones) driven in place (the interface: :mod:`.adapter`).

``A_cl = -A``, ``b_cl = b`` (Clarabel takes ``A x + s = b``, ``s`` in ``K``), the upper triangle
of ``P``; presolve off so that ``DefaultSolver.update`` may change the numbers in place.
"""

from __future__ import annotations

import time

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from .adapter import InPlaceSolver, RawSolution, _check_settings_object, _upper_triangle
from .compiled import CompilationError

# Clarabel may update the data in place only without presolve (which removes rows) and with
# the structural zeros kept.
_CLARABEL_UPDATE = {"presolve_enable": False, "input_sparse_dropzeros": False}


class ClarabelInPlace(InPlaceSolver):
    """Clarabel's ``DefaultSolver``, its data updated with ``update`` at every solve.

    Parameters
    ----------
    compiled : CompiledProblem
        The problem compiled for this solver.
    options : dict or None, optional
        The solver's settings by name, over :attr:`defaults` (checked now).
    """

    name = "CLARABEL"
    # Clarabel's defaults (1e-8) declare "AlmostSolved" (cvxpy: optimal_inaccurate) on some steps
    # of the tube problem, whose residuals stall just above them; 1e-7 is still far below anything
    # the closed loop can feel. One step of iterative refinement instead of Clarabel's 10 is faster
    # with the same statuses; none at all is not acceptable. Measured: docs/design.md, "Facts measured".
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
        """Clarabel's ``P`` (upper triangle) and ``A`` as sparse matrices from their nonzeros.

        Parameters
        ----------
        P_values : numpy.ndarray
            The nonzeros of the upper triangle of ``P`` (:meth:`clarabel_data`).
        A_values : numpy.ndarray
            The nonzeros of ``-A`` (:meth:`clarabel_data`).

        Returns
        -------
        tuple of scipy.sparse.csc_array
        """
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
