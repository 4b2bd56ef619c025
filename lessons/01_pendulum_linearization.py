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
# # Lesson 1: linearize a pendulum, solve one step of (14), close the loop
#
# The paper (Murillo, Sánchez, Giovanini, *Iterated non-linear model predictive control based on
# tubes and contractive constraints*) controls a 12-state quadcopter. Every idea of Sec. 2 fits on
# a screen for a 2-state plant, so this lesson uses a damped pendulum first:
#
# $$\dot\theta = \omega, \qquad
#   \dot\omega = -\frac{g}{l}\sin\theta - \frac{c}{m l^2}\,\omega + \frac{\tau + \tau_d}{m l^2},$$
#
# with $g = 9.81\ \mathrm{m/s^2}$, $l = 1$ m, $m = 1$ kg, $c = 0.1$ N m s/rad, the input torque
# $u = \tau$ bounded by $|\tau| \le 5$ N m (the set $\mathcal U$) and a disturbance torque
# $d = \tau_d$. The plan of the paper's Sec. 2:
#
# 1. discretize, $x_{k+1} = f(x_k, u_k, d_k)$ (1) — here one RK4 map $F$ with $T_s = 0.1$ s;
# 2. linearize along a trajectory, the LTV model (9) with the Jacobians (11)
#    $$\tilde x_{k+1|k} = A_{k|k}\tilde x_{k|k} + B_{u,k|k}\tilde u_{k|k} + B_{d,k|k}\tilde d_{k|k},\qquad
#      A = \frac{\partial f}{\partial x}\Big|_{(*)},\ B_u = \frac{\partial f}{\partial u}\Big|_{(*)},\
#      B_d = \frac{\partial f}{\partial d}\Big|_{(*)};$$
# 3. minimize the quadratic cost (12) subject to (9) and $u \in \mathcal U$: the convex problem (14),
#    once per sampling instant (Algorithm 1).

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
pendulum = cm.Pendulum()
p = pendulum.params
print(p)
print("states", pendulum.state_names, "| input", pendulum.input_names, "| disturbance", pendulum.disturbance_names)
print(f"U = [{pendulum.input_lower[0]:g}, {pendulum.input_upper[0]:g}] N m")

# %% [markdown]
# ## 1. The Jacobians by hand
#
# Hold the pendulum at $\theta^* = 0.5$ rad: at rest this needs the torque
# $\tau^* = m g l \sin\theta^*$. Differentiating the right-hand side at $(\theta^*, 0, \tau^*)$ gives
# the *continuous-time* Jacobians
#
# $$A_c = \begin{bmatrix} 0 & 1 \\ -\frac{g}{l}\cos\theta^* & -\frac{c}{m l^2}\end{bmatrix},\qquad
#   B_c = B_{d,c} = \begin{bmatrix} 0 \\ \frac{1}{m l^2}\end{bmatrix}.$$
#
# The controller does not use $A_c$: it uses the derivatives of the *discrete* map $F$ (RK4, 2
# substeps over $T_s$; `contractive_mpc/discretization.py`), the same map the simulator steps.
# Because $F(x, u, d) = x + T_s f(x, u, d) + O(T_s^2)$,
#
# $$A = \frac{\partial F}{\partial x} = I + T_s A_c + O(T_s^2),\qquad B = T_s B_c + O(T_s^2),$$
#
# and at an equilibrium, where the linearized flow is exactly $e^{A_c t}$, RK4 reproduces
# $e^{A_c T_s}$ up to its own truncation error, $O(T_s^5)$.

# %%
theta_star = 0.5                                           # rad
tau_star = p.mass * p.g * p.length * np.sin(theta_star)    # N m, holds theta_star at rest
x_star, u_star, d_star = np.array([theta_star, 0.0]), np.array([tau_star]), np.zeros(1)
print(f"tau* = {tau_star:.4f} N m;  f(x*, u*, 0) = {pendulum.f(x_star, u_star, d_star)}  (an equilibrium)")

inertia = p.mass * p.length**2
A_c = np.array([[0.0, 1.0],
                [-p.g / p.length * np.cos(theta_star), -p.damping / inertia]])
B_c = np.array([[0.0],
                [1.0 / inertia]])
print("A_c =\n", A_c, "\nB_c =\n", B_c)

# %% [markdown]
# `linearize(model, x, u, d)` takes a trajectory, time-major: states of shape $(N+1, n_x)$, inputs
# $(N, n_u)$, disturbances $(N, n_d)$. A one-step trajectory that stays at $x^*$ gives $A$ and $B$ at
# the equilibrium.

