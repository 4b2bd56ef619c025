"""Plain NMPC by successive linearization: problem (14), Algorithm 1.

At every instant ``k`` the controller

1. forms the warm start ``u^0`` of (16): the previous optimal sequence shifted by one
   move, its last move the reference input (hover);
2. linearizes the plant along the nonlinear prediction from ``x_k`` under ``u^0``
   (docs/design.md, decision 1), which gives the LTV model (9) with ``x~_{k|k} = 0``;
3. solves the convex problem (14) in the deviations ``dx, du`` from that trajectory,
   with the cost (12) measured from the maneuver's reference;
4. applies the first move of ``u^0 + du*``.

The decision variables are the deviations ``du_i = u_i - u^r_i`` and
``dx_i = x_i - x^r_i`` of (10). With ``e_i = x^r_i - x_ref_i`` the cost (12) reads

    J = sum_i |L_Q (dx_i + e_i)|^2 + |L_R (du_i + g_i)|^2 + |L_P dx_N + L_P e_N|^2,

where ``L^T L`` factors each weight. ``L_P e_N`` is passed as its own Parameter so the
problem stays DPP (a Parameter times a Parameter is not).
"""

from __future__ import annotations

import time
import warnings

import cvxpy as cp
import numpy as np

from ..cost import TerminalWeights, quadratic_cost, weight_factor
from ..discretization import DiscreteModel
from ..errors import InvalidInputError, NonFinitePredictionError, SolverNotSupportedError
from ..linearization import Linearization, linearize_rollout
from ..validation import as_array, positive_int, weight_matrix
from .clarabel_program import ClarabelProgram
from .result import SolveResult

SOLVERS = ("CLARABEL", "SCS", "OSQP")
CONE_SOLVERS = ("CLARABEL", "SCS")
#: How a solve reaches the solver: "direct" updates a compiled Clarabel problem in place
#: (:class:`~contractive_mpc.algorithms.clarabel_program.ClarabelProgram`), "cvxpy" calls
#: ``Problem.solve``; "auto" is "direct" for CLARABEL and "cvxpy" for the others.
BACKENDS = ("auto", "direct", "cvxpy")

# Clarabel's defaults (1e-8) declare "AlmostSolved" (cvxpy: optimal_inaccurate) on about
# 1 % of the Sec. 5.2 steps of the tube problem, whose residuals stall near 5e-8: measured
# on this package. 1e-7 is still far below anything the closed loop can feel.
DEFAULT_SOLVER_OPTIONS = {
    "CLARABEL": {"tol_gap_abs": 1e-7, "tol_gap_rel": 1e-7, "tol_feas": 1e-7},
    "SCS": {},
    "OSQP": {},
}

# Constraint violation (in the constraint's own units, relative to 1 + |rhs|) below which an
# "optimal_inaccurate" solution is verified feasible and applied; see PlainNMPC._accept.
FEASIBILITY_TOL = 1e-6

# A dual value above this (the multiplier is dimensionless for (15) and (21)) marks a
# constraint active; interior-point solvers return about 1e-9 for inactive ones.
ACTIVE_DUAL_TOL = 1e-5


def assign(parameter: cp.Parameter, value) -> None:
    """Set a Parameter's value without cvxpy's validation.

    ``parameter.value = ...`` checks shape, sign and finiteness at about 60 microseconds a
    call, eight to eleven calls a solve. The values set here are computed by the package
    from validated inputs, with the Parameter's shape, and the linearization is checked
    finite once (``PlainNMPC._set_linearization``), so the check would only repeat.
    """
    parameter.save_value(np.asarray(value, dtype=float).reshape(parameter.shape))


