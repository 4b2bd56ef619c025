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
# # Lesson 6: when does a contractive constraint bind?
#
# Sec. 2 adds to (14) the contractive constraint
#
# $$\mathcal J(k) \le \mathcal J_0(k), \tag{15}$$
#
# where $\mathcal J_0(k)$ is the cost (12) of the warm start
# $\mathbf u^0_k = [u^*_{k|k-1}, \dots, u^*_{k+N-2|k-1}, 0]^T$ (16), and Sec. 5.1 reports that "this
# constraint is never active". The reason is built into Algorithm 1: the LTV model (9) is linearized
# along the prediction of $\mathbf u^0_k$ itself, so the decision $\tilde{\mathbf u} = 0$ reproduces that
# prediction exactly and costs exactly $\mathcal J_0(k)$. The optimum of (14) is therefore never worse
# than $\mathcal J_0(k)$, (15) cannot cut it off, and by complementary slackness,
# $\lambda_{15}\,(\mathcal J^* - \mathcal J_0) = 0$ with $\mathcal J^* < \mathcal J_0$, its multiplier is
# zero (`contractive_mpc/algorithms/contractive.py`).
#
# This lesson measures that along a run, then looks for where a contractive constraint *does* bind: the
# robust constraint (21) of the tube and iterated problems. How much room the bounds leave depends on the
# warm start: under the paper's reading of (16) (the last move $0$ taken as rotor speeds 0, the package's
# default) $\mathcal J_0$ is many times $\mathcal J$; under the hover reading (`warm_start="hover"`) it is
# about $1.1\,\mathcal J$ (lesson 5, `docs/design.md`, decision 7). We fly both.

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
# result (`ConvexController.accept`, contractive_mpc/algorithms/base.py), so the warning adds nothing
# to a lesson.
warnings.filterwarnings("ignore", message="Solution may be inaccurate")
# CONTRACTIVE_MPC_FAST=1 shortens every closed loop (the test suite turns it on).
print("fast mode:", settings.fast_mode())

# %%
from contractive_mpc.scenarios import climb_forward_land

scenario = climb_forward_land(seed=0)
model = cm.DiscreteModel(cm.Quadcopter())
Q, R = scenario.Q, scenario.R
n_steps = settings.steps(400, 100)


# %% [markdown]
# ## The problems, as the paper writes them
#
# `describe()` prints a controller's problem group by group with its equation number, and a notebook
# displays the controller as a table with the equations typeset. Problem (17) is (14) plus (15); the tube
# problem (22) adds (21). Both contractive constraints are handed to the solver as second-order cones,
# $\|r\|_2 \le \sqrt{\mathcal J_0}$ with $\mathcal J = \|r\|_2^2$: the same set as $\mathcal J \le \mathcal J_0$,
# exactly, not an approximation (lesson 9 compares the two forms).

# %%
from IPython.display import display

display(cm.ContractiveNMPC(model, Q, R, horizon=3))
print(cm.TubeRobustNMPC(model, Q, R, horizon=3, wind_bound=scenario.wind_bound).describe())


# %% [markdown]
# `simulate` logs which inequality constraints were active at each step (`result.active`, a
# multiplier above the package's threshold `ACTIVE_DUAL_TOL`), but not the multipliers themselves.
# A controller is anything with `model`, `horizon`, `name`, `reset()` and `solve(...)`, so a thin
# wrapper can log them.

# %%
class Recorder:
    """A controller for simulate() that wraps another and logs every step.

    It follows the Controller protocol (model, horizon, name, reset, solve). After each solve it
    keeps the inputs of the step, the warm start u^0 (16) the controller started from, the result
    and the dual values of the labelled constraints.
    """

    def __init__(self, ctrl, labels=()):
        self.ctrl, self.labels = ctrl, tuple(labels)
        self.model, self.horizon, self.name = ctrl.model, ctrl.horizon, ctrl.name
        self.log = []

    def reset(self):
        self.ctrl.reset()
        self.log = []

    def solve(self, x, x_ref, u_ref, d):
        u0 = self.ctrl.warm_start(u_ref)
        res = self.ctrl.solve(x, x_ref, u_ref, d)
        duals = {}
        for label in self.labels:
            value = self.ctrl.dual(label)
            duals[label] = np.nan if value is None else float(np.max(value))
        self.log.append({"x": x.copy(), "x_ref": x_ref, "u_ref": u_ref, "d": d, "u0": u0, "result": res,
                         "dual": duals})
        return res