# %%
import scipy.linalg

model = cm.DiscreteModel(pendulum)          # RK4, 2 substeps, Ts = 0.1 s
Ts = model.Ts
lin = cm.linearize(model, np.vstack([x_star, x_star]), u_star[None, :], d_star[None, :])
A, B = lin.A[0], lin.B_u[0]
print("A (exact derivative of F) =\n", A)
print("I + Ts A_c =\n", np.eye(2) + Ts * A_c)
print("expm(A_c Ts) =\n", scipy.linalg.expm(A_c * Ts))
print("B =", B.ravel(), "  Ts B_c =", (Ts * B_c).ravel(), "  B_d =", lin.B_d[0].ravel())
print("residual F(x*, u*, 0) - x* =", lin.residual[0])

# %% [markdown]
# How fast do they agree? Halve $T_s$ a few times: the Euler difference $|A - (I + T_s A_c)|$ should
# fall by 4 per halving (second order), the difference to $e^{A_c T_s}$ by 32 (fifth order).

# %%
rows = []
for h in (0.2, 0.1, 0.05, 0.025, 0.0125):
    lin_h = cm.linearize(cm.DiscreteModel(pendulum, Ts=h), np.vstack([x_star, x_star]),
                         u_star[None, :], d_star[None, :])
    A_h, B_h = lin_h.A[0], lin_h.B_u[0]
    rows.append((h, np.abs(A_h - np.eye(2) - h * A_c).max(), np.abs(B_h - h * B_c).max(),
                 np.abs(A_h - scipy.linalg.expm(A_c * h)).max()))
rows = np.array(rows)
print(f"{'Ts':>7} {'|A-(I+Ts A_c)|':>15} {'/Ts^2':>7} {'|B-Ts B_c|':>11} {'|A-expm(A_c Ts)|':>17} {'/Ts^5':>7}")
for h, ea, eb, ex in rows:
    print(f"{h:7.4f} {ea:15.3e} {ea / h**2:7.3f} {eb:11.3e} {ex:17.3e} {ex / h**5:7.3f}")

with plotting.style():
    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.loglog(rows[:, 0], rows[:, 1], "o-", label=r"$|A - (I + T_s A_c)|$")
    ax.loglog(rows[:, 0], rows[:, 3], "s-", label=r"$|A - e^{A_c T_s}|$")
    ax.loglog(rows[:, 0], rows[:, 1][1] * (rows[:, 0] / 0.1) ** 2, "k:", linewidth=1, label=r"slope 2")
    ax.loglog(rows[:, 0], rows[:, 3][1] * (rows[:, 0] / 0.1) ** 5, "k--", linewidth=1, label=r"slope 5")
    ax.set_xticks(rows[:, 0], labels=[f"{h:g}" for h in rows[:, 0]], minor=False)
    ax.minorticks_off()
    ax.set_xlabel("sampling period $T_s$ [s]")
    ax.set_ylabel("max. entry difference")
    ax.set_title("discrete A against its approximations")
    ax.legend()
    plt.show()

# %% [markdown]
# Away from an equilibrium there is no closed form to compare with, but the Jacobians must still be
# the derivatives of $F$. Check them against central finite differences of `model.step` at a
# swinging state. `linearize_rollout(model, x0, u, d)` linearizes along the *nonlinear prediction*
# from `x0`, which is what every controller of the package does (Algorithm 1, Step 1-2).

# %%
x1, u1 = np.array([1.0, -0.5]), np.array([2.0])
lin1 = cm.linearize_rollout(model, x1, u1[None, :])        # d omitted: zero disturbance
h = 1e-6
A_fd = np.column_stack([(model.step(x1 + h * e, u1) - model.step(x1 - h * e, u1)) / (2 * h) for e in np.eye(2)])
B_fd = ((model.step(x1, u1 + h) - model.step(x1, u1 - h)) / (2 * h))[:, None]
a_err, b_err = np.abs(A_fd - lin1.A[0]).max(), np.abs(B_fd - lin1.B_u[0]).max()
print("A =\n", lin1.A[0], "\nfinite differences =\n", A_fd)
print(f"max |A - A_fd| = {a_err:.1e},  max |B - B_fd| = {b_err:.1e}")
assert a_err < 1e-7 and b_err < 1e-7