class PlainNMPC:
    """Plain NMPC by successive linearization, problem (14).

    Parameters
    ----------
    model : DiscreteModel
        The discrete map used for prediction.
    Q : array_like, shape (nx, nx) or (nx,)
        Stage weight of (12) (symmetric positive semidefinite; a vector is a diagonal).
    R : array_like, shape (nu, nu) or (nu,)
        Input weight of (12) (symmetric positive definite).
    horizon : int, optional
        Prediction horizon N (3 as in Sec. 5).
    terminal : {"dare", "lyapunov"} or array_like, optional
        Terminal weight ``P`` of (12). A method name computes it with
        :func:`~contractive_mpc.cost.terminal_weight` at every sampling instant, as
        Sec. 5.1 says, at the equilibrium nearest the predicted terminal state
        (:meth:`Model.equilibrium_near`; hover at the predicted heading for the
        quadcopter), cached per equilibrium. A matrix fixes it. The Lyapunov equation
        (13) has no solution at hover (see :mod:`contractive_mpc.cost`).
    solver : {"CLARABEL", "SCS", "OSQP"}, optional
        The solver, by name. OSQP takes quadratic programs only.
    solver_options : dict, optional
        Solver settings by name, over the package's defaults (``DEFAULT_SOLVER_OPTIONS``).
    backend : {"auto", "direct", "cvxpy"}, optional
        "direct" (CLARABEL only) compiles the problem once and updates Clarabel's data in
        place at every solve (:class:`~contractive_mpc.algorithms.clarabel_program.ClarabelProgram`,
        the same problem and solution, a third of the time at N = 3); "cvxpy" calls
        ``problem.solve`` every time. "auto": "direct" for CLARABEL, else "cvxpy".

    Attributes
    ----------
    problem : cvxpy.Problem
        The problem, built once; every step updates its Parameters. After a solve its
        variables and dual values hold the solution on either backend; ``problem.status``
        and ``problem.value`` are cvxpy's own and are set by ``backend="cvxpy"`` only (the
        :class:`SolveResult` carries both).
    constraints : dict of str to list of cvxpy.Constraint
        The constraints grouped by the paper's equation numbers.
    """

    name = "plain"
    #: Whether the problem has second-order cone constraints (then OSQP cannot take it).
    needs_cone = False

    def __init__(self, model: DiscreteModel, Q, R, *, horizon: int = 3, terminal="dare",
                 solver: str = "CLARABEL", solver_options: dict | None = None, backend: str = "auto"):
        if not isinstance(model, DiscreteModel):
            raise InvalidInputError(f"model: expected a DiscreteModel, got {type(model).__name__}")
        self.model = model
        self.horizon = positive_int("horizon", horizon)
        nx, nu = model.nx, model.nu
        self.Q = weight_matrix("Q", Q, nx, definite=False)
        self.R = weight_matrix("R", R, nu, definite=True)
        self._terminal_weight = TerminalWeights(model, self.Q, self.R, terminal)
        self.P, self._L_P = self._terminal_weight(model.model.equilibrium_state())
        self.solver = self._check_solver(solver)
        self.solver_options = {**DEFAULT_SOLVER_OPTIONS[self.solver], **(solver_options or {})}
        self.backend = self._check_backend(backend)
        self._program: ClarabelProgram | None = None  # compiled at the first direct solve
        self.u_lower = np.asarray(model.model.input_lower, dtype=float)
        self.u_upper = np.asarray(model.model.input_upper, dtype=float)
        self._L_Q, self._L_R = weight_factor(self.Q), weight_factor(self.R)
        self._build()
        self._previous: np.ndarray | None = None

    # ------------------------------------------------------------------ set-up
    def _check_solver(self, solver: str) -> str:
        name = str(solver).upper()
        if name not in SOLVERS:
            raise SolverNotSupportedError(f"solver: expected one of {SOLVERS}, got {solver!r}")
        if self.needs_cone and name not in CONE_SOLVERS:
            raise SolverNotSupportedError(
                f"solver: {name} solves quadratic programs only; {type(self).__name__} has second-order cone "
                f"constraints ((15) J <= J0 is a convex quadratic constraint). Use one of {CONE_SOLVERS}."
            )
        return name

    def _check_backend(self, backend: str) -> str:
        if backend not in BACKENDS:
            raise InvalidInputError(f"backend: expected one of {BACKENDS}, got {backend!r}")
        if backend == "auto":
            return "direct" if self.solver == "CLARABEL" else "cvxpy"
        if backend == "direct" and self.solver != "CLARABEL":
            raise SolverNotSupportedError(f"backend: 'direct' drives CLARABEL only, got solver {self.solver!r}; "
                                          "use backend='cvxpy'")
        return backend

    def _build(self) -> None:
        N, nx, nu = self.horizon, self.model.nx, self.model.nu
        self.dx = cp.Variable((N + 1, nx), name="dx")  # x~ of (10): deviation from the linearization trajectory
        self.du = cp.Variable((N, nu), name="du")  # u~ of (10)
        # A_{k+i|k}, B_{k+i|k} of (11), stacked in one Parameter each (one value update per
        # step instead of N); A[i] and B[i] are slices of it.
        self.A_stack = cp.Parameter((N * nx, nx), name="A")
        self.B_stack = cp.Parameter((N * nx, nu), name="B_u")
        self.A = [self.A_stack[i * nx:(i + 1) * nx] for i in range(N)]
        self.B = [self.B_stack[i * nx:(i + 1) * nx] for i in range(N)]
        self.c = cp.Parameter((N, nx), name="c")  # affine residual of the linearization (zero along a rollout)
        self.e_x = cp.Parameter((N, nx), name="e_x")  # x^r_i - x_ref_i, i < N
        self.e_u = cp.Parameter((N, nu), name="e_u")  # u^r_i - u_ref_i
        self.L_P = cp.Parameter((nx, nx), name="L_P", value=self._L_P)
        self.L_P_e_N = cp.Parameter(nx, name="L_P_e_N")  # L_P (x^r_N - x_ref_N)
        self.du_lower = cp.Parameter((N, nu), name="du_lower")  # U - u^r
        self.du_upper = cp.Parameter((N, nu), name="du_upper")

        self.stage_terms = (cp.sum_squares((self.dx[:N] + self.e_x) @ self._L_Q.T)
                            + cp.sum_squares((self.du + self.e_u) @ self._L_R.T))
        self.terminal_term = cp.sum_squares(self.L_P @ self.dx[N] + self.L_P_e_N)
        self.J = self.stage_terms + self.terminal_term  # eq. (12)
        # The same cost as one stacked residual, J = |cost_residual|^2 (for the cone form of (15)).
        self.cost_residual = cp.hstack([cp.vec((self.dx[:N] + self.e_x) @ self._L_Q.T, order="C"),
                                        cp.vec((self.du + self.e_u) @ self._L_R.T, order="C"),
                                        self.L_P @ self.dx[N] + self.L_P_e_N])

        self.constraints: dict[str, list[cp.Constraint]] = {
            "(14) initial state": [self.dx[0] == 0],  # x~_{k|k} = x_k - x^r_{k|k} = 0
            "(14) LTV model (9)": [self.dx[i + 1] == self.A[i] @ self.dx[i] + self.B[i] @ self.du[i] + self.c[i]
                                   for i in range(N)],
            "U": [self.du >= self.du_lower, self.du <= self.du_upper],
        }
        self.constraints.update(self._extra_constraints())
        for label, group in self.constraints.items():
            for con in group:
                con.set_label(label)
        self.problem = cp.Problem(cp.Minimize(self.J), [c for group in self.constraints.values() for c in group])
        if not self.problem.is_dcp(dpp=True):  # a defect of the class, not of the input
            raise RuntimeError(f"{type(self).__name__}: the problem is not DPP; cvxpy would recompile it every step")

    def _extra_constraints(self) -> dict[str, list[cp.Constraint]]:
        """Constraints a subclass adds to (14); none for the plain problem."""
        return {}

    # ------------------------------------------------------------------ per step
    def reset(self) -> None:
        """Forget the previous optimal sequence (the next warm start is the reference input)."""
        self._previous = None

    def warm_start(self, u_ref: np.ndarray) -> np.ndarray:
        """The initial solution ``u^0`` of (16).

        The previous optimal sequence shifted by one move, with the reference input
        (hover, the paper's ``0`` in deviation) as its last move; the reference input
        over the whole horizon at the first instant.
        """
        if self._previous is None:
            return u_ref.copy()
        return np.vstack([self._previous[1:], u_ref[-1:]])

    def _set_linearization(self, lin: Linearization, x_ref: np.ndarray, u_ref: np.ndarray) -> None:
        N, nx = self.horizon, self.model.nx
        if not (np.all(np.isfinite(lin.x)) and np.all(np.isfinite(lin.A)) and np.all(np.isfinite(lin.B_u))):
            raise NonFinitePredictionError(
                "the nonlinear prediction from x_k under the warm start u^0 (16) is not finite: the model "
                f"diverges within the horizon (N = {N}); the state or the inputs are outside the model's range")
        self._update_terminal(lin)
        assign(self.A_stack, lin.A.reshape(N * nx, nx))
        assign(self.B_stack, lin.B_u.reshape(N * nx, -1))
        assign(self.c, lin.residual)
        assign(self.e_x, lin.x[:N] - x_ref[:N])
        assign(self.e_u, lin.u - u_ref)
        assign(self.L_P_e_N, self._L_P @ (lin.x[N] - x_ref[N]))
        assign(self.du_lower, self.u_lower - lin.u)
        assign(self.du_upper, self.u_upper - lin.u)

    def _update_terminal(self, lin: Linearization) -> None:
        """Sec. 5.1: ``P`` is recomputed at each sampling instant (here: looked up)."""
        P, L_P = self._terminal_weight(lin.x[-1])
        if P is not self.P:
            self.P, self._L_P = P, L_P
            assign(self.L_P, L_P)

    def nominal_cost(self, lin: Linearization, x_ref: np.ndarray, u_ref: np.ndarray) -> float:
        """Cost (12) of the linearization trajectory itself (``du = 0``); ``J0(k)`` at ``u^0``."""
        return quadratic_cost(lin.x - x_ref, lin.u - u_ref, self.Q, self.R, self.P)

    def _prepare(self, lin: Linearization, x_ref: np.ndarray, u_ref: np.ndarray, bounds: dict) -> dict:
        """Set every Parameter for one solve; return what the result needs besides ``J``.

        ``bounds`` carries the right-hand sides of the contractive constraints, fixed
        for the time instant (``J0``, ``J0_delta``); the plain problem has none.
        """
        self._set_linearization(lin, x_ref, u_ref)
        return {}

    def _instant_bounds(self, lin: Linearization, x_ref: np.ndarray, u_ref: np.ndarray) -> dict:
        """Bounds of the contractive constraints at this instant, from the warm start."""
        self._update_terminal(lin)
        return {"J0": self.nominal_cost(lin, x_ref, u_ref)}

    def _optimize(self) -> str:
        """Solve the problem with the current Parameter values; return cvxpy's status name."""
        if self.backend == "direct":
            if self._program is None:  # compiled once, after the Parameters have values
                self._program = ClarabelProgram(self.problem, self.solver_options)
            try:
                status = self._program.solve()
            except (KeyboardInterrupt, SystemExit):
                raise
            except BaseException as exc:  # a Rust panic arrives as a BaseException
                return f"solver_error: {type(exc).__name__}: {exc}".splitlines()[0][:200]
            self._objective = self._program.value
            return status
        try:
            with warnings.catch_warnings():
                # "Solution may be inaccurate": the status says it, and _accept decides.
                warnings.simplefilter("ignore", UserWarning)
                # The solver is fixed per controller, so cvxpy compiles this problem for it once.
                self.problem.solve(solver=self.solver, enforce_dpp=True, **self.solver_options)
        except cp.SolverError as exc:
            return f"solver_error: {exc}".splitlines()[0][:200]
        self._objective = self.problem.value
        return str(self.problem.status)

    def _bound_roots(self) -> dict[str, cp.Parameter]:
        """Constraints written as ``|r| <= sqrt(bound)``, with the Parameter holding the root.

        None for the plain problem; (15) and (21) in the subclasses.
        """
        return {}

    def active_constraints(self) -> tuple[str, ...]:
        """Labels of (15), (21) and U when their multiplier is positive at the last solve."""
        out = []
        for label in ("(15)", "(21)", "U"):
            if label in self.constraints:
                dual = self.dual(label)
                if dual is not None and float(np.max(dual)) > ACTIVE_DUAL_TOL:
                    out.append(label)
        return tuple(out)

    def _solve_linearized(self, lin, x_ref, u_ref, bounds) -> tuple[str, dict]:
        """Solve the convex problem once around ``lin``; return its status and outcome."""
        extra = self._prepare(lin, x_ref, u_ref, bounds)
        status = self._optimize()
        if not self._accept(status):
            return status, extra
        extra.update(u=lin.u + self.du.value, x=lin.x + self.dx.value, J=float(self._objective),
                     active=self.active_constraints())
        return status, extra

    def _accept(self, status: str) -> bool:
        """Whether the last solve gives a point to apply.

        ``optimal`` always. ``optimal_inaccurate`` (Clarabel's "AlmostSolved": the reduced
        tolerances, 5e-5, were met but not ours) only when every constraint of the problem,
        (15) and (21) included, is verified to hold within ``FEASIBILITY_TOL``: such a point
        is a feasible input sequence, better in cost than the warm start, so falling back
        would only throw it away. Anything else falls back (Remark 3). The status is kept
        in the result either way.
        """
        if status == cp.OPTIMAL:
            return True
        if status != cp.OPTIMAL_INACCURATE or self.du.value is None:
            return False
        for group in self.constraints.values():
            for con in group:
                rhs = con.args[-1].value  # J0, J0_delta, a bound or 0: the scale of the constraint
                scale = 1.0 + (float(np.max(np.abs(rhs))) if rhs is not None else 0.0)
                if float(np.max(con.violation())) > FEASIBILITY_TOL * scale:
                    return False
        return True

    def _check_step_inputs(self, x, x_ref, u_ref, d):
        N, nx, nu, nd = self.horizon, self.model.nx, self.model.nu, self.model.nd
        return (as_array("x", x, (nx,)), as_array("x_ref", x_ref, (N + 1, nx)), as_array("u_ref", u_ref, (N, nu)),
                as_array("d", d, (N, nd)))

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
        x, x_ref, u_ref, d = self._check_step_inputs(x, x_ref, u_ref, d)
        u0 = self.warm_start(u_ref)
        lin = linearize_rollout(self.model, x, u0, d)  # Step 1-2
        bounds = self._instant_bounds(lin, x_ref, u_ref)
        status, out = self._solve_linearized(lin, x_ref, u_ref, bounds)  # Step 3
        result = self._result(status, out, lin, bounds, start)
        self._previous = result.u
        return result

    def _result(self, status, out, lin, bounds, start, **fields) -> SolveResult:
        tube = {k: out[k] for k in ("tube_lower", "tube_upper", "J_delta") if k in out}
        if "u" in out:
            return SolveResult(status=status, u=out["u"], x=out["x"], J=out["J"], J0=bounds["J0"],
                               J0_delta=bounds.get("J0_delta", np.nan), active=out["active"],
                               solve_time=time.perf_counter() - start, **tube, **fields)
        # Remark 3: u^0 satisfies every constraint of the instant, so it is the fallback.
        return SolveResult(status=status, u=lin.u, x=lin.x, J=bounds["J0"], J0=bounds["J0"],
                           J_delta=bounds.get("J0_delta", np.nan), J0_delta=bounds.get("J0_delta", np.nan),
                           fallback=True, solve_time=time.perf_counter() - start, **fields)

    def dual(self, label: str) -> np.ndarray | float | None:
        """Multipliers of a labelled group of constraints at the last solve.

        Parameters
        ----------
        label : str
            A key of :attr:`constraints`, e.g. ``"U"``, ``"(15)"``.

        Returns
        -------
        numpy.ndarray or float or None
            The group's dual values stacked along a new first axis when it has several
            constraints (``"U"``: ``[lower, upper]``, shape (2, N, nu); the LTV model:
            (N, nx)), the single constraint's otherwise; ``None`` before a solve. For (15)
            and (21), written as cones ``|r| <= sqrt(bound)``, the multiplier ``mu / (2 sqrt(bound))``
            of the paper's form ``J <= bound``.
        """
        if label not in self.constraints:
            raise KeyError(f"label: expected one of {list(self.constraints)}, got {label!r}")
        values = [c.dual_value for c in self.constraints[label]]
        if any(v is None for v in values):
            return None
        root = self._bound_roots().get(label)
        if root is not None:
            return float(values[0]) / (2.0 * max(float(root.value), 1e-12))
        return np.stack([np.asarray(v, dtype=float) for v in values]) if len(values) > 1 else values[0]

    def __repr__(self) -> str:
        return f"{type(self).__name__}(N={self.horizon}, solver={self.solver!r})"
