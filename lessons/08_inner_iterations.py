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
# # Lesson 8: the inner iterations of Algorithm 2
#
# Linearization errors "could be large if linearization trajectories are far from the system
# operating point" (Sec. 4). Algorithm 2 therefore re-linearizes at each instant: solve (22) around
# $\mathbf u^q_k$, update $\mathbf u^{*,q}_k = \mathbf u^q_k + \tilde{\mathbf u}^{*,q}_k$, and stop when
#
# $$\|\mathbf u^{*,q}_k - \mathbf u^{*,q-1}_k\|_\infty \le \epsilon, \tag{Step 6}$$
#
# otherwise set $\mathbf u^{q+1}_k = \mathbf u^{*,q}_k$ and linearize again. Theorem 3 states that the loop
# converges to the optimal value: by the convex-combination argument of Appendix C,
# $\mathcal J^{q+1}(k) \le \mathcal J^q(k)$ (42), with $\mathcal J^q$ the cost (40) of iteration $q$.
#
# `contractive_mpc.iterate(ctrl, x, x_ref, u_ref, d, max_iterations=..., tolerance=...)` is the loop
# alone and runs with any problem class. It returns `iteration_steps`
# ($\|\mathbf u^{*,q} - \mathbf u^{*,q-1}\|_\infty$) and `iteration_costs` ($\mathcal J^{*,q}$). We run it
# with `PlainNMPC` (problem (14)) and `IteratedRobustNMPC` (problem (22)) at three states, with
# 10 iterations at most and $\epsilon = 10^{-8}$, so that we see the convergence rather than the
# stopping rule.

# %%
import warnings

import matplotlib.pyplot as plt
import numpy as np

import contractive_mpc as cm
from contractive_mpc import plotting, settings
from contractive_mpc.simulation import simulate

np.set_printoptions(precision=4, suppress=True, linewidth=110)
# cvxpy warns "Solution may be inaccurate" when Clarabel stops at reduced accuracy. The package then
# checks the point against every constraint before it uses it and keeps the solver status in the
# result (contractive_mpc/algorithms/base.py, ConvexController.accept), so the warning adds nothing to a lesson.
warnings.filterwarnings("ignore", message="Solution may be inaccurate")
# CONTRACTIVE_MPC_FAST=1 shortens every closed loop (the test suite turns it on).
print("fast mode:", settings.fast_mode())

# %%
from contractive_mpc.scenarios import climb_forward_land

scenario = climb_forward_land(seed=0)
model = cm.DiscreteModel(cm.Quadcopter())
Q, R, N = scenario.Q, scenario.R, 3
plain = cm.PlainNMPC(model, Q, R, horizon=N)
robust = cm.IteratedRobustNMPC(model, Q, R, horizon=N, wind_bound=scenario.wind_bound)
print(f"IteratedRobustNMPC defaults: max_iterations = {robust.max_iterations}, tolerance = {robust.tolerance} rad/s")

def horizon_reference(k):
    x_ref, u_ref = scenario.reference(scenario.Ts * (k + np.arange(N + 1)))
    return x_ref, u_ref[:N]


# %% [markdown]
# The states: (a) displaced from hover, (b) tilted and moving fast (far from linear), both with the
# hover warm start of a first instant, and (c) a state of the Sec. 5.1 closed loop at which (21) was
# active, with the warm start the loop had there. After `simulate` the controller keeps its last
# solution, so `robust.warm_start(u_ref)` is the warm start (16) of the next instant.

# %%
cases = {}
x = np.zeros(12)
x[[2, 3, 6]] = [0.5, 0.4, 0.2]                              # h, u, phi
cases["(a) displaced"] = (x, *horizon_reference(100), np.zeros((N, 3)), None)
x = np.zeros(12)
x[[2, 3, 4, 6, 7, 9]] = [0.3, 0.8, -0.5, 0.25, -0.2, 0.5]   # h, u, v, phi, theta, p
cases["(b) tilted, moving"] = (x, *horizon_reference(150), np.tile([0.5, -0.3, 0.2], (N, 1)), None)

