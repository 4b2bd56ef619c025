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
# # Lesson 7: the outer bounding tube against Monte Carlo trajectories
#
# Sec. 3 writes the nonlinear system as the LTV model plus the second-order Taylor remainder,
#
# $$\tilde x_{k+1|k} = A_{k|k}\tilde x_{k|k} + B_{k|k}\tilde u_{k|k} + R_1(\tilde x_k, \tilde u_k, \tilde d_k), \tag{20}$$
#
# and proposes to maximize $R_1$ to obtain the worst trajectory $\mathbf x^\Delta_k$ and an outer tube
# that "contains all the system state trajectories". The paper leaves the maximization open
# (footnote 4). The package (`contractive_mpc/algorithms/tube.py`) bounds the deviation
# $e_i = x_i - x^r_i$ of the nonlinear trajectory from the linearization trajectory, for every
# disturbance in the box $|d - \hat d| \le \rho_d$, by the recursion (element-wise absolute values)
#
# $$w_{i+1} = |A_i|\,w_i + |B_{d,i}|\,\rho_d + r(w_i, \rho_d), \qquad w_0 = 0,$$
#
# where $r$ bounds $|R_1|$ with a sampled supremum of the Hessians of $F$ over the flight envelope
# (`RemainderBound` in `contractive_mpc/linearization.py`), and $\rho_d = b + |\hat d|$ since the true
# wind is anywhere in $[-b, b]$ with $b = 1$ N. Here we test the claim: push the nonlinear plant through
# every corner of the wind box and through random admissible winds, at one state and then along the closed
# loops of the paper's controller on both maneuvers, and count how many trajectories leave the tube.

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
Q, R, b = scenario.Q, scenario.R, scenario.wind_bound
N = 3

# A state from a closed-loop run: the last state of the run, climbing (and moving north at full length).
run = simulate(cm.IteratedRobustNMPC(model, Q, R, horizon=N, wind_bound=b), scenario,
               n_steps=settings.steps(150, 60))
k = run.n_steps
x_k = run.x[k]
x_ref, u_ref = scenario.reference(scenario.Ts * (k + np.arange(N + 1)))
u_ref = u_ref[:N]
d_hat = np.tile(run.wind[k - 1], (N, 1))        # footnote 1: the last measured wind, held
print(f"t = {k * scenario.Ts:.1f} s, position {x_k[:3]}, velocity {x_k[3:6]}")
print("wind estimate d^ =", d_hat[0])

# %% [markdown]
# The tube is taken along a linearization trajectory: here the nominal prediction of the tube
# controller's plan at $x_k$, `linearize_rollout(model, x_k, u, d_hat)`, with `ctrl.tube(lin)` giving
# the half-widths $w_i$, shape $(N+1, n_x)$.

# %%
ctrl = cm.TubeRobustNMPC(model, Q, R, horizon=N, wind_bound=b)
plan = ctrl.solve(x_k, x_ref, u_ref, d_hat)
lin = cm.linearize_rollout(model, x_k, plan.u, d_hat)
width = ctrl.tube(lin)
names = model.model.state_names
print("half-widths w_i of the states that move (rows i = 0..N):")
moving = [j for j in range(model.nx) if width[:, j].max() > 0]
print("  " + "".join(f"{names[j]:>9}" for j in moving))
for i in range(N + 1):
    print(f"{i} " + "".join(f"{width[i, j]:9.4f}" for j in moving))
rho_d = b + np.abs(lin.d)
assert np.allclose(width, cm.algorithms.outer_tube(lin, ctrl.remainder, rho_d))   # the recursion above

# %% [markdown]
# This is also the tube the controller reports: `plan.tube_lower`, `plan.tube_upper` (and
# `ctrl.applied_tube(x, u, d)` for any inputs) are centred on the nonlinear prediction under the inputs
# it chose, with these half-widths (`docs/design.md`, decision 9). Centred instead on the LTV prediction
# of the decision (`plan.x`), the tube would miss the decision's own linearization error; under the paper's
# reading of the warm start (16) that error is large at the last stage, where the LTV model was taken
# without thrust (lesson 5):

