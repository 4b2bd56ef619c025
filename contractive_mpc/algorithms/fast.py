"""The fast route of a pass: :mod:`contractive_mpc.fastpath` behind ``ConvexController.solve_pass``.

When it is taken
----------------
For the package's own problem classes (:class:`PlainNMPC`, :class:`ContractiveNMPC`,
:class:`TubeRobustNMPC`, :class:`IteratedRobustNMPC`; a subclass of yours takes the cvxpy
path) up to the horizon each class declares (``fast_max_horizon``: 10 for the plain and the
iterated controller, 5 for the contractive and the tube controller, where the route was
measured faster than the cvxpy path: the pass function's products of the sparse condensed
matrices grow as N^3, docs/design.md), with no constraint of yours (``add_constraint``), the
default solvers (DAQP on the condensed QP; with cones, DAQP screening in front of CLARABEL:
what ``"auto"`` picks up to ``DENSE_QP_LIMIT``, named or not), no solver options and the
direct backend. Anything else
takes the cvxpy path of :mod:`.backends`, unchanged. ``CONTRACTIVE_MPC_FAST_ROUTE=0`` in the
environment turns the route off (to compare the two; ``CONTRACTIVE_MPC_FAST`` is another switch,
the lessons' shortened runs).

What it does
------------
A pass is then: the rollout Jacobians (the same function, the same bits), one call of the
compiled pass function (:mod:`~contractive_mpc.fastpath.passdata`), the 12-variable box QP (its
minimizer without the box where that lies inside it, else DAQP), the cone checks, and where a cone
is violated the certified cone solve on the condensed inputs (:mod:`~contractive_mpc.fastpath.conesolve`).
Where its certificate fails the pass is solved by the cvxpy path (Clarabel on the whole problem):
:attr:`PassOutcome.path` is ``"qp"``, ``"sqp"`` (the certified cone solve) or ``"socp"`` (Clarabel).

The cvxpy objects are kept as the cvxpy path leaves them, written when they are read
(:class:`~.base.SyncedAttribute`: ``ctrl.du``, ``ctrl.problem``, ``ctrl.constraints``,
``dual()``, ``describe()``, ``ctrl.sync()``, ...; a closed loop that reads nothing writes
nothing): the Parameters hold the last pass attempted, the Variables ``dx``, ``du`` its
solution and every constraint its dual value, in cvxpy's conventions
(the multipliers of the LTV model (9) and of the initial state from the stationarity of the
Lagrangian in ``dx``, a backward recursion; tested against the cvxpy path in
``tests/test_fastpath.py``), so ``dual()``, ``active_constraints()`` and a student's reading of
``ctrl.du.value`` work as before. The bounds, ``J``, ``J^Delta`` and the active sets are
computed from the arrays at hand, without reading a cvxpy value; the reported tube
(decision 9) is one compiled call (:mod:`~contractive_mpc.fastpath.tubefunction`).
"""

from __future__ import annotations

import os

import numpy as np

from ..fastpath.fastpass import FastPass, PassSolution
from ..fastpath.tubefunction import TubeFunction
from ..linearization import Linearization
from ..validation import all_finite

#: Environment variable that turns the fast route off when set to "0".
ROUTE_ENV = "CONTRACTIVE_MPC_FAST_ROUTE"

#: The solver (and screening QP solver) the route stands for, by whether the problem has cones.
ROUTE_SOLVERS = {False: ("DAQP", None), True: ("CLARABEL", "DAQP")}


def _no_fallback(data) -> None:
    """The fast pass's fallback here: None, and the caller takes the cvxpy path (``FastRoute.solve``)."""
    return None


def ineligibility(ctrl) -> str | None:
    """Why the fast route does not apply to a controller, or None when it does (module docstring).

    Parameters
    ----------
    ctrl : ConvexController

    Returns
    -------
    str or None
    """
    if os.environ.get(ROUTE_ENV, "1").strip() == "0":
        return f"{ROUTE_ENV}=0"
    cones = type(ctrl).__dict__.get("fast_cones")
    if cones is None:
        return f"{type(ctrl).__name__} is not one of the package's problem classes"
    limit = type(ctrl).__dict__.get("fast_max_horizon", 0)
    if ctrl.horizon > limit:
        return f"horizon N = {ctrl.horizon} above the route's {limit} for {type(ctrl).__name__}"
    if ctrl.user_groups():
        return "constraints of your own (add_constraint)"
    if (ctrl.solver, ctrl.qp_solver) != ROUTE_SOLVERS[bool(cones)]:
        return f"solver {ctrl.solver!r} with qp_solver {ctrl.qp_solver!r}"
    if ctrl.backend != "direct" or ctrl._solver_options or ctrl._qp_solver_options:
        return "backend or solver options of your own"
    return None


