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
# offsets of the reference, the input bounds, $\mathcal J_0(k)$. This lesson is about the package's
# internals, the subpackage `contractive_mpc.algorithms.backends` (`docs/design.md`, decision 11), and
# opens that loop:
#
# 1. why the problem can be compiled once (DPP: the solver's data are an *affine* function of the
#    parameters), checked numerically on `backends.compiled.CompiledProblem`;
# 2. what `backends.direct.DirectSolve` does with that affine map (update the solver's numbers in place),
#    and that it gives the same answer as `Problem.solve`;
# 3. the *QP-first screening* of the cone constraints (15) and (21) (`backends.screening`): a solve
#    settled by the QP, one settled by the cone solver, `SolveResult.path`, and the share over a run;
# 4. how (15) $\mathcal J(k) \le \mathcal J_0(k)$ is handed to the solver: as the second-order cone
#    $\|r\| \le \sqrt{\mathcal J_0}$ with $\mathcal J = \|r\|^2$, and what the literal form would cost.

# %%
import time
import warnings

import cvxpy as cp
import numpy as np

import contractive_mpc as cm
from contractive_mpc import settings
from contractive_mpc.algorithms.backends import CompiledProblem, DirectSolve
from contractive_mpc.scenarios import climb_forward_land
from contractive_mpc.simulation import simulate

np.set_printoptions(precision=4, suppress=True, linewidth=110)
warnings.filterwarnings("ignore", message="Solution may be inaccurate")   # see lesson 3
print("fast mode:", settings.fast_mode())
scenario = climb_forward_land(seed=0)
model = cm.DiscreteModel(cm.Quadcopter())
N = 3
x = np.zeros(12)
x[[1, 2, 3]] = [0.2, 0.6, 0.3]        # 0.2 m east, 0.6 m up, 0.3 m/s forward: off the reference
x_ref, u_ref = scenario.reference(scenario.Ts * (120 + np.arange(N + 1)))
u_ref, d_hat = u_ref[:N], np.tile([0.3, 0.1, -0.2], (N, 1))

plain = cm.PlainNMPC(model, scenario.Q, scenario.R, horizon=N)
res = plain.solve(x, x_ref, u_ref, d_hat)
print(res.status, f"J* = {res.J:.4f}, J0 = {res.J0:.4f}, solver {plain.solver}, backend {plain.backend!r}")
print("DPP:", plain.problem.is_dcp(dpp=True))


# %% [markdown]
# ## 1. The data are affine in the parameters
#
# cvxpy turns the problem into a cone program,
#
# $$\min_z \tfrac12 z^\top P z + q^\top z \quad \text{s.t.}\quad A z + b \in \mathcal K,$$
#
# where $z$ stacks $\tilde x$, $\tilde u$ and cvxpy's auxiliary variables and $\mathcal K$ is a product of
# cones (here zeros for the equalities and the non-negative orthant for the input box). A problem is
# *DPP* (disciplined parametrized programming) when $P, q, A, b$ depend affinely on the parameters, so
# cvxpy can compute that map once: $\mathrm{vec}(A, b) = T_A\,[p; 1]$, and likewise for $P$ and $q$, with
# $p$ the stacked parameter values. `CompiledProblem(problem, solver)` compiles once, keeps the tensors,
# and `form()` reads the Parameters and returns the data. Check the affinity: move the parameter `e_x`
# (the offset $x^r_i - x_{ref,i}$ of the cost) along a direction $\Delta$ and look at the second difference.

# %%
compiled = CompiledProblem(plain.problem, plain.solver)
print(f"cone program for {plain.solver}: {compiled.n} variables, {compiled.m} rows "
      f"({compiled.dims.zero} equalities, {compiled.dims.nonneg} inequalities)")


def solver_data(compiled):
    data = compiled.form()
    return data.P.toarray(), data.q, data.A.toarray(), data.b