# %%
assert np.allclose(plan.tube_lower, lin.x - width) and np.allclose(plan.tube_upper, lin.x + width)
lower, upper = ctrl.applied_tube(x_k, plan.u, d_hat)
print("reported tube = nonlinear prediction -+ w:", np.allclose(lower, plan.tube_lower) and np.allclose(upper, plan.tube_upper))
gap = np.abs(plan.x - lin.x)
i_gap, j_gap = np.unravel_index(np.argmax(gap), gap.shape)
print(f"largest |LTV prediction - nonlinear prediction| under the plan: {gap.max():.3f} in {names[j_gap]} at stage "
      f"{i_gap}, where the half-width is {width[i_gap, j_gap]:.3f}")

# %% [markdown]
# ### Your turn: the first step of the recursion
#
# Start the recursion by hand. With $w_0 = 0$ the first step is
# $w_1 = |B_{d,0}|\,\rho_{d,0} + r(0, \rho_{d,0})$: the wind box pushed through one step of the LTV
# model, plus the remainder of a box that has width only in the disturbance. `lin.B_d[0]` is
# $B_{d,0}$, `rho_d[0]` is $\rho_{d,0}$, and `ctrl.remainder.bound(dz)` is $r$ for a box of half-widths
# `dz` $= (\delta x, \delta u, \delta d)$, stacked in that order ($n_x + n_u + n_d = 12 + 4 + 3$ entries).
# Replace `...` by $w_1$, an array of 12 half-widths.

# %% tags=["your-turn"]
w_1 = ...  # half-widths of the tube at stage i = 1, shape (12,)

# %% tags=["check"]
if w_1 is ...:
    print("not attempted yet: replace ... in the cell above by your answer, then run it and this cell again")
else:
    assert np.shape(w_1) == (model.nx,), f"expected 12 half-widths, got shape {np.shape(w_1)}"
    assert np.allclose(w_1, width[1], rtol=1e-9, atol=1e-15), (
        f"not quite: the tube has w_1 =\n{width[1]}\n(the remainder of the disturbance box is small at i = 1, but it is part of the recursion)")
    share = ctrl.remainder.bound(np.concatenate([np.zeros(model.nx + model.nu), rho_d[0]])) / np.where(w_1 > 0, w_1, 1)
    print(f"correct: w_1 is the wind term plus the remainder; the remainder is at most {share.max():.1e} of it")

# %% [markdown] tags=["solution"]
# <details><summary>Solution</summary>
#
# ```python
# w_1 = (np.abs(lin.B_d[0]) @ rho_d[0]
#        + ctrl.remainder.bound(np.concatenate([np.zeros(model.nx), np.zeros(model.nu), rho_d[0]])))
# ```
#
# </details>

# %% [markdown]
# ## Monte Carlo at this state
#
# Which winds should a test of an outer bound draw? The deviation from the centre is, to first order,
# $|B_d|$ times the wind error, largest where every component of the wind sits at a bound: the *corners*
# of the box $[-b, b]^{3N}$, $2^{3N} = 512$ wind sequences at $N = 3$. All of them, plus 100 winds drawn
# uniformly in the box, each pushed through the nonlinear map $F$ under the same inputs. `model.jacobians`
# evaluates $F$ (and its Jacobians, unused here) at a whole batch of points in one call; it gives
# `model.step`'s values bit for bit, checked below on a few draws with `model.rollout`.

# %%
import itertools


def admissible_winds(bound, N, n_uniform, rng):
    """Every corner sequence of the box |d_j| <= bound (j = 0..N-1), then uniform draws; shape (draws, N, 3)."""
    corners = bound * np.array(list(itertools.product((-1.0, 1.0), repeat=3 * N))).reshape(-1, N, 3)
    return np.concatenate([corners, rng.uniform(-bound, bound, size=(n_uniform, N, 3))])