probe = simulate(robust, scenario, n_steps=settings.steps(60, 15))
active = [k for k, a in enumerate(probe.active) if "(21)" in a and k > 0]
k_c = active[0] if active else probe.n_steps // 2
replay = simulate(robust, scenario, n_steps=k_c)            # the loop up to instant k_c
x_ref_c, u_ref_c = horizon_reference(k_c)
cases[f"(c) closed loop, k = {k_c}"] = (replay.x[k_c], x_ref_c, u_ref_c,
                                        np.tile(scenario.wind[k_c - 1], (N, 1)), robust.warm_start(u_ref_c))
print("steps of the probe run with (21) active:", active)


# %%
def fmt(values):
    return " ".join(f"{v:8.1e}" for v in values)

results = {}
for case, (x, x_ref, u_ref, d, u_init) in cases.items():
    for ctrl in (plain, robust):
        ctrl.reset()
        res = cm.iterate(ctrl, x, x_ref, u_ref, d, max_iterations=10, tolerance=1e-8, u_init=u_init)
        results[case, ctrl.name] = res
        steps = np.array(res.iteration_steps)
        print(f"{case:<24} {ctrl.name:>8}: {res.iterations:2d} iterations, status {res.status}, "
              f"J0 = {res.J0:.4f}, bound of the accepted pass J_bound = {res.J_bound:.4f}, active {res.active}")
        print(f"{'':>10} ||du||_inf     {fmt(steps)}")
        print(f"{'':>10} ratio          {fmt(steps[1:] / steps[:-1])}")
        print(f"{'':>10} J^q - J^(q-1)  {fmt(np.diff(res.iteration_costs))}")

# %%
with plotting.style():
    fig, axes = plt.subplots(2, len(cases), figsize=(13, 6.5), sharex=True)
    for col, case in enumerate(cases):
        for name in ("plain", "iterated"):
            res = results[case, name]
            q = np.arange(1, res.iterations + 1)
            kw = plotting.algorithm_style(name, marker="o", markersize=4)
            kw["label"] = {"plain": "PlainNMPC (14)", "iterated": "IteratedRobustNMPC (22)"}[name]
            axes[0, col].semilogy(q, res.iteration_steps, **kw)
            axes[1, col].plot(q, res.iteration_costs, **kw)
        J0_case = results[case, "plain"].J0
        if J0_case < 1.5 * max(max(results[case, name].iteration_costs) for name in ("plain", "iterated")):
            axes[1, col].axhline(J0_case, color="0.2", linestyle=(0, (4, 2)), linewidth=1.2, label=r"$\mathcal{J}_0(k)$")
        else:   # the paper's warm start: J0 far above the costs (lesson 5), off the scale
            axes[1, col].set_title(rf"$\mathcal{{J}}_0(k)$ = {J0_case:.3g}, off the scale", fontsize=10)
        axes[0, col].set_title(case, fontsize=12)
        axes[1, col].set_xlabel("inner iteration $q$")
    axes[0, 0].set_ylabel(r"$\|\mathbf{u}^{*,q} - \mathbf{u}^{*,q-1}\|_\infty$ [rad/s]")
    axes[1, 0].set_ylabel(r"$\mathcal{J}^{*,q}(k)$ (linear scale)")
    axes[0, 0].legend(fontsize=9)
    axes[1, 0].legend(fontsize=9)
    plt.show()

# %% [markdown]
# ### Your turn: how many passes does the stopping rule take?
#
# The runs above use $\epsilon = 10^{-8}$ to show the convergence. `IteratedRobustNMPC` stops much
# earlier, at its default tolerance `robust.tolerance` (printed at the top, in rad/s). From the printed
# $\|\mathbf u^{*,q} - \mathbf u^{*,q-1}\|_\infty$ of the *plain* iteration at state (b), how many passes
# (the first one included) would Algorithm 2 make with that tolerance before Step 6 stops it? Replace
# `...` by the number, or by an expression that computes it from `results`.