base = plain.e_x.value.copy()
direction = np.random.default_rng(0).normal(size=base.shape)
samples = []
for t in (0.0, 1.0, 2.0):
    plain.e_x.value = base + t * direction
    samples.append(solver_data(compiled))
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
    A_base, measured = solver_data(compiled)[2], set()
    for parameter in plain.problem.parameters():
        saved = parameter.value.copy()
        parameter.value = saved + np.random.default_rng(1).normal(size=saved.shape)
        if np.max(np.abs(solver_data(compiled)[2] - A_base)) > 0:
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
# parameter values into one vector $p$, multiply by the fixed tensors, and hand the numbers to the solver.
#
# ## 2. Updating the solver in place
#
# `Problem.solve` redoes more than that at every call: it re-applies the parameters through scipy's
# sparse constructors, builds a new solver and maps the solution back through cvxpy's reduction chain.
# `DirectSolve(problem, solver, options, path)` (what `backend="direct"` builds for CLARABEL, DAQP and
# PIQP) keeps the compiled tensors and one solver workspace, updates its numbers at every solve (the
# sparsity pattern never changes), and writes the solution back into the cvxpy Variables and dual
# values. Its `solve()` returns a `SolveOutcome`: status, objective value, path, the time spent inside the
# solver and its iterations. Same problem, same answer; here for the plain problem's QP solver, DAQP:

# %%
direct = DirectSolve(plain.problem, plain.solver, {}, "qp")


def best_of(solve, repeats=30):
    """The fastest of `repeats` calls: its return value and its wall time in ms."""
    best = (None, np.inf)
    for _ in range(repeats):
        start = time.perf_counter()
        out = solve()
        elapsed = time.perf_counter() - start
        if elapsed < best[1]:
            best = (out, elapsed)
    return best[0], 1e3 * best[1]


outcome, t_direct = best_of(direct.solve)
du_direct = plain.du.value.copy()


def cvxpy_solve():
    plain.problem.solve(solver=plain.solver)
    return plain.problem.status


status_cvxpy, t_cvxpy = best_of(cvxpy_solve)
print(f"DirectSolve.solve: {outcome.status}, J* = {outcome.value:.6f}, {t_direct:.2f} ms "
      f"(of which inside {plain.solver} {1e3 * outcome.solver_time:.2f} ms, {outcome.iterations} iteration(s))")
print(f"Problem.solve:     {status_cvxpy}, J* = {plain.problem.value:.6f}, {t_cvxpy:.2f} ms")
print("largest |du_direct - du_cvxpy|:", np.max(np.abs(du_direct - plain.du.value)), "rad/s")
assert outcome.status == status_cvxpy == "optimal"
assert np.allclose(du_direct, plain.du.value, atol=1e-6)

# %% [markdown]
# The times depend on the machine (and are not what the tests check); the ratio is what to look at. The
# benchmarks (`benchmarks/README.md`) measure it over whole runs. `ctrl.optimize()` is the same call for
# a controller's own backend, with its Parameters as they are now.
#
# ## 3. The QP-first screening of (15) and (21)
#
# (15) and (21) are second-order cones, so the contractive, tube and iterated problems need a cone solver
# (CLARABEL by default). But the problem *without* them is a QP, and if the QP's optimum happens to
# satisfy the cones it is the optimum of the whole problem, exactly: it is feasible, and nothing in a
# smaller set can do better; the cones' multipliers are then zero. So each solve runs the QP first (DAQP)
# and calls the cone solver only when a cone is violated at the QP's point. `SolveResult.path` (and
# `SolveOutcome.path`) says which settled it: `"qp"` or `"socp"`.
#
# At our state the tube problem (22) is settled by the QP. Then lower $\mathcal J_0^\Delta$ by hand to just
# below the QP point's worst-case cost, `tube.sqrt_J0_delta` being the Parameter $\sqrt{\mathcal J_0^\Delta}$,
# and call `tube.optimize()`: the QP's point now violates (21), and the cone solver takes the whole problem.

