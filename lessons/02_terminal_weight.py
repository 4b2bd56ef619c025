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
# # Lesson 2: the terminal weight (13), and why the quadcopter has none
#
# The cost (12) ends with $\tilde x_{k+N|k}^T P_{k|k}\,\tilde x_{k+N|k}$, and the paper chooses $P$ from
# the Lyapunov equation
#
# $$P_{k|k} - A_{k|k}^T P_{k|k} A_{k|k} = Q. \tag{13}$$
#
# Its solution is the infinite sum $P = \sum_{j \ge 0} (A^T)^j Q A^j$, the cost of letting the LTV
# model run freely after the horizon. The sum converges for every $Q$ only if $A$ is *Schur stable*,
# all eigenvalues strictly inside the unit circle. Sec. 5.1 says $P$ "was computed at each sampling
# interval using (13)", with $Q$ of (23):
#
# $$Q = \mathrm{diag}(10, 1, 100, 10, 0, 10, 0, 10, 0, 10, 0, 10), \qquad R = \mathrm{diag}(0.1, 0.1, 0.1, 0.1).$$
#
# This lesson looks at $A$ of the quadcopter at hover, shows that (13) has no solution there, and shows
# what the package does instead (`contractive_mpc/cost.py`).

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
import scipy.linalg

from contractive_mpc.scenarios import climb_forward_land

quad = cm.Quadcopter()
model = cm.DiscreteModel(quad)                 # RK4, Ts = 0.1 s
scenario = climb_forward_land(seed=0)
Q, R = scenario.Q, scenario.R                  # eq. (23)

x_hover, u_hover = quad.equilibrium_state(), quad.equilibrium_input()
print(f"hover rotor speed {u_hover[0]:.2f} rad/s")
lin = cm.linearize(model, np.vstack([x_hover, x_hover]), u_hover[None, :], np.zeros((1, quad.nd)))
A, B = lin.A[0], lin.B_u[0]
eig = np.linalg.eigvals(A)
print("1 - |eigenvalues of A| =", np.array2string(np.sort(1 - np.abs(eig)), precision=2, floatmode="maxprec"))
print("spectral radius =", np.abs(eig).max())
for name, a in zip(quad.state_names, np.diag(A), strict=True):
    print(f"  A[{name:>5}, {name:<5}] = {a:.8f}")

# %% [markdown]
# All twelve eigenvalues lie on the unit circle or within $3\cdot 10^{-5}$ of it. Linearized at
# hover, the quadcopter is a chain of integrators: positions integrate velocities, Euler angles
# integrate body rates, and the drag terms that would pull the eigenvalues inside are tiny
# ($\mu/m = 10^{-5}$ s$^{-1}$ on $u, v$; $k\rho A/I \approx 3\cdot 10^{-4}$ s$^{-1}$ on the rates; the
# quadratic drag $w|w|$ has zero slope at $w = 0$). The diagonal of $A$ above shows which state
# carries which eigenvalue.
#
# The package offers (13) as the paper states it and refuses it with an explanation when $A$ is not
# Schur stable:

# %%
try:
    cm.terminal_weight(A, B, Q, R, method="lyapunov")
except cm.IllPosedTerminalWeightError as err:
    print(type(err).__name__ + ":", err)

# %% [markdown]
# What would a Lyapunov solver return if asked anyway? `scipy.linalg.solve_discrete_lyapunov` solves
# $X - M X M^T = Q$, so we pass $M = A^T$. The "solution" is numerical garbage: entries of size
# $10^{65}$, indefinite, and it does not even satisfy (13).

# %%
P_bad = scipy.linalg.solve_discrete_lyapunov(A.T, Q)
sym = 0.5 * (P_bad + P_bad.T)
print(f"max |P| = {np.abs(P_bad).max():.2e}")
print(f"eigenvalues of P from {np.linalg.eigvalsh(sym).min():.2e} to {np.linalg.eigvalsh(sym).max():.2e}")
print(f"residual max |P - A^T P A - Q| = {np.abs(P_bad - A.T @ P_bad @ A - Q).max():.2e}")

