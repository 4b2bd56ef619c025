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
# result (`ConvexController.accept`, contractive_mpc/algorithms/base.py), so the warning adds nothing
# to a lesson.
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
# Fig. 2(c) plots that $\mathcal J_0(k)$, the bound of the first pass of each instant; the later passes of
# Algorithm 2 are bounded by the previous pass's cost (`bounds="previous_pass"`, lesson 8), and there (21)
# binds at about half of the steps, while (15) never does: its multiplier stays below
# `ACTIVE_DUAL_TOL` (lesson 6), so the log never counts it active, as the paper says ("this constraint
# is never active").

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
print("steps with (15) active:", sum("(15)" in a for a in result.active),
      "| with (21) active:", sum("(21)" in a for a in result.active), "of", result.n_steps)

# %% [markdown]
# ## Fig. 2(d): position errors for larger horizons
#
# The paper's claim: $N = 3$ "corresponds to the shortest horizon possible", and for larger $N$ "the
# differences between the simulations are small". Same controller, same wind, $N = 5$, $10$ and $20$;
# does the claim hold here?

# %%
runs = {3: result}
for N in (5, 10, 20):
    longer = cm.IteratedRobustNMPC(model, scenario.Q, scenario.R, horizon=N, wind_bound=scenario.wind_bound)
    runs[N] = simulate(longer, scenario, n_steps=n_steps)


def axis_rms(r, K=None):
    """RMS position error per axis (n, e, h) of a run over its first K steps (all by default) [m]."""
    K = r.n_steps if K is None else K
    return np.sqrt(np.mean((r.x[:K, :3] - r.x_ref[:K, :3]) ** 2, axis=0))


def rms(r, K=None):
    """RMS of the position error |p - p_ref| over the first K steps [m]."""
    return float(np.sqrt(np.sum(axis_rms(r, K) ** 2)))


print(f"{'N':>3} {'RMS n':>7} {'RMS e':>7} {'RMS h':>7} {'RMS |p|':>8} {'max |p - p_ref|':>16} {'median step':>12} {'fallbacks':>9}")
for N, r in runs.items():
    per_axis, s = axis_rms(r), r.summary()
    print(f"{N:3d} {per_axis[0]:7.3f} {per_axis[1]:7.3f} {per_axis[2]:7.3f} {s['rms_position_error']:8.3f} "
          f"{s['max_position_error']:14.3f} m {1e3 * s['solve_time_median']:9.1f} ms {s['fallback_count']:9d}")

with plotting.style():
    fig, ax = plt.subplots(figsize=(8, 4))
    for N, r in runs.items():
        plotting.plot_position_errors(ax, r, **plotting.horizon_style(N))
    ax.legend(loc="upper left")
    ax.set_title("Fig. 2(d): position error, iterated robust NMPC")
    plt.show()

# %% [markdown]
# Up to $N = 10$ a longer horizon helps, but $N = 20$ is clearly *worse*: over the whole maneuver its RMS
# error is about three times that of $N = 10$ (0.31 m against 0.105 m, with bursts up to 1 m), and almost
# all of the difference is east. The paper's "the differences are small" does not reproduce. Two causes
# are possible:
#
# 1. **successive linearization**: each pass of Algorithm 2 optimizes the LTV model (9) taken along the
#    previous pass's solution; over 20 steps (2 s) that model may be far from the nonlinear prediction,
#    and three passes may not be enough to close the gap;
# 2. **the problem itself**: the cost (12) with the weights (23) may be a worse controller at $N = 20$,
#    whatever solves it.
#
# They can be told apart by solving the *same* problem without linearizing it: the nonlinear program (5)
# with the cost (12), the same $Q$, $R$, terminal weight and input set, solved to convergence by IPOPT at
# every step (`contractive_mpc.baselines.IpoptNMPC`: CasADi, exact derivatives, the same RK4 map). If the
# NLP degrades the same way, the weights are the cause; if it does not, the linearization is.

# %%
from contractive_mpc.baselines import IpoptNMPC

nlp_horizons = (3, 10, 20) if settings.fast_mode() else (3, 5, 10, 20)    # fast mode leaves N = 5 out
nlp_steps = settings.steps(scenario.n_steps, 40)   # 40 s, or the first 4 s in fast mode (IPOPT at N = 20: ~50 ms a step)
nlp = {N: simulate(IpoptNMPC(model, scenario.Q, scenario.R, horizon=N), scenario, n_steps=nlp_steps)
       for N in nlp_horizons}

# %% [markdown]
# The east channel of (23) is nearly free: east weighs 1 (north 10, altitude 100), and the east velocity
# $v$ and the roll $\phi$, the states through which the vehicle moves east, weigh 0. The last zero of (23)
# besides the yaw is the pitch rate $q$. A variant that weighs all four like the others,
# $Q_e = Q_v = Q_\phi = Q_q = 10$, flown by the NLP at $N = 20$ on the same wind:

# %%
Q_east = scenario.Q.copy()
for name in ("e", "v", "phi", "q"):
    Q_east[quad.state_names.index(name), quad.state_names.index(name)] = 10.0
print("diag Q of the variant =", np.diag(Q_east))
nlp_east = simulate(IpoptNMPC(model, Q_east, scenario.R, horizon=20), scenario, n_steps=nlp_steps)

