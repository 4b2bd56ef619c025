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
# result (contractive_mpc/algorithms/plain.py), so the warning adds nothing to a lesson.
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

# %%
for (case, name), res in results.items():
    costs, steps = np.array(res.iteration_costs), np.array(res.iteration_steps)
    assert res.status in ("optimal", "optimal_inaccurate") and not res.fallback, (case, name)
    assert np.all(costs <= res.J0 * (1 + 1e-6) + 1e-8), (case, name)      # the bound of the instant
    assert res.J <= res.J_bound * (1 + 1e-6) + 1e-8, (case, name)         # ... and of the accepted pass
    if name == "plain":                                                   # successive linearization converges
        assert steps[-1] < 1e-2 * steps[0], (case, steps)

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