# %% [markdown]
# ### Your turn: the continuous Jacobian at a swinging state
#
# The state `x1` $= (\theta, \omega) = (1.0, -0.5)$ is not an equilibrium, but the Jacobian of the
# right-hand side $f$ is still the matrix $A_c$ written above, evaluated at `x1`. Write it down by hand
# as a $2 \times 2$ array (use `p.g`, `p.length`, `p.mass`, `p.damping`), replacing `...`; the check
# compares it with finite differences of `pendulum.f` and then shows how far $I + T_s A_c$ is from the
# exact discrete $A$ at this state.

# %% tags=["your-turn"]
A_c_swing = ...  # d f / d x at x1, u1: a (2, 2) array

# %% tags=["check"]
if A_c_swing is ...:
    print("not attempted yet: replace ... in the cell above by your answer, then run it and this cell again")
else:
    h = 1e-6
    A_c_fd = np.column_stack([(pendulum.f(x1 + h * e, u1) - pendulum.f(x1 - h * e, u1)) / (2 * h) for e in np.eye(2)])
    assert np.shape(A_c_swing) == (2, 2), f"expected a (2, 2) array, got shape {np.shape(A_c_swing)}"
    assert np.allclose(A_c_swing, A_c_fd, atol=1e-6), (
        f"not quite: finite differences of f give\n{A_c_fd}\n(at which angle did you evaluate the cosine?)")
    print(f"correct: A_c(x1) =\n{A_c_fd}\nmax |A - (I + Ts A_c(x1))| = "
          f"{np.abs(lin1.A[0] - np.eye(2) - Ts * A_c_fd).max():.1e}, of the order of Ts^2 = {Ts**2:g}")

# %% [markdown] tags=["solution"]
# <details><summary>Solution</summary>
#
# Only the gravity term depends on the state nonlinearly; its derivative is taken at $\theta = 1.0$:
#
# ```python
# A_c_swing = np.array([[0.0, 1.0],
#                       [-p.g / p.length * np.cos(x1[0]), -p.damping / (p.mass * p.length**2)]])
# ```
#
# </details>

# %% [markdown]
# ## 2. One step of problem (14)
#
# The cost (12) over a horizon of $N$ steps, with $\tilde x = x - x^{\mathrm{ref}}$ and
# $\tilde u = u - u^{\mathrm{ref}}$:
#
# $$\mathcal J(k) = \sum_{i=0}^{N-1}\left[\tilde x_{k+i|k}^T Q\,\tilde x_{k+i|k}
#     + \tilde u_{k+i|k}^T R\,\tilde u_{k+i|k}\right] + \tilde x_{k+N|k}^T P\,\tilde x_{k+N|k}.$$
#
# Problem (14) minimizes it over $u \in \mathcal U$ subject to the LTV model (9). `PlainNMPC` builds it
# once in cvxpy with `Parameter`s. Its decision variables are the deviations `dx`, `du` from the
# *linearization trajectory*: the nonlinear prediction from $x_k$ under the warm start
# $\mathbf u^0_k = [u^*_{k|k-1}, \dots, u^*_{k+N-2|k-1}, 0]$ of (16): the previous solution shifted by one
# move, and a last move $0$, which the package reads literally (`warm_start="paper"`, the default: zero
# torque here, rotor speeds 0 for the quadcopter; `warm_start="hover"` reads it as the reference input,
# `docs/design.md`, decision 7, and lesson 5 compares the two). At the first instant there is no previous
# solution and the reference input takes its place, the last move still 0. The cost is measured from the
# *reference* (`docs/design.md`, decision 1). We take $N = 10$ (1 s),
# $Q = \mathrm{diag}(10, 1)$, $R = 0.1$; the terminal weight $P$ is the package's default (lesson 2
# explains it). Start hanging at rest and ask for $\theta^{\mathrm{ref}} = 0.5$ rad, held by
# $u^{\mathrm{ref}} = \tau^*$.

# %%
N = 10
Q, R = np.diag([10.0, 1.0]), np.array([[0.1]])
ctrl = cm.PlainNMPC(model, Q, R, horizon=N)

x0 = np.zeros(2)                                  # hanging, at rest
x_ref = np.tile([theta_star, 0.0], (N + 1, 1))    # (N + 1, nx), time-major
u_ref = np.full((N, 1), tau_star)                 # (N, nu)
d_hat = np.zeros((N, 1))                          # disturbance estimate over the horizon
u0 = ctrl.warm_start(u_ref)                       # (16) at the first instant: u_ref, last move 0
res = ctrl.solve(x0, x_ref, u_ref, d_hat)
print("warm start u^0 =", u0[:, 0].round(3), "N m")
print("status:", res.status, "| J =", round(res.J, 4), "| J0 (cost of the warm start) =", round(res.J0, 4))
print("u* =", res.u[:, 0], "N m")
print("active:", res.active, "| solver:", ctrl.solver)

