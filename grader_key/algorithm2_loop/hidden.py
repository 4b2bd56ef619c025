"""Hidden checks of homework 4 (grader side only)."""

from contractive_mpc.grader.homework.checks import Check
from contractive_mpc.grader.homework.handouts.algorithm2_loop import (
    compare_all,
    compare_call_arguments,
    compare_call_count,
    compare_flags,
    compare_result,
)

SEED = 0x6A1E_0044
INSTANCES = (("tests", 2), ("norm", 2), ("tie_rule", 1), ("converges", 3), ("max_iterations", 2), ("tie", 2),
             ("fails", 2), ("fails_first", 1))
_LOOPS = ("converges", "max_iterations", "tie")

CHECKS = (
    Check("(a) Step 6 uses the infinity norm of the whole difference, with absolute values", 1.0, "converged",
          compare_flags, kinds=("tests", "norm"), hidden=True,
          hint="take the largest |u_new - u_old| over all entries (not the 2-norm, not the signed maximum)."),
    Check("(a) a difference of exactly eps counts as converged (<=)", 0.5, "converged", compare_flags,
          kinds=("tie_rule",), hidden=True, hint="Step 6 reads ||.||_inf <= eps."),
    Check("(b) solve gets u^0, then each new solution u^{*,q-1}", 1.5, "iterate", compare_call_arguments,
          kinds=_LOOPS, hidden=True,
          hint="after a solve that did not converge, the next linearization sequence is the solution just found."),
    Check("(b) the loop stops at convergence (including ||.||_inf == eps) and after max_iterations solves", 1.5,
          "iterate", compare_call_count, kinds=_LOOPS, hidden=True,
          hint="compare each solution with the sequence it was linearized along; stop when they agree within eps "
               "or when solve has been called max_iterations times."),
    Check("(b) returns the last solution and the steps ||u^{*,q} - u^q||_inf", 1.5, "iterate", compare_result,
          kinds=_LOOPS, hidden=True,
          hint="u_star is the last solution returned by solve; steps has one entry per accepted solve."),
    Check("(b) a failed solve (None) ends the loop and keeps the last accepted solution (u^0 if none)", 1.0,
          "iterate", compare_all, kinds=("fails", "fails_first"), hidden=True,
          hint="do not call solve again after it returned None, and do not return None."),
)
