"""Plain NMPC by successive linearization: problem (14), Algorithm 1.

At every instant ``k`` the controller (:meth:`PlainNMPC.solve`)

1. forms the warm start ``u^0`` of (16) (:meth:`PlainNMPC.warm_start`);
2. linearizes the plant along the nonlinear prediction from ``x_k`` under ``u^0``
   (docs/design.md, decision 1), which gives the LTV model (9) with ``x~_{k|k} = 0``;
3. solves the convex problem (14) in the deviations ``dx, du`` from that trajectory, with the
   cost (12) measured from the maneuver's reference (:meth:`PlainNMPC.cost`,
   :meth:`PlainNMPC.constraint_groups`);
4. applies the first move of ``u^0 + du*``.

The decision variables are the deviations ``du_i = u_i - u^r_i`` and ``dx_i = x_i - x^r_i`` of
(10). With ``e_i = x^r_i - x_ref_i`` the cost (12) reads

    J = sum_i |L_Q (dx_i + e_i)|^2 + |L_R (du_i + g_i)|^2 + |L_P dx_N + L_P e_N|^2,

where ``L^T L`` factors each weight. ``L_P e_N`` is passed as its own Parameter so the problem
stays DPP (a Parameter times a Parameter is not).

The machinery (solvers, compilation, acceptance, duals, :meth:`~ConvexController.add_constraint`,
:meth:`~ConvexController.describe`) is :class:`~contractive_mpc.algorithms.base.ConvexController`'s.
"""

from __future__ import annotations

import time
import warnings

import cvxpy as cp
import numpy as np

from ..cost import quadratic_cost
from ..linearization import Linearization
from ..threads import single_blas_thread
from . import describe as _describe
from .base import ACTIVE_DUAL_TOL, ACTIVE_MARGIN_TOL, FEASIBILITY_TOL, WARM_STARTS, ConvexController, PassBounds, assign
from .extension import Prediction
from .result import SolveResult