# %% [markdown]
# ### The problem as the paper writes it
#
# `ctrl.describe()` prints the problem the controller solves, one constraint group per line with its
# equation number, and what each symbol of the code stands for. In a notebook the controller itself
# displays the same as a table with the equations typeset (`display(ctrl)`, or `ctrl` as the last line
# of a cell). The problem (14) has no cone constraint, so it is a quadratic program: the default
# `solver="auto"` picks DAQP, a dense active-set QP solver.

# %%
from IPython.display import display

print(ctrl.describe())
display(ctrl)

# %% [markdown]
# The same groups are `ctrl.constraints`, keyed by those labels, and can be printed as cvxpy sees them.
# `A` and `B_u` are one stacked `Parameter` each; `A[0:2, 0:2]` is $A_{k|k}$, `c` the affine residual of
# the linearization (zero along a rollout).

# %%
for label, group in ctrl.constraints.items():
    print(f"{label!r}: {len(group)} constraint(s)")
print()
for con in ctrl.constraints["(14) LTV model (9)"][:2]:
    print(con)
for con in ctrl.constraints["U"]:
    print(con)
print("\nA_{k|k} =\n", ctrl.A[0].value, "\nB_{k|k} =", ctrl.B[0].value.ravel())

# The model is the linearization along the rollout of the warm start u0 (u_ref with a last move 0).
lin0 = cm.linearize_rollout(model, x0, u0, d_hat)
assert np.allclose(ctrl.A_stack.value, lin0.A.reshape(-1, 2)) and np.allclose(ctrl.B_stack.value, lin0.B_u.reshape(-1, 1))

# %% [markdown]
# The objective is (12) written as sums of squares of factored weights ($L^T L = Q$, ...; cvxpy prints
# $\|v\|^2$ as `quad_over_lin(v, 1)`). Its value at the solution is `res.J`, and
# `trajectory_cost` evaluates (12) on any trajectory: on the LTV prediction of $u^*$ it gives $J$, on
# the rollout of the warm start `u0` it gives $J_0$ (its last move, zero torque instead of $\tau^*$, is
# part of that cost).

# %%
print(ctrl.problem.objective)
print("P =\n", ctrl.P)
J_check = cm.trajectory_cost(res.x, res.u, x_ref, u_ref, Q, R, ctrl.P)
J0_check = cm.trajectory_cost(lin0.x, u0, x_ref, u_ref, Q, R, ctrl.P)
print(f"J: solver {res.J:.6f}, (12) on the LTV prediction {J_check:.6f}")
print(f"J0: reported {res.J0:.6f}, (12) on the warm-start rollout {J0_check:.6f}")

x_true = model.rollout(x0, res.u, d_hat)          # what F does with u*
print("LTV prediction of theta over the horizon:", res.x[:, 0])
print("nonlinear rollout of theta:              ", x_true[:, 0])
print(f"linearization error: {np.abs(x_true - res.x).max():.3e}")
assert np.isclose(J_check, res.J, rtol=1e-6) and np.isclose(J0_check, res.J0, rtol=1e-9)

# %% [markdown]
# ### Dual values
#
# The first move sits on the torque bound. The multiplier $\lambda_i \ge 0$ of
# $\tilde u_i \le \bar u - u^r_i$ is the sensitivity of the optimal cost to that bound:
# raising $\bar u$ by $\delta$ lowers $\mathcal J^*$ by about $\sum_i \lambda_i\,\delta$. Read the
# duals from the constraints themselves (`ctrl.constraints["U"]` holds the lower and the upper
# bound) or with `ctrl.dual("U")`, which stacks the group: `[lower, upper]`. Then check the
# prediction by solving again with a 0.01 N m larger bound.

# %%
from dataclasses import replace

lower, upper = ctrl.constraints["U"]
print("dual of the lower bound:", lower.dual_value[:, 0])
print("dual of the upper bound:", upper.dual_value[:, 0])
print("ctrl.dual('U') stacks [lower, upper]:", np.allclose(ctrl.dual("U"), [lower.dual_value, upper.dual_value]))
assert np.allclose(ctrl.dual("U"), [lower.dual_value, upper.dual_value])

