"""Iterated robust NMPC: Algorithm 2 around problem (22).

At one time instant the problem is re-linearized along its own latest solution until
``||u^{*,q} - u^{*,q-1}||_inf <= eps`` or ``max_iterations`` passes (3, as Sec. 5.3
reports). :func:`iterate` is the loop alone and runs with any of the problem classes;
with :class:`~contractive_mpc.algorithms.plain.PlainNMPC` iterated to convergence it
finds a fixed point of successive linearization, which is a KKT point of the nonlinear
program (5).

Which ``J0`` bounds iteration ``q``
-----------------------------------
The bounds of (15) and (21) are those of the time instant, ``J0(k)`` and
``J0^Delta(k)`` computed from the warm start ``u^0`` (16), and stay fixed over the
iterations (Algorithm 2 never recomputes them). Consequence, tested: every accepted
iterate satisfies ``J^{*,q}(k) <= J0(k)``, measured on its own linearization. Because the
model of iteration ``q >= 1`` is linearized along ``u^{*,q-1}`` while ``J0(k)`` came from
``u^0``, ``du = 0`` no longer costs ``J0(k)``, and (15) can be active (or even
infeasible, when linearization error makes ``u^{*,q-1}`` cost more than ``J0(k)``). An
infeasible or failed iteration stops the loop and the last accepted iterate is applied;
the loop "can be stopped at any time" (Sec. 4).
"""

from __future__ import annotations

import time

import numpy as np

from ..linearization import linearize_rollout
from ..validation import positive_float, positive_int
from .plain import PlainNMPC
from .result import SolveResult
from .tube import TubeRobustNMPC


def iterate(controller: PlainNMPC, x, x_ref, u_ref, d, *, max_iterations: int = 3, tolerance: float = 1e-3,
            u_init=None) -> SolveResult:
    """Algorithm 2 at one instant, for any problem class of the package.

    Parameters
    ----------
    controller : PlainNMPC or a subclass
        Supplies the convex problem solved at each pass.
    x, x_ref, u_ref, d
        As for :meth:`PlainNMPC.solve`.
    max_iterations : int, optional
        Passes at most.
    tolerance : float, optional
        ``eps`` of Step 6, in input units.
    u_init : array_like, shape (N, nu), optional
        Initial sequence ``u^0``; the controller's warm start (16) by default.

    Returns
    -------
    SolveResult
        With ``iterations``, ``iteration_costs`` (``J^{*,q}``) and ``iteration_steps``
        (``||u^{*,q} - u^{*,q-1}||_inf``). The controller's warm start is updated.

    Notes
    -----
    ``SolveResult.active`` is that of the accepted iterate. The cvxpy objects (variable
    values, ``controller.dual``) hold the last pass attempted, which is the accepted one
    unless a later pass was infeasible or failed.
    """
    start = time.perf_counter()
    max_iterations = positive_int("max_iterations", max_iterations)
    tolerance = positive_float("tolerance", tolerance)
    x, x_ref, u_ref, d = controller._check_step_inputs(x, x_ref, u_ref, d)
    u0 = controller.warm_start(u_ref) if u_init is None else np.array(u_init, dtype=float)
    lin = linearize_rollout(controller.model, x, u0, d)  # Step 1-3 at q = 0
    bounds = controller._instant_bounds(lin, x_ref, u_ref)  # J0(k), J0^Delta(k): fixed for the instant
    accepted, accepted_lin, status = None, lin, "not solved"
    costs, steps = [], []
    for q in range(max_iterations):
        if q > 0:  # Step 6 "else": u^q = u^{*,q-1}, back to Step 2
            lin = linearize_rollout(controller.model, x, accepted["u"], d)
        status, out = controller._solve_linearized(lin, x_ref, u_ref, bounds)  # Step 4-5
        if "u" not in out:  # infeasible or failed: stop, keep the last accepted iterate
            break
        accepted, accepted_lin, accepted_status = out, lin, status
        costs.append(out["J"])
        steps.append(float(np.max(np.abs(out["u"] - lin.u))))
        if steps[-1] <= tolerance:  # Step 6
            break
    if accepted is not None:
        status, out = accepted_status, accepted
    else:
        out = {}
    result = controller._result(status, out, accepted_lin, bounds, start, iterations=max(len(costs), 1),
                                iteration_costs=tuple(costs), iteration_steps=tuple(steps))
    controller._previous = result.u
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
        On Sec. 5.1 it takes 2.3 passes per instant on average against 2.8 at 0.01 rad/s,
        and the same RMS position error to 0.1 mm (0.3576 m against 0.3574 m).
    **kwargs
        Those of :class:`~contractive_mpc.algorithms.tube.TubeRobustNMPC`.
    """

    name = "iterated"

    def __init__(self, model, Q, R, *, max_iterations: int = 3, tolerance: float = 0.1, **kwargs):
        self.max_iterations = positive_int("max_iterations", max_iterations)
        self.tolerance = positive_float("tolerance", tolerance)
        super().__init__(model, Q, R, **kwargs)

    def solve(self, x, x_ref, u_ref, d) -> SolveResult:
        """One instant of Algorithm 2; see :func:`iterate`."""
        return iterate(self, x, x_ref, u_ref, d, max_iterations=self.max_iterations, tolerance=self.tolerance)