# %% tags=["your-turn"]
passes_needed = ...  # an integer: passes of the plain iteration at state (b) with tolerance robust.tolerance

# %% tags=["check"]
if passes_needed is ...:
    print("not attempted yet: replace ... in the cell above by your answer, then run it and this cell again")
else:
    x_b, x_ref_b, u_ref_b, d_b, _ = cases["(b) tilted, moving"]
    plain.reset()
    stopped = cm.iterate(plain, x_b, x_ref_b, u_ref_b, d_b, max_iterations=10, tolerance=robust.tolerance)
    assert passes_needed == stopped.iterations, (
        f"not quite: {passes_needed!r}; Step 6 stops after the first pass whose step is <= {robust.tolerance} rad/s, "
        "and that pass counts")
    print(f"correct: {stopped.iterations} passes, the last step {stopped.iteration_steps[-1]:.1e} rad/s; "
          f"IteratedRobustNMPC stops at max_iterations = {robust.max_iterations} whatever the step (Sec. 5.3: "
          "at most three iterations)")

# %% [markdown] tags=["solution"]
# <details><summary>Solution</summary>
#
# The pass $q$ (counting from 1) that stops is the first whose step is at most the tolerance:
#
# ```python
# steps_b = np.array(results["(b) tilted, moving", "plain"].iteration_steps)
# passes_needed = 1 + int(np.argmax(steps_b <= robust.tolerance))
# ```
#
# </details>

# %% [markdown]
# ## The loop of homework 4 and the package's
#
# Homework 4 (`contractive_mpc/grader/homework/handouts/algorithm2_loop.py`) asks for Algorithm 2 as a loop
# `iterate(solve, u0, eps, max_iterations)` over a callable `solve(u) -> u*` that does Steps 2-5 (linearize
# along `u`, solve once, return `u + du*`, or `None` when the solve failed). The package's `cm.iterate` is the
# same loop, with `solve` spelled out in the public pass methods of every problem class
# (`contractive_mpc/algorithms/base.py`): `linearize(x, u, d)` (Steps 2-3), `bounds_at(lin, x_ref, u_ref)` (the
# bounds of (15) and (21) around it), and `solve_pass(lin, x_ref, u_ref, bounds)` (Steps 4-5), which returns a
# `PassOutcome` whose `accepted` flag is the handout's `None` test. Here is the package's loop itself, as it
# stands in `contractive_mpc/algorithms/iterated.py`:

# %%
import inspect

from contractive_mpc.algorithms import iterated

source = inspect.getsource(iterated.iterate)
print(source[source.index("        for q in range(max_iterations):"):source.index("        result = controller.conclude(")])


# %% [markdown]
# The handout's `solve` from those methods, for state (a), is three lines; one call of it is the first pass
# of the package's loop, so a homework `iterate` handed this `solve` flies the package's problem (22).

# %%
def pass_solver(ctrl, x, x_ref, u_ref, d):
    """The handout's ``solve(u) -> u*``: Steps 2-5 around ``u`` with the controller's public pass methods."""
    def solve(u):
        lin = ctrl.linearize(x, u, d)                              # Steps 2-3
        outcome = ctrl.solve_pass(lin, x_ref, u_ref, ctrl.bounds_at(lin, x_ref, u_ref))   # Steps 4-5
        return outcome.u if outcome.accepted else None
    return solve


x_a, x_ref_a, u_ref_a, d_a, _ = cases["(a) displaced"]
robust.reset()
u0_a = robust.warm_start(u_ref_a)
u_star = pass_solver(robust, x_a, x_ref_a, u_ref_a, d_a)(u0_a)
robust.reset()
one_pass = cm.iterate(robust, x_a, x_ref_a, u_ref_a, d_a, max_iterations=1)
print(f"solve(u^0) equals the first pass of cm.iterate: max |difference| = {np.max(np.abs(u_star - one_pass.u)):.1e} rad/s")
assert np.allclose(u_star, one_pass.u, rtol=0, atol=1e-9)