delta = 0.01
wider = cm.PlainNMPC(cm.DiscreteModel(cm.Pendulum(replace(p, torque_limit=p.torque_limit + delta))),
                     Q, R, horizon=N)
res_wider = wider.solve(x0, x_ref, u_ref, d_hat)
predicted = -upper.dual_value.sum() * delta
print(f"change of J* for a {delta} N m wider bound: predicted {predicted:.5f}, measured {res_wider.J - res.J:.5f}")
assert res.status == "optimal" and "U" in res.active
assert np.isclose(res_wider.J - res.J, predicted, rtol=0.05)


# %% [markdown]
# ## 3. A short closed loop
#
# `simulate(controller, scenario)` runs Algorithm 1: at each instant it reads the reference over the
# horizon, hands the controller the last measured disturbance held over the horizon (footnote 1 of
# the paper), applies the first move to the plant with the *true* disturbance, and logs everything.
# It reads only `Ts`, `x0`, `wind` (one row per step), `n_steps`, `reference(t)` (returning the
# reference states and inputs at the times `t`), `name` and `seed` from the scenario, so a small class
# will do. Ours swings the pendulum to 0.5 rad at $t = 0.5$ s and to $-0.3$ rad at $t = 4$ s, with a
# random disturbance torque of at most 0.3 N m; the reference input is always the torque that holds
# the reference angle.

# %%
class SwingScenario:
    """Swing to a sequence of target angles; the attributes simulate() reads."""

    name = "pendulum_swing"

    def __init__(self, n_steps, *, Ts=0.1, seed=0, gust=0.3):
        self.Ts, self.n_steps, self.seed = Ts, n_steps, seed
        self.x0 = np.zeros(2)
        self.wind = np.random.default_rng(seed).uniform(-gust, gust, size=(n_steps, 1))  # N m

    def theta_ref(self, t):
        return np.select([t < 0.5, t < 4.0], [0.0, 0.5], -0.3)

    def reference(self, t):
        theta = self.theta_ref(np.atleast_1d(t))
        x_ref = np.column_stack([theta, np.zeros_like(theta)])
        u_ref = (p.mass * p.g * p.length * np.sin(theta))[:, None]   # holds theta at rest
        return x_ref, u_ref

swing = SwingScenario(n_steps=settings.steps(80, 30))   # 8 s, or 3 s in fast mode
result = simulate(ctrl, swing)
print(result.summary())

# %%
t = result.t
with plotting.style():
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
    ax1.plot(t, result.x[:-1, 0], **plotting.algorithm_style("plain", label="plain NMPC (14), N = 10"))
    ax1.step(t, result.x_ref[:, 0], where="post", **plotting.REFERENCE_STYLE)
    ax1.set_ylabel(r"$\theta$ [rad]")
    ax1.legend(loc="upper right")
    ax2.step(t, result.u[:, 0], where="post", **plotting.algorithm_style("plain", label=r"$\tau$"))
    ax2.step(t, result.u_ref[:, 0], where="post", **plotting.REFERENCE_STYLE)
    for bound in (pendulum.input_lower[0], pendulum.input_upper[0]):
        ax2.axhline(bound, color="0.4", linestyle=":", linewidth=1)
    ax2.set_ylabel(r"torque $\tau$ [N m]")
    ax2.set_xlabel("time $t$ [s]")
    fig.suptitle("pendulum swing, closed loop")
    plt.show()

# %%
final_error = abs(result.x[-1, 0] - swing.theta_ref(result.n_steps * swing.Ts))
print(f"final angle error {final_error:.4f} rad; fallbacks {result.fallback_count}")
assert result.completed and result.fallback_count == 0
assert np.all(np.abs(result.u) <= p.torque_limit + 1e-6)
assert final_error < 0.05

# %% [markdown]
# ## Questions
#
# 1. $A$ agrees with $I + T_s A_c$ only to $O(T_s^2)$. Why does (9) use the exact derivative of the
#    discrete map $F$ rather than the Euler matrix, given that the simulated plant *is* $F$? What
#    would the LTV prediction error look like with the Euler matrix?
# 2. Only the upper bound of the first move has a positive multiplier. Why that stage?
#    Predict from the duals how much $\mathcal J^*$ would fall if the bound were 5.5 N m, and check
#    it: where does the first-order prediction stop being accurate, and why?
# 3. Set `u_ref` to zero instead of the torque that holds the target and run the closed loop again.
#    What happens to the final angle, and which term of (12) is responsible?