def rollouts(x0, u, winds):
    """The nonlinear trajectories from x0 under the inputs u for every wind sequence, shape (draws, N + 1, nx)."""
    M, N = winds.shape[0], u.shape[0]
    out = np.empty((M, N + 1, model.nx))
    out[:, 0] = x0
    for i in range(N):
        out[:, i + 1] = model.jacobians(out[:, i], np.tile(u[i], (M, 1)), winds[:, i])[0]
    return out


rng = np.random.default_rng(0)
n_uniform = 100
winds = admissible_winds(b, N, n_uniform, rng)
trajs = rollouts(x_k, plan.u, winds)
for j in rng.choice(len(winds), 5, replace=False):
    assert np.array_equal(trajs[j], model.rollout(x_k, plan.u, winds[j]))   # the batch is model.rollout
n_corners = 2 ** (3 * N)
deviation = {"uniform": trajs[n_corners:] - lin.x, "corners": trajs[:n_corners] - lin.x}
contained = {kind: np.all(np.abs(dev) <= width, axis=(1, 2)) for kind, dev in deviation.items()}   # no tolerance
for kind in deviation:
    print(f"{kind:>8}: {contained[kind].sum()} of {len(contained[kind])} trajectories inside the tube")
worst = np.max(np.abs(np.concatenate(list(deviation.values()))), axis=0)
with np.errstate(invalid="ignore", divide="ignore"):
    tightness = np.where(width > 0, worst / width, np.nan)
print("largest |deviation| / half-width per state (i = 1..N):")
print("  " + "".join(f"{names[j]:>9}" for j in moving))
for i in range(1, N + 1):
    print(f"{i} " + "".join(f"{tightness[i, j]:9.6f}" for j in moving))

# %%
from matplotlib.collections import LineCollection


def draw_bundle(ax, t, trajectories, **line_kw):
    """Draw many trajectories (the rows of `trajectories`) as one LineCollection: one artist, fast to draw."""
    ax.add_collection(LineCollection([np.column_stack([t, y]) for y in trajectories], **line_kw))
    ax.autoscale_view()


t_pred = (k + np.arange(N + 1)) * scenario.Ts
panels = [(0, "north $n$"), (1, "east $e$"), (2, "altitude $h$"), (3, "$u$"), (4, "$v$"), (5, "$w$")]
with plotting.style():
    fig, axes = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
    for ax, (j, label) in zip(axes.ravel(), panels, strict=True):
        ax.fill_between(t_pred, -width[:, j], width[:, j], color=plotting.ALGORITHM_COLORS["tube"],
                        alpha=0.25, label="outer tube")
        for kind, color in (("uniform", "0.45"), ("corners", "black")):
            draw_bundle(ax, t_pred, deviation[kind][:, :, j], color=color, linewidth=0.4, alpha=0.4)
        unit = "m" if j < 3 else "m/s"
        ax.set_title(f"{label}: deviation from the centre [{unit}]", fontsize=11)
    for ax in axes[1]:
        ax.set_xlabel("time $t$ [s]")
    axes[0, 0].legend(loc="upper left", fontsize=9)
    fig.suptitle(f"outer tube and {len(winds)} nonlinear trajectories (black: the {n_corners} corners, grey: uniform winds)")
    plt.show()

# %% [markdown]
# ## Monte Carlo along the closed loops
#
# One state proves little. `tests/test_tube_containment.py` tests the tube the paper's controller reports,
# in closed loop, on both maneuvers: the iterated robust NMPC at $N = 3$ of the package's figures
# (`figures.closed_loop`, cached per process), at 20 states spread from the first move to the ground,
# with the whole sequence $\mathbf u^*_k$ it chose there (`figures.applied_sequences`: the log keeps only
# its first move) and the tube it reported (`result.tube_lower[k]`, `tube_upper[k]`). For the windless
# spiral of Sec. 5.2 the admissible set is the robust design bound, 1 N: the tube the controller reports
# there is the one for that set, and calm air is one of its members. Fast mode takes 5 states of the
# figures' 60-step runs. Every draw is checked with no tolerance.
#
# Tightness is measured per draw by its *worst ratio* $\max |x - \text{centre}| / w$ over the states and
# stages of non-zero width: 1 means the draw touches the tube somewhere.