# %% [markdown]
# ## Reading the plots
#
# Where the two curves coincide (one hides the other), no contractive constraint is active and (22)
# has the same solution as (14) at every iteration.
#
# **Which $\mathcal J_0$ bounds iteration $q$.** Algorithm 2 does not say, and the package offers both
# readings (`IteratedRobustNMPC(bounds=...)`, `iterate(..., bounds=...)`, `docs/design.md`, decision 10).
# The default, `bounds="previous_pass"`, bounds pass $q \ge 1$ by the costs of the previous pass's sequence
# $\mathbf u^{*,q-1}$ on its own new linearization, as the proof of Theorem 3 does ((41)-(42)); then
# $\tilde{\mathbf u} = 0$ attains the bounds at every pass, no later pass can be infeasible, and each pass
# improves on the previous pass's sequence. `bounds="instant"` keeps $\mathcal J_0(k)$ and
# $\mathcal J^\Delta_0(k)$ of the warm start for the whole instant; since pass $q \ge 1$ is linearized
# along $\mathbf u^{*,q-1}$ and not along $\mathbf u^0$, $\tilde{\mathbf u} = 0$ no longer costs
# $\mathcal J_0(k)$, and (15) and (21) can be active there, or infeasible; an infeasible or failed pass
# stops the loop and the last accepted iterate is applied, since the loop "can be stopped at any time"
# (Sec. 4). `SolveResult.J_bound` and `J_delta_bound` are the bounds of the accepted pass, `J0` and
# `J0_delta` those of the instant. The costs plotted above are each measured on its own linearization
# and stay below $\mathcal J_0(k)$ here under either reading.
#
# **Rate.** The plain iteration is successive linearization of the nonlinear program (5): at a fixed
# point $\tilde{\mathbf u} = 0$ and the LTV model is exact along the trajectory, which makes it a KKT
# point of (5). Each pass solves a problem whose Hessian is that of the cost alone (the second
# derivatives of the dynamics are missing, as in Gauss-Newton), so the steps shrink by a roughly
# constant factor: linear convergence, visible as a straight line on the log scale.
#
# **Theorem 3.** Compare the $\mathcal J^{*,q}$ curves with (42): where do they decrease, and where
# not? Each $\mathcal J^{*,q}$ is the optimum of a *different* convex problem (another linearization,
# and for (22) another tube), so the convex-combination argument of Appendix C, which compares
# points of one problem, does not order them.

# %% [markdown]
# ## Both bounds in closed loop (`docs/design.md`, decision 10)
#
# Three states say little about a rule that acts at every pass of every instant. Both maneuvers, each
# reading of the warm start (16) (lesson 5) and each reading of the bounds: eight closed loops of the
# iterated robust NMPC at $N = 3$. The four loops of a maneuver are flown in lockstep, one step of each in
# turn (lesson 5), so that their CPU times per step (`time.process_time` around `solve`) see the same
# machine load. Per step a `SolveResult` says how many passes were *attempted* (`iteration_paths`, one
# path per pass) and how many gave a point and were *accepted* (`iteration_costs`); a later pass that was
# attempted and not accepted was infeasible or failed, and the loop kept the last accepted iterate.

# %%
import time

from contractive_mpc.algorithms.base import ACTIVE_DUAL_TOL
from contractive_mpc.scenarios import spiral_descent