# %%
from contractive_mpc.algorithms.base import ACTIVE_DUAL_TOL

contractive = Recorder(cm.ContractiveNMPC(model, Q, R, horizon=3), labels=["(15)"])
res_c = simulate(contractive, scenario, n_steps=n_steps)
dual_15 = np.array([entry["dual"]["(15)"] for entry in contractive.log])
steps_15 = sum("(15)" in a for a in res_c.active)
print(f"contractive NMPC (17): (15) active at {steps_15} of {res_c.n_steps} steps")
print(f"largest multiplier of (15): {np.nanmax(dual_15):.2e}   (threshold for 'active': {ACTIVE_DUAL_TOL:g})")
print(f"smallest margin J0 - J: {np.min(res_c.J0 - res_c.J):.3e}; median J0 / J = {np.median(res_c.J0 / res_c.J):.3g}")
paths_c = [entry["result"].path for entry in contractive.log]
print(f"solves settled by the QP-first screening: {paths_c.count('qp')} of {len(paths_c)}")

with plotting.style():
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    ax1.semilogy(res_c.t, res_c.J0 - res_c.J, **plotting.algorithm_style("contractive", label=r"$\mathcal{J}_0 - \mathcal{J}$"))
    ax1.set_xlabel("time $t$ [s]")
    ax1.set_title("margin of (15)")
    ax1.legend()
    ax2.semilogy(res_c.t, np.abs(dual_15) + 1e-16, **plotting.algorithm_style("contractive", label=r"$\lambda_{15}$"))
    ax2.axhline(ACTIVE_DUAL_TOL, color="0.4", linestyle=":", label="ACTIVE_DUAL_TOL")
    ax2.set_xlabel("time $t$ [s]")
    ax2.set_title("multiplier of (15)")
    ax2.legend()
    plt.show()

# %% [markdown]
# The multiplier is zero: the QP-first screening (lesson 9) finds the optimum of (14) inside (15) at every
# step, so the cone solver is never called and (15)'s multiplier is set to 0. The margin
# $\mathcal J_0 - \mathcal J$ is strictly positive, and large: every step improves on its warm start, by a
# factor (the median of $\mathcal J_0/\mathcal J$ printed above) that comes from the warm start's last move
# without thrust.
#
# ## The robust constraint (21)
#
# The tube problem (22) adds $\mathcal J^\Delta(k) \le \mathcal J^\Delta_0(k)$ (21), where
# $\mathcal J^\Delta$ is the cost of the worst trajectory in the outer tube of half-widths $w_i$
# (lesson 7). The package bounds it stage by stage with the triangle inequality
# (`contractive_mpc/algorithms/tube.py`):
#
# $$\mathcal J^\Delta = \sum_{i=0}^{N-1}\Big(\|L_Q(\hat x_i - x^{\mathrm{ref}}_i)\| + \|L_Q w_i\|\Big)^2
#     + \sum_{i=0}^{N-1}\|L_R(u_i - u^{\mathrm{ref}}_i)\|^2
#     + \Big(\|L_P(\hat x_N - x^{\mathrm{ref}}_N)\| + \|L_P w_N\|\Big)^2 .$$
#
# Expanding a square gives $\mathcal J$, constants, and the cross terms $2\|L_Q \tilde x_i\|\,\|L_Q w_i\|$: a stage's
# error counts in proportion to how wide the tube is there. $\mathcal J^\Delta$ is a *different*
# objective from $\mathcal J$. The minimizer of $\mathcal J$ may trade a smaller error at one stage
# for a larger one at a stage where the tube is wide, and raise $\mathcal J^\Delta$ above its value at
# the warm start. Then (21) cuts it off. It never makes the problem infeasible at the first pass:
# $\tilde{\mathbf u} = 0$ still gives $\mathcal J^\Delta = \mathcal J^\Delta_0$ (Remark 5).

