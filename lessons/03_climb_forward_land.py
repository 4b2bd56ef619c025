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
# # Lesson 3: climb, move forward, land (Sec. 5.1, Figs. 1 and 2)
#
# The first maneuver of the paper: the quadcopter of Appendix D starts on the ground and climbs at
# $\dot h = 0.15$ m/s; at about $t = 10$ s it starts moving forward along the north axis; at
# $t = 20$ s it reaches $h_{sp} = 3$ m and keeps moving forward for 5 s more; at $t = 25$ s it starts
# to land and is back on the ground 10 s later. Colored wind gusts between $-1$ N and $1$ N act at
# its centre of gravity (Fig. 1). The controller is the iterated robust NMPC (Algorithm 2 around
# problem (22)) with $N = 3$, $T_s = 0.1$ s and the weights
#
# $$Q = \mathrm{diag}(10, 1, 100, 10, 0, 10, 0, 10, 0, 10, 0, 10), \qquad
#   R = \mathrm{diag}(0.1, 0.1, 0.1, 0.1) \tag{23}$$
#
# on the state $x = [n\ e\ h\ u\ v\ w\ \phi\ \theta\ \psi\ p\ q\ r]^T$ (43) and the rotor speeds
# $u = [\Omega_0\ \Omega_1\ \Omega_2\ \Omega_3]^T$ (44). Problem (22) is (14) plus the two contractive
# constraints
#
# $$\mathcal J(k) \le \mathcal J_0(k) \quad (15), \qquad \mathcal J^\Delta(k) \le \mathcal J_0^\Delta(k) \quad (21),$$
#
# where $\mathcal J_0$ is the cost of the warm start $\mathbf u^0_k$ of (16) and $\mathcal J^\Delta$
# the cost of the worst trajectory in the outer tube (lesson 7). The terminal weight is the DARE
# solution of lesson 2, since (13) has none at hover.
#
# The figures in `figures/` (`python -m contractive_mpc figures`, data from
# `contractive_mpc.figures.fig2_climb_data`) come from the same closed loop and are drawn with the
# same `contractive_mpc.plotting` helpers used below; here we build the controller and run the loop
# ourselves.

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
print(scenario.caption())
print("\nvalues the paper does not give (scenario.values):")
for key, (value, unit) in scenario.values.items():
    print(f"  {key:<30} {value:g} {unit}")
print("diag Q =", np.diag(scenario.Q), " diag R =", np.diag(scenario.R))

# %% [markdown]
# ## Fig. 1: the wind
#
# One seeded realisation per scenario, so every controller flies through the same gusts: a force in
# newtons in the inertial frame (north, east, up), each component a first-order Gauss-Markov process
# mapped onto $[-1, 1]$ N (`contractive_mpc/scenarios.py`, `colored_wind`).

# %%
bound = scenario.wind_bound
with plotting.style():
    fig, ax = plt.subplots(figsize=(8, 3.6))
    for j, axis in enumerate(plotting.AXES):
        ax.plot(scenario.times, scenario.wind[:, j], **plotting.axis_style(axis, label=f"$d$ {axis}"))
    for b in (-bound, bound):
        ax.axhline(b, color="0.4", linewidth=0.9, linestyle=":")
    ax.set_ylim(-1.2 * bound, 1.5 * bound)
    ax.set_xlabel("time $t$ [s]")
    ax.set_ylabel("wind force $d$ [N]")
    ax.set_title("Fig. 1: colored wind gusts")
    ax.legend(loc="upper center", ncols=3, frameon=False)
    plt.show()

# %% [markdown]
# ## The controller and the closed loop
#
# `IteratedRobustNMPC` solves (22) up to `max_iterations = 3` times per instant, re-linearizing along
# its own latest solution until $\|\mathbf u^{*,q} - \mathbf u^{*,q-1}\|_\infty \le \epsilon$ (Step 6 of
# Algorithm 2). Its constraints carry the paper's labels; displayed in a notebook, the controller shows
# its problem as the paper writes it (`ctrl.describe()` gives the same as text; lessons 1 and 6).

# %%
model = cm.DiscreteModel(cm.Quadcopter())      # Appendix D, RK4 with Ts = 0.1 s

# %%
from IPython.display import display

ctrl = cm.IteratedRobustNMPC(model, scenario.Q, scenario.R, horizon=3, wind_bound=scenario.wind_bound)
print(ctrl, "| max_iterations", ctrl.max_iterations, "| tolerance", ctrl.tolerance, "rad/s",
      "| warm start", repr(ctrl.warm_start_reading))
for label, group in ctrl.constraints.items():
    print(f"  {label!r}: {len(group)} constraint(s)")
display(ctrl)

