"""The machinery every problem class shares: :class:`ConvexController`.

A problem class of the package (:mod:`.plain`, :mod:`.contractive`, :mod:`.tube`, or your own)
states its convex problem in a few public hooks; this module turns them into a compiled cvxpy
problem, solves it through :mod:`.backends`, decides whether a solution may be applied, reads
its duals and active sets, and renders it for reading. The math lives in the problem classes;
nothing here depends on the paper's equations except through the hooks.

The records it hands around live next to it: :class:`~.cones.ConeBound` (one declaration of a
constraint ``|r| <= sqrt(bound)``, such as (15) and (21)) in :mod:`.cones`;
:class:`~.passes.PassBounds` (the right-hand sides of those constraints at one pass) and
:class:`~.passes.PassOutcome` (what one solve of the linearized problem gave) in :mod:`.passes`.

Solver choice
-------------
``solver`` names the solver of the whole problem (any installed cvxpy solver that can take it:
a QP solver for (14), a second-order cone solver once (15) or (21) is in; solvers are accepted
by capability, :mod:`.backends.solvers`). ``"auto"`` is DAQP on the condensed QP up to
:data:`DENSE_QP_LIMIT` decision entries, PIQP above (docs/design.md, decision 15), and CLARABEL
for a cone program. ``qp_solver`` is the QP-first screening of the cone constraints
(:mod:`.backends.screening`): the problem without its cones is solved by this QP solver first,
the whole problem only when a cone is violated. Its default ``"auto"`` screens when ``solver``
is ``"auto"`` too, and does not when you name ``solver``: a solver you name solves every
problem (name ``qp_solver`` as well to keep the screening in front of it). ``None`` never
screens. ``backend="direct"`` compiles the problem once and updates CLARABEL, DAQP or PIQP in
place; ``"cvxpy"`` calls ``Problem.solve`` (any solver); ``"auto"`` is ``"direct"`` where the
solver allows. ``SolveResult.solver`` and ``SimulationResult.summary()`` say which solver
settled each step.
"""

from __future__ import annotations

import os
import resource
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import fields
from types import MappingProxyType

import cvxpy as cp
import numpy as np

from ..cost import TerminalWeights, weight_factor
from ..discretization import DiscreteModel
from ..errors import ConstraintError, InvalidInputError, ProblemCompiledError, ProblemTooLargeError
from ..linearization import Linearization, linearize_rollout
from ..validation import as_array, choice, positive_int, weight_matrix
from . import describe as _describe
from . import fast as _fast
from .backends import BACKENDS, IN_PLACE_SOLVERS, ConeCheck, SolveOutcome, generic_check, make_backend
from .backends.solvers import check_options, is_linear_constraint, solver_name
from .cones import ConeBound
from .extension import ConstraintGroups, Prediction, build_group
from .passes import PassBounds, PassOutcome
from .result import SolveResult

#: Readings of the last move of the warm start (16): ``"paper"`` takes the paper's ``0``
#: literally (rotor speeds 0), ``"hover"`` reads it as the reference input (``u~ = 0``).
WARM_STARTS = ("paper", "hover")

#: Largest number of decision entries (dx and du, 16 N + 12 for the quadcopter, N = 70) for which
#: "auto" picks DAQP on the condensed QP; above it PIQP (measured crossover: docs/design.md, decision 15).
DENSE_QP_LIMIT = 16 * 70 + 12

#: Constraint violation (in the constraint's own units, relative to 1 + |rhs|) below which an
#: "optimal_inaccurate" solution is verified feasible and applied (:meth:`ConvexController.accept`).
FEASIBILITY_TOL = 1e-6

#: A constraint is active when its multiplier exceeds ACTIVE_DUAL_TOL and, for a cone bound
#: ``|r| <= sqrt(bound)``, its relative margin ``1 - |r| / sqrt(bound)`` is below ACTIVE_MARGIN_TOL
#: (the interior point's residues these thresholds separate: docs/design.md, "Facts measured").
ACTIVE_DUAL_TOL = 1e-4
ACTIVE_MARGIN_TOL = 1e-5

