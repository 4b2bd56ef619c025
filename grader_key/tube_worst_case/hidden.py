"""Hidden checks of homework 5 (grader side only)."""

from contractive_mpc.grader.homework.checks import Check, array_close, scalar_close
from contractive_mpc.grader.homework.handouts.tube_worst_case import TOL

SEED = 0x6A1E_0055
INSTANCES = (("tube_linear", 3), ("tube_remainder", 3), ("vertex", 4), ("cost", 4))

CHECKS = (
    Check("(a) without remainder (M = 0): w_0 = 0 and w_{i+1} = |A_i| w_i + |B_d,i| rho_i", 1.5, "outer_tube",
          array_close(**TOL, what="width"), kinds=("tube_linear",), hidden=True,
          hint="the tube starts at zero width and uses absolute values |A_i| and |B_d,i| element-wise "
               "(a bound on |A e| for every |e| <= w), not A itself."),
    Check("(a) the remainder term: + remainder.bound(z_i) with z_i = (w_i, 0, rho_i)", 1.5, "outer_tube",
          array_close(**TOL, what="width"), kinds=("tube_remainder",), hidden=True,
          hint="evaluate the bound at the current half-widths (w_i, zeros for the inputs, rho_i) and add it."),
    Check("(b) x_delta: the corner of each box farthest from the reference (Q, terminal P)", 2.0,
          "worst_case_trajectory", array_close(**TOL, what="x_delta"), kinds=("vertex",), hidden=True,
          hint="with a full (non-diagonal) weight the farthest corner is not x_i + sign(x_i - x_ref,i) w_i: "
               "compare the weighted deviation of all 2^nx corners; the terminal stage uses P."),
    Check("(c) J^Delta: (|x_i - x_ref,i|_Q + |w_i|_Q)^2 per stage, inputs as in (12), terminal with P", 2.0,
          "worst_case_cost", scalar_close(**TOL, what="J_delta"), kinds=("cost",), hidden=True,
          hint="square the *sum* of the two norms (not the sum of their squares); |v|_Q = sqrt(v^T Q v)."),
)
