"""One pass on the fast path: the compiled pass data, DAQP on raw arrays, the cone checks, the cone solve.

A pass of problems (14), (17) and (22) around one linearization, on the condensed inputs
``y = du`` (:mod:`.passdata`):

1. one call of the compiled pass function on the pass's linearization (the QP over the input
   moves, the tube of (20), ``J0``, ``J0^Delta``; :mod:`.passdata`);
2. the box QP ``min 1/2 y'Hy + f'y, lower <= y <= upper`` (the problem without its cones: the
   QP-first screening of ``backends/screening.py``, exact by the same argument): where the
   minimizer without the box, ``-H^{-1} f`` (the pass function's Cholesky solve), lies in the
   box it is the solution (zero multipliers; :data:`FREE_SOLVER`), otherwise DAQP solves it;
3. numpy checks of (15) and (21) at the QP point in their cone form, to ``SCREEN_RTOL``;
4. where a cone is violated, the cone program on the condensed inputs
   (:func:`.conesolve.solve`), used when its KKT certificate holds; otherwise the caller's
   fallback (Clarabel on the whole problem).

The route that settled the pass is :attr:`PassSolution.path`: ``"qp"`` (the screening's QP
point), ``"sqp"`` (the certified cone solve), ``"socp"`` (the fallback, Clarabel).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import conesolve
from .conefunction import ConeFunction, ValueFunction
from .passdata import PassData, PassFunction

#: DAQP's infinity.
_BIG = 1e30

#: The solver name of a pass settled by the QP's minimizer without its box (module docstring, step 2).
FREE_SOLVER = "CHOLESKY"

#: Cone labels a pass can carry, by the problem class: (15) for problems (17) and (22), (21) for (22).
CONE_LABELS = ("(15)", "(21)")

#: Longest horizon at which the cone solve evaluates its functions by the compiled cone function: one call
#: is 15 us at N = 3 against about 60 us for the numpy form, but the compiled form multiplies the blocks
#: M_i'M_i at every iterate in CasADi's sparse product (about 0.7 ms a call at N = 10 under load), where
#: numpy forms them once per cone solve (``conesolve.ConeFunctions``).
CONE_FUNCTION_MAX_HORIZON = 5


@dataclass(slots=True)
class PassSolution:
    """The answer of one pass (:meth:`FastPass.solve`); a record of slots (made at every pass: a frozen
    dataclass's ``__init__`` costs twice as much).

    Attributes
    ----------
    status : str
        cvxpy's status name (``"optimal"``, ``"infeasible"``, ...).
    du : numpy.ndarray or None, shape (N, nu)
        The input moves (None without a solution).
    path : str
        ``"qp"``, ``"sqp"`` or ``"socp"`` (module docstring).
    J, J_delta : float
        Cost (12) and worst-case cost (21) at the solution (NaN without one; ``J_delta`` NaN
        without (21)).
    lam15, lam21 : float
        Multipliers of (15) and (21) in the paper's form ``J <= b`` (0 on the QP path).
    mu : numpy.ndarray or None, shape (N nu,)
        Multipliers of the input box on ``y``, DAQP's sign (positive at an upper bound).
    iterations : int
        Solver iterations (DAQP's, plus the sequential QP's).
    certificate : dict or None
        The KKT residuals of the cone solve (:func:`.conesolve.kkt_residuals`), when one ran.
    x : numpy.ndarray or None, shape (N + 1, nx)
        The prediction of the LTV model (9) under ``du`` (``x^r + S du``), where the box QP's point
        settled the pass (the caller forms it otherwise).
    solver : str
        What settled the box QP: ``"DAQP"``, or :data:`FREE_SOLVER` (its minimizer without the
        box lay inside the box); on the ``"sqp"`` path the cone solve's subproblems are DAQP's.
    """

    status: str
    du: np.ndarray | None
    path: str
    J: float
    J_delta: float
    lam15: float = 0.0
    lam21: float = 0.0
    mu: np.ndarray | None = None
    iterations: int = 0
    certificate: dict | None = None
    x: np.ndarray | None = None
    solver: str = "DAQP"


class FastPass:
    """The data and the solve of one pass on the fast path (module docstring).

    Parameters
    ----------
    model : DiscreteModel
    horizon : int
    L_Q, L_R : numpy.ndarray
        Factors of the weights of (12).
    u_lower, u_upper : numpy.ndarray
        The input box U.
    cones : sequence of str
        The cone constraints of the problem class, from :data:`CONE_LABELS`.
    remainder_M : numpy.ndarray, optional
        ``RemainderBound.M`` for the tube of (20) (needed with (21)).
    wind_bound : float, optional
        ``b`` of (19).
    compiled : {"auto", True, False}, optional
        As for :class:`DiscreteModel`.
    screen_rtol : float, optional
        Relative tolerance of the cone checks at the QP point (``backends.SCREEN_RTOL``).
    daqp_settings : dict, optional
        DAQP's settings (the package's ``primal_tol`` 1e-9 by default).
    cone_iterations : int, optional
        Iterations of the cone solve at most (:data:`.conesolve.MAX_ITERATIONS`).
    """

    def __init__(self, model, horizon: int, L_Q, L_R, u_lower, u_upper, *,
                 cones=(), remainder_M=None, wind_bound: float = 0.0, compiled="auto", screen_rtol: float = 1e-9,
                 daqp_settings: dict | None = None, cone_iterations: int = conesolve.MAX_ITERATIONS):
        unknown = [c for c in cones if c not in CONE_LABELS]
        if unknown:
            from ..errors import InvalidInputError

            raise InvalidInputError(f"cones: expected labels among {CONE_LABELS}, got {unknown}")
        self.horizon, self.nx, self.nu = int(horizon), model.nx, model.nu
        self.cones = tuple(cones)
        self.function = PassFunction(model, horizon, L_Q, L_R, u_lower, u_upper, remainder_M=remainder_M,
                                     wind_bound=wind_bound, compiled=compiled)
        compiled_cones = cones and self.horizon <= CONE_FUNCTION_MAX_HORIZON
        self.evaluate = (ConeFunction(self.horizon, model.nx, model.nu, model.nd, compiled,
                                      data_nonzero=self.function.nonzero_out) if compiled_cones else None)
        self.values = ValueFunction(self.horizon, model.nx, model.nu, model.nd, compiled,
                                    data_nonzero=self.function.nonzero_out)
        import daqp  # here, not at the package's import (the cvxpy path does not need it)

        self._daqp_solve = daqp.solve
        self._has15, self._has21 = "(15)" in self.cones, "(21)" in self.cones
        self.screen_rtol = float(screen_rtol)
        self.daqp_settings = {"primal_tol": conesolve.BOX_TOL, **(daqp_settings or {})}
        self.cone_iterations = int(cone_iterations)
        n = self.horizon * self.nu
        # The box on y is U - u at every pass: empty exactly when U is (rounding is monotone).
        self._empty_box = bool(np.any(np.asarray(u_lower) > np.asarray(u_upper)))
        self._no_rows = np.zeros((0, n))
        self._sense = np.zeros(n, dtype=np.int32)

    # ------------------------------------------------------------------ data
    def data(self, lin, x_ref, u_ref, L_P) -> PassData:
        """The pass's data around a linearization (a rollout) with the terminal weight's factor ``L_P``.

        Parameters
        ----------
        lin : Linearization
        x_ref : numpy.ndarray, shape (N + 1, nx)
        u_ref : numpy.ndarray, shape (N, nu)
        L_P : numpy.ndarray, shape (nx, nx)

        Returns
        -------
        PassData
        """
        return self.function(lin, x_ref, u_ref, L_P)

    def cone_data(self, data: PassData) -> conesolve.ConeData:
        """The cone program of a pass's data.

        Parameters
        ----------
        data : PassData

        Returns
        -------
        conesolve.ConeData
        """
        return conesolve.ConeData(M=data.M, m=data.m, H=data.H, f=data.f, lower=data.lower, upper=data.upper,
                                  weights=data.weights, nx=self.nx)

    # ------------------------------------------------------------------ solve
    def solve(self, data: PassData, b15: float | None = None, b21: float | None = None,
              fallback: Callable[[PassData], PassSolution] | None = None) -> PassSolution:
        """Solve the pass's problem (module docstring, steps 2-4).

        Parameters
        ----------
        data : PassData
            From :meth:`data`.
        b15, b21 : float, optional
            Right-hand sides of (15) and (21) (``J <= b15``, ``J^Delta <= b21``); needed for the
            cones the problem class has.
        fallback : callable, optional
            ``fallback(data) -> PassSolution``: the whole problem by the cone solver, for a
            cone solve whose certificate fails. Without one such a pass is reported with status
            ``"solver_error"``.

        Returns
        -------
        PassSolution
            A solver that raises gives status ``"solver_error: ..."`` and no solution (the caller falls back).
        """
        try:
            return self._solve(data, b15, b21, fallback)
        except (KeyboardInterrupt, SystemExit):
            raise
        except Exception as exc:  # a solver that raises costs this pass only (the caller falls back, Remark 3)
            status = f"solver_error: {type(exc).__name__}: {exc}".splitlines()[0][:200]
            return PassSolution(status, None, "qp", float("nan"), float("nan"))

    def _solve(self, data, b15, b21, fallback) -> PassSolution:
        if self._empty_box:  # infeasible as it stands (as DaqpCondensed says)
            return PassSolution("infeasible", None, "qp", float("nan"), float("nan"))
        if data.free_margin >= 0.0:
            # The minimizer without the box lies in it (the pass function's Cholesky solve): the box QP's KKT
            # conditions hold there with zero multipliers, so it is the QP's solution, without a QP solver.
            y, mu, iterations, solver = data.y_free.copy(), np.zeros(self.horizon * self.nu), 0, FREE_SOLVER
        else:
            y, _, exitflag, info = self._daqp_solve(data.H, data.f, self._no_rows, data.upper, data.lower,
                                                    self._sense, **self.daqp_settings)
            if exitflag <= 0:
                return PassSolution("infeasible" if exitflag == -1 else "solver_error", None, "qp", float("nan"),
                                    float("nan"), iterations=int(info["iterations"]))
            mu, iterations, solver = info["lam"], int(info["iterations"]), "DAQP"
        # J and J^Delta at the QP point, one compiled call (the cone function also forms the Lagrangian's
        # Hessian, which only the cone solve needs).
        J, J_delta, x = self.values(data.flat, y, data.lin.x)
        has15, has21 = self._has15, self._has21
        rtol = 1.0 + self.screen_rtol
        # (15), (21) in their cone form |r| <= sqrt(b), as the screening checks them (backends/screening.py).
        ok15 = not has15 or math.sqrt(J) <= math.sqrt(b15) * rtol
        if ok15 and (not has21 or math.sqrt(J_delta) <= math.sqrt(b21) * rtol):
            return PassSolution("optimal", y.reshape(self.horizon, self.nu), "qp", J,
                                J_delta if has21 else float("nan"), mu=mu, iterations=iterations, x=x, solver=solver)
        cone = self.cone_data(data)
        # Only the cones the class has: a missing one gets a bound no point reaches.
        b15, b21 = (b15 if has15 else _BIG), (b21 if has21 else _BIG)
        evaluate = None  # numpy's (conesolve.numpy_evaluator), with the blocks' products formed once
        if self.evaluate is not None:
            self.evaluate.bind(data.flat)
            evaluate = conesolve.compiled_evaluator(self.evaluate, b15, b21)
        sol = conesolve.solve(cone, b15, b21, y, evaluate=evaluate, max_iterations=self.cone_iterations,
                              daqp_settings=self.daqp_settings)
        if sol.certified:
            return PassSolution("optimal", sol.y.reshape(self.horizon, self.nu), "sqp", sol.value,
                                sol.J_delta if has21 else float("nan"), lam15=sol.lam15 if has15 else 0.0,
                                lam21=sol.lam21 if has21 else 0.0, mu=sol.mu, iterations=iterations + sol.iterations,
                                certificate=sol.residuals)
        if fallback is None:
            return PassSolution("solver_error", None, "sqp", float("nan"), float("nan"), certificate=sol.residuals)
        return fallback(data)


__all__ = ["CONE_FUNCTION_MAX_HORIZON", "CONE_LABELS", "FREE_SOLVER", "FastPass", "PassSolution"]