#: A horizon whose estimated compile memory (:meth:`ConvexController.compile_memory_mib`, a fit of
#: measured peaks: docs/design.md, "Facts measured") exceeds this share of the memory available is
#: refused before compiling.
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

    Parameters
    ----------
    stored : str
        The instance attribute that holds the value.
    doc : str
        The attribute's documentation (":attr:`solver`" and the like show it).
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


class SyncedAttribute:
    """A cvxpy object of a controller (a Variable, Parameter, expression) that is brought up to date when read.

    The fast route (:mod:`.fast`) solves a pass on arrays and keeps the pass it settled aside;
    the cvxpy objects are written from it (``FastRoute.flush``) only when something reads them:
    this attribute (``ctrl.du``, ``ctrl.e_x``, ``ctrl.J``, ``ctrl.prediction``, ...),
    :attr:`ConvexController.problem`, :attr:`~ConvexController.constraints`,
    :meth:`~ConvexController.dual`, :meth:`~ConvexController.describe` and the like. A reference
    kept from before a step (``du = ctrl.du``) is the same object, but its ``.value`` is only
    brought up to date by a read through the controller (``ctrl.du.value``).

    Installed by :class:`ConvexController` on the package's problem classes, for the cvxpy
    objects their hooks create; the value lives in the instance's ``__dict__``.

    Parameters
    ----------
    name : str
        The attribute's name.
    """

    def __init__(self, name: str):
        self.name = name

    def __get__(self, obj, owner=None):
        if obj is None:
            return self
        stored = obj.__dict__
        route = stored.get("_fast_route")
        if route is not None and route.pending is not None:
            route.flush()
        try:
            return stored[self.name]
        except KeyError:
            raise AttributeError(self.name) from None

    def __set__(self, obj, value):
        obj.__dict__[self.name] = value


def _is_cvxpy_object(value) -> bool:
    """Whether a value read from a controller depends on the values the fast route writes lazily."""
    if isinstance(value, (cp.Expression, Prediction)):
        return True
    return isinstance(value, (list, tuple)) and bool(value) and all(isinstance(v, cp.Expression) for v in value)


def assign(parameter: cp.Parameter, value) -> None:
    """Set a Parameter's value without cvxpy's validation.

    ``parameter.value = ...`` checks shape, sign and finiteness at every call, several calls
    a solve (its cost: docs/design.md, "Facts measured"). The values set here are computed by
    the package from validated inputs, with the Parameter's shape, and the linearization is
    checked finite once (:func:`~contractive_mpc.linearization.linearize_rollout`), so the
    check would only repeat.

    Parameters
    ----------
    parameter : cvxpy.Parameter
        The Parameter to set.
    value : array_like
        Its new value, of the Parameter's size (reshaped to its shape).
    """
    parameter.save_value(np.asarray(value, dtype=float).reshape(parameter.shape))


_RESULT_FIELDS = frozenset(f.name for f in fields(SolveResult))


