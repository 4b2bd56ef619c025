"""PIQP (proximal interior point, QPs; sparse) driven in place (the interface: :mod:`.adapter`).

``A_z x = -b_z``, ``-A_n x <= b_n``, the solver's ``update``.
"""

from __future__ import annotations

import time

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from .adapter import InPlaceSolver, RawSolution, _check_settings_object, _csc_ptr, _upper_triangle


class PiqpInPlace(InPlaceSolver):
    """PIQP's sparse solver, set up once and updated at every solve.

    Parameters
    ----------
    compiled : CompiledProblem
        The problem compiled for this solver.
    options : dict or None, optional
        The solver's settings by name, over :attr:`defaults` (checked now).
    """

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