def lockstep_passes(scenario, variants, n_steps):
    """Fly IteratedRobustNMPC(**options) for each variant side by side; the per-step numbers of each."""
    Ts, N = scenario.Ts, 3
    ctrls = {v: cm.IteratedRobustNMPC(model, scenario.Q, scenario.R, horizon=N, wind_bound=scenario.wind_bound,
                                      warm_start=v[0], bounds=v[1]) for v in variants}
    try:
        model.compile_rollouts(N)                              # before the clock (lesson 5)
    except cm.ContractiveMPCError as err:                      # no compiler: the virtual machine is timed
        print("rollouts not compiled:", err)
    x_ref_all, _ = scenario.reference(Ts * np.arange(n_steps + N + 1))
    for c in ctrls.values():
        c.precompute(x_ref_all)
        c.reset()
    x = {v: np.array(scenario.x0, dtype=float) for v in variants}
    log = {v: [] for v in variants}
    for k in range(n_steps):
        x_ref, u_ref = scenario.reference(k * Ts + Ts * np.arange(N + 1))   # as simulate does
        d = np.zeros((N, 3)) if k == 0 else np.tile(scenario.wind[k - 1], (N, 1))
        for v, c in ctrls.items():
            start = time.process_time()
            res = c.solve(x[v].copy(), x_ref, u_ref[:N], d)
            cpu = time.process_time() - start
            dual_15, dual_21 = c.dual("(15)"), c.dual("(21)")                  # of the last pass solved
            log[v].append({"cpu": cpu, "error": np.linalg.norm(x[v][:3] - x_ref[0, :3]), "passes": res.iterations,
                           "attempted": len(res.iteration_paths), "accepted": len(res.iteration_costs),
                           "fallback": res.fallback, "J": res.J, "J0": res.J0, "J_bound": res.J_bound,
                           "active": res.active,
                           "dual_15": np.nan if dual_15 is None else dual_15,
                           "dual_21": np.nan if dual_21 is None else dual_21})
            x[v] = model.step(x[v], res.u[0], scenario.wind[k])
    return log


variants = [(w, bnd) for w in ("paper", "hover") for bnd in ("previous_pass", "instant")]
maneuvers = {"Sec. 5.1": scenario, "Sec. 5.2": spiral_descent(seed=0)}
closed = {}
for label, sc in maneuvers.items():
    flown = lockstep_passes(sc, variants, settings.steps(sc.n_steps, 80))   # 40 s and 65 s, or 8 s in fast mode
    for v, rows in flown.items():
        closed[label, *v] = rows

print(f"{'maneuver':<9} {'warm start':<11} {'bounds':<14} {'RMS |p|':>8} {'passes':>7} {'later':>6} {'infeasible':>10} "
      f"{'(15) active':>11} {'max dual (15)':>13} {'J at (15)':>9} {'(21) active':>11} {'J > J0(k)':>9} {'CPU/step':>9}")
table = {}
for (label, warm, bnd), rows in closed.items():
    col = {key: np.array([r[key] for r in rows]) for key in rows[0] if key != "active"}
    table[label, warm, bnd] = row = {
        "rms": np.sqrt(np.mean(col["error"] ** 2)), "passes": col["passes"].mean(),
        "later": int(np.sum(np.maximum(col["attempted"] - 1, 0))),
        "infeasible": int(np.sum(np.where(col["fallback"], 0, col["attempted"] - col["accepted"]))),
        "active_21": sum("(21)" in r["active"] for r in rows), "active_15": sum("(15)" in r["active"] for r in rows),
        "only_15": sum("(15)" in r["active"] and "(21)" not in r["active"] for r in rows),
        "above_J0": int(np.sum(col["J"] > col["J0"] * (1 + 1e-9))), "cpu_ms": 1e3 * np.median(col["cpu"][1:]),
        "max_dual_15": np.nanmax(col["dual_15"]),
        "min_dual_21_active": min((r["dual_21"] for r in rows if "(21)" in r["active"]), default=np.nan),
        "margins_15_active": np.array([(r["J_bound"] - r["J"]) / r["J_bound"] for r in rows if "(15)" in r["active"]]),
        "tight_15": int(np.sum((col["J_bound"] - col["J"]) / col["J_bound"] < 1e-5)),   # J at its bound (15)
        "fallbacks": int(col["fallback"].sum()),
    }
    print(f"{label:<9} {warm:<11} {bnd:<14} {row['rms']:8.4f} {row['passes']:7.2f} {row['later']:6d} "
          f"{row['infeasible']:10d} {row['active_15']:11d} {row['max_dual_15']:13.1e} {row['tight_15']:9d} {row['active_21']:11d} "
          f"{row['above_J0']:9d} {row['cpu_ms']:6.2f} ms")
