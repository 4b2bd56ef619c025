"""Plausible wrong answers to the homework, one mistake each.

A wrong answer is the reference solution (``contractive_mpc.grader.instructor.build.solution_script``)
with a few exact text replacements, so that the mistake is the only difference and no
complete solution is kept in the tests. ``fails`` lists the checks it must fail (name
prefixes, e.g. ``"Hidden: (a) A_c"``), ``passes`` the ones it must still pass: that is
the partial credit. Together the wrong answers of an exercise fail every hidden check
(``tests/test_grader.py`` checks that).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Wrong:
    """One wrong answer."""

    assignment: str
    name: str
    mistake: str
    replace: tuple[tuple[str, str], ...]
    fails: tuple[str, ...]
    passes: tuple[str, ...] = ()


WRONG = (
    # ---------------------------------------------------------------- homework 1: Jacobians
    Wrong("pendulum_jacobians", "sin_for_cos", "the derivative of sin(theta) taken as sin(theta)",
          (("np.cos(theta)", "np.sin(theta)"),),
          fails=("Hidden: (a) A_c", "Hidden: (b) forward Euler", "Hidden: (c) RK4: A", "Public: (a) continuous"),
          passes=("Hidden: (a) B_c", "Public: (a) continuous_jacobians returns")),
    Wrong("pendulum_jacobians", "mass_not_inertia", "the torque divided by m instead of m l^2",
          (("B_c = np.array([[0.0], [1.0 / inertia]])", "B_c = np.array([[0.0], [1.0 / params.mass]])"),),
          fails=("Hidden: (a) B_c", "Hidden: (c) RK4: B"), passes=("Hidden: (a) A_c", "Hidden: (c) RK4: A")),
    Wrong("pendulum_jacobians", "euler_without_identity", "dF/dx of x + Ts f taken as Ts A_c",
          (("return np.eye(2) + Ts * A_c, Ts * B_c", "return Ts * A_c, Ts * B_c"),),
          fails=("Hidden: (b) forward Euler",), passes=("Hidden: (a) A_c", "Hidden: (a) B_c", "Hidden: (c) RK4")),
    Wrong("pendulum_jacobians", "rk4_as_euler", "the RK4 A replaced by the Euler one",
          (("A = I2 + h / 6 * (A1 + 2 * dk2_dx + 2 * dk3_dx + dk4_dx)", "A = I2 + h * A1"),),
          fails=("Hidden: (c) RK4: A",), passes=("Hidden: (c) RK4: B", "Hidden: (b) forward Euler")),
    Wrong("pendulum_jacobians", "rk4_b_without_chain", "u enters each k_j only directly, not through its point",
          (("A2 @ (h / 2 * B1) + B2", "B2"), ("A3 @ (h / 2 * dk2_du) + B3", "B3"), ("A4 @ (h * dk3_du) + B4", "B4")),
          fails=("Hidden: (c) RK4: B",), passes=("Hidden: (c) RK4: A", "Hidden: (a)")),
    # ---------------------------------------------------------------- homework 2: warm start and J0
    Wrong("warm_start_cost", "zero_last_move", "the paper's 0 appended as an absolute input",
          (("u_ref[-1:]])", "np.zeros_like(u_ref[-1:])])"),),
          fails=("Hidden: (a) u^0 drops", "Hidden: (c) J0"),
          passes=("Hidden: (a) at the first instant", "Hidden: (b)")),
    Wrong("warm_start_cost", "no_first_instant", "no case for the first instant (u_prev is None)",
          (("    if u_prev is None:\n        return u_ref.copy()\n", ""),),
          fails=("Hidden: (a) at the first instant",), passes=("Hidden: (a) u^0 drops", "Hidden: (b)", "Hidden: (c)")),
    Wrong("warm_start_cost", "terminal_weight_q", "the terminal state weighed by Q",
          (("ex[-1] @ P @ ex[-1]", "ex[-1] @ Q @ ex[-1]"),),
          fails=("Hidden: (b) the terminal term", "Hidden: (c) J0"), passes=("Hidden: (b) the stage terms",)),
    Wrong("warm_start_cost", "no_input_cost", "the input term u~^T R u~ forgotten",
          ((" + eu[i] @ R @ eu[i]", ""),),
          fails=("Hidden: (b) the stage terms", "Hidden: (c) J0"), passes=("Hidden: (b) the terminal term",)),
    Wrong("warm_start_cost", "unshifted_rollout", "the prediction simulated under u_prev, not under u^0",
          (("u0 = shift_warm_start(u_prev, u_ref)", "u0 = np.asarray(u_prev, dtype=float)"),),
          fails=("Hidden: (c) J0",), passes=("Hidden: (a)", "Hidden: (b)")),
    # ---------------------------------------------------------------- homework 3: constraint (15)
    Wrong("contractive_constraint", "no_constraint", "(14) returned as it is",
          (("return cp.Problem(cp.Minimize(plain.J), plain.constraints + [plain.J <= plain.J0])",
            "return plain.problem"),),
          fails=("Hidden: (a) with J0(k) below", "Hidden: (a) probe points", "Hidden: (a) the feasible set"),
          passes=("Hidden: (a) with J0(k) above", "Hidden: (b)")),
    Wrong("contractive_constraint", "reversed", "J(k) >= J0(k) (not convex: cvxpy refuses it)",
          (("return cp.Problem(cp.Minimize(plain.J), plain.constraints + [plain.J <= plain.J0])",
            "return cp.Problem(cp.Minimize(plain.J), plain.constraints + [plain.J >= plain.J0])"),),
          fails=("Hidden: (a) with J0(k) above", "Hidden: (a) with J0(k) below", "Hidden: (a) probe points"),
          passes=("Hidden: (b)",)),
    Wrong("contractive_constraint", "number_not_parameter", "the current value of J0 instead of the Parameter",
          (("return cp.Problem(cp.Minimize(plain.J), plain.constraints + [plain.J <= plain.J0])",
            "return cp.Problem(cp.Minimize(plain.J), plain.constraints + [plain.J <= plain.J0.value])"),),
          fails=("Hidden: (a) with J0(k) below", "Hidden: (a) probe points", "Hidden: (a) the feasible set"),
          passes=("Hidden: (a) with J0(k) above",)),
    Wrong("contractive_constraint", "relaxed_bound", "J(k) <= 1.2 J0(k)",
          (("return cp.Problem(cp.Minimize(plain.J), plain.constraints + [plain.J <= plain.J0])",
            "return cp.Problem(cp.Minimize(plain.J), plain.constraints + [plain.J <= 1.2 * plain.J0])"),),
          fails=("Hidden: (a) probe points", "Hidden: (a) the feasible set"),
          passes=("Hidden: (a) with J0(k) above", "Hidden: (a) with J0(k) below")),
    Wrong("contractive_constraint", "dropped_model", "(15) alone, without the constraints of (14)",
          (("return cp.Problem(cp.Minimize(plain.J), plain.constraints + [plain.J <= plain.J0])",
            "return cp.Problem(cp.Minimize(plain.J), [plain.J <= plain.J0])"),),
          fails=("Hidden: (a) with J0(k) above", "Hidden: (a) the feasible set"),
          passes=("Hidden: (a) probe points", "Hidden: (b)")),
    Wrong("contractive_constraint", "effort_objective_j", "the effort problem minimizes J again",
          (("cp.Minimize(cp.sum_squares(plain.du))", "cp.Minimize(plain.J)"),),
          fails=("Hidden: (b) least input effort",), passes=("Hidden: (a)",)),
    Wrong("contractive_constraint", "effort_without_15", "the effort problem forgets (15)",
          (("cp.Minimize(cp.sum_squares(plain.du)), plain.constraints + [plain.J <= plain.J0])",
            "cp.Minimize(cp.sum_squares(plain.du)), plain.constraints)"),),
          fails=("Hidden: (b) least input effort",), passes=("Hidden: (a)",)),
    # ---------------------------------------------------------------- homework 4: Algorithm 2
    Wrong("algorithm2_loop", "two_norm", "the 2-norm instead of the infinity norm",
          (("np.max(np.abs(np.asarray(u_new, dtype=float) - np.asarray(u_old, dtype=float)))",
            "np.linalg.norm(np.asarray(u_new, dtype=float) - np.asarray(u_old, dtype=float))"),),
          fails=("Hidden: (a) Step 6",)),
    Wrong("algorithm2_loop", "signed_max", "the largest signed difference (no absolute value)",
          (("np.max(np.abs(np.asarray(u_new, dtype=float) - np.asarray(u_old, dtype=float)))",
            "np.max(np.asarray(u_new, dtype=float) - np.asarray(u_old, dtype=float))"),),
          fails=("Hidden: (a) Step 6",)),
    Wrong("algorithm2_loop", "strict_less", "< eps instead of <= eps",
          (("dtype=float))) <= eps)", "dtype=float))) < eps)"),),
          fails=("Hidden: (a) a difference of exactly eps", "Hidden: (b) the loop stops"),
          passes=("Hidden: (a) Step 6", "Hidden: (b) solve gets")),
    Wrong("algorithm2_loop", "never_relinearize", "every solve linearized along u^0",
          (("        u_q = u_new\n    return", "    return"),),
          fails=("Hidden: (b) solve gets", "Hidden: (b) returns the last"), passes=("Hidden: (b) the loop stops",)),
    Wrong("algorithm2_loop", "one_more_iteration", "max_iterations + 1 solves",
          (("for _ in range(max_iterations):", "for _ in range(max_iterations + 1):"),),
          fails=("Hidden: (b) the loop stops",), passes=("Hidden: (b) solve gets", "Hidden: (a)")),
    Wrong("algorithm2_loop", "compare_with_u0", "every solution compared with u^0 instead of the previous one",
          (("if converged(u_new, u_q, eps):", "if converged(u_new, np.asarray(u0, dtype=float), eps):"),),
          fails=("Hidden: (b) the loop stops",), passes=("Hidden: (a)",)),
    Wrong("algorithm2_loop", "none_on_failure", "None returned when a solve fails",
          (("            break\n        u_new = np.asarray",
            "            return None, steps\n        u_new = np.asarray"),),
          fails=("Hidden: (b) a failed solve",), passes=("Hidden: (b) solve gets", "Hidden: (b) the loop stops")),
    Wrong("algorithm2_loop", "returns_linearization", "the last linearization sequence returned instead of u*",
          (("    return u_star, steps", "    return u_q, steps"),),
          fails=("Hidden: (b) returns the last",), passes=("Hidden: (b) solve gets", "Hidden: (b) the loop stops")),
    # ---------------------------------------------------------------- homework 5: tube
    Wrong("tube_worst_case", "signed_a", "A_i instead of |A_i| in the recursion",
          (("np.abs(lin.A[i]) @ w[i]", "lin.A[i] @ w[i]"),),
          fails=("Hidden: (a) without remainder",), passes=("Hidden: (b)", "Hidden: (c)")),
    Wrong("tube_worst_case", "no_remainder", "the remainder bound left out",
          ((" @ rho_d[i] + r\n", " @ rho_d[i]\n"),),
          fails=("Hidden: (a) the remainder term",), passes=("Hidden: (a) without remainder",)),
    Wrong("tube_worst_case", "no_disturbance", "the disturbance term |B_d| rho left out",
          ((" + np.abs(lin.B_d[i]) @ rho_d[i]", ""),),
          fails=("Hidden: (a) without remainder", "Hidden: (a) the remainder term")),
    Wrong("tube_worst_case", "sign_corner", "the corner x_i + sign(x_i - x_ref,i) w_i (right for a diagonal Q only)",
          (('out[i] = corners[np.argmax(np.einsum("vi,ij,vj->v", e, W, e))]',
            "out[i] = x[i] + np.sign(x[i] - x_ref[i]) * width[i]"),),
          fails=("Hidden: (b) x_delta",), passes=("Hidden: (a)", "Hidden: (c)")),
    Wrong("tube_worst_case", "sum_of_squares", "the squares of the two norms added instead of their sum squared",
          (("(norm(x[i] - x_ref[i], Q) + norm(width[i], Q)) ** 2",
            "norm(x[i] - x_ref[i], Q) ** 2 + norm(width[i], Q) ** 2"),),
          fails=("Hidden: (c) J^Delta",), passes=("Hidden: (a)", "Hidden: (b)")),
)