# %%
from contractive_mpc import figures
from contractive_mpc.scenarios import SCENARIOS

ROTATION = slice(6, 12)   # phi, theta, psi, p, q, r of (43)
n_states = settings.steps(20, 5)
mc = {}
for maneuver in ("climb_forward_land", "spiral_descent"):
    loop = figures.closed_loop(maneuver)                 # iterated robust NMPC, N = 3, the figures' run
    plans = figures.applied_sequences(maneuver)
    bound = SCENARIOS[maneuver](figures.SEED).wind_bound  # 1 N for both (the design bound for the spiral)
    draws_rng = np.random.default_rng(20240610)
    states = np.linspace(1, loop.n_steps - 1, n_states).astype(int)
    x_true = np.array([rollouts(loop.x[s], plans[s], admissible_winds(bound, loop.horizon, n_uniform, draws_rng))
                       for s in states])                 # (states, draws, N + 1, nx)
    lo, hi = loop.tube_lower[states][:, None], loop.tube_upper[states][:, None]
    centre, half = (lo + hi) / 2, (hi - lo) / 2
    ratio = np.where(half > 0, np.abs(x_true - centre) / np.where(half > 0, half, 1.0), 0.0)
    corners_N = 2 ** (3 * loop.horizon)
    mc[maneuver] = {
        "draws": x_true.shape[0] * x_true.shape[1],
        "outside": int(np.sum(~np.all((x_true >= lo) & (x_true <= hi), axis=(2, 3)))),
        "stage 1": float(ratio[:, :, 1].max()),
        "median uniform": float(np.median(ratio.max(axis=(2, 3))[:, corners_N:])),
        "rotation width": float(np.max(hi[..., ROTATION] - lo[..., ROTATION])),
        "rotation exact": bool(np.all(x_true[..., ROTATION] == lo[..., ROTATION])),
    }
    print(f"{maneuver}: {len(states)} states of {loop.n_steps}, {mc[maneuver]['draws']} draws, "
          f"{mc[maneuver]['outside']} outside the reported tube")
    print(f"   worst ratio at stage 1: 1 - {1 - mc[maneuver]['stage 1']:.1e}; median worst ratio of the uniform "
          f"draws {mc[maneuver]['median uniform']:.2f}")
    print(f"   rotation states: largest width {mc[maneuver]['rotation width']:g}, true states equal to the centre "
          f"bit for bit: {mc[maneuver]['rotation exact']}")

# %% [markdown]
# Measured with 20 states per maneuver (full mode): none of the 12 240 draws of either maneuver leaves
# the tube. It is tight. At stage 1 the deviation is $B_{d,0}(d_0 - \hat d_0)$ plus a second-order
# remainder, so a corner wind reaches the width up to the remainder bound: a worst ratio of
# $1 - 1.8 \cdot 10^{-7}$ (Sec. 5.1) and $1 - 1.7 \cdot 10^{-7}$ (Sec. 5.2) at these states, $1 - 1.6 \cdot 10^{-7}$
# at the tightest state of the runs; that remainder bound is also the margin that keeps the draw inside,
# far above rounding, so no floating-point tolerance is needed. The median worst ratio of the uniform draws
# is 0.73 on Sec. 5.1 and 0.80 on Sec. 5.2 here (0.74 and 0.80 over every state of the runs,
# `docs/design.md`, decision 9): a tube inflated by half again would fall to about 0.5. The
# rotation rows are exact: width 0, and the true attitude and rates equal the centre bit for bit. The wind
# is a force at the centre of gravity (decision 4): it enters the translational rows of (45) only, and
# under fixed inputs the rows of $\phi, \theta, \psi, p, q, r$ depend on the attitude, the rates and the
# rotor speeds alone, so every wind gives the same attitude trajectory, computed by the same arithmetic.

# %% [markdown]
# ## A longer horizon
#
# The recursion has no horizon limit. Over 10 steps the remainder term, quadratic in $w$, starts to
# matter; does the tube still contain the trajectories? And does it stay where its remainder bound
# holds?

