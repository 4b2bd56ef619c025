"""Hidden checks of homework 2 (grader side only)."""

from contractive_mpc.grader.homework.checks import Check, array_close, scalar_close
from contractive_mpc.grader.homework.handouts.warm_start_cost import COST_TOL, SHIFT_TOL

SEED = 0x6A1E_0022
INSTANCES = (("shift", 4), ("first", 2), ("stage", 3), ("terminal", 3), ("j0", 4))

CHECKS = (
    Check("(a) u^0 drops the first move, keeps the others in order and appends the last reference input", 1.5,
          "shift_warm_start", array_close(**SHIFT_TOL, what="u0"), kinds=("shift",), hidden=True,
          hint="u0[i] = u_prev[i + 1] for i < N - 1 and u0[N - 1] = u_ref[N - 1]; the input size nu may be > 1."),
    Check("(a) at the first instant (u_prev is None) u^0 is the reference input", 0.5, "shift_warm_start",
          array_close(**SHIFT_TOL, what="u0"), kinds=("first",), hidden=True,
          hint="with no previous solution, return a copy of u_ref."),
    Check("(b) the stage terms of (12): x~_i^T Q x~_i + u~_i^T R u~_i for i = 0 .. N-1", 1.5, "trajectory_cost",
          scalar_close(**COST_TOL, what="J"), kinds=("stage",), hidden=True,
          hint="on these instances the terminal state sits on its reference: only Q and R count. Sum the stages "
               "i = 0 .. N-1 and weigh the inputs with R."),
    Check("(b) the terminal term x~_N^T P x~_N", 1.0, "trajectory_cost", scalar_close(**COST_TOL, what="J"),
          kinds=("terminal",), hidden=True,
          hint="on these instances only the terminal state deviates: it is weighed by P, not by Q, and only once."),
    Check("(c) J0(k): the cost (12) of the prediction from x0 under u^0", 2.5, "warm_start_cost",
          scalar_close(**COST_TOL, what="J0"), kinds=("j0",), hidden=True,
          hint="x[0] = x0 and x[i + 1] = step(x[i], u0[i]) with the *shifted* sequence u0, then (12) on (x, u0)."),
)