# %% [markdown]
# For contrast, the damped pendulum of lesson 1, hanging at rest, *is* Schur stable (friction pulls
# both eigenvalues inside), and (13) has the positive definite solution the paper expects:

# %%
pend = cm.DiscreteModel(cm.Pendulum())
lin_p = cm.linearize(pend, np.zeros((2, 2)), np.zeros((1, 1)), np.zeros((1, 1)))
A_p, B_p, Q_p, R_p = lin_p.A[0], lin_p.B_u[0], np.diag([10.0, 1.0]), np.array([[0.1]])
P_p = cm.terminal_weight(A_p, B_p, Q_p, R_p, method="lyapunov")
print("|eig(A)| =", np.abs(np.linalg.eigvals(A_p)))
print("P =\n", P_p)
print(f"residual of (13): {np.abs(P_p - A_p.T @ P_p @ A_p - Q_p).max():.1e}")

# %% [markdown]
# ## What the package does instead: the DARE with $Q + \varepsilon I$
#
# The default, `method="dare"`, solves the discrete algebraic Riccati equation
#
# $$P = A^T P A - A^T P B\,(R + B^T P B)^{-1} B^T P A + Q + \varepsilon I,$$
#
# the cost-to-go of the LQR controller $u = Kx$, $K = -(R + B^T P B)^{-1}B^T P A$. Rearranged it reads
#
# $$P - (A + BK)^T P\,(A + BK) = Q + \varepsilon I + K^T R K,$$
#
# which is (13) written for the *closed loop* $A + BK$: the terminal cost is still the infinite-horizon
# cost of the tail, but of a tail that is stabilized instead of left to drift. $P$ is computed at the
# hover of the predicted heading and cached (`PlainNMPC(terminal="dare")`, the default).

# %%
P = cm.terminal_weight(A, B, Q, R)               # method="dare", regularization=10 (cost.DARE_REGULARIZATION)
K = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
A_cl = A + B @ K
lhs = P - A_cl.T @ P @ A_cl
rhs = Q + np.eye(quad.nx) + K.T @ R @ K
print(f"P: eigenvalues from {np.linalg.eigvalsh(P).min():.3f} to {np.linalg.eigvalsh(P).max():.1f}")
print(f"(13) for the closed loop, relative residual {np.abs(lhs - rhs).max() / np.abs(rhs).max():.1e}")
print("spectral radius of A + BK:", np.abs(np.linalg.eigvals(A_cl)).max())

with plotting.style():
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 4))
    circle = np.exp(1j * np.linspace(0, 2 * np.pi, 400))
    for ax in (ax1, ax2):
        ax.plot(circle.real, circle.imag, color="0.6", linewidth=1)
        ax.plot(eig.real, eig.imag, "x", color="black", markersize=9, label="A (open loop)")
        ev_cl = np.linalg.eigvals(A_cl)
        ax.plot(ev_cl.real, ev_cl.imag, "o", mfc="none", color=plotting.ALGORITHM_COLORS["iterated"],
                label="A + BK (DARE)")
        ax.set_aspect("equal")
        ax.set_xlabel("Re")
    ax1.set_ylabel("Im")
    ax1.set_title("eigenvalues")
    ax1.legend(loc="lower left", fontsize=9)
    ax2.set_xlim(0.75, 1.05)
    ax2.set_ylim(-0.15, 0.15)
    ax2.set_title("zoom near 1")
    plt.show()

# %% [markdown]
# ### Your turn: $P$ is a cost-to-go
#
# The closed-loop form of the DARE says that $x^T P x$ is the cost of the stabilized tail: start the
# LTV model at $x_0$, apply $u_j = K x_j$ forever, and add up the stage costs with the weights the
# equation contains,
#
# $$x_0^T P\, x_0 = \sum_{j \ge 0} x_j^T \left(Q + \varepsilon I + K^T R K\right) x_j,
#   \qquad x_{j+1} = (A + BK)\, x_j,\quad \varepsilon = 10 .$$
#
# Check it numerically for a 1 m height error, $x_0 = e_h$ (`x_start` below): run the recursion for a
# few hundred steps (the spectral radius printed above tells you how many are enough) and store the
# sum in `tail_cost`, replacing `...`.

