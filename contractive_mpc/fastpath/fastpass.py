"""One pass on the fast path: the compiled pass data, DAQP on raw arrays, the cone checks, the cone solve.

A pass of problems (14), (17) and (22) around one linearization, on the condensed inputs
``y = du`` (:mod:`.passdata`):

1. one call of the compiled pass function (rollout, Jacobians, the QP over the input moves,
   the tube of (20), ``J0``, ``J0^Delta``), the terminal weight looked up at the rollout's
   terminal state (Sec. 5.1; a second call only when the guess of the last pass was another);
2. DAQP on the box QP ``min 1/2 y'Hy + f'y, lower <= y <= upper`` (the problem without its
   cones: the QP-first screening of ``backends/screening.py``, exact by the same argument);
3. numpy checks of (15) and (21) at the QP point in their cone form, to ``SCREEN_RTOL``;
4. where a cone is violated, the cone program on the condensed inputs
   (:func:`.conesolve.solve`), used when its KKT certificate holds; otherwise the caller's
   fallback (Clarabel on the whole problem).

The route that settled the pass is :attr:`PassSolution.path`: ``"qp"`` (the screening's QP
point), ``"sqp"`` (the certified cone solve), ``"socp"`` (the fallback, Clarabel).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import conesolve
from .passdata import PassData, PassFunction

#: DAQP's infinity.
_BIG = 1e30

#: Cone labels a pass can carry, by the problem class: (15) for problems (17) and (22), (21) for (22).
CONE_LABELS = ("(15)", "(21)")


@dataclass(frozen=True)
class PassSolution:
    """The answer of one pass (:meth:`FastPass.solve`).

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
    terminal_weight : callable
        ``terminal_weight(x_N) -> (P, L_P)``: the terminal weight at a predicted terminal
        state (``cost.TerminalWeights``).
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

    def __init__(self, model, horizon: int, L_Q, L_R, u_lower, u_upper, terminal_weight: Callable, *,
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
        self.terminal_weight = terminal_weight
        self.screen_rtol = float(screen_rtol)
        self.daqp_settings = {"primal_tol": conesolve.BOX_TOL, **(daqp_settings or {})}
        self.cone_iterations = int(cone_iterations)
        self._L_P = None
        n = self.horizon * self.nu
        self._no_rows = np.zeros((0, n))
        self._sense = np.zeros(n, dtype=np.int32)

    # ------------------------------------------------------------------ data
    def linearize(self, x, u, d, x_ref, u_ref) -> tuple[PassData, np.ndarray, np.ndarray]:
        """The pass's data along the rollout from ``x`` under ``u``, and the terminal weight ``(P, L_P)`` it used.

        The terminal weight depends on the rollout's terminal state (Sec. 5.1: at the
        equilibrium nearest it); the last pass's is the guess, and a second call is made only
        when the lookup gives another.
        """
        L_P = self._L_P
        if L_P is None:
            L_P = self.terminal_weight(x_ref[-1])[1]
        data = self.function(x, u, d, x_ref, u_ref, L_P)
        P, L_P_new = self.terminal_weight(data.x[-1])
        if L_P_new is not L_P:
            data = self.function(x, u, d, x_ref, u_ref, L_P_new)
        self._L_P = L_P_new
        return data, P, L_P_new

    def reset(self) -> None:
        """Forget the last terminal weight (the guess of the next pass)."""
        self._L_P = None

    def cone_data(self, data: PassData) -> conesolve.ConeData:
        """The cone program of a pass's data (:class:`.conesolve.ConeData`)."""
        return conesolve.ConeData(M=data.M, m=data.m, H=data.H, f=data.f, lower=data.lower, upper=data.upper,
                                  weights=data.weights, nx=self.nx)

    # ------------------------------------------------------------------ solve
    def solve(self, data: PassData, b15: float | None = None, b21: float | None = None,
              fallback: Callable[[PassData], PassSolution] | None = None) -> PassSolution:
        """Solve the pass's problem (module docstring, steps 2-4).

        Parameters
        ----------
        data : PassData
            From :meth:`linearize`.
        b15, b21 : float, optional
            Right-hand sides of (15) and (21) (``J <= b15``, ``J^Delta <= b21``); needed for the
            cones the problem class has.
        fallback : callable, optional
            ``fallback(data) -> PassSolution``: the whole problem by the cone solver, for a
            cone solve whose certificate fails. Without one such a pass is reported with status
            ``"solver_error"``.
        """
        import daqp

        if np.any(data.lower > data.upper):  # an empty box: infeasible as it stands (as DaqpCondensed says)
            return PassSolution("infeasible", None, "qp", float("nan"), float("nan"))
        y, _, exitflag, info = daqp.solve(data.H, data.f, self._no_rows, data.upper, data.lower, self._sense,
                                          **self.daqp_settings)
        if exitflag <= 0:
            return PassSolution("infeasible" if exitflag == -1 else "solver_error", None, "qp", float("nan"),
                                float("nan"), iterations=int(info["iterations"]))
        y = np.asarray(y, dtype=float)
        mu = np.asarray(info["lam"], dtype=float)
        iterations = int(info["iterations"])
        has15, has21 = "(15)" in self.cones, "(21)" in self.cones
        cone = self.cone_data(data)
        if has15 or has21:
            ok15, ok21 = conesolve.holds(cone, y, b15 if has15 else np.inf, b21 if has21 else None,
                                         self.screen_rtol)
        else:
            ok15 = ok21 = True
        if ok15 and ok21:
            v = conesolve.values(cone, y) if has21 else None
            r = data.M @ y + data.m
            return PassSolution("optimal", y.reshape(self.horizon, self.nu), "qp", float(r @ r),
                                v.J_delta if has21 else float("nan"), mu=mu, iterations=iterations)
        # Only the cones the class has: a missing one gets a bound no point reaches.
        big15 = b15 if has15 else _BIG
        big21 = b21 if has21 else _BIG
        sol = conesolve.solve(cone, big15, big21, y, max_iterations=self.cone_iterations,
                              daqp_settings=self.daqp_settings)
        if sol.certified:
            return PassSolution("optimal", sol.y.reshape(self.horizon, self.nu), "sqp", sol.value,
                                sol.J_delta if has21 else float("nan"), lam15=sol.lam15 if has15 else 0.0,
                                lam21=sol.lam21 if has21 else 0.0, mu=sol.mu, iterations=iterations + sol.iterations,
                                certificate=sol.residuals)
        if fallback is None:
            return PassSolution("solver_error", None, "sqp", float("nan"), float("nan"), certificate=sol.residuals)
        return fallback(data)


__all__ = ["CONE_LABELS", "FastPass", "PassSolution"]
