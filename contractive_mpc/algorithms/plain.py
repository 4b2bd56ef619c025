"""Plain NMPC by successive linearization: problem (14), Algorithm 1.

At every instant ``k`` the controller

1. forms the warm start ``u^0`` of (16): the previous optimal sequence shifted by one
   move, its last move ``0`` (``warm_start="paper"``, rotor speeds 0) or the reference input
   (``warm_start="hover"``), docs/design.md, decision 7;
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

Your own constraints: :meth:`PlainNMPC.add_constraint` (see
:mod:`contractive_mpc.algorithms.extension`). The math as text: :meth:`PlainNMPC.describe`.
How a solve reaches its solver: :mod:`contractive_mpc.algorithms.backends`.
"""

from __future__ import annotations

import os
import resource
import time
import warnings
from collections.abc import Callable

import cvxpy as cp
import numpy as np

from ..cost import TerminalWeights, quadratic_cost, weight_factor
from ..discretization import DiscreteModel
from ..errors import (
    ConstraintError,
    InvalidInputError,
    ProblemCompiledError,
    ProblemTooLargeError,
)
from ..linearization import Linearization, linearize_rollout
from ..threads import single_blas_thread
from ..validation import as_array, choice, positive_int, weight_matrix
from . import describe as _describe
from .backends import BACKENDS, IN_PLACE_SOLVERS, SCREEN_RTOL, ConeCheck, SolveOutcome, generic_check, make_backend
from .backends.solvers import check_options, is_linear_constraint, solver_name
from .extension import ConstraintGroups, Prediction, build_group
from .result import SolveResult

#: Readings of the last move of the warm start (16): ``"paper"`` takes the paper's ``0``
#: literally (rotor speeds 0), ``"hover"`` reads it as the reference input (``u~ = 0``).
WARM_STARTS = ("paper", "hover")

# Largest number of decision entries (dx and du, 16 N + 12 for the quadcopter) for which "auto"
# picks DAQP on the condensed QP (backends/condensing.py); above it the sparse interior-point
# PIQP. Measured per QP solve in closed loop (benchmarks/bench_qp.py): condensed DAQP 1.3-3.3x
# faster than PIQP through N = 40 (n = 652), even at N = 50 (n = 812). Per closed-loop step of
# PlainNMPC (Sec. 5.1, 60 steps, CPU, one run): DAQP / PIQP 5.9 / 7.4 ms at N = 50, 9.0 / 11.0 at
# N = 70, 12.4 / 11.1 at N = 80, 20 / 12 at N = 90 and 100 (the condensing's dense products grow
# as N^3): the crossover lies between N = 70 and 80, hence N = 70.
DENSE_QP_LIMIT = 16 * 70 + 12

# Constraint violation (in the constraint's own units, relative to 1 + |rhs|) below which an
# "optimal_inaccurate" solution is verified feasible and applied; see PlainNMPC._accept.
FEASIBILITY_TOL = 1e-6

# A constraint is active when its multiplier exceeds ACTIVE_DUAL_TOL and, for (15) and (21)
# (written |r| <= sqrt(bound)), its relative margin 1 - |r| / sqrt(bound) is below
# ACTIVE_MARGIN_TOL. Measured with Clarabel at 1e-7 (iterated controller, both maneuvers, both
# readings of (16); lessons 6 and 8): the interior point leaves multipliers up to 8.7e-5 on a (15)
# that holds with a margin of 3.7e-5 to 4e-4; where (21) binds its margins are 1.8e-6 and less and
# its multipliers 1.9e-4 to 0.25; under the hover reading (15) binds too, multipliers up to 25.
ACTIVE_DUAL_TOL = 1e-4
ACTIVE_MARGIN_TOL = 1e-5

# Peak memory of cvxpy's DPP compilation, measured (peak RSS of a fresh process building the
# controller): plain 140-154 MiB at N = 10-150; contractive 1277 MiB at N = 100; tube 210, 407,
# 1069, 3694 MiB at N = 10, 25, 50, 100. The cone constraints make it grow as N^2; the fit
# 160 + c N^2 MiB holds within 5 % with the class's ``compile_memory_quadratic``. A horizon whose
# estimate exceeds this share of the memory available is refused before compiling.
COMPILE_MEMORY_SHARE = 0.8


