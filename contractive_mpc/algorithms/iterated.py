"""Iterated robust NMPC: Algorithm 2 around problem (22).

At one time instant the problem is re-linearized along its own latest solution until
``||u^{*,q} - u^{*,q-1}||_inf <= eps`` or ``max_iterations`` passes (3, as Sec. 5.3
reports). :func:`iterate` is the loop alone and runs with any of the problem classes;
with :class:`~contractive_mpc.algorithms.plain.PlainNMPC` iterated to convergence it
finds a fixed point of successive linearization, which is a KKT point of the nonlinear
program (5).

Which ``J0`` bounds pass ``q`` (docs/design.md, decision 10)
----------------------------------------------------------
Algorithm 2 does not say. Two readings, both offered (``bounds=``):

``"previous_pass"`` (default)
    The proof of Theorem 3, (41)-(42), bounds pass ``q + 1`` by the cost of pass ``q``:
    ``J^{q+1}(k) <= J^q(k)``. Here the bounds of pass ``q >= 1`` are ``J0`` and ``J0^Delta``
    of the previous pass's sequence ``u^{*,q-1}`` on its own (new) linearization, i.e. its
    nonlinear prediction. ``du = 0`` then attains the bound at every pass, as at the first, so
    no later pass can be infeasible, and the costs of the passes do not increase
    (``J^{*,q} <= J0^q``).
``"instant"``
    ``J0(k)`` and ``J0^Delta(k)`` of the warm start ``u^0`` (16) stay the bounds for every pass
    of the instant. Since pass ``q >= 1`` is linearized along ``u^{*,q-1}``, ``du = 0`` no
    longer costs ``J0(k)``: (15) can be active, or infeasible when linearization error makes
    ``u^{*,q-1}`` cost more than ``J0(k)``.

An infeasible or failed pass stops the loop and the last accepted iterate is applied; the loop
"can be stopped at any time" (Sec. 4). The numbers of both readings (infeasible passes,
tracking, passes per instant) are in docs/design.md, decision 10, and lesson 8.
"""

from __future__ import annotations

import time

from ..errors import InvalidInputError
from ..threads import single_blas_thread
from ..validation import as_array, choice, positive_float, positive_int
from .base import ConvexController
from .result import SolveResult
from .tube import TubeRobustNMPC

#: Readings of the bounds of the later passes of Algorithm 2 (module docstring).
ITERATION_BOUNDS = ("previous_pass", "instant")


