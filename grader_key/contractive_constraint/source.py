# %% [markdown]
# # Homework 3 — the contractive constraint (15) in cvxpy
#
# Problem (14) minimizes the cost (12) of the LTV model (9) over the input deviations. The
# contractive NMPC (17) adds one constraint,
#
# $$J(k) \le J_0(k), \tag{15}$$
#
# where $J_0(k)$ is the cost of the warm start (16). Here (14) is given to you, built in cvxpy
# in the deviations `dx`, `du` of (10): `plain.dx`, `plain.du` (variables), `plain.J` (the cost
# (12) as a cvxpy expression), `plain.constraints` (initial state, LTV model, input bounds),
# `plain.problem` (= minimize `plain.J` subject to `plain.constraints`) and `plain.J0`, a
# `cp.Parameter` holding $J_0(k)$.
#
# **How it is graded.** By what your problem computes, not by how it is written: the grader
# changes `plain.J0.value`, solves your problem, minimizes other linear functions of `du`
# over its feasible set, and asks whether given points are feasible. So use the *Parameter*
# `plain.J0` (not the number in it), and keep every constraint of (14).
# `contractive_mpc.algorithms` (which contains (15) already) cannot be imported while grading.
# Tolerances: optimal values `rtol = 1e-5`, solutions `atol = 1e-4`.

# %%
import cvxpy as cp

from contractive_mpc.grader.homework.handouts.contractive_constraint import pendulum_plain_problem
from contractive_mpc.grader.homework.public import check

plain = pendulum_plain_problem(seed=1)
plain.problem.solve(solver="CLARABEL")
print(f"optimum of (14): {plain.problem.value:.4f};  J0(k) = cost of du = 0: {plain.J0.value:.4f}")

# %% [markdown]
# ## (a) Problem (17)
#
# Return a new `cp.Problem`: the objective and constraints of `plain.problem` plus (15).
# Do not solve it here.


# %%
def contractive_problem(plain):
    """Return problem (17): problem (14) with the contractive constraint J(k) <= J0(k)."""
    ### BEGIN SOLUTION
    return cp.Problem(cp.Minimize(plain.J), plain.constraints + [plain.J <= plain.J0])
    ### END SOLUTION


# %% [check]
check("contractive_constraint", part="a")

# %% [markdown]
# With the objective $J$ itself, (15) only says "no worse than the warm start": it is inactive
# whenever $J_0(k)$ is at least the optimum of (14), which is always the case in the nominal
# problem (the paper: "this constraint is never active"). It binds as soon as the objective
# is something else. Sec. 2 reads (17) as a multi-objective problem; try it:
#
# ## (b) Least input effort under (15)
#
# Return the problem that minimizes the input effort $\sum_i \|\delta u_i\|^2$ subject to the
# constraints of (14) and (15). For $J_0(k)$ between the optimum of (14) and the cost of
# $\delta u = 0$ the constraint (15) is active at its solution.


# %%
def effort_problem(plain):
    """Return: minimize sum_i |du_i|^2 subject to the constraints of (14) and J(k) <= J0(k)."""
    ### BEGIN SOLUTION
    return cp.Problem(cp.Minimize(cp.sum_squares(plain.du)), plain.constraints + [plain.J <= plain.J0])
    ### END SOLUTION


# %% [check]
check("contractive_constraint")

# %% [markdown]
# ## Questions (not graded)
#
# 1. Solve your problem (17) twice, with `plain.J0.value` above and below the optimum of (14).
#    What are the two solver statuses, and why?
# 2. In (b), read the dual value of (15) for several $J_0$: how does it change as $J_0$
#    approaches the optimum of (14)?
#
# **Submit** this notebook (or a `.py` file with the two functions).