# %%
tube = cm.TubeRobustNMPC(model, scenario.Q, scenario.R, horizon=N, wind_bound=scenario.wind_bound)
print(f"tube problem: solver {tube.solver}, screening with {tube.qp_solver}")
res_t = tube.solve(x, x_ref, u_ref, d_hat)
print(f"solve:            path {res_t.path!r}, J = {res_t.J:.4f}, J_delta = {res_t.J_delta:.4f} <= "
      f"J0_delta = {res_t.J0_delta:.4f}; multiplier of (21) {tube.dual('(21)'):.1e}")

always_cone = cm.TubeRobustNMPC(model, scenario.Q, scenario.R, horizon=N, wind_bound=scenario.wind_bound,
                                qp_solver=None)          # no screening: CLARABEL every time
res_cone = always_cone.solve(x, x_ref, u_ref, d_hat)
print(f"without screening: path {res_cone.path!r}, max |u_screened - u_cone| = "
      f"{np.abs(res_t.u - res_cone.u).max():.1e} rad/s")

tube.sqrt_J0_delta.value = np.sqrt(0.999 * res_t.J_delta)
tightened = tube.optimize()
print(f"J0_delta lowered to {0.999 * res_t.J_delta:.4f}: {tightened.status}, path {tightened.path!r}, "
      f"objective {tightened.value:.4f}, {tightened.iterations} iterations in all; multiplier of (21) "
      f"{tube.dual('(21)'):.3g}, of (15) {tube.dual('(15)'):.1e}")

# %% [markdown]
# The tightened problem costs a little more, its (21) is active with a positive multiplier, and its
# `SolveOutcome` counts the iterations of both solvers (the QP's and the cone solver's).
#
# ### Over a run
#
# How often does the QP settle a solve? In the iterated controller of Sec. 5.1 (three passes per
# instant), a thin wrapper logs every `SolveResult`; `iteration_paths` has the path of each pass.

# %%
class Recorder:
    """A controller for simulate() that keeps every SolveResult of the controller it wraps."""

    def __init__(self, ctrl):
        self.ctrl, self.model, self.horizon, self.name = ctrl, ctrl.model, ctrl.horizon, ctrl.name
        self.results = []

    def reset(self):
        self.ctrl.reset()
        self.results = []

    def solve(self, x, x_ref, u_ref, d):
        self.results.append(self.ctrl.solve(x, x_ref, u_ref, d))
        return self.results[-1]


n_steps = settings.steps(scenario.n_steps, 100)
runs = {}
for label, qp_solver in (("screened", "auto"), ("cone solver every time", None)):
    recorder = Recorder(cm.IteratedRobustNMPC(model, scenario.Q, scenario.R, horizon=N,
                                              wind_bound=scenario.wind_bound, qp_solver=qp_solver))
    runs[label] = (recorder, simulate(recorder, scenario, n_steps=n_steps))
recorder, run = runs["screened"]
passes = [path for r in recorder.results for path in r.iteration_paths]
by_pass = [[r.iteration_paths[q] for r in recorder.results if len(r.iteration_paths) > q] for q in range(3)]
print(f"{len(recorder.results)} instants, {len(passes)} passes: {passes.count('qp') / len(passes):.0%} of the passes "
      f"settled by the QP, {np.mean([r.path == 'qp' for r in recorder.results]):.0%} of the instants entirely")
print("by pass: " + ", ".join(f"q = {q + 1}: {paths.count('qp') / len(paths):.0%}" for q, paths in enumerate(by_pass)))
for label, (_, r) in runs.items():
    print(f"{label:<24}: median step {1e3 * np.median(r.solve_time[1:]):.1f} ms, RMS error "
          f"{r.summary()['rms_position_error']:.4f} m")
deviation = np.abs(runs["screened"][1].u - runs["cone solver every time"][1].u).max()
print(f"largest difference of the applied inputs between the two runs: {deviation:.1e} rad/s")