# %% tags=["your-turn"]
x_start = np.zeros(quad.nx)
x_start[2] = 1.0  # 1 m above the reference
tail_cost = ...  # the sum above, truncated after enough steps

# %% tags=["check"]
if tail_cost is ...:
    print("not attempted yet: replace ... in the cell above by your answer, then run it and this cell again")
else:
    expected = x_start @ P @ x_start
    assert np.isclose(tail_cost, expected, rtol=1e-6), (
        f"not quite: {float(tail_cost):.6g} against x0^T P x0 = {expected:.6g} (are all three weights in the sum, "
        "and enough steps?)")
    print(f"correct: the tail cost is x0^T P x0 = {expected:.4f}, the terminal cost (12) of a 1 m height error")

# %% [markdown] tags=["solution"]
# <details><summary>Solution</summary>
#
# ```python
# W = Q + 10.0 * np.eye(quad.nx) + K.T @ R @ K
# x_j, tail_cost = x_start.copy(), 0.0
# for _ in range(300):          # |lambda(A + BK)| <= 0.93: 0.93^600 ~ 1e-19
#     tail_cost += x_j @ W @ x_j
#     x_j = A_cl @ x_j
# ```
#
# </details>

# %% [markdown]
# ## Why the regularization $\varepsilon I$
#
# $Q$ of (23) puts zero weight on $v$, $\phi$, $\psi$ and $q$. The yaw $\psi$ is an undamped integrator
# that $Q$ does not see, so $(A, Q^{1/2})$ is not detectable and the Riccati equation with $Q$ alone
# has no stabilizing solution. A tiny $\varepsilon$ makes it solvable, but leaves the yaw mode of
# $A + BK$ essentially on the unit circle: the terminal cost "allows" the yaw to drift. The slowest
# closed-loop eigenvalue $\lambda$ tells how slowly: its time constant is $-T_s/\ln|\lambda|$.

# %%
print(f"{'epsilon':>8}  {'slowest |lambda(A+BK)|':>22}  {'time constant':>13}")
P_by_eps = {}
for eps in (0.0, 1e-6, 1e-2, 1.0, 10.0):
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)   # scipy warns about the eigenvalue pair at 1
            P_eps = cm.terminal_weight(A, B, Q, R, regularization=eps)
    except (np.linalg.LinAlgError, ValueError) as err:
        print(f"{eps:8g}  no solution: {type(err).__name__}: {err}")
        continue
    P_by_eps[eps] = P_eps
    K_eps = -np.linalg.solve(R + B.T @ P_eps @ B, B.T @ P_eps @ A)
    lam, vec = np.linalg.eig(A + B @ K_eps)
    i = np.argmax(np.abs(lam))
    slowest, mode = np.abs(lam[i]), quad.state_names[np.argmax(np.abs(vec[:, i]))]
    print(f"{eps:8g}  {slowest:22.6f}  {-model.Ts / np.log(slowest):11.1f} s   (mode mostly in {mode})")

# %% [markdown]
# Does it matter in closed loop? Fly the first part of the Sec. 5.1 maneuver (lesson 3) with plain
# NMPC at $N = 3$ and three terminal weights: $\varepsilon = 10^{-6}$, $\varepsilon = 1$ and the default
# $\varepsilon = 10$ (`cost.DARE_REGULARIZATION`).
# A matrix passed as `terminal=` is used at every instant; that is fine here because the yaw
# reference of Sec. 5.1 is 0, the heading at which $P$ was computed.