class PlainNMPC(ConvexController):
    """Plain NMPC by successive linearization, problem (14), Algorithm 1.

    Parameters
    ----------
    model : DiscreteModel
        The discrete map used for prediction.
    Q, R : array_like
        The stage and input weights of the cost (12).
    horizon, terminal, solver, solver_options, qp_solver, qp_solver_options, backend, warm_start : optional
        As :class:`~contractive_mpc.algorithms.base.ConvexController` describes them (defaults
        ``horizon=3``, ``terminal="dare"``, ``solver="auto"``, ``qp_solver="auto"``,
        ``backend="auto"``, ``warm_start="paper"``), with the attributes.
    """

    name = "plain"
    #: The cone bounds of the class for the fast route of a pass (algorithms/fast.py); defined on each of the
    #: package's classes itself, so that a subclass of yours takes the cvxpy path.
    fast_cones = ()
    fast_max_horizon = 10  # the longest horizon at which the fast route was measured faster (docs/design.md)

    # ------------------------------------------------------------------ the problem (14)
    def cost(self) -> cp.Expression:
        """The cost (12) in the deviations, ``J = |cost_residual|^2`` (module docstring)."""
        N = self.horizon
        self.stage_terms = (cp.sum_squares((self.dx[:N] + self.e_x) @ self._L_Q.T)
                            + cp.sum_squares((self.du + self.e_u) @ self._L_R.T))
        self.terminal_term = cp.sum_squares(self.L_P @ self.dx[N] + self.L_P_e_N)
        # The same cost as one stacked residual r, J = |r|^2 (the cone form of (15) bounds |r|).
        self.cost_residual = cp.hstack([cp.vec((self.dx[:N] + self.e_x) @ self._L_Q.T, order="C"),
                                        cp.vec((self.du + self.e_u) @ self._L_R.T, order="C"),
                                        self.L_P @ self.dx[N] + self.L_P_e_N])
        J = self.stage_terms + self.terminal_term  # eq. (12)
        self.prediction = Prediction(x=self.x_lin + self.dx, u=self.u_lin + self.du, dx=self.dx, du=self.du,
                                     x_lin=self.x_lin, u_lin=self.u_lin, x_ref=self.x_ref, u_ref=self.u_ref,
                                     J=J, horizon=N)
        return J

    def constraint_groups(self) -> dict[str, list[cp.Constraint]]:
        """The constraints of (14), by label: initial state, the LTV model (9), the input box U."""
        N = self.horizon
        return {
            **super().constraint_groups(),
            "(14) initial state": [self.dx[0] == 0],  # x~_{k|k} = x_k - x^r_{k|k} = 0
            "(14) LTV model (9)": [self.dx[i + 1] == self.A[i] @ self.dx[i] + self.B[i] @ self.du[i] + self.c[i]
                                   for i in range(N)],
            "U": [self.du >= self.du_lower, self.du <= self.du_upper],
        }

    def warm_start(self, u_ref: np.ndarray) -> np.ndarray:
        """The initial solution ``u^0`` of (16).

        ``[u*_{k|k-1}, ..., u*_{k+N-2|k-1}, last]``: the previous optimal sequence shifted by
        one move, then the last move, which (16) writes ``0``. Under ``warm_start="paper"``
        it is 0 (rotor speeds 0: the linearization then has no thrust on the last stage,
        since the thrust column of ``B_u`` is ``2 b Omega``); under ``"hover"`` it is the
        reference input. At the first instant the reference input takes the place of the
        previous sequence (the last move is still the reading's).

        Parameters
        ----------
        u_ref : numpy.ndarray, shape (N, nu)
            The reference inputs over the horizon.

        Returns
        -------
        numpy.ndarray, shape (N, nu)
        """
        u0 = u_ref.copy()  # the last move is the reference input's (then the reading's, below)
        if self._previous is not None:
            u0[:-1] = self._previous[1:]
        if self.warm_start_reading == "paper":
            u0[-1] = 0.0
        return u0

    def solve(self, x, x_ref, u_ref, d) -> SolveResult:
        """One instant of Algorithm 1.

        Parameters
        ----------
        x : array_like, shape (nx,)
            Current state ``x_{k|k}``.
        x_ref : array_like, shape (N + 1, nx)
            Reference states over the horizon.
        u_ref : array_like, shape (N, nu)
            Reference inputs over the horizon.
        d : array_like, shape (N, nd)
            Disturbance estimate over the horizon (footnote 1).

        Returns
        -------
        SolveResult
            On an infeasible, inaccurate or failed solve the warm start ``u^0`` (feasible
            by Remark 3) with ``fallback=True`` and the solver's status.
        """
        start = time.perf_counter()
        x, x_ref, u_ref, d = self.check_inputs(x, x_ref, u_ref, d)
        with single_blas_thread():  # the step's small dense products gain nothing from BLAS threads
            u0 = self.warm_start(u_ref)  # Step 1
            lin = self.linearize(x, u0, d)  # Step 2
            bounds = self.bounds_at(lin, x_ref, u_ref)
            outcome = self.solve_pass(lin, x_ref, u_ref, bounds)  # Step 3
            result = self.conclude((outcome,), outcome if outcome.accepted else None, bounds, x=x, d=d,
                                   start=start)  # Step 4: u*_{k|k} is result.u0
        self.remember(result)
        return result

    # ------------------------------------------------------------------ Variables and Parameters
    def declare(self) -> None:
        """The decision ``dx, du`` of (10) and the Parameters every pass sets."""
        N, nx, nu = self.horizon, self.model.nx, self.model.nu
        zeros = np.zeros
        self._terminal_for: Linearization | None = None  # the linearization P was last looked up for
        self.dx = cp.Variable((N + 1, nx), name="dx")  # x~ of (10): deviation from the linearization trajectory
        self.du = cp.Variable((N, nu), name="du")  # u~ of (10)
        # A_{k+i|k}, B_{k+i|k} of (11), stacked in one Parameter each (one value update per
        # pass instead of N); A[i] and B[i] are slices of it.
        self.A_stack = cp.Parameter((N * nx, nx), name="A", value=zeros((N * nx, nx)))
        self.B_stack = cp.Parameter((N * nx, nu), name="B_u", value=zeros((N * nx, nu)))
        self.A = [self.A_stack[i * nx:(i + 1) * nx] for i in range(N)]
        self.B = [self.B_stack[i * nx:(i + 1) * nx] for i in range(N)]
        self.c = cp.Parameter((N, nx), name="c", value=zeros((N, nx)))  # affine residual (zero along a rollout)
        self.e_x = cp.Parameter((N, nx), name="e_x", value=zeros((N, nx)))  # x^r_i - x_ref_i, i < N
        self.e_u = cp.Parameter((N, nu), name="e_u", value=zeros((N, nu)))  # u^r_i - u_ref_i
        self.L_P = cp.Parameter((nx, nx), name="L_P", value=self._L_P)
        self.L_P_e_N = cp.Parameter(nx, name="L_P_e_N", value=zeros(nx))  # L_P (x^r_N - x_ref_N)
        self.du_lower = cp.Parameter((N, nu), name="du_lower", value=-np.ones((N, nu)))  # U - u^r
        self.du_upper = cp.Parameter((N, nu), name="du_upper", value=np.ones((N, nu)))
        # The trajectories themselves, for constraints of your own on the absolute states.
        self.x_lin = cp.Parameter((N + 1, nx), name="x_lin", value=zeros((N + 1, nx)))
        self.u_lin = cp.Parameter((N, nu), name="u_lin", value=zeros((N, nu)))
        self.x_ref = cp.Parameter((N + 1, nx), name="x_ref", value=zeros((N + 1, nx)))
        self.u_ref = cp.Parameter((N, nu), name="u_ref", value=zeros((N, nu)))

    def set_parameters(self, lin: Linearization, x_ref: np.ndarray, u_ref: np.ndarray, bounds: PassBounds) -> None:
        """Every Parameter of (14) from the linearization ``lin`` (the plain problem has no bounds to set).

        Parameters
        ----------
        lin : Linearization
            The linearization of the pass.
        x_ref : numpy.ndarray, shape (N + 1, nx)
            The reference states over the horizon.
        u_ref : numpy.ndarray, shape (N, nu)
            The reference inputs over the horizon.
        bounds : PassBounds
            The bounds of the pass (unused by (14); the subclasses' constraints read them).
        """
        N, nx = self.horizon, self.model.nx
        self._update_terminal(lin)
        # Always (not only when P changes): the fast route writes a pass's own P here later (FastRoute.flush).
        assign(self.L_P, self._L_P)
        assign(self.A_stack, lin.A.reshape(N * nx, nx))
        assign(self.B_stack, lin.B_u.reshape(N * nx, -1))
        assign(self.c, lin.residual)
        assign(self.e_x, lin.x[:N] - x_ref[:N])
        assign(self.e_u, lin.u - u_ref)
        assign(self.L_P_e_N, self._L_P @ (lin.x[N] - x_ref[N]))
        assign(self.du_lower, self.u_lower - lin.u)
        assign(self.du_upper, self.u_upper - lin.u)
        assign(self.x_lin, lin.x)
        assign(self.u_lin, lin.u)
        assign(self.x_ref, x_ref)
        assign(self.u_ref, u_ref)

    def _update_terminal(self, lin: Linearization) -> None:
        """Sec. 5.1: ``P`` is recomputed at each sampling instant (here: looked up, once per linearization)."""
        if self._terminal_for is lin:
            return
        P, L_P = self._terminal_weight(lin.x[-1])
        if P is not self.P:
            self.P, self._L_P = P, L_P
            # The Parameter itself, not through ``self.L_P``: that read would write the fast route's last pass,
            # in the middle of this update (the route writes it later with its own P, FastRoute.flush).
            assign(self.__dict__["L_P"], L_P)
        self._terminal_for = lin

    # ------------------------------------------------------------------ the cost in numpy
    def bounds_at(self, lin: Linearization, x_ref: np.ndarray, u_ref: np.ndarray) -> PassBounds:
        """The bound ``J0`` of (15) for a pass around ``lin``: the cost (12) of ``du = 0``.

        Parameters
        ----------
        lin : Linearization
            The linearization of the pass.
        x_ref : numpy.ndarray, shape (N + 1, nx)
            The reference states over the horizon.
        u_ref : numpy.ndarray, shape (N, nu)
            The reference inputs over the horizon.

        Returns
        -------
        PassBounds
        """
        route = self.fast_route()
        if route is not None:  # from the pass function's arrays (algorithms/fast.py)
            return PassBounds(J0=route.data(lin, x_ref, u_ref).J0)
        self._update_terminal(lin)
        return PassBounds(J0=self.nominal_cost(lin, x_ref, u_ref))

    def nominal_cost(self, lin: Linearization, x_ref: np.ndarray, u_ref: np.ndarray) -> float:
        """Cost (12) of the linearization trajectory itself (``du = 0``); ``J0(k)`` at ``u^0``.

        Parameters
        ----------
        lin : Linearization
            The linearization of the pass.
        x_ref : numpy.ndarray, shape (N + 1, nx)
            The reference states over the horizon.
        u_ref : numpy.ndarray, shape (N, nu)
            The reference inputs over the horizon.

        Returns
        -------
        float
        """
        return quadratic_cost(lin.x - x_ref, lin.u - u_ref, self.Q, self.R, self.P)

    def cost_residual_value(self) -> np.ndarray:
        """The numpy twin of ``cost_residual`` (``r``, ``J = |r|^2``) at the Variables' current values."""
        N = self.horizon
        dx, du = self.dx.value, self.du.value
        return np.concatenate([((dx[:N] + self.e_x.value) @ self._L_Q.T).ravel(),
                               ((du + self.e_u.value) @ self._L_R.T).ravel(),
                               self.L_P.value @ dx[N] + self.L_P_e_N.value])

    def cost_value(self) -> float:
        """The cost (12) at the Variables' current values, in numpy (``J.value`` without cvxpy's walk)."""
        N = self.horizon
        dx, du = self.dx.value, self.du.value
        stages = (dx[:N] + self.e_x.value) @ self._L_Q.T
        inputs = (du + self.e_u.value) @ self._L_R.T
        terminal = self.L_P.value @ dx[N] + self.L_P_e_N.value
        return float(np.sum(stages * stages) + np.sum(inputs * inputs) + terminal @ terminal)

    # ------------------------------------------------------------------ run state, reading
    def reset(self) -> None:
        """Forget everything a run leaves behind: warm start, solver state, terminal weight.

        A reset controller gives bit-identical results to a freshly built one.
        """
        super().reset()
        self._terminal_for = None
        self.P, self._L_P = self._P0
        assign(self.L_P, self._L_P)

    def equations(self) -> list[tuple[str, str, str]]:
        """``(label, LaTeX, text)`` of the cost (12) and the groups of (14) (see :mod:`.describe`)."""
        return _describe.plain_groups(self)


_MOVED = {"available_memory_mib": "base", "FixedAttribute": "base", "COMPILE_MEMORY_SHARE": "base",
          "DENSE_QP_LIMIT": "base", "SCREEN_RTOL": "backends"}


def __getattr__(name: str):
    """Names that moved to :mod:`.base` or :mod:`.backends`, kept working with a DeprecationWarning."""
    if name not in _MOVED:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    warnings.warn(f"contractive_mpc.algorithms.plain.{name} moved to contractive_mpc.algorithms.{_MOVED[name]}",
                  DeprecationWarning, stacklevel=2)
    return getattr(importlib.import_module(f"{__package__}.{_MOVED[name]}"), name)


__all__ = ["ACTIVE_DUAL_TOL", "ACTIVE_MARGIN_TOL", "FEASIBILITY_TOL", "WARM_STARTS", "PlainNMPC"]