# %%
N10 = 10
ctrl10 = cm.TubeRobustNMPC(model, Q, R, horizon=N10, wind_bound=b)
x_ref10, u_ref10 = scenario.reference(scenario.Ts * (k + np.arange(N10 + 1)))
d_hat10 = np.tile(run.wind[k - 1], (N10, 1))
plan10 = ctrl10.solve(x_k, x_ref10, u_ref10[:N10], d_hat10)
lin10 = cm.linearize_rollout(model, x_k, plan10.u, d_hat10)
width10 = ctrl10.tube(lin10)
ws10 = b * rng.choice([-1.0, 1.0], size=(200, N10, 3))   # 200 of the 2^30 corners
dev10 = rollouts(x_k, plan10.u, ws10) - lin10.x
contained10 = np.all(np.abs(dev10) <= width10, axis=(1, 2))
print(f"N = 10: {contained10.mean():.1%} of {len(ws10)} corner winds inside; final half-widths n, e, h = "
      f"{width10[-1, :3].round(3)} m")

# Where the remainder bound holds: the envelope it was sampled over (velocities, attitude, rates; positions and
# yaw do not enter the Hessians). How far does the tube reach into it, as a share of each range?
env_upper = model.model.state_envelope[1]
env = model.model.envelope_states
for label, lin_, w_ in (("N = 3", lin, width), ("N = 10", lin10, width10)):
    reach = (np.abs(lin_.x) + w_)[:, env].max(axis=0) / env_upper[env]
    j = int(np.argmax(reach))
    print(f"{label}: the tube reaches {reach[j]:.2f} of the envelope's range in {np.array(names)[env][j]} "
          f"(|{np.array(names)[env][j]}| <= {env_upper[env][j]:g})")

t10 = (k + np.arange(N10 + 1)) * scenario.Ts
with plotting.style():
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), sharex=True)
    for ax, (j, label) in zip(axes, panels[:3], strict=True):
        ax.fill_between(t10, -width10[:, j], width10[:, j], color=plotting.ALGORITHM_COLORS["tube"], alpha=0.25)
        draw_bundle(ax, t10, dev10[:, :, j], color="black", linewidth=0.4, alpha=0.4)
        ax.set_title(f"{label}: deviation from $x^r$ [m], N = 10", fontsize=11)
        ax.set_xlabel("time $t$ [s]")
    plt.show()

# %% [markdown]
# The tube contains these draws too, but at $N = 10$ the guarantee is gone. The remainder bound $r$ is a
# supremum of the Hessians sampled over the flight envelope (`model.model.state_envelope`: $|u|, |v|, |w|
# \le 3$ m/s, $|\phi|, |\theta| \le 0.5$ rad, rates $\le 2$ rad/s, with the inputs in $\mathcal U$ and
# $|d| \le b$). At $N = 3$ the whole tube lies well inside it; over 10 steps its velocity widths grow until the
# tube leaves it: along the closed loop of the iterated controller at $N = 10$ (Sec. 5.1) the tube reaches
# 1.2 times the envelope's 3 m/s in $w$ (at $N = 20$, 4.9 times; at $N = 3$ and $5$ it stays within 35 % and
# 50 % of every velocity range). There $r$ is extrapolated beyond the points it was sampled at, and the tube
# is no longer a guaranteed outer bound, however many draws it happens to contain (`docs/design.md`,
# decision 9).

# %% [markdown]
# ## The decision documented in `tube.py`: the tube bounds the disturbance, not the decision
#
# The recursion above has no $|B_u|\,\rho_u$ term: the tube is taken under the linearization inputs
# themselves. A tube that also covered a box $|\tilde u| \le \rho_u$ of decisions would add
# $|B_{u,i}|\,\rho_u$ at every step and, through the state-input blocks of the Hessians, a remainder
# that grows quadratically with $\rho_u$. The linearization error of the decision is instead what the
# inner iterations of Algorithm 2 remove: at their fixed point $\tilde{\mathbf u} = 0$ and the
# linearization trajectory *is* the nominal one. Compute the rejected alternative with
# $\rho_u = 20$ rad/s (a tenth of hover):

