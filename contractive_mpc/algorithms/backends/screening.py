"""QP-first screening of the cone constraints (15) and (21).

Why it is exact
---------------
Let the problem be ``min J`` over a set ``S`` (the LTV model (9), the input box U and any
linear constraint) intersected with the cone constraints ``C`` ((15), (21) and any other
second-order cone). If the minimizer ``x*`` of ``J`` over ``S`` alone lies in ``C``, it is
feasible for the whole problem and no feasible point can do better (``S ∩ C`` is a subset of
``S``): ``x*`` is the optimum with the cones, and the cones' multipliers are zero. So the
problem without its cones, a QP, is solved first by a QP solver; its point is accepted when
every cone holds (checked numerically, to :data:`SCREEN_RTOL` relative); otherwise the whole
problem is solved by the cone solver. (15) is inactive on every first pass by construction
(docs/design.md, decision 1) and (21) on most instants, so most solves end at the QP.

The QP is derived from the same cvxpy problem: the same Variables, Parameters and objective
and the same constraint objects without the cone groups, so both solvers write the same
Variables and dual values.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from .outcome import SolveOutcome

#: Relative tolerance of the cone check at the QP point (``lhs <= rhs (1 + SCREEN_RTOL)``).
#: An accepted point satisfies the cones to this tolerance, tighter than the cone solver's
#: own feasibility tolerance (1e-7).
SCREEN_RTOL = 1e-9


@dataclass(frozen=True)
class ConeCheck:
    """A group of cone constraints and a numeric test of them at the Variables' current values.

    Attributes
    ----------
    label : str
        The group's label (e.g. ``"(15)"``).
    constraints : tuple of cvxpy.Constraint
        The group's constraints (their dual values are set to 0 when the QP point is accepted).
    holds : callable () -> bool
        Whether every constraint of the group holds at the current values, to
        :data:`SCREEN_RTOL`.
    """

    label: str
    constraints: tuple
    holds: Callable[[], bool]


def generic_check(label: str, constraints: Sequence[cp.Constraint]) -> ConeCheck:
    """A :class:`ConeCheck` by cvxpy's own evaluation, ``Constraint.violation`` (slower than a cone's numpy twin).

    Parameters
    ----------
    label : str
        The group's label.
    constraints : sequence of cvxpy.Constraint
        The group's cone constraints.

    Returns
    -------
    ConeCheck
    """

    def holds() -> bool:
        for con in constraints:
            if any(v.value is None for v in con.variables()):
                # A variable that only this group has (an epigraph of yours): the QP left it unset, so the QP
                # cannot say the group holds; the whole problem decides.
                return False
            rhs = con.args[-1].value
            scale = 1.0 + (float(np.max(np.abs(rhs))) if rhs is not None else 0.0)
            if float(np.max(con.violation())) > SCREEN_RTOL * scale:
                return False
        return True

    return ConeCheck(label, tuple(constraints), holds)


class Screened:
    """Solve the QP first and the whole problem only when a cone constraint is violated.

    Parameters
    ----------
    qp : DirectSolve or CvxpySolve
        The problem without its cone constraints.
    full : DirectSolve or CvxpySolve
        The whole problem.
    checks : sequence of ConeCheck
        The cone groups left out of ``qp``.
    """

    def __init__(self, qp, full, checks: Sequence[ConeCheck]):
        self.qp, self.full, self.checks = qp, full, tuple(checks)
        self.path = "qp"

    def reset(self) -> None:
        """Reset both solvers."""
        self.qp.reset()
        self.full.reset()

    def solve(self) -> SolveOutcome:
        """The QP; the whole problem only when a cone check fails at the QP's point (module docstring).

        Returns
        -------
        SolveOutcome
        """
        first = self.qp.solve()
        if first.status == cp.OPTIMAL and all(check.holds() for check in self.checks):
            for check in self.checks:
                for con in check.constraints:
                    con.save_dual_value(np.zeros(con.shape) if con.shape else 0.0)
            return first
        whole = self.full.solve()
        return SolveOutcome(whole.status, whole.value, "socp", first.solver_time + whole.solver_time,
                            first.iterations + whole.iterations, whole.solver)
