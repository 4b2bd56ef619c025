"""What one solve of a controller's convex problem reports, whatever the backend."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SolveOutcome:
    """Outcome of one solve; the solution itself is in the cvxpy Variables and dual values.

    Attributes
    ----------
    status : str
        cvxpy's status name (``"optimal"``, ``"optimal_inaccurate"``, ``"infeasible"``, ...).
    value : float
        Objective value (NaN without a solution).
    path : str
        ``"qp"`` when the problem without its cone constraints settled it (the QP-first
        screening accepted the point, or the problem has no cones); ``"socp"`` when the whole
        problem, cones included, was solved.
    solver_time : float
        Wall time spent inside the solver calls (data update and solve), in seconds.
    iterations : int
        Solver iterations, summed over the calls of this solve.
    solver : str
        The solver that settled it (cvxpy name): the QP solver on the ``"qp"`` path of a
        screened problem, the cone solver on ``"socp"``.
    """

    status: str
    value: float
    path: str
    solver_time: float = 0.0
    iterations: int = 0
    solver: str = ""