print(f"\n(15) at the accepted pass, against ACTIVE_DUAL_TOL = {ACTIVE_DUAL_TOL:g}:")
for (label, warm, bnd), row in table.items():
    if row["active_15"]:
        print(f"  {label}, {warm}, {bnd}: flagged at {row['active_15']} steps, multiplier up to {row['max_dual_15']:.2g}, "
              f"relative margin (J_bound - J) / J_bound there: median {np.median(row['margins_15_active']):.1e}, "
              f"below 1e-5 at {np.sum(row['margins_15_active'] < 1e-5)} steps; {row['only_15']} of the steps without (21)")
    else:
        print(f"  {label}, {warm}, {bnd}: never flagged, largest multiplier {row['max_dual_15']:.1e}")
print(f"smallest multiplier of (21) where it is flagged, Sec. 5.1, paper, previous_pass: "
      f"{table['Sec. 5.1', 'paper', 'previous_pass']['min_dual_21_active']:.1e}")

# %% [markdown]
# Measured over the whole maneuvers (full mode, the package's defaults, so the fast route of
# `docs/design.md`, decision 17; CPU times from a 2-core host at load 1, so read them as ratios within a
# maneuver). "(15) active" is the log's flag (a multiplier above `ACTIVE_DUAL_TOL`), "J at (15)" the steps
# where $\mathcal J$ is within $10^{-5}$ of (15)'s bound (`tight_15` below):
#
# | maneuver, warm start | bounds | RMS error | passes per instant | later passes | infeasible later passes | (15) active | J at (15) | (21) active | CPU ms per step |
# |---|---|---:|---:|---:|---:|---:|---:|---:|---:|
# | Sec. 5.1, `"paper"` | `"previous_pass"` | 0.236 m | 3.00 | 800 | 0 | 0 | 0 | 227 | 0.72 |
# | Sec. 5.1, `"paper"` | `"instant"` | 0.244 m | 3.00 | 800 | 0 | 0 | 0 | 0 | 0.61 |
# | Sec. 5.1, `"hover"` | `"previous_pass"` | 0.243 m | 2.21 | 484 | 0 | 0 | 173 | 201 | 0.56 |
# | Sec. 5.1, `"hover"` | `"instant"` | 0.242 m | 2.24 | 508 | 11 | 0 | 0 | 26 | 0.49 |
# | Sec. 5.2, `"paper"` | `"previous_pass"` | 0.0207 m | 3.00 | 1300 | 0 | 0 | 0 | 46 | 0.65 |
# | Sec. 5.2, `"paper"` | `"instant"` | 0.0219 m | 3.00 | 1300 | 0 | 0 | 0 | 0 | 0.63 |
# | Sec. 5.2, `"hover"` | `"previous_pass"` | 0.0219 m | 1.17 | 113 | 0 | 0 | 103 | 18 | 0.33 |
# | Sec. 5.2, `"hover"` | `"instant"` | 0.0219 m | 1.17 | 113 | 0 | 0 | 0 | 0 | 0.33 |
#
# On the cvxpy path (`CONTRACTIVE_MPC_FAST_ROUTE=0`, Clarabel on the cone program) the same runs give the
# same RMS errors to 1e-4 m, the same passes and infeasible passes, and the same "J at (15)" (174 and 103);
# the "(15) active" column reads 94 and 53 for the two hover/`"previous_pass"` runs (0 elsewhere), "(21)
# active" 202 and 23 there, and every step costs 2.8-7.9 times as much (4.75 ms for the first row). Why the
# flags differ and the points do not is the last point below.
#
# No run has $\mathcal J$ above $\mathcal J_0(k)$ of (16) at any step. What the table says:
#
# - **Under the paper's reading, `"instant"` bounds nothing.** $\mathcal J_0(k)$ is hundreds of times $\mathcal J$
#   (lesson 5), so at every pass (15) and (21) have room to spare: `"instant"` is then problem (14) at every
#   pass, settled by the QP, cheaper, and no pass is infeasible.
# - **Under the hover reading the fixed bound binds, and then it breaks.** $\mathcal J_0(k)$ is just above
#   $\mathcal J$; a later pass, linearized along $\mathbf u^{*,q-1}$ and not along $\mathbf u^0$, may find no point under
#   the old bound: 11 later passes of Sec. 5.1 are infeasible, and the loop applies the last accepted iterate.
# - **`"previous_pass"` never leaves a pass infeasible**, in any of the eight runs: $\tilde{\mathbf u} = 0$ attains
#   its bounds at every pass, which is the proof of Theorem 3 ((41)-(42)). And its bounds do work: under the
#   paper's reading (21) binds at the accepted pass at 227 of the 400 steps of Sec. 5.1 (46 of the 650 of Sec.
#   5.2). That costs CPU time where it binds (a cone solve instead of the QP alone, lesson 9: 18 % more time
#   per step on Sec. 5.1 on the fast route, about twice on the cvxpy path, a few percent on the calm spiral)
#   and buys a little tracking (4 % on Sec. 5.1, 5 % on Sec. 5.2).
# - **(15) never binds under the paper's reading**, with either bound. Where (21) binds, Clarabel's interior
#   point (the cvxpy path) leaves a multiplier on (15) of at most $8.1 \cdot 10^{-5}$ (Sec. 5.1; $7.9 \cdot
#   10^{-5}$ on Sec. 5.2), a residue of its stopping tolerance while (15) keeps a relative margin of
#   $4 \cdot 10^{-4}$ or more; (21)'s multipliers where it binds on Sec. 5.1 are $1.1 \cdot 10^{-3}$ and more.
#   `ACTIVE_DUAL_TOL` $= 10^{-4}$ (`algorithms.base`) lies between the two, so the log never counts (15)
#   active there (lesson 6 reads the margins); the fast route's cone solve reports 0. Under the hover reading
#   with `"previous_pass"` it is another matter: the previous pass's cost is a tight bound, and $\mathcal J$ sits
#   at (15)'s bound at 173 steps of Sec. 5.1 and 103 of Sec. 5.2. On the cvxpy path the log flags (15) at 94
#   and 53 of them, with multipliers up to 1.3 and 23 (not a residue) and a relative margin below $10^{-5}$ at 87
#   and 53; on Sec. 5.1 nearly always together with (21) (3 steps without it), on the spiral mostly alone (38
#   of 53). The flag is a threshold on a multiplier, so near $10^{-4}$ it is a judgement: read it with the
#   margin.
#
#   **And the multiplier of (15) is not unique.** The problem minimizes $\mathcal J$ itself, and (15) is
#   $\mathcal J \le \mathcal J_0$. If $(\lambda_{15}, \lambda_{21}, \mu)$ satisfy the KKT conditions at a point, so do
#   $(0, \lambda_{21}/(1+\lambda_{15}), \mu/(1+\lambda_{15}))$: divide the stationarity condition
#   $(1+\lambda_{15})\nabla\mathcal J + \lambda_{21}\nabla g_{21} + \dots = 0$ by $1+\lambda_{15}$. So the same point is
#   optimal without (15): minimizing $\mathcal J$ under $\mathcal J \le b$, the bound either holds at the optimum
#   of the rest or makes the problem infeasible; it never moves the solution. Which multiplier a solver reports
#   is its choice on that ray: Clarabel (the cvxpy path, which measured the 1.3 and 23 above) spreads the weight,
#   the package's certified cone solve of the fast route (decision 17) reports $\lambda_{15} = 0$, so on the
#   fast route the "(15) active" column is 0 even where $\mathcal J$ sits at its bound, and "(21) active" counts
#   the steps where Clarabel split the weight and left (21) under the threshold (18 against 23 on the spiral).
#   The margin is the honest measure: "J at (15)" (`tight_15`), the same on both paths.
#
# **Why `"previous_pass"` is the default.** It is the bound of the proof of Theorem 3, the only one of the two
# with which no later pass can be infeasible whatever the warm start, and with it each pass costs at most what
# the previous pass's sequence costs on its nonlinear prediction, so the loop "can be stopped at any time"
# (Sec. 4) with the last pass no worse than the one before. Its price is CPU time where its cones bind; with
# the paper's $\mathcal J_0(k)$, `"instant"` is cheaper only because it constrains nothing.