# %%
rho_u = np.full(model.nu, 20.0)
w_alt = np.zeros_like(width)
for i in range(N):
    r = ctrl.remainder.bound(np.concatenate([w_alt[i], rho_u, rho_d[i]]))
    w_alt[i + 1] = np.abs(lin.A[i]) @ w_alt[i] + np.abs(lin.B_u[i]) @ rho_u + np.abs(lin.B_d[i]) @ rho_d[i] + r
for j in (0, 2, 6, 7, 9):
    print(f"{names[j]:>6}: half-widths with a decision box {w_alt[:, j].round(3)}  vs. without {width[:, j].round(4)}")

# %% [markdown]
# ## Explore: horizon, wind bound and terminal weight
#
# The tube depends on the horizon $N$ (how many steps the recursion runs), on the wind bound $b$ (through
# $\rho_d = b + |\hat d|$ and the remainder bound, whose envelope contains every wind up to $b$), and on
# the plan it is taken along, which the terminal weight changes ($P$ from the DARE with $Q + \varepsilon I$,
# lesson 2, passed as `terminal=`) and so does the reading of the warm start (16) from which the plan is
# solved (`warm_start=`, lesson 5). `tube_at` recomputes the tube at the same state $x_k$ and tests it with
# 100 winds at the vertices of $[-b, b]^3$; the wind estimate is the measured one scaled to the new bound.
#
# Predict first: how does the tube's final half-width in $n$ grow with $N$: linearly, quadratically,
# faster? With $b$? Does the tightness (largest |deviation| / half-width) improve or worsen as the
# tube grows? Does the reading of the warm start change the tube, or only the plan?

# %%
import functools

import ipywidgets as widgets
from IPython.display import display

from contractive_mpc import cost

x_hover, u_hover = model.model.equilibrium_state(), model.model.equilibrium_input()
lin_hover = cm.linearize(model, np.vstack([x_hover, x_hover]), u_hover[None, :], np.zeros((1, model.model.nd)))