# %%
n_steps = settings.steps(scenario.n_steps, 80)     # 40 s, or 8 s in fast mode
result = simulate(ctrl, scenario, n_steps=n_steps)
for key, value in result.summary().items():
    print(f"  {key:<22} {value:.4g}")

# %% [markdown]
# ## Fig. 2(a): position
#
# The reference is the piecewise-linear path described above (the forward speed, 0.3 m/s, is our
# choice: see `scenario.values`). Footnote 5 of the paper: $n$ points north, $e$ east, $h = -z$ up.
# The plant has no ground contact: after touchdown the vehicle is held near $h = 0$ by the controller
# alone, against the vertical gusts, which lift it by up to about 0.3 m after $t = 35$ s.

# %%
with plotting.style():
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 6.5))
    plotting.plot_positions(axes, result)
    axes[0].legend(loc="upper left")
    fig.suptitle("Fig. 2(a): position, iterated robust NMPC, N = 3")
    plt.show()

# %% [markdown]
# ## Fig. 2(b): rotor speeds
#
# The paper notes that the four inputs vary alike in shape and magnitude, which keeps the vehicle
# level, and that they are physically realizable. The set $\mathcal U$ (not given in the paper) is
# $0 \le \Omega_i \le 1.6\,\bar\Omega$ with the hover speed $\bar\Omega = \sqrt{mg/4b}$.

# %%
quad = model.model
print(f"hover speed {quad.hover_speed:.2f} rad/s, U = [{quad.input_lower[0]:.1f}, {quad.input_upper[0]:.1f}] rad/s")
print(f"applied rotor speeds between {result.u.min():.1f} and {result.u.max():.1f} rad/s")
with plotting.style():
    fig, ax = plt.subplots(figsize=(8, 4))
    plotting.plot_rotor_speeds(ax, result)
    ax.legend(loc="upper right", ncols=5, fontsize=9)
    ax.set_title("Fig. 2(b): rotor speeds")
    plt.show()

# %% [markdown]
# ### Your turn: which rotor does what
#
# Each rotor enters (45) through $\Omega_i^2$: in the thrust, $\dot w = \dots - \frac{b}{m}\sum_i \Omega_i^2$
# ($w$ points down), and in the three torque rows, for example
# $\dot p = \dots + \frac{d b \sqrt 2}{2 I_x}\left(-\Omega_0^2 - \Omega_1^2 + \Omega_2^2 + \Omega_3^2\right)$.
# For each motion, give the sign ($+1$ or $-1$) with which each $\Omega_i^2$ pushes it *up*: the height $h$,
# the roll $\phi$, the pitch $\theta$ and the yaw $\psi$. Replace `...` by a dictionary of four lists of
# four signs, in the order of the rotors.

# %% tags=["your-turn"]
rotor_signs = ...  # {"height": [s0, s1, s2, s3], "roll": [...], "pitch": [...], "yaw": [...]}

# %% tags=["check"]
if rotor_signs is ...:
    print("not attempted yet: replace ... in the cell above by your answer, then run it and this cell again")
else:
    x_hover, u_hover = quad.equilibrium_state(), quad.equilibrium_input()
    lin_hover = cm.linearize(model, np.vstack([x_hover, x_hover]), u_hover[None, :], np.zeros((1, quad.nd)))
    rows = {"height": 2, "roll": 6, "pitch": 7, "yaw": 8}  # h, phi, theta, psi in x (43)
    for motion, row in rows.items():
        expected = np.sign(lin_hover.B_u[0][row]).astype(int)  # how one step of each rotor moves the state
        given = np.asarray(rotor_signs.get(motion, ()))
        assert given.shape == (4,) and np.array_equal(np.sign(given), expected), (
            f"not quite: {motion} {list(given)}; read the {motion} row of (45) again (h = -z, w points down)")
    print("correct: to accelerate north the vehicle pitches nose down (theta < 0, since u' = -g sin(theta) + ...), "
          "so the controller speeds up the rear rotors 1 and 2 and slows the front rotors 0 and 3")

# %% [markdown] tags=["solution"]
# <details><summary>Solution</summary>
#
# The thrust raises $h$ with every rotor; the torque rows of (45) give the others directly:
#
# ```python
# rotor_signs = {"height": [1, 1, 1, 1], "roll": [-1, -1, 1, 1], "pitch": [1, -1, -1, 1], "yaw": [1, -1, 1, -1]}
# ```
#
# </details>

