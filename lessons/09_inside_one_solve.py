# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     notebook_metadata_filter: -jupytext.text_representation.jupytext_version
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Lesson 9: inside one solve
#
# Every controller of the package builds **one** cvxpy problem at construction and changes only the
# values of its `cp.Parameter`s at each instant: the linearization $A_{k+i|k}, B_{k+i|k}$ of (11), the
# offsets of the reference, the input bounds, $\mathcal J_0(k)$. This lesson opens that loop:
#
# 1. why the problem can be compiled once (DPP: the solver's data are an *affine* function of the
#    parameters), checked numerically;
# 2. what `ClarabelProgram` does with that affine map (update Clarabel's numbers in place), and that it
#    gives the same answer as `Problem.solve`;
# 3. how (15) $\mathcal J(k) \le \mathcal J_0(k)$ is handed to the solver: as the second-order cone
#    $\|r\| \le \sqrt{\mathcal J_0}$ with $\mathcal J = \|r\|^2$, and what the literal form would cost.

# %%
import time

import cvxpy as cp
import numpy as np

import contractive_mpc as cm
from contractive_mpc import settings
from contractive_mpc.algorithms.clarabel_program import ClarabelProgram
from contractive_mpc.scenarios import climb_forward_land

np.set_printoptions(precision=4, suppress=True, linewidth=110)
print("fast mode:", settings.fast_mode(), "(nothing here depends on it)")
scenario = climb_forward_land(seed=0)
model = cm.DiscreteModel(cm.Quadcopter())
N = 3
x = np.zeros(12)
x[[1, 2, 3]] = [0.2, 0.6, 0.3]        # 0.2 m east, 0.6 m up, 0.3 m/s forward: off the reference
x_ref, u_ref = scenario.reference(scenario.Ts * (120 + np.arange(N + 1)))
u_ref, d_hat = u_ref[:N], np.tile([0.3, 0.1, -0.2], (N, 1))

plain = cm.PlainNMPC(model, scenario.Q, scenario.R, horizon=N)
res = plain.solve(x, x_ref, u_ref, d_hat)
print(res.status, f"J* = {res.J:.4f}, J0 = {res.J0:.4f}, backend = {plain.backend!r}")
print("DPP:", plain.problem.is_dcp(dpp=True))


# %% [markdown]
# ## 1. The data are affine in the parameters
#
# cvxpy turns the problem into a cone program for Clarabel,
#
# $$\min_z \tfrac12 z^\top P z + q^\top z \quad \text{s.t.}\quad A z + s = b,\ s \in \mathcal K,$$
#
# where $z$ stacks $\tilde x$, $\tilde u$ and cvxpy's auxiliary variables. A problem is *DPP*
# (disciplined parametrized programming) when $P, q, A, b$ depend affinely on the parameters, so cvxpy
# can compute that map once. Check it: move the parameter `e_x` (the offset $x^r_i - x_{ref,i}$ of
# the cost) along a direction $\Delta$ and look at the second difference of $A$, $b$ and $q$.

# %%
def solver_data(problem):
    data, _, _ = problem.get_problem_data(cp.CLARABEL, enforce_dpp=True)
    return data["P"].toarray(), data["q"] if "q" in data else data["c"], data["A"].toarray(), data["b"]

base = plain.e_x.value.copy()
direction = np.random.default_rng(0).normal(size=base.shape)
samples = []
for t in (0.0, 1.0, 2.0):
    plain.e_x.value = base + t * direction
    samples.append(solver_data(plain.problem))
plain.e_x.value = base
for name, d0, d1, d2 in zip(("P", "q", "A", "b"), *samples, strict=True):
    second = np.max(np.abs(d2 - 2 * d1 + d0))
    print(f"{name}: shape {np.shape(d0)}, largest change {np.max(np.abs(d1 - d0)):.3g}, "
          f"second difference {second:.1e}")
    assert second <= 1e-9 * (1 + np.max(np.abs(d0)))