# %%
tubes, tube_runs = {}, {}
for reading in ("paper", "hover"):
    tubes[reading] = Recorder(cm.TubeRobustNMPC(model, Q, R, horizon=3, wind_bound=scenario.wind_bound,
                                                warm_start=reading), labels=["(15)", "(21)"])
    tube_runs[reading] = r = simulate(tubes[reading], scenario, n_steps=n_steps)
    a15 = sum("(15)" in a for a in r.active)
    a21 = [k for k, a in enumerate(r.active) if "(21)" in a]
    print(f"tube-robust (22), warm start {reading!r}: (15) active at {a15} steps, (21) at {len(a21)} of "
          f"{r.n_steps} steps {a21}; median J0_delta / J_delta = {np.median(r.J0_delta / r.J_delta):.3g}")

# %% [markdown]
# Under the paper's reading $\mathcal J^\Delta_0$ is far above $\mathcal J^\Delta$, as $\mathcal J_0$ is above
# $\mathcal J$, and (21) never binds. Under the hover reading the bound is tight and (21) binds at a few
# instants. We take the hover run apart.

# %%
tube, res_t = tubes["hover"], tube_runs["hover"]
active_21 = [k for k, a in enumerate(res_t.active) if "(21)" in a]

dual_21 = np.array([entry["dual"]["(21)"] for entry in tube.log])
with plotting.style():
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    ax1.semilogy(res_t.t, np.abs(dual_21) + 1e-16, **plotting.algorithm_style("tube", label=r"$\lambda_{21}$"))
    ax1.semilogy(res_t.t[active_21], np.abs(dual_21[active_21]), "o", color="black", label="active")
    ax1.axhline(ACTIVE_DUAL_TOL, color="0.4", linestyle=":", label="ACTIVE_DUAL_TOL")
    ax1.set_xlabel("time $t$ [s]")
    ax1.set_title('multiplier of (21), tube-robust NMPC, warm_start="hover"')
    ax1.legend(fontsize=9)
    ax2.semilogy(res_t.t, res_t.J0_delta - res_t.J_delta + 1e-12, **plotting.algorithm_style("tube", label=r"$\mathcal{J}^\Delta_0 - \mathcal{J}^\Delta$"))
    ax2.set_xlabel("time $t$ [s]")
    ax2.set_title("margin of (21)")
    ax2.legend(fontsize=9)
    plt.show()

# %% [markdown]
# ### One active step, taken apart
#
# Take the first step at which (21) was active and solve problem (17), the same problem *without*
# (21), from the same state and the same warm start. `iterate(..., max_iterations=1, u_init=u0)`
# is exactly one solve from a given $\mathbf u^0$. Then evaluate the worst-case cost of its solution
# on the same tube.

# %%
k = active_21[0] if active_21 else int(np.argmax(dual_21))
entry = tube.log[k]
x, x_ref, u_ref, d, u0 = entry["x"], entry["x_ref"], entry["u_ref"], entry["d"], entry["u0"]
with_21 = entry["result"]

without_21 = cm.iterate(cm.ContractiveNMPC(model, Q, R, horizon=3, warm_start="hover"), x, x_ref, u_ref, d,
                        max_iterations=1, u_init=u0)
lin = cm.linearize_rollout(model, x, u0, d)           # the linearization both problems used
width = tube.ctrl.tube(lin)                            # outer tube half-widths along it
J_delta_without = tube.ctrl.worst_case_cost(without_21.x, without_21.u, x_ref, u_ref, width)