@functools.lru_cache(maxsize=64)
def tube_and_draws(N, wind_bound, epsilon, warm_start, n_draws=100):
    """The tube at x_k for these settings, and the deviations of n_draws vertex winds (cached)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # a weak P may make the Riccati solver warn
        P = cm.terminal_weight(lin_hover.A[0], lin_hover.B_u[0], Q, R, regularization=epsilon)
    tube_ctrl = cm.TubeRobustNMPC(model, Q, R, horizon=N, wind_bound=wind_bound, terminal=P, warm_start=warm_start)
    x_ref_N, u_ref_N = scenario.reference(scenario.Ts * (k + np.arange(N + 1)))
    d_hat_N = np.tile(run.wind[k - 1] * wind_bound / b, (N, 1))      # the measured wind, scaled to the bound
    plan_N = tube_ctrl.solve(x_k, x_ref_N, u_ref_N[:N], d_hat_N)
    lin_N = cm.linearize_rollout(model, x_k, plan_N.u, d_hat_N)
    draws = wind_bound * np.random.default_rng(1).choice([-1.0, 1.0], size=(n_draws, N, 3))
    deviations = np.array([model.rollout(x_k, plan_N.u, w) for w in draws]) - lin_N.x
    return tube_ctrl.tube(lin_N), deviations, plan_N


def tube_at(N=3, wind_bound=1.0, epsilon=cost.DARE_REGULARIZATION, warm_start="paper"):
    """Recompute the tube at x_k; plot it with the Monte Carlo deviations of n, e, h; print the numbers."""
    w, dev, plan_N = tube_and_draws(int(N), float(wind_bound), float(epsilon), warm_start)
    inside = np.all(np.abs(dev) <= w + 1e-12, axis=(1, 2))
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(w > 0, np.abs(dev).max(axis=0) / w, np.nan)
    t_N = (k + np.arange(int(N) + 1)) * scenario.Ts
    with plotting.style():
        fig, axes = plt.subplots(1, 3, figsize=(12, 3.4), sharex=True)
        for ax, (j, label) in zip(axes, panels[:3], strict=True):
            ax.fill_between(t_N, -w[:, j], w[:, j], color=plotting.ALGORITHM_COLORS["tube"], alpha=0.25)
            draw_bundle(ax, t_N, dev[:, :, j], color="black", linewidth=0.4, alpha=0.4)
            ax.set_title(f"{label} [m]", fontsize=11)
            ax.set_xlabel("time $t$ [s]")
        fig.suptitle(f'N = {int(N)}, wind bound {wind_bound:g} N, epsilon = {epsilon:.3g}, warm_start="{warm_start}"')
        plt.show()
    print(f"plan: {plan_N.status}; {inside.mean():.0%} of {len(inside)} draws inside the tube; "
          f"final half-widths n, e, h = {w[-1, :3].round(4)} m; "
          f"largest |deviation| / half-width (positions, velocities) = {np.nanmax(ratio[1:, :6]):.3f}")
    return inside, plan_N


explored = tube_at()    # the default settings: the tube of the Monte Carlo section, with other draws

# %% [markdown]
# The controls below call `tube_at` again when you release them (in a running kernel; a notebook viewer
# without a kernel shows only the cell above). A new wind bound samples a new remainder bound, which
# takes about a second.

# %%
controls = {
    "N": widgets.IntSlider(value=3, min=1, max=15, description="horizon N", continuous_update=False),
    "wind_bound": widgets.FloatSlider(value=1.0, min=0.1, max=2.0, step=0.1, description="wind [N]",
                                      continuous_update=False),
    "epsilon": widgets.FloatLogSlider(value=cost.DARE_REGULARIZATION, base=10, min=-6, max=2, step=0.5,
                                      description="epsilon", readout_format=".1e", continuous_update=False),
    "warm_start": widgets.ToggleButtons(options=["paper", "hover"], value="paper", description="warm start"),
}
explore_output = widgets.Output()
explore_history = []   # (inside, plan) of every setting explored with the sliders, newest last


def on_change(_change):
    with explore_output:   # an error inside is shown in the output area
        explore_output.clear_output(wait=True)
        explore_history.append(tube_at(**{name: control.value for name, control in controls.items()}))


for control in controls.values():
    control.observe(on_change, names="value")
display(widgets.VBox([*controls.values(), explore_output]))

# %%
for kind in deviation:
    assert contained[kind].all(), f"{kind}: {np.count_nonzero(~contained[kind])} trajectories left the tube"
for maneuver, row in mc.items():                           # the closed loops: every draw inside, no tolerance
    assert row["outside"] == 0, (maneuver, row)
    assert 1 - 1e-4 <= row["stage 1"] <= 1.0, (maneuver, row)    # tight at stage 1 (1 - 1.8e-7, 1 - 1.7e-7 measured)
    assert 0.6 <= row["median uniform"] <= 0.95, (maneuver, row)  # 0.73 and 0.80 measured (fast mode: 0.74, 0.78)
    assert row["rotation width"] == 0.0 and row["rotation exact"], (maneuver, row)
assert contained10.all()
assert plan.status in ("optimal", "optimal_inaccurate") and not plan.fallback
assert explored[0].all() and not explored[1].fallback                  # the explorer's default setting

# %% [markdown]
# ## Questions
#
# 1. The worst ratio at stage 1 is $1 - 1.6 \cdot 10^{-7}$, not 1. Where do the $1.6 \cdot 10^{-7}$ come from,
#    and what would the Monte Carlo find if the recursion dropped the remainder term $r$ (try it on the
#    state above: the exercise's wrong answer is that tube's first step)?
# 2. The rotation rows are exact because the wind is a force at the centre of gravity. What would change
#    with a wind *torque* (a gust that hits one rotor harder than the others), and which rows of (45) would
#    then get a width, at which stage first?
# 3. The remainder bound is a sampled supremum over an envelope (`model.model.state_envelope`). What
#    happens to the guarantee when a trajectory leaves the envelope, and how would you detect it in a
#    controller?