class FastRoute:
    """The fast route of one controller (module docstring).

    Parameters
    ----------
    ctrl : ConvexController
        One of the package's problem classes, eligible (:func:`ineligibility`).
    """

    def __init__(self, ctrl):
        self.ctrl = ctrl
        self.cones = tuple(type(ctrl).fast_cones)
        remainder = getattr(ctrl, "remainder", None)
        self.contractive, self.tube = "(15)" in self.cones, "(21)" in self.cones
        self.fast = FastPass(ctrl.model, ctrl.horizon, ctrl._L_Q, ctrl._L_R, ctrl.u_lower, ctrl.u_upper,
                             cones=self.cones, remainder_M=None if remainder is None else remainder.M,
                             wind_bound=getattr(ctrl, "wind_bound", 0.0), compiled=ctrl.model.compiled)
        self.tube_function = (TubeFunction(ctrl.model, ctrl.horizon, remainder.M, ctrl.wind_bound,
                                           compiled=ctrl.model.compiled) if self.tube else None)
        self._cache: tuple | None = None  # (lin, x_ref, u_ref, L_P, PassData) of the last evaluation
        self._refs: tuple | None = None
        self.pending: tuple | None = None  # the last pass the route settled, not yet written (flush)

    def compile(self) -> dict[str, str]:
        """Compile the route's functions now (or load them from the cache), as a timed run needs.

        Returns
        -------
        dict of str to str
            Each function's mode after it (``"compiled"``, or ``"vm"`` where no compiler is at hand).
        """
        functions = {"pass function": self.fast.function.compiled, "value function": self.fast.values.compiled}
        if self.fast.evaluate is not None:
            functions["cone function"] = self.fast.evaluate.compiled
        if self.tube_function is not None:
            functions["tube function"] = self.tube_function.compiled
        return {name: fn.compile_now() for name, fn in functions.items()}

    def reset(self) -> None:
        """Forget the last evaluation and the pass not yet written."""
        self._cache = self._refs = self.pending = None

    # ------------------------------------------------------------------ data
    def data(self, lin: Linearization, x_ref=None, u_ref=None):
        """The pass data around ``lin`` (cached for the last one); the references of the last call by default.

        The tube's widths do not depend on the references, so the applied tube of decision 9
        (``step_fields``, which has none) is read with the instant's.

        Parameters
        ----------
        lin : Linearization
        x_ref : numpy.ndarray, shape (N + 1, nx), optional
        u_ref : numpy.ndarray, shape (N, nu), optional

        Returns
        -------
        PassData
        """
        refs = self._refs if x_ref is None else (x_ref, u_ref)
        self.ctrl._update_terminal(lin)  # Sec. 5.1: P at the rollout's terminal heading (may write the last pass)
        self._refs = refs
        x_ref, u_ref = refs
        L_P = self.ctrl._L_P
        cache = self._cache
        if cache is not None and cache[0] is lin and cache[1] is x_ref and cache[2] is u_ref and cache[3] is L_P:
            return cache[4]
        data = self.fast.data(lin, x_ref, u_ref, L_P)
        self._cache = (lin, x_ref, u_ref, L_P, data)
        return data

    def applied_tube(self, x, u, d) -> tuple[np.ndarray, np.ndarray] | None:
        """The reported tube of decision 9 from one call (:mod:`~contractive_mpc.fastpath.tubefunction`).

        Parameters
        ----------
        x : numpy.ndarray, shape (nx,)
        u : numpy.ndarray, shape (N, nu)
            The applied sequence.
        d : numpy.ndarray, shape (N, nd)

        Returns
        -------
        tuple of numpy.ndarray or None
            ``(lower, upper)``, each (N + 1, nx); None where the prediction or the tube is not finite
            (the caller's linearization then raises as it always did).
        """
        x_pred, width = self.tube_function(x, u, d)
        if not (all_finite(x_pred.reshape(-1)) and all_finite(width.reshape(-1))):
            return None
        return x_pred - width, x_pred + width

    # ------------------------------------------------------------------ one pass
    def solve(self, lin: Linearization, x_ref, u_ref, J0: float, J0_delta: float) -> tuple[object, PassSolution] | None:
        """Solve one pass.

        Parameters
        ----------
        lin : Linearization
        x_ref : numpy.ndarray, shape (N + 1, nx)
        u_ref : numpy.ndarray, shape (N, nu)
        J0, J0_delta : float
            The bounds of (15) and (21).

        Returns
        -------
        tuple or None
            ``(data, solution)``, or None when the cone solve's certificate failed (the caller then
            takes the cvxpy path).
        """
        data = self.data(lin, x_ref, u_ref)
        sol = self.fast.solve(data, J0 if self.contractive else None, J0_delta if self.tube else None,
                              fallback=_no_fallback)
        return None if sol is None else (data, sol)

    def active(self, sol: PassSolution, J0: float, J0_delta: float, dual_tol: float, margin_tol: float) -> tuple:
        """The active inequality groups at a pass's solution, as ``ConvexController.active_constraints`` reads them.

        Parameters
        ----------
        sol : PassSolution
        J0, J0_delta : float
            The bounds of (15) and (21).
        dual_tol, margin_tol : float
            ``ACTIVE_DUAL_TOL`` and ``ACTIVE_MARGIN_TOL`` of ``algorithms/base.py``.

        Returns
        -------
        tuple of str
        """
        mu = [] if sol.mu is None else sol.mu.tolist()  # a dozen numbers: Python's max is cheaper than numpy's
        box = bool(mu) and (max(mu) > dual_tol or -min(mu) > dual_tol)
        if sol.path == "qp":  # the screening's QP point has the cones' multipliers at 0 exactly
            return ("U",) if box else ()
        out = ["U"] if box else []
        cones = (("(15)", sol.lam15, sol.J, J0), ("(21)", sol.lam21, sol.J_delta, J0_delta))
        for label, lam, value, bound in cones:
            if label in self.cones and lam > dual_tol and 1.0 - np.sqrt(value / bound) < margin_tol:
                out.append(label)
        return tuple(out)

    # ------------------------------------------------------------------ the cvxpy objects
    def flush(self) -> None:
        """Write the last pass the route settled into the cvxpy objects, once: its Parameters (the class's
        ``set_parameters``), then its solution and multipliers (:meth:`write`)."""
        if self.pending is None:
            return
        (data, sol, bounds, x_ref, u_ref), self.pending = self.pending, None
        # Written at any later read: set_parameters looks up the pass's own terminal weight (Sec. 5.1) and
        # fills the caches for its linearization; the controller's state of the moment is put back after.
        ctrl = self.ctrl
        saved = (ctrl.P, ctrl._L_P, ctrl._terminal_for, getattr(ctrl, "_tube_cache", None), self._cache, self._refs)
        try:
            ctrl.set_parameters(data.lin, x_ref, u_ref, bounds)
            self.write(data, sol, bounds.J0, bounds.J0_delta)
        finally:
            ctrl.P, ctrl._L_P, ctrl._terminal_for, tube_cache, self._cache, self._refs = saved
            if hasattr(ctrl, "_tube_cache"):
                ctrl._tube_cache = tube_cache

    def write(self, data, sol: PassSolution, J0: float, J0_delta: float) -> None:
        """Put a pass's solution and multipliers into the cvxpy Variables and dual values (module docstring).

        Parameters
        ----------
        data : PassData
        sol : PassSolution
        J0, J0_delta : float
            The bounds of (15) and (21) (the cones' multipliers in their cone form scale with their roots).
        """
        ctrl = self.ctrl
        groups = ctrl.constraints
        if sol.du is None:
            ctrl.du.save_value(None)
            ctrl.dx.save_value(None)
            return
        lin = data.lin
        N, nx, nu = ctrl.horizon, ctrl.model.nx, ctrl.model.nu
        y = sol.du.ravel()
        dx = (data.S @ y).reshape(N + 1, nx)
        ctrl.du.save_value(sol.du)
        ctrl.dx.save_value(dx)
        mu = np.zeros(N * nu) if sol.mu is None else sol.mu
        lower, upper = groups["U"]
        lower.save_dual_value(np.maximum(-mu, 0.0).reshape(N, nu))
        upper.save_dual_value(np.maximum(mu, 0.0).reshape(N, nu))
        # The gradient in dx of the Lagrangian's cost terms, (1 + l15) J + l21 J^Delta, stage by stage:
        # d/dx_i J = 2 L_Q' r_i (L_P at i = N); J^Delta adds 2 c_i L_Q' r_i / |r_i|.
        r = data.M @ y + data.m
        L_Q, L_P = ctrl._L_Q, ctrl._L_P
        stages = r[:N * nx].reshape(N, nx)
        terminal = r[-nx:]
        g = np.empty((N + 1, nx))
        scale = np.full(N + 1, 2.0 * (1.0 + sol.lam15 + sol.lam21))
        if self.tube and sol.lam21:
            norms = np.append(np.sqrt(np.einsum("kj,kj->k", stages, stages)), np.sqrt(terminal @ terminal))
            with np.errstate(divide="ignore", invalid="ignore"):
                scale += np.where(norms > 0.0, 2.0 * sol.lam21 * data.weights / norms, 0.0)
        g[:N] = (stages * scale[:N, None]) @ L_Q
        g[N] = scale[N] * (terminal @ L_P)
        # Stationarity in dx of L = ... + nu_0' dx_0 + sum_i nu_{i+1}' (dx_{i+1} - A_i dx_i - B_i du_i - c_i):
        # nu_N = -g_N, nu_i = A_i' nu_{i+1} - g_i (cvxpy's dual of `lhs == rhs` is that of lhs - rhs = 0).
        nu_ = np.empty((N + 1, nx))
        nu_[N] = -g[N]
        for i in range(N - 1, -1, -1):
            nu_[i] = lin.A[i].T @ nu_[i + 1] - g[i]
        groups["(14) initial state"][0].save_dual_value(nu_[0])
        for i, con in enumerate(groups["(14) LTV model (9)"]):
            con.save_dual_value(nu_[i + 1])
        # The cones' multipliers in their cone form |r| <= sqrt(b): mu = 2 sqrt(b) lambda (ConeBound.paper_dual).
        for label, lam, bound in (("(15)", sol.lam15, J0), ("(21)", sol.lam21, J0_delta)):
            if label in self.cones:
                groups[label][0].save_dual_value(2.0 * np.sqrt(bound) * lam)


__all__ = ["ROUTE_ENV", "ROUTE_SOLVERS", "FastRoute", "ineligibility"]