print(f"step k = {k} (t = {k * scenario.Ts:.1f} s), multiplier of (21) {entry['dual']['(21)']:.3g}")
print(f"{'':>16} {'J':>10} {'J0':>10} {'J_delta':>10} {'J0_delta':>10}")
print(f"{'(22), with (21)':>16} {with_21.J:10.4f} {with_21.J0:10.4f} {with_21.J_delta:10.4f} {with_21.J0_delta:10.4f}")
print(f"{'(17), without':>16} {without_21.J:10.4f} {without_21.J0:10.4f} {J_delta_without:10.4f} {with_21.J0_delta:10.4f}")
print("max |u*(22) - u*(17)| =", np.abs(with_21.u - without_21.u).max().round(4), "rad/s")

# %% [markdown]
# Problem (17) finds a slightly lower $\mathcal J$, but its worst-case cost exceeds
# $\mathcal J^\Delta_0$: (21) is what keeps the robust problem from taking it.
#
# ### Your turn: what the decision $\tilde{\mathbf u} = 0$ costs
#
# The argument at the top of the lesson says that $\tilde{\mathbf u} = 0$, i.e. applying the warm start
# `u0` itself, costs exactly $\mathcal J_0(k)$ and $\mathcal J^\Delta_0(k)$, so both contractive
# constraints hold there with equality. Verify it at step $k$: evaluate (12) and the worst-case cost on
# the trajectory that $\tilde{\mathbf u} = 0$ predicts. `lin.x` is that trajectory, and `cm.trajectory_cost`
# and `tube.ctrl.worst_case_cost` (used above) evaluate the two costs; the terminal weight is `tube.ctrl.P`.
# Replace `...` by the pair `(J, J_delta)`.

# %% tags=["your-turn"]
zero_decision_costs = ...  # (J, J_delta) of the decision du = 0 at step k

# %% tags=["check"]
if zero_decision_costs is ...:
    print("not attempted yet: replace ... in the cell above by your answer, then run it and this cell again")
else:
    J_zero, J_delta_zero = zero_decision_costs
    assert np.isclose(J_zero, with_21.J0, rtol=1e-6), f"not quite: J = {J_zero:.6g}, but J0(k) = {with_21.J0:.6g}"
    assert np.isclose(J_delta_zero, with_21.J0_delta, rtol=1e-6), \
        f"not quite: J_delta = {J_delta_zero:.6g}, but J0_delta(k) = {with_21.J0_delta:.6g}"
    print(f"correct: du = 0 costs J0 = {J_zero:.4f} and J0_delta = {J_delta_zero:.4f}; it is feasible for (22), "
          "with both contractive constraints holding with equality")

# %% [markdown] tags=["solution"]
# <details><summary>Solution</summary>
#
# The linearization is taken along the prediction of `u0`, so $\tilde{\mathbf u} = 0$ predicts `lin.x` under `u0`:
#
# ```python
# zero_decision_costs = (cm.trajectory_cost(lin.x, u0, x_ref, u_ref, Q, R, tube.ctrl.P),
#                        tube.ctrl.worst_case_cost(lin.x, u0, x_ref, u_ref, width))
# ```
#
# </details>

# %% [markdown]
# ### And the iterated problem
#
# Algorithm 2 re-linearizes along its own latest solution, so pass $q \ge 1$ has a new model and needs
# bounds. By default (`bounds="previous_pass"`, `docs/design.md`, decision 10) the bounds of pass $q$ are
# the costs $\mathcal J_0^q$, $\mathcal J^{\Delta,q}_0$ of the previous pass's sequence on its new
# linearization, as the proof of Theorem 3 does ((41)-(42)): $\tilde{\mathbf u} = 0$ attains them at every
# pass, the argument above holds pass by pass, and no later pass can be infeasible. `SolveResult.J_bound`
# and `J_delta_bound` are the bounds of the accepted pass. The log counts a constraint as active when its
# multiplier exceeds `ACTIVE_DUAL_TOL`; read it together with the margin:

# %%
iterated = Recorder(cm.IteratedRobustNMPC(model, Q, R, horizon=3, wind_bound=scenario.wind_bound))
res_i = simulate(iterated, scenario, n_steps=n_steps)
results_i = [entry["result"] for entry in iterated.log]
margin_15 = np.array([(r.J_bound - r.J) / r.J_bound for r in results_i])                 # relative margins
margin_21 = np.array([(r.J_delta_bound - r.J_delta) / r.J_delta_bound for r in results_i])
flagged_15 = np.array(["(15)" in r.active for r in results_i])
flagged_21 = np.array(["(21)" in r.active for r in results_i])
print(f"iterated robust NMPC, {res_i.n_steps} steps, {res_i.iterations.mean():.2f} passes per instant")
for label, flagged, margin in (("(15)", flagged_15, margin_15), ("(21)", flagged_21, margin_21)):
    inside = margin[flagged]
    print(f"{label} flagged active at {flagged.sum():3d} steps; relative margin (bound - value) / bound there: "
          + (f"from {inside.min():.1e} to {inside.max():.1e}" if flagged.any() else "-"))
qp_share = [np.mean([r.iteration_paths[q] == "qp" for r in results_i if len(r.iteration_paths) > q]) for q in range(3)]
print("share of the instants whose pass q was settled by the QP (no cone binds): "
      + ", ".join(f"q = {q + 1}: {share:.0%}" for q, share in enumerate(qp_share)))

# %% [markdown]
# Where (21) is flagged, its margin is at the solver's tolerance: it binds, and only at the last pass (the
# earlier passes are settled by the QP at every instant: no cone is even touched). (15) keeps a margin orders
# of magnitude larger: it holds with room to spare. When (21) binds, the interior-point solver still leaves
# a small multiplier on (15) (up to about $10^{-4}$: Clarabel stops at a duality gap of $10^{-7}$, and the
# product of margin and multiplier is below it), which is why `ACTIVE_DUAL_TOL` is $10^{-4}$, measured on
# this run: (21)'s multipliers where it binds are $10^{-3}$ and more. (15) does not bind in the iterated
# problem either. Lesson 8 follows the passes one by one.

# %%
assert res_c.completed and res_i.completed and all(r.completed for r in tube_runs.values())
assert steps_15 == 0 and np.nanmax(dual_15) < ACTIVE_DUAL_TOL       # Sec. 5.1: "never active"
assert set(paths_c) == {"qp"}                                       # ... never even checked by the cone solver
assert np.all(res_c.J <= res_c.J0 * (1 + 1e-6) + 1e-8) and np.median(res_c.J0 / res_c.J) > 5
assert not any("(21)" in a for a in tube_runs["paper"].active)      # the paper's reading: room to spare
assert len(active_21) > 0                                           # hover: (21) binds somewhere
assert J_delta_without > with_21.J0_delta * (1 + 1e-9)             # ... and there it cuts (17) off
assert with_21.J_delta <= with_21.J0_delta * (1 + 1e-6) + 1e-8
assert np.all(margin_15 > 1e-5)                                     # (15) never binds in Algorithm 2 either
assert flagged_21.any() and np.all(margin_21[flagged_21] < 1e-5)   # (21) does, where it is flagged
assert res_i.fallback_count == 0

# %% [markdown]
# ## Questions
#
# 1. In the nominal problem the multiplier of (15) is zero because $\tilde{\mathbf u} = 0$ is feasible
#    with cost $\mathcal J_0(k)$. Suppose the bound were instead the previous optimal cost
#    $\mathcal J^*(k-1)$, the chain (18) of Remark 1. Could (15) then be active, and when? What would
#    happen after a strong gust?
# 2. (21) weighs each stage by its tube width $\|L_Q w_i\|$. Which stages have the widest tube, and
#    what does the constraint therefore discourage the controller from doing?
# 3. The multiplier of (21) is a price: the decrease of $\mathcal J^*$ per unit increase of
#    $\mathcal J_0^\Delta$. From the numbers at step $k$, how much would $\mathcal J^*$ fall if
#    $\mathcal J_0^\Delta$ were 1 % larger? Compare with $\mathcal J(17) - \mathcal J(22)$, and relate
#    both to Remark 4, which calls $\mathcal J_0^\Delta$ "a relaxed upper bound".