def iterate(controller: ConvexController, x, x_ref, u_ref, d, *, max_iterations: int = 3, tolerance: float = 1e-3,
            u_init=None, bounds: str = "previous_pass") -> SolveResult:
    """Algorithm 2 at one instant, for any problem class of the package.

    Parameters
    ----------
    controller : ConvexController
        Supplies the convex problem solved at each pass (:class:`PlainNMPC` or a subclass).
    x, x_ref, u_ref, d
        As for :meth:`PlainNMPC.solve`.
    max_iterations : int, optional
        Passes at most.
    tolerance : float, optional
        ``eps`` of Step 6, in input units.
    u_init : array_like, shape (N, nu), optional
        Initial sequence ``u^0``; the controller's warm start (16) by default.
    bounds : {"previous_pass", "instant"}, optional
        The bounds of (15) and (21) at passes ``q >= 1`` (module docstring).

    Returns
    -------
    SolveResult
        With ``iterations``, ``iteration_costs`` (``J^{*,q}``), ``iteration_steps``
        (``||u^{*,q} - u^{*,q-1}||_inf``), ``iteration_paths`` and ``iteration_solvers``. ``J0``
        and ``J0_delta`` are the bounds of the first pass (the instant's). The controller's warm
        start is updated.

    Notes
    -----
    ``SolveResult.active`` is that of the accepted iterate. The cvxpy objects (variable
    values, ``controller.dual``) hold the last pass attempted, which is the accepted one
    unless a later pass was infeasible or failed.
    """
    start = time.perf_counter()
    if not isinstance(controller, ConvexController):
        raise InvalidInputError(f"controller: expected a problem class of the package (PlainNMPC or a subclass), "
                                f"got {type(controller).__name__}")
    max_iterations = positive_int("max_iterations", max_iterations)
    tolerance = positive_float("tolerance", tolerance)
    bounds = choice("bounds", bounds, ITERATION_BOUNDS)
    x, x_ref, u_ref, d = controller.check_inputs(x, x_ref, u_ref, d)
    N, nu = controller.horizon, controller.model.nu
    with single_blas_thread():  # the passes' small dense products gain nothing from BLAS threads
        u = controller.warm_start(u_ref) if u_init is None else as_array("u_init", u_init, (N, nu))  # u^0
        lin = controller.linearize(x, u, d)  # Step 1-3 at q = 0
        instant = pass_bounds = controller.bounds_at(lin, x_ref, u_ref)  # J0(k), J0^Delta(k) of u^0
        passes, accepted = [], []
        for q in range(max_iterations):
            if q > 0:  # Step 6 "else": u^q = u^{*,q-1}, back to Step 2
                lin = controller.linearize(x, accepted[-1].u, d)
                if bounds == "previous_pass":  # (41)-(42): bounded by the previous pass's cost
                    pass_bounds = controller.bounds_at(lin, x_ref, u_ref)
            outcome = controller.solve_pass(lin, x_ref, u_ref, pass_bounds)  # Step 4-5
            passes.append(outcome)
            if not outcome.accepted:  # infeasible or failed: stop, keep the last accepted iterate
                break
            accepted.append(outcome)
            if outcome.step <= tolerance:  # Step 6: ||u^{*,q} - u^{*,q-1}||_inf <= eps
                break
        result = controller.conclude(
            tuple(passes), accepted[-1] if accepted else None, instant, x=x, d=d, start=start,
            iterations=max(len(accepted), 1), iteration_costs=tuple(p.J for p in accepted),
            iteration_steps=tuple(p.step for p in accepted), iteration_paths=tuple(p.path for p in passes),
            iteration_solvers=tuple(p.solver for p in passes))
    controller.remember(result)
    return result


class IteratedRobustNMPC(TubeRobustNMPC):
    """Iterated robust NMPC, Algorithm 2 with problem (22).

    Parameters
    ----------
    model, Q, R
        As for :class:`~contractive_mpc.algorithms.plain.PlainNMPC`.
    max_iterations : int, optional
        Passes at most per instant (3 in Sec. 5.3).
    tolerance : float, optional
        ``eps`` of Step 6 (rad/s for the quadcopter): 0.1 rad/s, 0.05 % of the hover speed.
    bounds : {"previous_pass", "instant"}, optional
        The bounds of (15) and (21) at the later passes (:mod:`.iterated`).
    **kwargs
        Those of :class:`~contractive_mpc.algorithms.tube.TubeRobustNMPC`.
    """

    name = "iterated"
    #: The cone bounds of the class for the fast route of a pass (algorithms/fast.py); defined on each of the
    #: package's classes itself, so that a subclass of yours takes the cvxpy path.
    fast_cones = ("(15)", "(21)")
    fast_max_horizon = 10  # the longest horizon at which the fast route was measured faster (docs/design.md)

    def __init__(self, model, Q, R, *, max_iterations: int = 3, tolerance: float = 0.1,
                 bounds: str = "previous_pass", **kwargs):
        self.max_iterations = positive_int("max_iterations", max_iterations)
        self.tolerance = positive_float("tolerance", tolerance)
        self.bounds = choice("bounds", bounds, ITERATION_BOUNDS)
        super().__init__(model, Q, R, **kwargs)

    def solve(self, x, x_ref, u_ref, d) -> SolveResult:
        """One instant of Algorithm 2; see :func:`iterate`.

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
        """
        return iterate(self, x, x_ref, u_ref, d, max_iterations=self.max_iterations, tolerance=self.tolerance,
                       bounds=self.bounds)