# %%
for (case, name), res in results.items():
    costs, steps = np.array(res.iteration_costs), np.array(res.iteration_steps)
    assert res.status in ("optimal", "optimal_inaccurate") and not res.fallback, (case, name)
    assert np.all(costs <= res.J0 * (1 + 1e-6) + 1e-8), (case, name)      # the bound of the instant
    assert res.J <= res.J_bound * (1 + 1e-6) + 1e-8, (case, name)         # ... and of the accepted pass
    if name == "plain":                                                   # successive linearization converges
        assert steps[-1] < 1e-2 * steps[0], (case, steps)
for (label, warm, bnd), row in table.items():
    assert row["fallbacks"] == 0 and row["above_J0"] == 0, (label, warm, bnd)   # J <= J0(k) of (16) throughout
    if warm == "paper":                                                 # (15) never binds under the paper's J0
        assert row["active_15"] == 0 and row["max_dual_15"] < ACTIVE_DUAL_TOL, (label, bnd)
    if bnd == "previous_pass":
        assert row["infeasible"] == 0, (label, warm)                    # Theorem 3's bound: no later pass infeasible
        if warm == "hover":                                             # the previous pass's cost is tight: J at (15)'s bound
            assert row["tight_15"] > 0, label                           # 173 and 103 steps measured (margin < 1e-5)
    elif warm == "paper":
        assert row["active_21"] == 0 and row["infeasible"] == 0, label  # the paper's J0(k) bounds nothing