# %% [markdown]
# ## Fig. 2(c): the cost and its bound
#
# $\mathcal J(k)$ stays below $\mathcal J_0(k)$ at every step: that is (15). The right panel shows the
# same for the worst-case costs of (21); Remark 4 calls $\mathcal J_0^\Delta$ a *relaxed* upper bound. As in
# the paper's Fig. 2(c), $\mathcal J_0$ lies orders of magnitude above $\mathcal J$: the warm start (16)
# ends with the move $0$, rotor speeds 0, whose prediction falls for one step (lesson 5 takes this apart).
# The log flags (15) as active at some steps; lesson 6 reads those flags against the margins: (15) holds
# there with a relative margin of $10^{-4}$ or more, the flag is a residue of the solver's tolerance.

# %%
with plotting.style():
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    plotting.plot_costs(ax1, result)
    ax1.legend(loc="upper right", fontsize=8)
    ax1.set_title(r"Fig. 2(c): $\mathcal{J}(k)$ and $\mathcal{J}_0(k)$")
    ax2.plot(result.t, result.J0_delta, color="0.2", linestyle=(0, (4, 2)), linewidth=1.4,
             label=r"$\mathcal{J}_0^\Delta(k)$")
    ax2.plot(result.t, result.J_delta, **plotting.algorithm_style("iterated", label=r"$\mathcal{J}^\Delta(k)$"))
    ax2.set_yscale("log")
    ax2.set_xlabel("time $t$ [s]")
    ax2.set_ylabel("worst-case cost [-]")
    ax2.set_title("worst-case costs of (21)")
    ax2.legend(loc="upper right", fontsize=9)
    plt.show()
print("max J / J0 =", np.max(result.J / result.J0), "| median J0 / J =", np.median(result.J0 / result.J))
print("steps with (15) flagged active:", sum("(15)" in a for a in result.active),
      "| with (21) active:", sum("(21)" in a for a in result.active), "of", result.n_steps)

# %% [markdown]
# ## Fig. 2(d): position errors for larger horizons
#
# The paper's claim: $N = 3$ "corresponds to the shortest horizon possible" and larger horizons change
# little. Same controller, same wind, $N = 5$ and $N = 10$; does the claim hold here?

# %%
runs = {3: result}
for N in (5, 10):
    longer = cm.IteratedRobustNMPC(model, scenario.Q, scenario.R, horizon=N, wind_bound=scenario.wind_bound)
    runs[N] = simulate(longer, scenario, n_steps=n_steps)

print(f"{'N':>3} {'RMS n':>7} {'RMS e':>7} {'RMS h':>7} {'max |p - p_ref|':>16} {'median step':>12} {'fallbacks':>9}")
for N, r in runs.items():
    rms = np.sqrt(np.mean((r.x[:-1, :3] - r.x_ref[:, :3]) ** 2, axis=0))
    s = r.summary()
    print(f"{N:3d} {rms[0]:7.3f} {rms[1]:7.3f} {rms[2]:7.3f} {s['max_position_error']:14.3f} m "
          f"{1e3 * s['solve_time_median']:9.1f} ms {s['fallback_count']:9d}")

with plotting.style():
    fig, ax = plt.subplots(figsize=(8, 4))
    for N, r in runs.items():
        plotting.plot_position_errors(ax, r, **plotting.horizon_style(N))
    ax.legend(loc="upper left")
    ax.set_title("Fig. 2(d): position error, iterated robust NMPC")
    plt.show()

# %%
touchdown = int(round(scenario.values["touchdown_time"][0] / scenario.Ts))
assert result.completed and result.fallback_count == 0
assert np.all(result.J <= result.J0 * (1 + 1e-6) + 1e-8)                 # (15)
assert np.median(result.J0 / result.J) > 10                              # Fig. 2(c): J0 far above J
assert np.all(result.J_delta <= result.J0_delta * (1 + 1e-6) + 1e-8)     # (21)
assert result.summary()["max_position_error"] < 1.5
if result.n_steps > touchdown:   # 5.6 cm at the touchdown time, measured: the descent lags by about 0.2 s
    assert abs(result.x[touchdown, 2]) <= 0.08, "on the ground at touchdown"
assert all(r.completed for r in runs.values())

# %% [markdown]
# ## Questions
#
# 1. $\mathcal J_0(k)$ is the cost of the warm start (16). Why is it always *attainable* by the
#    problem (22) at the first inner iteration, and what does that imply for the multiplier of (15)?
#    (Lesson 6 measures it.)
# 2. In Fig. 2(b) the four rotor speeds move together most of the time. With the signs of the exercise,
#    which rotors must differ to reject an east gust, and in which direction does the vehicle tilt?
#    Why are these differences so much smaller than the common change that climbs and lands?
# 3. In Fig. 2(d), compare the error of each axis across horizons with its weight in (23). Which axis
#    profits from a longer horizon, and which one does not? Why might a longer horizon not help when
#    the disturbance estimate is "the last measured wind, held over the horizon" (footnote 1)?
