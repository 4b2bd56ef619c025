"""DAQP (dense dual active set, QPs) driven in place on the whole QP (the interface: :mod:`.adapter`).

The rows as ``-b_z <= A_z x <= -b_z`` (equalities) and ``-A_n x <= b_n``; dense ``H`` and ``A``, a
``daqp.Model`` workspace reused. The default route condenses the QP first: :mod:`.condensing`.
"""

from __future__ import annotations

import time

import cvxpy as cp
import numpy as np

from ...errors import InvalidInputError
from .adapter import InPlaceSolver, RawSolution, _unknown_options

# DAQP exit flags (https://darnstrom.github.io/daqp/parameters), as cvxpy's interface maps them.
#: DAQP exit flags after which a warm-started solve is repeated once from a cold start: -2
#: (cycling) and -4 (iteration limit). With soft constraints (slacks with a linear penalty, a
#: singular cost in their directions) the working set carried over from the last solve can make
#: DAQP cycle on the whole QP, and a cold start then solves nearly all (measured: docs/design.md, decision 15;
#: tests/test_daqp_retry.py).
DAQP_RETRY_COLD = (-2, -4)

_DAQP_STATUS = {1: cp.OPTIMAL, 2: cp.OPTIMAL, -1: cp.INFEASIBLE, -6: cp.INFEASIBLE, -3: cp.UNBOUNDED,
                -4: cp.USER_LIMIT}


class DaqpInPlace(InPlaceSolver):
    """DAQP's ``Model`` workspace, set up once and updated at every solve (dense data).

    Parameters
    ----------
    compiled : CompiledProblem
        The problem compiled for this solver.
    options : dict or None, optional
        The solver's settings by name, over :attr:`defaults` (checked now).
    """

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