# %% [markdown]
# The same two runs drawn: at which instants the cone solver settled a pass of the screened run, and what
# each step cost with the screening and without it.

# %%
import matplotlib.pyplot as plt

from contractive_mpc import plotting

with plotting.style():
    fig, (ax_path, ax_time) = plt.subplots(2, 1, sharex=True, figsize=(7.0, 4.4), height_ratios=[1, 2.2])
    for q in range(3):
        t_cone = [run.t[k] for k, r in enumerate(recorder.results)
                  if len(r.iteration_paths) > q and r.iteration_paths[q] == "socp"]
        ax_path.plot(t_cone, np.full(len(t_cone), q + 1), "|", markersize=9, color=f"C{q}")
    ax_path.set_yticks([1, 2, 3], [f"pass {q}" for q in (1, 2, 3)])
    ax_path.set_ylim(0.5, 3.5)
    ax_path.set_title("instants at which the cone solver settled a pass (screened run)")
    for label, (_, r) in runs.items():
        ax_time.plot(r.t[1:], 1e3 * r.solve_time[1:], linewidth=0.9, label=label)
    ax_time.set_yscale("log")
    ax_time.set_ylim(top=6 * ax_time.get_ylim()[1])   # room for the legend above the curves
    ax_time.set_xlabel("time $t$ [s]")
    ax_time.set_ylabel("solve time per step [ms]")
    ax_time.legend(loc="upper center", ncols=2, frameon=False)
    plt.show()

# %% [markdown]
# In this run the first two passes never needed the cone solver: at the first, the bounds are the costs
# of the warm start, loose under the paper's reading (lesson 6); at the second, the costs of the first
# pass's sequence on its new linearization (`docs/design.md`, decision 10), still far from the fixed point.
# At the third, with steps of a fraction of a rad/s, (21) binds at a share of the instants (lesson 6) and
# the cone solver takes over. Both runs fly the same closed loop, to the solvers' tolerances; the screened
# one saves the cone solves it does not need.

# %% [markdown]
# ### A solver you name is the one that solves
#
# The screening is what `solver="auto"` does. A solver you *name* solves every problem itself: with
# `solver="SCS"` the QP-first screening is off (`qp_solver` stays `None`), so every step is SCS's, and the
# result says so (`SolveResult.solver`; `summary()` counts `solved_by[<SOLVER>]`). Name `qp_solver` too and
# the screening comes back in front of your solver. Both ways, on the contractive problem (17) for the first
# steps of Sec. 5.1:

# %%
short = settings.steps(40, 15)
ways = {"auto (screened)": {}, "SCS named": {"solver": "SCS"},
        "SCS named, DAQP screening": {"solver": "SCS", "qp_solver": "DAQP"}}
named_runs = {}
for label, kwargs in ways.items():
    ctrl = cm.ContractiveNMPC(model, scenario.Q, scenario.R, horizon=N, **kwargs)
    named_runs[label] = simulate(ctrl, scenario, n_steps=short)
    summary = named_runs[label].summary()
    counts = {k[len("solved_by["):-1]: v for k, v in summary.items() if k.startswith("solved_by[")}
    print(f"{label:<27} solver {ctrl.solver:<8} qp_solver {str(ctrl.qp_solver):<5}: steps settled by {counts}, "
          f"median step {1e3 * np.median(named_runs[label].solve_time[1:]):.1f} ms, "
          f"RMS {summary['rms_position_error']:.5f} m")

# %% [markdown]
# Named alone, SCS settles every step, and its first-order accuracy shows in the RMS error's last digits;
# behind the screening, the QP settles the steps where (15) is inactive (every one here, `docs/design.md`,
# decision 1) and SCS is never called: the results are the QP's, whatever cone solver stands behind it.
# With the defaults (the fast route, `docs/design.md`, decision 17) even the QP solver is not called here:
# the QP's minimizer without the input box, $-H^{-1} f$, already lies in the box, so it is the QP's
# solution, and the result names it `CHOLESKY` (the factorization that gave it).
#
# ## 4. How (15) reaches the solver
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
print(contractive.constraints["(15)"][0])     # as cvxpy sees it: PnormApprox is its class of the 2-norm (exact for p = 2)
print(f"J = {contractive.J.value:.6f},  |r|^2 = {cp.norm(contractive.cost_residual).value ** 2:.6f}")