# %% [markdown]
# ### Your turn: which parameters reach the constraint matrix $A$?
#
# `plain.problem.parameters()` lists the nine Parameters of problem (14): the cost offsets `e_x`, `e_u`
# and `L_P_e_N`, the terminal factor `L_P`, the LTV model `A`, `B_u` and its residual `c` of (9), and the
# input bounds `du_lower`, `du_upper`. Predict from (9)-(12) which of them change the matrix $A$ of the
# cone program (the others can only move $q$ or $b$), and replace `...` by the set of their names. The
# check moves each Parameter and looks.

# %% tags=["your-turn"]
constraint_matrix_parameters = ...  # a set of Parameter names, e.g. {"e_x"}

# %% tags=["check"]
if constraint_matrix_parameters is ...:
    print("not attempted yet: replace ... in the cell above by your answer, then run it and this cell again")
else:
    A_base, measured = solver_data(plain.problem)[2], set()
    for parameter in plain.problem.parameters():
        saved = parameter.value.copy()
        parameter.value = saved + np.random.default_rng(1).normal(size=saved.shape)
        if np.max(np.abs(solver_data(plain.problem)[2] - A_base)) > 0:
            measured.add(parameter.name())
        parameter.value = saved
    assert set(constraint_matrix_parameters) == measured, (
        f"not quite: {sorted(set(constraint_matrix_parameters))}; which Parameters multiply a variable in (9) or in the cost?")
    print(f"correct: {sorted(measured)} multiply variables; every other Parameter enters q or b only")

# %% [markdown] tags=["solution"]
# <details><summary>Solution</summary>
#
# `A` and `B_u` multiply $\tilde x_i$ and $\tilde u_i$ in the rows of (9), and `L_P` multiplies
# $\tilde x_N$ in the terminal residual $L_P \tilde x_N + L_P e_N$; the offsets, the residual `c` and the
# bounds are constants:
#
# ```python
# constraint_matrix_parameters = {"A", "B_u", "L_P"}
# ```
#
# </details>

# %% [markdown]
# Only $b$ moves with `e_x`: cvxpy gives the weighted residual $L_Q(\tilde x_i + e_{x,i})$ an auxiliary
# variable of its own, defined by an equality row, so the offset lands on the right-hand side; $A$ moves
# with $A_{k+i|k}, B_{k+i|k}$ and $L_P$. In every case the map is affine, so a solve needs only: gather the
# parameter values into one vector $p$, multiply by the fixed tensor, and hand the numbers to the solver.
#
# ## 2. Updating Clarabel in place
#
# `Problem.solve` redoes more than that at every call: it re-applies the parameters through scipy's
# sparse constructors, builds a new Clarabel solver and maps the solution back through cvxpy's
# reduction chain. `ClarabelProgram` (the package's default `backend="direct"`) keeps the tensors,
# keeps one Clarabel solver and calls its `update` with the new nonzeros (the sparsity pattern never
# changes); the solution is written back into the cvxpy variables and dual values. Same problem, same
# answer:

# %%
program = ClarabelProgram(plain.problem, plain.solver_options)

def best_of(solve, repeats=30):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        status = solve()
        times.append(time.perf_counter() - start)
    return status, 1e3 * min(times)

status_direct, t_direct = best_of(program.solve)
du_direct, J_direct = plain.du.value.copy(), program.value

def cvxpy_solve():
    plain.problem.solve(solver=cp.CLARABEL, **plain.solver_options)
    return plain.problem.status

status_cvxpy, t_cvxpy = best_of(cvxpy_solve)
print(f"ClarabelProgram.solve: {status_direct}, J* = {J_direct:.6f}, {t_direct:.2f} ms "
      f"(of which inside Clarabel {1e3 * program.call_time:.2f} ms)")
print(f"Problem.solve:         {status_cvxpy}, J* = {plain.problem.value:.6f}, {t_cvxpy:.2f} ms")
print("largest |du_direct - du_cvxpy|:", np.max(np.abs(du_direct - plain.du.value)), "rad/s")
assert status_direct == status_cvxpy == "optimal"
assert np.allclose(du_direct, plain.du.value, atol=1e-6)

