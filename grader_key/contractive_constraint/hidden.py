"""Hidden checks of homework 3 (grader side only)."""

from contractive_mpc.grader.homework.checks import Check
from contractive_mpc.grader.homework.handouts.contractive_constraint import (
    compare_bounds,
    compare_directions,
    compare_effort,
    compare_probes,
)

SEED = 0x6A1E_0033
INSTANCES = (("random", 3),)

CHECKS = (
    Check("(a) with J0(k) above the optimum of (14), problem (17) has the same optimum", 1.0, "contractive_problem",
          compare_bounds(("above",)), hidden=True,
          hint="minimize plain.J itself; (15) must be J <= J0, not J >= J0, and it is inactive here."),
    Check("(a) with J0(k) below the optimum of (14), problem (17) is infeasible", 1.0, "contractive_problem",
          compare_bounds(("below",)), hidden=True,
          hint="the constraint must use the Parameter plain.J0 (so that it follows plain.J0.value) and bound the "
               "whole cost plain.J."),
    Check("(a) probe points: your constraints admit exactly the points with J(k) <= J0(k)", 2.0,
          "contractive_problem", compare_probes, hidden=True,
          hint="bound the full cost (12), stage, input and terminal terms, by J0 itself (no factor, no offset)."),
    Check("(a) the feasible set of (17): minima of random linear functions of du", 1.0, "contractive_problem",
          compare_directions, hidden=True,
          hint="keep every constraint of plain.constraints (initial state, LTV model, input bounds) next to (15)."),
    Check("(b) least input effort subject to (14) and (15), for two values of J0(k)", 2.0, "effort_problem",
          compare_effort, hidden=True,
          hint="objective sum_squares(plain.du); constraints plain.constraints + [plain.J <= plain.J0]."),
)