J0 = cp.Parameter(nonneg=True, value=res_c.J0)
others = [c for label, group in contractive.constraints.items() if label != "(15)" for c in group]
forms = {
    "cone |r| <= sqrt(J0)": contractive.problem,
    "literal J <= J0": cp.Problem(cp.Minimize(contractive.J), others + [contractive.J <= J0]),
}
solutions, iterations = {}, {}
for label, problem in forms.items():
    data, _, _ = problem.get_problem_data(cp.CLARABEL, enforce_dpp=True)
    problem.solve(solver=cp.CLARABEL, **contractive.solver_options)
    solutions[label], iterations[label] = contractive.du.value.copy(), problem.solver_stats.num_iters
    print(f"{label:22s} cones {data['dims'].soc}, Clarabel iterations {iterations[label]}, J* = {problem.value:.6f}")
gap = np.max(np.abs(solutions["cone |r| <= sqrt(J0)"] - solutions["literal J <= J0"]))
print("largest difference of du between the two forms:", gap)

# %% [markdown]
# Both forms give the same solution; the cone form gives Clarabel one cone for (15) instead of one per
# term of (12), and fewer iterations. Its multiplier $\mu$ belongs to $\|r\| \le \sqrt{\mathcal J_0}$;
# `ctrl.dual("(15)")` reports the multiplier of the paper's form, $\lambda = \mu / (2\sqrt{\mathcal J_0})$
# (the two Lagrangians have the same stationary point; `tests/test_backends.py` checks the same conversion
# for (21) against $d\mathcal J^*/d\mathcal J_0^\Delta$ by finite differences).

# %%
assert res.status == "optimal" and res.path == "qp"
assert res_t.path == "qp" and np.abs(res_t.u - res_cone.u).max() < 1e-4          # the screening is exact
assert tightened.status == "optimal" and tightened.path == "socp" and tube.dual("(21)") > 1e-3
assert by_pass[0].count("qp") == len(by_pass[0]) and 0 < passes.count("qp") < len(passes)
assert all(r.fallback_count == 0 and r.completed for _, r in runs.values()) and deviation < 1e-2
assert gap < 1e-5 and iterations["cone |r| <= sqrt(J0)"] <= iterations["literal J <= J0"]
assert set(named_runs["SCS named"].solved_by) == {"SCS"}                      # a named solver solves every step
assert set(named_runs["auto (screened)"].solved_by) <= {"DAQP", "CHOLESKY"}  # the default screens (15) with a QP
assert set(named_runs["SCS named, DAQP screening"].solved_by) <= {"DAQP", "SCS"}

# %% [markdown]
# ## Questions
#
# 1. `L_Q` is not a Parameter of `PlainNMPC`, while `L_P` is. Why does the package need to change
#    the terminal factor between instants but not the stage factor, and what would making `L_Q` a
#    Parameter cost in the compiled problem (exercise above)?
# 2. Show that $\lambda = \mu / (2\sqrt{\mathcal J_0})$: write the KKT stationarity condition of
#    $\min \mathcal J$ s.t. $\mathcal J \le \mathcal J_0$ and of the cone form, and compare.
# 3. The screening's argument needs the QP's point to satisfy every cone *to a tolerance*
#    (`backends.screening.SCREEN_RTOL`). What could go wrong with a loose one? Under the other reading
#    of Algorithm 2's bounds, `bounds="instant"` (lesson 8), $\tilde{\mathbf u} = 0$ no longer attains the
#    bounds of the later passes. Predict what that does to the share of passes the QP settles, then
#    measure it with the `Recorder` above.