assert table["Sec. 5.1", "paper", "previous_pass"]["min_dual_21_active"] > 1e-3   # (21) binds (>= 1.1e-3 measured)
assert table["Sec. 5.1", "paper", "previous_pass"]["active_21"] > 0       # ... while the previous pass's cost does
assert table["Sec. 5.1", "paper", "previous_pass"]["passes"] > 2.9 > table["Sec. 5.1", "hover", "previous_pass"]["passes"]
if len(closed["Sec. 5.1", "hover", "instant"]) == scenario.n_steps:     # the whole maneuver: 11 measured
    assert table["Sec. 5.1", "hover", "instant"]["infeasible"] > 0

# %% [markdown]
# ## Questions
#
# 1. Estimate the convergence factor of the plain iteration at each state from the ratios printed
#    above, and predict from it the passes the default tolerance needs at states (a) and (c), as the
#    exercise counted them at (b). Where is "a maximum of three iterations" (Sec. 5.3) not enough,
#    and what does `IteratedRobustNMPC` apply when it stops at `max_iterations` before Step 6 holds?
# 2. At state (c) the robust iteration behaves differently from the plain one. Using the printed
#    `J^q - J^(q-1)` and `active`, explain why, with the paragraph on which $\mathcal J_0$ bounds
#    iteration $q$.
# 3. Run the three states again with `bounds="instant"`. Which passes become infeasible or have (15)
#    active, and why at those states? The default re-evaluates the bounds at every pass: what does that
#    cost, and what does it keep of the guarantee of Theorem 2?