def available_memory_mib() -> float:
    """Memory a new allocation may take, in MiB: ``MemAvailable`` (Linux) or the physical memory,
    capped by the address-space limit (``ulimit -v``) when one is set."""
    available = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**20
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    available = int(line.split()[1]) / 1024.0
    except OSError:
        pass
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    return available if soft == resource.RLIM_INFINITY else min(available, soft / 2**20)


class FixedAttribute:
    """A controller attribute fixed when it is built: read it, and setting it says why not.

    The problem is compiled for its solver and backend when the controller is built, so a
    later change would be silently ignored; instead it raises :class:`ProblemCompiledError`.
    """

    def __init__(self, stored: str, doc: str):
        self.stored, self.__doc__ = stored, f"{doc} Fixed when the controller is built."

    def __set_name__(self, owner, name: str) -> None:
        self.name = name

    def __get__(self, obj, owner=None):
        return self if obj is None else getattr(obj, self.stored)

    def __set__(self, obj, value):
        raise ProblemCompiledError(f"{self.name}: fixed when the controller is built (the problem is compiled "
                                   f"for it); build a new controller with {self.name}={value!r}")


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
        Prediction horizon N (3 as in Sec. 5); refused when compiling it would need more
        memory than is available (:meth:`compile_memory_mib`).
    terminal : {"dare", "lyapunov"} or array_like, optional
        Terminal weight ``P`` of (12). A method name computes it with
        :func:`~contractive_mpc.cost.terminal_weight` at every sampling instant, as
        Sec. 5.1 says, at the equilibrium nearest the predicted terminal state
        (:meth:`Model.equilibrium_near`; hover at the predicted heading for the
        quadcopter), cached per equilibrium. A matrix fixes it. The Lyapunov equation
        (13) has no solution at hover (see :mod:`contractive_mpc.cost`).
    solver : str, optional
        The solver of the whole problem, by cvxpy name: any installed cvxpy solver that can
        take it (a QP solver for (14); a second-order cone solver once (15) or (21) is in).
        ``"auto"``: DAQP (dense, active set) or PIQP (sparse, interior point, long horizons)
        for a QP, CLARABEL for a cone program.
    solver_options : dict, optional
        The solver's settings by name, over the package's defaults; checked now.
    qp_solver : str or None, optional
        The QP-first screening of the cone constraints (15), (21) and any of yours
        (:mod:`~contractive_mpc.algorithms.backends.screening`): the problem without them is
        solved by this QP solver first and the whole problem only when a cone is violated.
        ``"auto"`` as for ``solver``; ``None`` solves the whole problem every time. Unused
        by a problem without cones.
    qp_solver_options : dict, optional
        The QP solver's settings by name.
    backend : {"auto", "direct", "cvxpy"}, optional
        "direct" compiles the problem once and updates the solver's data in place at every
        solve (CLARABEL, DAQP, PIQP); "cvxpy" calls ``problem.solve`` every time (any
        solver). "auto": "direct" where the solver allows it.
    warm_start : {"paper", "hover"}, optional
        The last move of the warm start ``u^0`` of (16), which the paper writes ``0``.
        ``"paper"`` (default) reads it literally: rotor speeds 0 on the last move.
        ``"hover"`` reads it as the reference input (the ``0`` of a deviation). See
        :meth:`warm_start` and docs/design.md, decision 7.

    Attributes
    ----------
    problem : cvxpy.Problem
        The problem, built once; every step updates its Parameters. After a solve its
        variables and dual values hold the solution on every backend; ``problem.status``
        and ``problem.value`` are cvxpy's own and are set by ``backend="cvxpy"`` only (the
        :class:`SolveResult` carries both).
    constraints : ConstraintGroups
        The constraints grouped by the paper's equation numbers (and your labels), read-only.
    prediction : Prediction
        The predicted trajectory as cvxpy expressions, for constraints of your own.
    """

    name = "plain"
    #: MiB per N^2 of the problem's compilation (see ``COMPILE_MEMORY_SHARE``): no cones, flat.
    compile_memory_quadratic = 0.0

    @classmethod
    def compile_memory_mib(cls, horizon: int) -> float:
        """Estimated peak memory (MiB) of compiling the problem at this horizon (measured fit)."""
        return 160.0 + cls.compile_memory_quadratic * horizon**2

    def __init__(self, model: DiscreteModel, Q, R, *, horizon: int = 3, terminal="dare", solver: str = "auto",
                 solver_options: dict | None = None, qp_solver: str | None = "auto",
                 qp_solver_options: dict | None = None, backend: str = "auto", warm_start: str = "paper"):
        if not isinstance(model, DiscreteModel):
            raise InvalidInputError(f"model: expected a DiscreteModel, got {type(model).__name__}")
        self.model = model
        self.horizon = positive_int("horizon", horizon)
        need, have = self.compile_memory_mib(self.horizon), available_memory_mib()
        if need > COMPILE_MEMORY_SHARE * have:
            raise ProblemTooLargeError(
                f"horizon: N = {horizon} needs about {need / 1024:.1f} GiB to compile {type(self).__name__} "
                f"(it grows as N^2 with the cone constraints), more than the {have / 1024:.1f} GiB available; "
                "use a shorter horizon")
        self.warm_start_reading = choice("warm_start", warm_start, WARM_STARTS)
        self._backend_choice = choice("backend", backend, BACKENDS)
        nx, nu = model.nx, model.nu
        self.Q = weight_matrix("Q", Q, nx, definite=False)
        self.R = weight_matrix("R", R, nu, definite=True)
        self._terminal_weight = TerminalWeights(model, self.Q, self.R, terminal)
        self._P0 = self._terminal_weight(model.model.equilibrium_state())
        self.P, self._L_P = self._P0
        self._solver_choice = solver_name("solver", solver)
        self._qp_solver_choice = None if qp_solver is None else solver_name("qp_solver", qp_solver)
        self._solver_options = check_options("solver_options", solver_options)
        self._qp_solver_options = check_options("qp_solver_options", qp_solver_options)
        self.u_lower = np.asarray(model.model.input_lower, dtype=float)
        self.u_upper = np.asarray(model.model.input_upper, dtype=float)
        self._L_Q, self._L_R = weight_factor(self.Q), weight_factor(self.R)
        try:
            lower, upper = (np.asarray(b, dtype=float) for b in model.model.state_envelope)
            mask = np.asarray(model.model.envelope_states, dtype=bool)
            self._envelope = (np.where(mask, lower, -np.inf), np.where(mask, upper, np.inf))
        except (NotImplementedError, TypeError, AttributeError):
            self._envelope = None
        self._user_groups: dict[str, tuple[tuple, cp.Expression | None]] = {}
        self._previous: np.ndarray | None = None
        self._terminal_for: Linearization | None = None  # the linearization P was last looked up for
        self._last_path = "qp"
        self._solved = False
        self._declare()
        self._assemble()
        self._compile()

    # ------------------------------------------------------------------ fixed after construction
    solver = FixedAttribute("_solver", "The solver of the whole problem (cvxpy name).")
    qp_solver = FixedAttribute("_qp_solver", "The QP solver of the screening, or None.")
    backend = FixedAttribute("_backend_name", '``"direct"`` or ``"cvxpy"``: how the whole problem reaches its solver.')

    @property
    def solver_options(self) -> dict:
        """The solver's settings in force: the package's defaults and yours (a copy; fixed when built)."""
        adapter = IN_PLACE_SOLVERS.get(self._solver) if self._backend_name == "direct" else None
        return {**(adapter.defaults if adapter else {}), **self._solver_options}

    @property
    def problem(self) -> cp.Problem:
        """The cvxpy problem (read-only: add constraints with :meth:`add_constraint`)."""
        return self._problem

    @problem.setter
    def problem(self, value):
        raise ProblemCompiledError("problem: the controller compiles its own problem; add constraints with "
                                   "ctrl.add_constraint(label, rule) before the first solve")

    @property
    def constraints(self) -> ConstraintGroups:
        """The constraints grouped by label, read-only (see :class:`ConstraintGroups`)."""
        return self._groups

    # ------------------------------------------------------------------ set-up
    def _declare(self) -> None:
        """Variables, Parameters, the cost (12) and the constraint groups of the class."""
        N, nx, nu = self.horizon, self.model.nx, self.model.nu
        self.dx = cp.Variable((N + 1, nx), name="dx")  # x~ of (10): deviation from the linearization trajectory
        self.du = cp.Variable((N, nu), name="du")  # u~ of (10)
        # A_{k+i|k}, B_{k+i|k} of (11), stacked in one Parameter each (one value update per
        # step instead of N); A[i] and B[i] are slices of it.
        self.A_stack = cp.Parameter((N * nx, nx), name="A", value=np.zeros((N * nx, nx)))
        self.B_stack = cp.Parameter((N * nx, nu), name="B_u", value=np.zeros((N * nx, nu)))
        self.A = [self.A_stack[i * nx:(i + 1) * nx] for i in range(N)]
        self.B = [self.B_stack[i * nx:(i + 1) * nx] for i in range(N)]
        zeros = np.zeros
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

        self.stage_terms = (cp.sum_squares((self.dx[:N] + self.e_x) @ self._L_Q.T)
                            + cp.sum_squares((self.du + self.e_u) @ self._L_R.T))
        self.terminal_term = cp.sum_squares(self.L_P @ self.dx[N] + self.L_P_e_N)
        self.J = self.stage_terms + self.terminal_term  # eq. (12)
        # The same cost as one stacked residual, J = |cost_residual|^2 (for the cone form of (15)).
        self.cost_residual = cp.hstack([cp.vec((self.dx[:N] + self.e_x) @ self._L_Q.T, order="C"),
                                        cp.vec((self.du + self.e_u) @ self._L_R.T, order="C"),
                                        self.L_P @ self.dx[N] + self.L_P_e_N])
        self.prediction = Prediction(x=self.x_lin + self.dx, u=self.u_lin + self.du, dx=self.dx, du=self.du,
                                     x_lin=self.x_lin, u_lin=self.u_lin, x_ref=self.x_ref, u_ref=self.u_ref,
                                     J=self.J, horizon=N)
        groups = {
            "(14) initial state": [self.dx[0] == 0],  # x~_{k|k} = x_k - x^r_{k|k} = 0
            "(14) LTV model (9)": [self.dx[i + 1] == self.A[i] @ self.dx[i] + self.B[i] @ self.du[i] + self.c[i]
                                   for i in range(N)],
            "U": [self.du >= self.du_lower, self.du <= self.du_upper],
        }
        groups.update(self._extra_constraints())
        self._class_groups = {label: tuple(group) for label, group in groups.items()}
        for label, group in self._class_groups.items():
            for con in group:
                con.set_label(label)

    def _extra_constraints(self) -> dict[str, list[cp.Constraint]]:
        """Constraints a subclass adds to (14); none for the plain problem."""
        return {}

    def _objective_terms(self) -> list:
        """Terms a subclass adds to the objective besides the cost (12); none here."""
        return []

    def _assemble(self) -> None:
        """The problem from the class's groups, the user's groups and their penalties."""
        groups = dict(self._class_groups)
        objective = self.J
        for term in self._objective_terms():
            objective = objective + term
        for label, (group, penalty) in self._user_groups.items():
            groups[label] = group
            if penalty is not None:
                objective = objective + penalty
        problem = cp.Problem(cp.Minimize(objective), [c for group in groups.values() for c in group])
        if not problem.is_dcp(dpp=True):
            raise ConstraintError("the problem is not DPP with the constraints added (a Parameter multiplies a "
                                  "Parameter, or a Parameter enters non-affinely): cvxpy would recompile it at "
                                  "every step. Write Parameter products as one Parameter.")
        self._groups = ConstraintGroups(groups)
        self._problem = problem

    def _cone_labels(self) -> list[str]:
        """Groups that need a cone solver: the class's (15), (21) and user groups that are not linear."""
        return [label for label, group in self._groups.items()
                if not all(is_linear_constraint(c) for c in group)]

    def _cone_check(self, label: str) -> ConeCheck:
        """The numeric test of one cone group at the QP point (the subclasses give fast ones)."""
        return generic_check(label, self._groups[label])

    def _resolve_solvers(self, cones: bool) -> tuple[str, str | None]:
        n = self.dx.size + self.du.size
        qp_auto = "DAQP" if n <= DENSE_QP_LIMIT else "PIQP"
        solver = self._solver_choice
        if solver == "AUTO":
            solver = "CLARABEL" if cones else qp_auto
        qp = self._qp_solver_choice
        if qp == "AUTO":
            qp = qp_auto
        return solver, (qp if cones else None)

    def _compile(self) -> None:
        """Build the backend: compile the problem (and its QP) for the solvers; refuse what cannot work."""
        cone_labels = self._cone_labels()
        checks = [self._cone_check(label) for label in cone_labels]
        self._solver, self._qp_solver = self._resolve_solvers(bool(checks))
        self._backend_impl = make_backend(self._problem, checks, solver=self._solver, qp_solver=self._qp_solver,
                                          solver_options=self._solver_options,
                                          qp_solver_options=self._qp_solver_options, backend=self._backend_choice)
        full = getattr(self._backend_impl, "full", self._backend_impl)
        self._backend_name = "direct" if hasattr(full, "compiled") else "cvxpy"
        self._inequality_labels = tuple(label for label, group in self._groups.items()
                                        if all(isinstance(c, cp.constraints.Inequality) for c in group))
        self._linear_inequality_labels = tuple(label for label in self._inequality_labels
                                               if label not in cone_labels)

    def add_constraint(self, label: str, rule: Callable[[Prediction], object], *, soft: float | None = None):
        """Add a labelled group of constraints on the predicted trajectory.

        Parameters
        ----------
        label : str
            The group's name in :attr:`constraints`, :meth:`dual`, :meth:`active_constraints`,
            :meth:`describe` and the simulation log.
        rule : callable
            ``rule(p)`` with ``p`` the :class:`Prediction` (``p.x``, ``p.u``: absolute
            predicted states and inputs as cvxpy expressions), returning a cvxpy constraint
            or a list of them, e.g. ``lambda p: cp.abs(p.x[1:, 6]) <= 0.1`` (roll on stages
            1..N: the measured roll ``p.x[0]`` is not the decision's to change).
        soft : float, optional
            Penalty weight: soften every inequality of the group with a slack ``s >= 0``
            and add ``soft * sum(s)`` to the objective (an exact penalty, see
            :mod:`contractive_mpc.algorithms.extension`).

        Returns
        -------
        tuple of cvxpy.Constraint
            The group as added (softened if ``soft``).

        Raises
        ------
        ProblemCompiledError
            After the first solve (the problem and its solver data are fixed then): build a
            new controller.
        ConstraintError
            When the rule does not give DCP constraints, or the problem would not be DPP.
        SolverNotSupportedError
            When the solver cannot take the problem with the group (a cone in a QP solver).
        """
        if self._solved:
            raise ProblemCompiledError("add_constraint: the controller has solved; its problem is fixed. "
                                       "Build a new controller and add the constraint before the first solve.")
        if not isinstance(label, str) or not label.strip() or "," in label:
            raise InvalidInputError(f"label: expected a non-empty str without commas (the log joins labels with "
                                    f"','), got {label!r}")
        if label in self._groups:
            raise InvalidInputError(f"label: {label!r} is taken; labels are {list(self._groups)}")
        group, penalty = build_group(label, rule, self.prediction, soft)
        for con in group:
            con.set_label(label)
        self._user_groups[label] = (group, penalty)
        try:
            self._assemble()
            self._compile()
        except BaseException:
            del self._user_groups[label]
            self._assemble()
            self._compile()
            raise
        return group

    # ------------------------------------------------------------------ per step
    def reset(self) -> None:
        """Forget everything a run leaves behind: warm start, solver state, terminal weight.

        A reset controller gives bit-identical results to a freshly built one.
        """
        self._previous = None
        self._terminal_for = None
        self.P, self._L_P = self._P0
        assign(self.L_P, self._L_P)
        self._backend_impl.reset()

    def precompute(self, reference_states) -> int:
        """Compute the terminal weights a run along these reference states will need, ahead of it.

        The weights are cached per equilibrium (the heading, to the degree, for the
        quadcopter); the first run through new headings pays for them (the spiral's first
        run is 3-5x slower per step). Call this before timing a run.

        Parameters
        ----------
        reference_states : array_like, shape (K, nx)
            States whose neighbourhood the predictions will visit (each and 2 degrees of
            heading either side, for the quadcopter).

        Returns
        -------
        int
            Terminal weights now in the cache.
        """
        states = as_array("reference_states", reference_states, (None, self.model.nx))
        for x in states:
            for offset in (-2, -1, 0, 1, 2):
                probe = np.array(x, dtype=float)
                if probe.size > 8:
                    probe[8] += np.radians(offset)
                self._terminal_weight(probe)
        return len(self._terminal_weight)

    def warm_start(self, u_ref: np.ndarray) -> np.ndarray:
        """The initial solution ``u^0`` of (16).

        ``[u*_{k|k-1}, ..., u*_{k+N-2|k-1}, last]``: the previous optimal sequence shifted by
        one move, then the last move, which (16) writes ``0``. Under
        ``warm_start="paper"`` it is 0 (rotor speeds 0: the linearization then has no
        thrust on the last stage, since the thrust column of ``B_u`` is ``2 b Omega``);
        under ``"hover"`` it is the reference input. At the first instant there is no
        previous sequence and the reference input takes its place (the last move is still
        the reading's).
        """
        u0 = u_ref.copy() if self._previous is None else np.vstack([self._previous[1:], u_ref[-1:]])
        if self.warm_start_reading == "paper":
            u0[-1] = 0.0
        return u0

    def _linearize(self, x: np.ndarray, u: np.ndarray, d: np.ndarray) -> Linearization:
        """The LTV model along the nonlinear prediction from ``x`` under ``u`` (checked finite there)."""
        return linearize_rollout(self.model, x, u, d, check_inputs=False)

    def _set_linearization(self, lin: Linearization, x_ref: np.ndarray, u_ref: np.ndarray) -> None:
        N, nx = self.horizon, self.model.nx
        self._update_terminal(lin)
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
        self._terminal_for = lin
        P, L_P = self._terminal_weight(lin.x[-1])
        if P is not self.P:
            self.P, self._L_P = P, L_P
            assign(self.L_P, L_P)

    def nominal_cost(self, lin: Linearization, x_ref: np.ndarray, u_ref: np.ndarray) -> float:
        """Cost (12) of the linearization trajectory itself (``du = 0``); ``J0(k)`` at ``u^0``."""
        return quadratic_cost(lin.x - x_ref, lin.u - u_ref, self.Q, self.R, self.P)

    def _cost_value(self) -> float:
        """The cost (12) at the Variables' current values: ``|cost_residual|^2`` in numpy."""
        N = self.horizon
        dx, du = self.dx.value, self.du.value
        stages = (dx[:N] + self.e_x.value) @ self._L_Q.T
        inputs = (du + self.e_u.value) @ self._L_R.T
        terminal = self.L_P.value @ dx[N] + self.L_P_e_N.value
        return float(np.sum(stages * stages) + np.sum(inputs * inputs) + terminal @ terminal)

    def _prepare(self, lin: Linearization, x_ref: np.ndarray, u_ref: np.ndarray, bounds: dict) -> dict:
        """Set every Parameter for one solve; return what the result needs besides ``J``.

        ``bounds`` carries the right-hand sides of the contractive constraints (``J0``,
        ``J0_delta``); the plain problem has none.
        """
        self._set_linearization(lin, x_ref, u_ref)
        return {}

    def _instant_bounds(self, lin: Linearization, x_ref: np.ndarray, u_ref: np.ndarray) -> dict:
        """Bounds of the contractive constraints for a solve around ``lin``: the cost of ``du = 0``."""
        self._update_terminal(lin)
        return {"J0": self.nominal_cost(lin, x_ref, u_ref)}

    def _bound_roots(self) -> dict[str, cp.Parameter]:
        """Constraints written as ``|r| <= sqrt(bound)``, with the Parameter holding the root.

        None for the plain problem; (15) and (21) in the subclasses.
        """
        return {}

    def _bound_norms(self) -> dict[str, Callable[[], float]]:
        """``|r|`` of each constraint of :meth:`_bound_roots` at the Variables' values, in numpy."""
        return {}

    def _margin(self, label: str) -> float:
        """Relative margin ``1 - |r| / sqrt(bound)`` of a constraint of :meth:`_bound_roots`."""
        root = float(self._bound_roots()[label].value)
        return 1.0 - self._bound_norms()[label]() / max(root, 1e-300)

    def active_constraints(self) -> tuple[str, ...]:
        """Labels of the inequality groups whose multiplier is positive at the last solve."""
        out = []
        # A solve settled by the QP-first screening has the cones' multipliers at 0 exactly.
        labels = self._linear_inequality_labels if self._last_path == "qp" else self._inequality_labels
        roots = self._bound_roots()
        for label in labels:
            dual = self.dual(label)
            if dual is None or float(np.max(dual)) <= ACTIVE_DUAL_TOL:
                continue
            if label in roots and self._margin(label) >= ACTIVE_MARGIN_TOL:
                continue  # an interior-point residue on a constraint that holds with room to spare
            out.append(label)
        return tuple(out)

    def optimize(self) -> SolveOutcome:
        """Solve the convex problem with its Parameters as they are now.

        :meth:`solve` sets every Parameter from the state and calls this; call it yourself
        after changing a Parameter by hand (``ctrl.du_upper.value = ...``) to see what the
        problem does. The solution is in the Variables (``ctrl.du.value``) and the dual
        values (:meth:`dual`).

        Returns
        -------
        SolveOutcome
            Status, objective value, and which path settled it (``"qp"`` or ``"socp"``).
        """
        outcome = self._backend_impl.solve()
        self._solved = True
        self._last_path = outcome.path
        return outcome

    def _solve_linearized(self, lin, x_ref, u_ref, bounds) -> tuple[str, dict]:
        """Solve the convex problem once around ``lin``; return its status and outcome."""
        extra = self._prepare(lin, x_ref, u_ref, bounds)
        outcome = self.optimize()
        extra.update(path=outcome.path, J_bound=bounds["J0"], J_delta_bound=bounds.get("J0_delta", np.nan))
        if not self._accept(outcome.status):
            return outcome.status, extra
        extra.update(u=lin.u + self.du.value, x=lin.x + self.dx.value, J=self._cost_value(),
                     active=self.active_constraints())
        return outcome.status, extra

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
            return self.du.value is not None
        if status != cp.OPTIMAL_INACCURATE or self.du.value is None:
            return False
        for group in self._groups.values():
            for con in group:
                rhs = con.args[-1].value  # J0, J0_delta, a bound or 0: the scale of the constraint
                scale = 1.0 + (float(np.max(np.abs(rhs))) if rhs is not None else 0.0)
                if float(np.max(con.violation())) > FEASIBILITY_TOL * scale:
                    return False
        return True

    def _check_step_inputs(self, x, x_ref, u_ref, d):
        N, nx, nu, nd = self.horizon, self.model.nx, self.model.nu, self.model.nd
        checked = (as_array("x", x, (nx,)), as_array("x_ref", x_ref, (N + 1, nx)),
                   as_array("u_ref", u_ref, (N, nu)), as_array("d", d, (N, nd)))
        if self._envelope is not None:
            lower, upper = self._envelope
            outside = (checked[0] < lower) | (checked[0] > upper)
            if outside.any():  # solvable, but the linearization and the tube's remainder bound are not for it
                names = [self.model.model.state_names[i] for i in np.flatnonzero(outside)]
                warnings.warn(f"x: the state is outside the model's flight envelope in {', '.join(names)}; the "
                              "LTV model (9) and the remainder bound of (20) are not meant for it", RuntimeWarning,
                              stacklevel=3)
        return checked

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
        with single_blas_thread():  # the step's small dense products gain nothing from BLAS threads
            u0 = self.warm_start(u_ref)
            lin = self._linearize(x, u0, d)  # Step 1-2
            bounds = self._instant_bounds(lin, x_ref, u_ref)
            status, out = self._solve_linearized(lin, x_ref, u_ref, bounds)  # Step 3
            result = self._result(status, out, lin, bounds, start, x=x, d=d, paths=(out["path"],))
        self._previous = result.u
        return result

    def _finish(self, out: dict, lin: Linearization, x: np.ndarray, d: np.ndarray) -> dict:
        """Fields of the result computed once per instant from the applied sequence; none here."""
        return {}

    def _result(self, status, out, lin, bounds, start, *, x, d, paths=(), **fields) -> SolveResult:
        path = "socp" if "socp" in paths else "qp"
        if "u" in out:
            extra = {k: out[k] for k in ("J_delta", "J_bound", "J_delta_bound", "tube_lower", "tube_upper") if k in out}
            extra.update(self._finish(out, lin, x, d))
            return SolveResult(status=status, u=out["u"], x=out["x"], J=out["J"], J0=bounds["J0"],
                               J0_delta=bounds.get("J0_delta", np.nan), active=out["active"], path=path,
                               solve_time=time.perf_counter() - start, **extra, **fields)
        # Remark 3: u^0 satisfies every constraint of the instant, so it is the fallback.
        extra = self._finish({"u": lin.u, "x": lin.x}, lin, x, d)
        return SolveResult(status=status, u=lin.u, x=lin.x, J=bounds["J0"], J0=bounds["J0"],
                           J_delta=bounds.get("J0_delta", np.nan), J0_delta=bounds.get("J0_delta", np.nan),
                           J_bound=bounds["J0"], J_delta_bound=bounds.get("J0_delta", np.nan), fallback=True,
                           path=path, solve_time=time.perf_counter() - start, **extra, **fields)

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
        values = [c.dual_value for c in self._groups[label]]
        if any(v is None for v in values):
            return None
        root = self._bound_roots().get(label)
        if root is not None:
            return float(values[0]) / (2.0 * max(float(root.value), 1e-12))
        return np.stack([np.asarray(v, dtype=float) for v in values]) if len(values) > 1 else values[0]

    # ------------------------------------------------------------------ reading the math
    def describe(self) -> str:
        """The problem as the paper writes it: each group with its equation and named symbols.

        Returns
        -------
        str
            Plain text; in a notebook the controller displays the same as Markdown with LaTeX.
        """
        return _describe.as_text(self)

    def _repr_markdown_(self) -> str:
        return _describe.as_markdown(self)

    def _math(self) -> list[tuple[str, str, str]]:
        """``(label, LaTeX, plain text)`` of the class's groups and symbols (see :mod:`.describe`)."""
        return _describe.plain_groups(self)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(N={self.horizon}, solver={self._solver!r}, qp_solver={self._qp_solver!r})"


__all__ = [
    "ACTIVE_DUAL_TOL", "ACTIVE_MARGIN_TOL", "COMPILE_MEMORY_SHARE", "DENSE_QP_LIMIT", "FEASIBILITY_TOL", "SCREEN_RTOL",
    "WARM_STARTS", "PlainNMPC", "assign", "available_memory_mib",
]