K = nlp_steps   # the iterated runs over the same steps as the NLP (a closed loop's first K steps do not depend on later ones)
print(f"RMS errors over the first {K * scenario.Ts:g} s; RMS e is the east component")
print(f"{'N':>3} | {'iterated RMS':>12} {'RMS e':>6} | {'NLP RMS':>8} {'RMS e':>6} {'NLP step':>9} | {'NLP, Q_east':>11}")
for N in runs:
    it_row = f"{rms(runs[N], K):10.3f} m {axis_rms(runs[N], K)[1]:6.3f}"
    nlp_row = (f"{rms(nlp[N]):6.3f} m {axis_rms(nlp[N])[1]:6.3f} {1e3 * nlp[N].summary()['solve_time_median']:6.1f} ms"
               if N in nlp else f"{'':>6}   {'':>6} {'':>9}")
    east_row = f"{rms(nlp_east):9.3f} m" if N == 20 else ""
    print(f"{N:3d} | {it_row} | {nlp_row} | {east_row}")
print(f"\nfrom N = 10 to N = 20 the RMS error grows by {rms(runs[20], K) / rms(runs[10], K):.1f}x (iterated) "
      f"and {rms(nlp[20]) / rms(nlp[10]):.1f}x (NLP)")

with plotting.style():
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 3.8), sharey=True)
    for N in nlp:
        plotting.plot_position_errors(ax1, nlp[N], **plotting.horizon_style(N))
    ax1.set_title("full NLP (IPOPT), weights (23)")
    ax1.legend(loc="upper left")
    for r, kw in ((runs[20], plotting.algorithm_style("iterated", label="iterated, (23)")),
                  (nlp[20], plotting.algorithm_style("nlp", label="NLP, (23)")),
                  (nlp_east, plotting.algorithm_style("nlp", label=r"NLP, $Q_e = Q_v = Q_\phi = Q_q = 10$",
                                                      linestyle="-", color="black"))):
        plotting.plot_position_errors(ax2, r, **kw)
    ax2.set_title("N = 20")
    ax2.legend(loc="upper left", fontsize=9)
    plt.show()

# %% [markdown]
# Measured over the whole maneuver (full mode; `figures/README.md` has the same table):
#
# | N | iterated RMS | its east RMS | NLP RMS | its east RMS | NLP, $Q_e = Q_v = Q_\phi = Q_q = 10$ |
# |---:|---:|---:|---:|---:|---:|
# | 3 | 0.236 m | 0.135 | 0.244 m | 0.137 | 0.246 m |
# | 5 | 0.113 m | 0.070 | 0.119 m | 0.075 | |
# | 10 | 0.105 m | 0.086 | 0.112 m | 0.091 | 0.080 m |
# | 20 | 0.307 m | 0.291 | 0.374 m | 0.355 | 0.130 m |
#
# The NLP degrades from $N = 10$ to $N = 20$ as the iterated controller does (by 3.3x against 2.9x), and in
# the same axis. So successive linearization is not the cause: the problem itself, with the weights (23),
# is worse at $N = 20$. With the east channel weighted the NLP at $N = 20$ flies 0.130 m (0.080 m at $N = 10$
# with the same weights). One reading of why: the terminal weight $P$ (lesson 2) weighs every state; at $N = 3$ it sits
# 0.3 s ahead and pulls an east error back at once, at $N = 20$ it sits 2 s ahead, and in between the stage
# cost barely sees east, so the controller postpones the correction. Under the same weights the iterated
# controller even tracks a little better than the NLP (3-6 % at $N = 3, 5, 10$, 18 % at $N = 20$): the NLP
# minimizes (12), not the position error. Fast mode flies the NLP over the first 4 s only (the take-off,
# where the same pattern already shows), and the table above then compares the first 4 s of every run.
#
# The long horizons also fly a harder take-off: at $N = 20$ the pitch reaches 0.6 rad and the pitch rate
# 2.4 rad/s around $t = 3.7$ s (the NLP: 0.52 rad, 2.3 rad/s), briefly outside the flight envelope of the
# model ($|\theta| \le 0.5$ rad, rates $\le 2$ rad/s, `Quadcopter.state_envelope`), which is what the
# `RuntimeWarning` of the $N = 20$ run says: there the remainder bound of the tube (lesson 7) is
# extrapolated. The variant, which also weighs the pitch rate, stays inside (0.31 rad).

# %%
touchdown = int(round(scenario.values["touchdown_time"][0] / scenario.Ts))
assert result.completed and result.fallback_count == 0
assert np.all(result.J <= result.J0 * (1 + 1e-6) + 1e-8)                 # (15)
assert np.median(result.J0 / result.J) > 10                              # Fig. 2(c): J0 far above J
assert np.all(result.J_delta <= result.J0_delta * (1 + 1e-6) + 1e-8)     # (21)
assert not any("(15)" in a for a in result.active)                      # Sec. 5.1: (15) never active
assert result.summary()["max_position_error"] < 1.5
if result.n_steps > touchdown:   # 5.6 cm at the touchdown time, measured: the descent lags by about 0.2 s
    assert abs(result.x[touchdown, 2]) <= 0.08, "on the ground at touchdown"
assert all(r.completed and r.fallback_count == 0 for r in (*runs.values(), *nlp.values(), nlp_east))
assert rms(runs[20], K) > 1.5 * rms(runs[10], K) and rms(nlp[20]) > 1.5 * rms(nlp[10])    # both degrade at N = 20
assert axis_rms(runs[20], K)[1] > 2 * axis_rms(runs[10], K)[1] and axis_rms(nlp[20])[1] > 2 * axis_rms(nlp[10])[1]  # east
assert abs(rms(nlp[3]) / rms(runs[3], K) - 1) < 0.1                      # the NLP and Algorithm 2 alike at N = 3
assert rms(nlp_east) < 0.6 * rms(nlp[20])                                # the weights, not the linearization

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
# 4. The variant raised four weights at once. Fly the NLP at $N = 20$ with only the east channel raised
#    ($Q_e = Q_v = Q_\phi = 10$, the pitch rate $q$ left at 0): which part of the improvement is east's? And
#    would you then still call $N = 3$ "the shortest horizon possible" the best choice for this maneuver?