# %%
n_steps = settings.steps(400, 150)
runs = {}
for eps in (1e-6, 1.0, 10.0):
    ctrl = cm.PlainNMPC(model, Q, R, horizon=3, terminal=P_by_eps[eps])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # a run that blows up stops early, with .error set
        runs[eps] = simulate(ctrl, scenario, n_steps=n_steps)
    s = runs[eps].summary()
    print(f"epsilon = {eps:g}: {s['n_steps']} steps, max position error {s['max_position_error']:.2f} m, "
          f"error: {runs[eps].error or 'none'}")

with plotting.style():
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.6), sharex=True)
    for eps, style in ((1e-6, {"color": plotting.ALGORITHM_COLORS["plain"], "linestyle": "--"}),
                       (1.0, {"color": plotting.ALGORITHM_COLORS["tube"], "linestyle": ":"}),
                       (10.0, {"color": plotting.ALGORITHM_COLORS["iterated"]})):
        r = runs[eps]
        for ax, j, name in zip(axes, (1, 2, 8), ("east $e$ [m]", "height $h$ [m]", r"yaw $\psi$ [rad]"), strict=True):
            ax.plot(r.t, r.x[:-1, j], label=rf"$\varepsilon$ = {eps:g}", **style)
            ax.set_ylabel(name)
    for ax, j in zip(axes, (1, 2, 8), strict=True):
        ax.plot(runs[10.0].t, runs[10.0].x_ref[:, j], **plotting.REFERENCE_STYLE)
        ax.set_xlabel("time $t$ [s]")
        ax.set_ylim(-3, 5)
    axes[0].legend(loc="upper left")
    fig.suptitle("Sec. 5.1 with plain NMPC, N = 3, three terminal weights")
    plt.show()

# %%
good, weak = runs[10.0], runs[1e-6]
assert good.completed and good.fallback_count == 0
assert good.summary()["max_position_error"] < 1.5
assert weak.summary()["max_position_error"] > 3 * good.summary()["max_position_error"]
assert np.abs(np.linalg.eigvals(A)).max() >= 1 - 1e-9 > np.abs(np.linalg.eigvals(A_cl)).max()

# %% [markdown]
# ## Questions
#
# 1. From the diagonal of $A$, which states carry the eigenvalues that are exactly 1 and which carry
#    $1 - 3\cdot 10^{-5}$? Which physical terms of (45) would have to be larger for (13) to be solvable?
# 2. With $\varepsilon = 10^{-6}$ the Riccati equation has a solution and its slowest closed-loop mode is the
#    yaw, yet in the closed loop the *east* position departs before the yaw: 0.5 m off at $t \approx 8$ s, the yaw
#    0.3 rad off only at $t \approx 11$ s (the altitude error of about 1 m is there for every $\varepsilon$:
#    lesson 5 explains it). Plot the roll, the yaw and the rotor speeds of that run and propose an
#    explanation.
#    (The N = 3 controller is not the LQR: it is re-linearized along the flight, and $P$ was computed at hover.)
# 3. Under the paper's reading of the warm start (16), the package's default, plain NMPC at $N = 3$ with
#    $\varepsilon = 1$ or $\varepsilon = 3$ lost all ten flights of `climb_forward_land(seed)`, seeds 0-9, when we
#    measured it (lateral divergence, then a prediction that leaves the model's range), and with
#    $\varepsilon = 10$ none; under the hover reading (`warm_start="hover"`) $\varepsilon = 1$ lost six and
#    $\varepsilon = 3$ none (the sweep behind `cost.DARE_REGULARIZATION`). Repeat the closed loop above for a
#    few seeds, both values and both readings. What does a larger $\varepsilon$ change in $P$, why does that
#    damp the lateral mode that the weights (23) leave unweighted ($v$, $\phi$), and why would a warm start
#    whose last move has no thrust (lesson 5) need more of it?
# 4. The paper reports that $P$ was computed from (13) at every sampling instant. Propose what its
#    authors may have done in practice (for example around a non-hover trajectory, or with a
#    different $A$), and test one proposal with `terminal_weight`.