class ConvexController:
    """Base of the problem classes: one convex problem per pass, compiled once, solved in place.

    A problem class states its problem in public hooks; the base calls them in this order
    (``*``: required; the others have defaults, extend them with ``super()``).

    When the controller is built (once):

    1. :meth:`declare` * -- the Variables (at least ``dx``, ``du``) and Parameters.
    2. :meth:`cost` * -- the cost, a cvxpy expression, kept as ``self.J``.
    3. :meth:`constraint_groups` -- the constraints, a dict ``label -> list``; a cone bound
       ``|r| <= sqrt(bound)`` is declared with :meth:`cone` inside it.
    4. :meth:`objective` -- what is minimized (``self.J`` unless the class adds terms).

    The base then assembles the problem with your :meth:`add_constraint` groups, checks it
    DPP, chooses the solvers and compiles it (:mod:`.backends`).

    At every instant, the algorithm (:meth:`solve` *) runs over the public pass methods:
    :meth:`check_inputs`, :meth:`warm_start` * (the initial sequence), :meth:`linearize`,
    :meth:`bounds_at` * (the bounds of the contractive constraints around a linearization),
    :meth:`solve_pass`, :meth:`conclude`, :meth:`remember` (Algorithm 1 in :mod:`.plain`,
    Algorithm 2 in :mod:`.iterated`). Inside them:

    5. :meth:`set_parameters` * -- every Parameter from the linearization and the bounds, at
       the start of :meth:`solve_pass`, the one place where a linearized problem is solved
       (then :meth:`optimize`, :meth:`accept`);
    6. :meth:`pass_fields` -- values the class reads off an accepted solution (``J_delta``);
    7. :meth:`step_fields` -- fields of the instant's :class:`SolveResult` computed once from
       the applied sequence, in :meth:`conclude` (the reported tube).

    And :meth:`cost_value` (the cost at the solution, ``J``), :meth:`equations` (the math as
    text, for :meth:`describe`) and :meth:`reset`. How solvers are chosen: the module docstring.

    Parameters
    ----------
    model : DiscreteModel
        The discrete map used for prediction.
    Q : array_like, shape (nx, nx) or (nx,)
        Stage weight of (12) (symmetric positive semidefinite; a vector is a diagonal).
    R : array_like, shape (nu, nu) or (nu,)
        Input weight of (12) (symmetric positive definite).
    horizon : int, optional
        Prediction horizon N; refused when compiling it would need more memory than is
        available (:meth:`compile_memory_mib`).
    terminal : {"dare", "lyapunov"} or array_like, optional
        Terminal weight ``P`` of (12): a method of :func:`~contractive_mpc.cost.terminal_weight`,
        applied at the equilibrium nearest the predicted terminal state at every instant
        (Sec. 5.1; cached per equilibrium), or a fixed matrix.
    solver, qp_solver : str or None, optional
        The solver of the whole problem and of the QP-first screening (module docstring).
    solver_options, qp_solver_options : dict, optional
        Their settings by name, over the package's defaults; checked now (``qp_solver_options``
        refused where no screening runs, which would leave them unused).
    backend : {"auto", "direct", "cvxpy"}, optional
        How the problem reaches its solver (module docstring).
    warm_start : {"paper", "hover"}, optional
        The last move of the warm start (16) (:meth:`warm_start`; docs/design.md, decision 7).

    Attributes
    ----------
    problem : cvxpy.Problem
        Built once; every pass updates its Parameters. After a solve its Variables and dual
        values hold the solution on every backend (``problem.status`` and ``problem.value``
        only with ``backend="cvxpy"``; the :class:`SolveResult` carries both).
    constraints : ConstraintGroups
        The constraints grouped by the paper's equation numbers (and your labels), read-only.
    prediction : Prediction
        The predicted trajectory as cvxpy expressions, for constraints of your own (set by the
        problem class's :meth:`cost`).
    """

    name = "convex"
    #: MiB per N^2 of the problem's compilation (:meth:`compile_memory_mib`): no cones, flat.
    compile_memory_quadratic = 0.0

    @classmethod
    def compile_memory_mib(cls, horizon: int) -> float:
        """Estimated peak memory (MiB) of compiling the problem at this horizon (measured fit).

        Parameters
        ----------
        horizon : int
            Prediction horizon N.

        Returns
        -------
        float
            ``160 + compile_memory_quadratic * N**2`` (docs/design.md, "Facts measured").
        """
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
            self._envelope = (np.where(mask, lower, -np.inf).tolist(), np.where(mask, upper, np.inf).tolist())
        except (NotImplementedError, TypeError, AttributeError):
            self._envelope = None
        self._user_groups: dict[str, tuple[tuple, cp.Expression | None]] = {}
        self._cone_bounds: dict[str, ConeBound] = {}
        self._previous: np.ndarray | None = None
        self._last_path = "qp"
        self._solved = False
        self.declare()  # hook 1
        self.J = self.cost()  # hook 2
        groups = self.constraint_groups()  # hook 3
        self._class_groups = {label: tuple(group) for label, group in groups.items()}
        for label, group in self._class_groups.items():
            for con in group:
                con.set_label(label)
        self._assemble()
        self._compile()
        self._sync_on_read()

    def _sync_on_read(self) -> None:
        """Put a :class:`SyncedAttribute` on the class for each cvxpy object the hooks created (the package's
        problem classes only: only they take the fast route, whose writes are lazy)."""
        cls = type(self)
        if "fast_cones" not in cls.__dict__:
            return
        for name, value in list(self.__dict__.items()):
            if not name.startswith("_") and _is_cvxpy_object(value) and not hasattr(cls, name):
                setattr(cls, name, SyncedAttribute(name))

    def sync(self) -> None:
        """Write the last pass the fast route settled into the cvxpy objects now (done on any read of them).

        The fast route (:mod:`.fast`) writes the Parameters, the Variables and the dual values of its
        last pass only when they are read; reading them through the controller (``ctrl.du``,
        ``ctrl.problem``, ``ctrl.constraints``, :meth:`dual`, :meth:`describe`, ...) calls this. Call it
        yourself before reading a cvxpy object you kept a reference to from before the step.
        """
        route = self.__dict__.get("_fast_route")
        if route is not None:
            route.flush()

    # ------------------------------------------------------------------ the hooks of a problem class
    def declare(self) -> None:
        """Hook 1: create the Variables (``self.dx``, ``self.du`` at least) and the Parameters."""
        raise NotImplementedError(f"{type(self).__name__} must declare its Variables and Parameters")

    def cost(self) -> cp.Expression:
        """Hook 2: the cost, a cvxpy expression (kept as ``self.J``)."""
        raise NotImplementedError(f"{type(self).__name__} must state its cost")

    def constraint_groups(self) -> dict[str, list[cp.Constraint]]:
        """Hook 3: the constraints by label (the paper's equation numbers); extend ``super()``'s."""
        return {}

    def objective(self) -> cp.Expression:
        """Hook 4: what is minimized; the cost unless the class adds terms (extend ``super()``'s)."""
        return self.J

    def set_parameters(self, lin: Linearization, x_ref: np.ndarray, u_ref: np.ndarray, bounds: PassBounds) -> None:
        """Hook 5: set every Parameter for one pass around ``lin`` with these bounds.

        Parameters
        ----------
        lin : Linearization
            The linearization of the pass (:meth:`linearize`).
        x_ref : numpy.ndarray, shape (N + 1, nx)
            The reference states over the horizon.
        u_ref : numpy.ndarray, shape (N, nu)
            The reference inputs over the horizon.
        bounds : PassBounds
            The right-hand sides of the contractive constraints (:meth:`bounds_at`).
        """
        raise NotImplementedError(f"{type(self).__name__} must set its Parameters")

    def pass_fields(self, lin: Linearization) -> dict:
        """Hook 6: values read off an accepted solution, besides ``u``, ``x``, ``J`` (none here).

        Parameters
        ----------
        lin : Linearization
            The linearization of the pass (:meth:`linearize`).

        Returns
        -------
        dict
            Stored in ``PassOutcome.fields``; those named like a :class:`SolveResult` field
            reach the instant's result.
        """
        return {}

    def step_fields(self, u: np.ndarray, lin: Linearization, x: np.ndarray, d: np.ndarray,
                    outcome: PassOutcome | None) -> dict:
        """Hook 7: fields of the instant's result computed from the applied sequence ``u`` (none here).

        Parameters
        ----------
        u : numpy.ndarray, shape (N, nu)
            The applied input sequence (the accepted pass's, or the warm start at a fallback).
        lin : Linearization
            The linearization of the accepted pass (of the warm start at a fallback).
        x : numpy.ndarray, shape (nx,)
            The instant's state.
        d : numpy.ndarray, shape (N, nd)
            The instant's disturbance estimate.
        outcome : PassOutcome or None
            The accepted pass, or None at a fallback.

        Returns
        -------
        dict
            Further :class:`SolveResult` fields.
        """
        return {}

    def warm_start(self, u_ref: np.ndarray) -> np.ndarray:
        """The initial input sequence of an instant, (16) in :class:`~.plain.PlainNMPC`.

        Parameters
        ----------
        u_ref : numpy.ndarray, shape (N, nu)
            The reference inputs over the horizon.

        Returns
        -------
        numpy.ndarray, shape (N, nu)
        """
        raise NotImplementedError(f"{type(self).__name__} must give its warm start")

    def bounds_at(self, lin: Linearization, x_ref: np.ndarray, u_ref: np.ndarray) -> PassBounds:
        """The bounds of the contractive constraints for a pass around ``lin``: the costs of ``du = 0``.

        Parameters
        ----------
        lin : Linearization
            The linearization of the pass (:meth:`linearize`).
        x_ref : numpy.ndarray, shape (N + 1, nx)
            The reference states over the horizon.
        u_ref : numpy.ndarray, shape (N, nu)
            The reference inputs over the horizon.

        Returns
        -------
        PassBounds
        """
        raise NotImplementedError(f"{type(self).__name__} must give the bounds of a pass")

    def equations(self) -> list[tuple[str, str, str]]:
        """``(label, LaTeX, plain text)`` of the class's cost and groups, for :meth:`describe`."""
        return []

    def cost_value(self) -> float:
        """The cost at the Variables' current values (:meth:`solve_pass` reports it as ``J``)."""
        return float(self.J.value)

    # ------------------------------------------------------------------ cone bounds
    def cone(self, label: str, residual: cp.Expression, root: cp.Parameter, *,
             value: Callable[[], np.ndarray]) -> list[cp.Constraint]:
        """Declare the cone bound ``|residual| <= root`` once; return its group for :meth:`constraint_groups`.

        Parameters
        ----------
        label : str
            The group's label.
        residual : cvxpy.Expression
            ``r`` (a vector).
        root : cvxpy.Parameter
            ``sqrt(bound)``, non-negative.
        value : callable () -> numpy.ndarray
            The numpy twin of ``residual`` at the Variables' current values.
        """
        bound = ConeBound(label, residual, root, value, cp.norm(residual) <= root)
        self._cone_bounds[label] = bound
        return [bound.constraint]

    @property
    def cone_bounds(self) -> Mapping[str, ConeBound]:
        """The cone bounds declared with :meth:`cone`, by label (read-only)."""
        self.sync()
        return MappingProxyType(self._cone_bounds)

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
        self.sync()
        return self._problem

    @problem.setter
    def problem(self, value):
        raise ProblemCompiledError("problem: the controller compiles its own problem; add constraints with "
                                   "ctrl.add_constraint(label, rule) before the first solve")

    @property
    def constraints(self) -> ConstraintGroups:
        """The constraints grouped by label, read-only (see :class:`ConstraintGroups`)."""
        self.sync()
        return self._groups

    # ------------------------------------------------------------------ assembly and compilation
    def _assemble(self) -> None:
        """The problem from the class's groups, the user's groups and their penalties; DPP checked."""
        groups = dict(self._class_groups)
        objective = self.objective()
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

    def _cone_check(self, label: str) -> ConeCheck:
        """The screening's test of a cone group: its :class:`ConeBound`'s, else cvxpy's own evaluation."""
        bound = self._cone_bounds.get(label)
        return bound.check() if bound is not None else generic_check(label, self._groups[label])

    def _resolve_solvers(self, cones: bool) -> tuple[str, str | None]:
        """The solvers by name (module docstring): a named ``solver`` is not screened unless ``qp_solver`` is named."""
        n = self.dx.size + self.du.size
        qp_auto = "DAQP" if n <= DENSE_QP_LIMIT else "PIQP"
        solver, qp = self._solver_choice, self._qp_solver_choice
        if qp == "AUTO":
            qp = qp_auto if solver == "AUTO" else None
        if solver == "AUTO":
            solver = "CLARABEL" if cones else qp_auto
        return solver, (qp if cones else None)

    def _compile(self) -> None:
        """Build the backend: compile the problem (and its QP) for the solvers; refuse what cannot work."""
        self._fast_route = None  # decided at the first pass (fast_route), after every add_constraint
        self._fast_decided = False
        cone_labels = [label for label, group in self._groups.items()
                       if not all(is_linear_constraint(c) for c in group)]
        checks = [self._cone_check(label) for label in cone_labels]
        self._solver, self._qp_solver = self._resolve_solvers(bool(checks))
        if self._qp_solver_options and self._qp_solver is None:  # they would be ignored: say so before any work
            why = (f"solver {self._solver!r} is named without qp_solver, so no QP-first screening runs (name "
                   "qp_solver too)" if checks else
                   f"{type(self).__name__} has no cone constraint, so its QP is solved by the solver itself (pass "
                   "them as solver_options)")
            raise InvalidInputError(f"qp_solver_options: expected none here: {why}")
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

    # ------------------------------------------------------------------ the public pass methods
    def check_inputs(self, x, x_ref, u_ref, d) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Check one instant's arguments (shapes, finiteness; a warning outside the flight envelope).

        Parameters
        ----------
        x, x_ref, u_ref, d
            As for :meth:`solve`.

        Returns
        -------
        tuple of numpy.ndarray
            ``(x, x_ref, u_ref, d)`` as float arrays.
        """
        N, nx, nu, nd = self.horizon, self.model.nx, self.model.nu, self.model.nd
        checked = (as_array("x", x, (nx,)), as_array("x_ref", x_ref, (N + 1, nx)),
                   as_array("u_ref", u_ref, (N, nu)), as_array("d", d, (N, nd)))
        if self._envelope is not None:
            lower, upper = self._envelope
            # A dozen numbers: a comparison of Python floats costs a fifth of numpy's three calls.
            outside = [i for i, (v, lo, hi) in enumerate(zip(checked[0].tolist(), lower, upper, strict=True))
                       if v < lo or v > hi]
            if outside:  # solvable, but the linearization and the tube's remainder bound are not for it
                names = [self.model.model.state_names[i] for i in outside]
                warnings.warn(f"x: the state is outside the model's flight envelope in {', '.join(names)}; the "
                              "LTV model (9) and the remainder bound of (20) are not meant for it", RuntimeWarning,
                              stacklevel=3)
        return checked

    def linearize(self, x: np.ndarray, u: np.ndarray, d: np.ndarray) -> Linearization:
        """The LTV model (9) along the nonlinear prediction from ``x`` under ``u`` and ``d``.

        Parameters
        ----------
        x : numpy.ndarray, shape (nx,)
            The state the prediction starts from.
        u : numpy.ndarray, shape (N, nu)
            The input sequence predicted along.
        d : numpy.ndarray, shape (N, nd)
            The disturbance estimate over the horizon; all three checked (:meth:`check_inputs`).

        Returns
        -------
        Linearization
            Checked finite along the prediction.
        """
        return linearize_rollout(self.model, x, u, d, check_inputs=False)

    def solve_pass(self, lin: Linearization, x_ref: np.ndarray, u_ref: np.ndarray,
                   bounds: PassBounds) -> PassOutcome:
        """Solve the convex problem once around ``lin``: the one place a linearized problem is solved.

        Parameters
        ----------
        lin : Linearization
            From :meth:`linearize`.
        x_ref : numpy.ndarray, shape (N + 1, nx)
            The reference states over the horizon.
        u_ref : numpy.ndarray, shape (N, nu)
            The reference inputs over the horizon.
        bounds : PassBounds
            The right-hand sides of the contractive constraints (:meth:`bounds_at`).

        Returns
        -------
        PassOutcome
            ``accepted`` False when the solve is infeasible, failed or inaccurate beyond
            :data:`FEASIBILITY_TOL`; the status is kept either way.
        """
        route = self.fast_route()
        if route is not None:
            fast = route.solve(lin, x_ref, u_ref, bounds.J0, bounds.J0_delta)
            if fast is not None:
                return self._fast_outcome(route, lin, x_ref, u_ref, bounds, *fast)
            # The cone solve's certificate failed: the cvxpy path (Clarabel on the whole problem) settles it.
            route.pending = None
        self.set_parameters(lin, x_ref, u_ref, bounds)  # hook 5
        outcome = self.optimize()
        common = dict(status=outcome.status, lin=lin, bounds=bounds, path=outcome.path, solver=outcome.solver)
        if not self.accept(outcome.status):
            return PassOutcome(accepted=False, **common)
        return PassOutcome(accepted=True, u=lin.u + self.du.value, x=lin.x + self.dx.value, J=self.cost_value(),
                           active=self.active_constraints(), fields=MappingProxyType(self.pass_fields(lin)),
                           **common)

    def fast_route(self):
        """The fast route of :meth:`solve_pass` (:mod:`.fast`), or None when this controller takes the cvxpy path.

        Decided at the first pass (constraints of yours may be added until then); why a controller
        takes the cvxpy path: :func:`.fast.ineligibility`.

        Returns
        -------
        FastRoute or None
        """
        if not self._fast_decided:
            self._fast_decided = True
            self._fast_route = _fast.FastRoute(self) if _fast.ineligibility(self) is None else None
        return self._fast_route

    def _fast_outcome(self, route, lin: Linearization, x_ref, u_ref, bounds: PassBounds, data, sol) -> PassOutcome:
        """The :class:`PassOutcome` of a pass the fast route settled.

        Its Parameters, solution and multipliers are written into the cvxpy objects by :meth:`conclude`,
        :meth:`dual` or :meth:`active_constraints`, whichever comes first: once per step, not per pass.
        """
        route.pending = (data, sol, bounds, x_ref, u_ref)
        self._solved = True
        self._last_path = "qp" if sol.path == "qp" else "socp"
        solver = sol.solver if sol.path == "qp" else "DAQP-SQP"
        if sol.du is None:
            return PassOutcome(False, sol.status, lin, bounds, sol.path, solver)
        x = sol.x if sol.x is not None else lin.x + (data.S @ sol.du.ravel()).reshape(lin.x.shape)
        fields = MappingProxyType({"J_delta": sol.J_delta} if route.tube else {})
        active = route.active(sol, bounds.J0, bounds.J0_delta, ACTIVE_DUAL_TOL, ACTIVE_MARGIN_TOL)
        return PassOutcome(True, sol.status, lin, bounds, sol.path, solver, lin.u + sol.du, x, sol.J, active, fields)

    def conclude(self, passes: tuple[PassOutcome, ...], accepted: PassOutcome | None, instant: PassBounds, *,
                 x: np.ndarray, d: np.ndarray, start: float, **fields) -> SolveResult:
        """The instant's :class:`SolveResult` from its passes.

        Parameters
        ----------
        passes : tuple of PassOutcome
            Every pass attempted at the instant, in order (at least one).
        accepted : PassOutcome or None
            The pass whose solution is applied; None falls back to the warm start of the
            first pass (Remark 3: it satisfies every constraint of the instant).
        instant : PassBounds
            The bounds of the first pass (reported as ``J0``, ``J0_delta``).
        x, d : numpy.ndarray
            The instant's state and disturbance estimate.
        start : float
            ``time.perf_counter()`` at the start of the instant (for ``solve_time``).
        **fields
            Further :class:`SolveResult` fields (``iterations``, ...).
        """
        # "socp" when a cone constraint shaped a pass: the cone solver's or the fast route's cone solve ("sqp").
        path = "socp" if any(p.path in ("socp", "sqp") for p in passes) else "qp"
        solver = next(p.solver for p in reversed(passes) if (p.path == "qp") == (path == "qp"))
        if accepted is not None:
            extra = {k: v for k, v in accepted.fields.items() if k in _RESULT_FIELDS}
            extra.update(self.step_fields(accepted.u, accepted.lin, x, d, accepted))  # hook 7
            return SolveResult(status=accepted.status, u=accepted.u, x=accepted.x, J=accepted.J, J0=instant.J0,
                               J0_delta=instant.J0_delta, J_bound=accepted.bounds.J0,
                               J_delta_bound=accepted.bounds.J0_delta, active=accepted.active, path=path,
                               solver=solver, solve_time=time.perf_counter() - start, **extra, **fields)
        lin = passes[0].lin
        extra = self.step_fields(lin.u, lin, x, d, None)
        return SolveResult(status=passes[-1].status, u=lin.u, x=lin.x, J=instant.J0, J0=instant.J0,
                           J_delta=instant.J0_delta, J0_delta=instant.J0_delta, J_bound=instant.J0,
                           J_delta_bound=instant.J0_delta, fallback=True, path=path, solver=solver,
                           solve_time=time.perf_counter() - start, **extra, **fields)

    def remember(self, result: SolveResult) -> None:
        """Keep the instant's applied sequence: the next instant's warm start (16) shifts it.

        Parameters
        ----------
        result : SolveResult
            The instant's result (:meth:`conclude`).
        """
        self._previous = result.u

    # ------------------------------------------------------------------ one solve
    def optimize(self) -> SolveOutcome:
        """Solve the convex problem with its Parameters as they are now.

        :meth:`solve_pass` sets every Parameter and calls this; call it yourself after
        changing a Parameter by hand (``ctrl.du_upper.value = ...``) to see what the problem
        does. The solution is in the Variables (``ctrl.du.value``) and the dual values
        (:meth:`dual`).

        Returns
        -------
        SolveOutcome
            Status, objective value, which path settled it (``"qp"`` or ``"socp"``) and by
            which solver.
        """
        self.sync()  # a pass of the fast route not yet written is written first: what you set by hand stays
        outcome = self._backend_impl.solve()
        self._solved = True
        self._last_path = outcome.path
        return outcome

    def accept(self, status: str) -> bool:
        """Whether the last solve gives a point to apply.

        ``optimal`` always. ``optimal_inaccurate`` (Clarabel's "AlmostSolved": the reduced
        tolerances, 5e-5, were met but not ours) only when every constraint of the problem,
        (15) and (21) included, is verified to hold within :data:`FEASIBILITY_TOL`: such a
        point is a feasible input sequence, better in cost than the warm start, so falling
        back would only throw it away. Anything else falls back (Remark 3).

        Parameters
        ----------
        status : str
            cvxpy's status of the last solve.

        Returns
        -------
        bool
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

    def active_constraints(self) -> tuple[str, ...]:
        """Labels of the inequality groups whose multiplier is positive at the last solve.

        A cone bound counts only when its relative margin is below :data:`ACTIVE_MARGIN_TOL`
        too (an interior point leaves small multipliers on a cone that holds with room).
        """
        self.sync()
        out = []
        # A solve settled by the QP-first screening has the cones' multipliers at 0 exactly.
        labels = self._linear_inequality_labels if self._last_path == "qp" else self._inequality_labels
        for label in labels:
            dual = self.dual(label)
            if dual is None or float(np.max(dual)) <= ACTIVE_DUAL_TOL:
                continue
            bound = self._cone_bounds.get(label)
            if bound is not None and bound.margin() >= ACTIVE_MARGIN_TOL:
                continue  # an interior-point residue on a constraint that holds with room to spare
            out.append(label)
        return tuple(out)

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
            (N, nx)), the single constraint's otherwise; ``None`` before a solve. For a cone
            bound (15), (21), written ``|r| <= sqrt(bound)``, the multiplier of the paper's
            form ``J <= bound`` (:meth:`ConeBound.paper_dual`).
        """
        self.sync()
        values = [c.dual_value for c in self._groups[label]]
        if any(v is None for v in values):
            return None
        bound = self._cone_bounds.get(label)
        if bound is not None:
            return bound.paper_dual(values[0])
        return np.stack([np.asarray(v, dtype=float) for v in values]) if len(values) > 1 else values[0]

    # ------------------------------------------------------------------ run state
    def reset(self) -> None:
        """Forget everything a run leaves behind: warm start, solver state.

        A reset controller gives bit-identical results to a freshly built one. The cvxpy objects keep the
        last solve's values, as on the cvxpy path (the fast route's last pass is written first).
        """
        self.sync()
        self._previous = None
        self._backend_impl.reset()
        if self._fast_route is not None:
            self._fast_route.reset()

    def precompute(self, reference_states) -> int:
        """Compute the terminal weights a run along these reference states will need, ahead of it.

        The weights are cached per equilibrium (the heading, to the degree, for the
        quadcopter); the first run through new headings pays for them (docs/design.md,
        "Facts measured"). Call this before timing a run.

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

    # ------------------------------------------------------------------ reading the math
    def describe(self) -> str:
        """The problem as the paper writes it: each group with its equation and named symbols.

        Returns
        -------
        str
            Plain text; in a notebook the controller displays the same as Markdown with LaTeX.
        """
        self.sync()
        return _describe.as_text(self)

    def _repr_markdown_(self) -> str:
        self.sync()
        return _describe.as_markdown(self)

    def user_groups(self) -> dict[str, tuple[tuple, cp.Expression | None]]:
        """Your groups (:meth:`add_constraint`): ``label -> (constraints, penalty or None)``, a copy."""
        self.sync()
        return dict(self._user_groups)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(N={self.horizon}, solver={self._solver!r}, qp_solver={self._qp_solver!r})"


__all__ = [
    "ACTIVE_DUAL_TOL", "ACTIVE_MARGIN_TOL", "COMPILE_MEMORY_SHARE", "DENSE_QP_LIMIT", "FEASIBILITY_TOL",
    "WARM_STARTS", "ConeBound", "ConvexController", "FixedAttribute", "PassBounds", "PassOutcome", "SyncedAttribute",
    "assign",
    "available_memory_mib",
]