# %% [markdown]
# The times depend on the machine (and are not what the tests check); the ratio is what to look at. The
# benchmarks (`benchmarks/README.md`) measure it over whole runs.
#
# ## 3. How (15) reaches the solver
#
# The cost (12) is the squared norm of one stacked residual,
# $\mathcal J = \|r\|^2$ with $r = \big(L_Q(x_i - x_{ref,i}),\ L_R(u_i - u_{ref,i}),\ L_P(x_N - x_{ref,N})\big)$,
# so (15) is the cone $\|r\| \le \sqrt{\mathcal J_0}$: the same set. The package writes it that way (the
# Parameter is `sqrt_J0`); written literally, cvxpy turns each squared term of (12) into a cone of its
# own plus an epigraph variable. Compare the cone programs and Clarabel's iterations at $N = 10$.

# %%
N10 = 10
x_ref10, u_ref10 = scenario.reference(scenario.Ts * (120 + np.arange(N10 + 1)))
contractive = cm.ContractiveNMPC(model, scenario.Q, scenario.R, horizon=N10)
res_c = contractive.solve(x, x_ref10, u_ref10[:N10], np.tile([0.3, 0.1, -0.2], (N10, 1)))
print(contractive.constraints["(15)"][0])
print(f"J = {contractive.J.value:.6f},  |r|^2 = {cp.norm(contractive.cost_residual).value ** 2:.6f}")

J0 = cp.Parameter(nonneg=True, value=res_c.J0)
others = [c for label, group in contractive.constraints.items() if label != "(15)" for c in group]
forms = {
    "cone |r| <= sqrt(J0)": contractive.problem,
    "literal J <= J0": cp.Problem(cp.Minimize(contractive.J), others + [contractive.J <= J0]),
}
solutions = {}
for label, problem in forms.items():
    data, _, _ = problem.get_problem_data(cp.CLARABEL, enforce_dpp=True)
    problem.solve(solver=cp.CLARABEL, **contractive.solver_options)
    solutions[label] = contractive.du.value.copy()
    print(f"{label:22s} cones {data['dims'].soc}, Clarabel iterations {problem.solver_stats.num_iters}, "
          f"J* = {problem.value:.6f}")
gap = np.max(np.abs(solutions["cone |r| <= sqrt(J0)"] - solutions["literal J <= J0"]))
print("largest difference of du between the two forms:", gap)
assert gap < 1e-5

# %% [markdown]
# Both forms give the same solution; the cone form gives Clarabel one cone for (15) instead of one per
# term of (12), and fewer iterations (here 8 against 12; 8 against 11 at $N = 50$ in the benchmarks). Its multiplier
# $\mu$ belongs to $\|r\| \le \sqrt{\mathcal J_0}$; `ctrl.dual("(15)")` reports the multiplier of the
# paper's form, $\lambda = \mu / (2\sqrt{\mathcal J_0})$ (the two Lagrangians have the same stationary
# point; `tests/test_clarabel_program.py` checks the same conversion for (21) against
# $d\mathcal J^*/d\mathcal J_0^\Delta$ by finite differences).
#
# ## Questions
#
# 1. `L_Q` is not a Parameter of `PlainNMPC`, while `L_P` is. Why does the package need to change
#    the terminal factor between instants but not the stage factor, and what would making `L_Q` a
#    Parameter cost in the compiled problem (exercise above)?
# 2. Show that $\lambda = \mu / (2\sqrt{\mathcal J_0})$: write the KKT stationarity condition of
#    $\min \mathcal J$ s.t. $\mathcal J \le \mathcal J_0$ and of the cone form, and compare.
# 3. Why can `ClarabelProgram` keep one solver and only update its numbers, while a problem whose
#    *structure* changed (a new constraint, a longer horizon) needs a new one?
