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
# # Lesson 5: iterated robust NMPC against plain NMPC (Sec. 5.3, Fig. 5)
#
# Sec. 5.3 compares the iterated robust NMPC with "classical" NMPC on the maneuver of Sec. 5.1 and
# reports: with the same $N$ and without the contractive constraints the position errors grow; to
# match the iterated robust NMPC the classical one needs a larger $N$, hence more computation; the
# proposed algorithm needs at most three inner iterations.
#
# Here the classical controller is the package's plain NMPC, problem (14) with Algorithm 1: the same
# successive linearization (exact Jacobians along the nonlinear prediction of the warm start), one
# convex problem per instant, no contractive constraints and no inner iterations. Every run flies
# the same seed-0 wind. (The package's Fig. 5, `contractive_mpc.figures.fig5_comparison_data`, picks
# the plain horizon that matches the iterated controller's error; here we look at a few.)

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
n_steps = settings.steps(scenario.n_steps, 80)

configs = [("iterated", 3), ("plain", 3), ("plain", 5), ("plain", 10)]
runs = {}
for name, N in configs:
    extra = {"wind_bound": scenario.wind_bound} if name == "iterated" else {}
    ctrl = cm.ALGORITHMS[name](model, scenario.Q, scenario.R, horizon=N, **extra)
    runs[name, N] = simulate(ctrl, scenario, n_steps=n_steps)
    print(f"{name:>8} N = {N:2d}: {runs[name, N].n_steps} steps, error: {runs[name, N].error or 'none'}")


# %% [markdown]
# ## Fig. 5: position errors
#
# The Euclidean error $\|p(k) - p^{\mathrm{ref}}(k)\|$ of each run, and its RMS value per axis.

# %%
def style(name, N):
    if name == "iterated":
        return plotting.algorithm_style("iterated", label=f"iterated robust NMPC, N = {N}", linewidth=2.4)
    if N == 3:
        return plotting.algorithm_style("plain", label="plain NMPC (14), N = 3")
    return plotting.horizon_style(N, label=f"plain NMPC (14), N = {N}")

with plotting.style():
    fig, ax = plt.subplots(figsize=(8, 4))
    for (name, N), r in runs.items():
        plotting.plot_position_errors(ax, r, **style(name, N))
    ax.legend(loc="upper left", fontsize=9)
    ax.set_title("Fig. 5: position error, Sec. 5.1 maneuver")
    plt.show()

print(f"{'controller':<22} {'RMS n':>6} {'RMS e':>6} {'RMS h':>6} {'RMS |p|':>8} {'max |p|':>8}")
rms_total = {}
for (name, N), r in runs.items():
    rms = np.sqrt(np.mean((r.x[:-1, :3] - r.x_ref[:, :3]) ** 2, axis=0))
    s = r.summary()
    rms_total[name, N] = s["rms_position_error"]
    print(f"{name + ', N = ' + str(N):<22} {rms[0]:6.3f} {rms[1]:6.3f} {rms[2]:6.3f} "
          f"{s['rms_position_error']:8.3f} {s['max_position_error']:8.3f}")
ratio = rms_total["plain", 3] / rms_total["iterated", 3]
print(f"\nRMS error of plain N = 3 / iterated robust N = 3: {ratio:.2f}")

# %% [markdown]
# ## Computation per step
#
# `result.solve_time[k]` is the wall time of the whole control step $k$ (linearization, solves,
# bookkeeping), measured inside the controller. The first step also builds cvxpy's compiled problem
# data, so it is left out of the statistics.

# %%
print(f"{'controller':<22} {'median':>8} {'p95':>8} {'max':>8} {'iterations':>10} {'per solve':>10}")
median = {}
for (name, N), r in runs.items():
    times = 1e3 * r.solve_time[1:]
    per_solve = 1e3 * np.median(r.solve_time[1:] / r.iterations[1:])
    median[name, N] = np.median(times)
    print(f"{name + ', N = ' + str(N):<22} {np.median(times):6.2f}ms {np.percentile(times, 95):6.2f}ms "
          f"{times.max():6.1f}ms {r.iterations.mean():10.2f} {per_solve:8.2f}ms")

with plotting.style():
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    labels = [f"{name}\nN = {N}" for name, N in runs]
    ax1.boxplot([1e3 * r.solve_time[1:] for r in runs.values()], showfliers=False)
    ax1.set_xticks(range(1, len(labels) + 1), labels=labels)
    ax1.set_ylabel("time per control step [ms]")
    ax1.set_title("computation per step")
    for (name, N), r in runs.items():
        ax2.plot(1e3 * np.median(r.solve_time[1:]), rms_total[name, N], "o", markersize=9,
                 color=style(name, N)["color"], label=f"{name}, N = {N}")
    ax2.set_xlabel("median time per step [ms]")
    ax2.set_ylabel("RMS position error [m]")
    ax2.set_title("error against computation")
    ax2.legend(fontsize=9)
    plt.show()

# %% [markdown]
# ## Reading the numbers
#
# The paper does not describe its classical NMPC [28] in enough detail to rebuild it, so "plain NMPC"
# here is a strong version of it: it already linearizes along the nonlinear prediction of its
# warm start with exact derivatives, and it uses the same stabilizing terminal weight. The ratio
# printed under Fig. 5 is what the contractive constraints and the inner iterations add on top of
# that on this maneuver, and the timing table is what they cost: the iterated controller solves up to
# three second-order cone programs per step instead of one quadratic program. Whether a larger $N$
# helps depends on the axis; compare the per-axis RMS columns with the weights of (23).

# %% [markdown]
# ## Explore: horizon, wind and terminal weight
#
# The comparison above fixes three choices the paper makes or leaves open: the horizon $N = 3$, the
# wind bound $b = 1$ N of Sec. 5.1, and the terminal weight $P$, here the DARE solution with
# $Q + \varepsilon I$ and $\varepsilon = 10$ (`cost.DARE_REGULARIZATION`, lesson 2). `compare_at` flies both
# controllers with other values: the wind of the same seed scaled to the bound $b$ (and the robust
# controller told that bound), and $P$ computed at hover with the chosen $\varepsilon$ and passed as
# `terminal=` (a fixed matrix; the yaw reference of Sec. 5.1 is 0, so hover at heading 0 is the
# equilibrium the default would use). Runs are cached, so going back to a setting is free.
#
# Before you move the sliders, predict: at which $N$ does plain NMPC stop profiting from a longer
# horizon? Does a stronger wind hurt the iterated controller more or less than the plain one? And
# what happens to both below $\varepsilon = 1$?

# %%
import functools

import ipywidgets as widgets
from IPython.display import display

from contractive_mpc import cost

x_hover, u_hover = model.model.equilibrium_state(), model.model.equilibrium_input()
lin_hover = cm.linearize(model, np.vstack([x_hover, x_hover]), u_hover[None, :], np.zeros((1, model.model.nd)))
explore_steps = settings.steps(scenario.n_steps, 40)      # the whole maneuver, or 4 s in fast mode


@functools.lru_cache(maxsize=64)
def fly(name, N, wind_bound, epsilon):
    """One closed loop of the comparison with the given settings (cached)."""
    windy = climb_forward_land(seed=0, wind_amplitude=wind_bound)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # a weak P may make the Riccati solver warn
        P = cm.terminal_weight(lin_hover.A[0], lin_hover.B_u[0], windy.Q, windy.R, regularization=epsilon)
    extra = {"wind_bound": wind_bound} if name == "iterated" else {}
    ctrl = cm.ALGORITHMS[name](model, windy.Q, windy.R, horizon=N, terminal=P, **extra)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # a run that blows up stops early, with .error set
        return simulate(ctrl, windy, n_steps=explore_steps)


def compare_at(N=3, wind_bound=1.0, epsilon=cost.DARE_REGULARIZATION):
    """Fly iterated robust and plain NMPC with these settings; plot the position errors, print a table."""
    flown = {name: fly(name, int(N), float(wind_bound), float(epsilon)) for name in ("iterated", "plain")}
    with plotting.style():
        fig, ax = plt.subplots(figsize=(8, 3.4))
        for name, r in flown.items():
            plotting.plot_position_errors(ax, r, **plotting.algorithm_style(name, label=f"{name}, N = {int(N)}"))
        ax.set_title(f"N = {int(N)}, wind bound {wind_bound:g} N, epsilon = {epsilon:.3g}")
        ax.legend(loc="upper left", fontsize=9)
        plt.show()
    print(f"{'controller':<10} {'steps':>6} {'RMS |p|':>8} {'max |p|':>8} {'median step':>12} {'fallbacks':>9}  error")
    for name, r in flown.items():
        s = r.summary()
        print(f"{name:<10} {s['n_steps']:6d} {s['rms_position_error']:8.3f} {s['max_position_error']:8.3f} "
              f"{1e3 * s['solve_time_median']:9.1f} ms {s['fallback_count']:9d}  {r.error or 'none'}")
    return flown


explored = compare_at()    # the default settings: the same as the comparison above, over the first steps in fast mode

# %% [markdown]
# The sliders below call `compare_at` again when you release them (in a running kernel; a notebook
# viewer without a kernel shows only the cell above).

# %%
controls = {
    "N": widgets.IntSlider(value=3, min=2, max=10, description="horizon N", continuous_update=False),
    "wind_bound": widgets.FloatSlider(value=1.0, min=0.1, max=2.0, step=0.1, description="wind [N]",
                                      continuous_update=False),
    "epsilon": widgets.FloatLogSlider(value=cost.DARE_REGULARIZATION, base=10, min=-6, max=2, step=0.5,
                                      description="epsilon", readout_format=".1e", continuous_update=False),
}
explore_output = widgets.Output()
explore_history = []   # the runs of every setting explored with the sliders, newest last


def on_change(_change):
    with explore_output:   # an error inside is shown in the output area
        explore_output.clear_output(wait=True)
        explore_history.append(compare_at(**{name: control.value for name, control in controls.items()}))


for control in controls.values():
    control.observe(on_change, names="value")
display(widgets.VBox([*controls.values(), explore_output]))

# %%
assert all(r.completed and r.fallback_count == 0 for r in runs.values())
assert all(rms_total[key] < 1.0 for key in runs)
assert runs["iterated", 3].iterations.mean() > 1.0          # it does iterate
assert median["iterated", 3] > median["plain", 3]           # ... and pays for it
assert all(r.completed and r.fallback_count == 0 for r in explored.values())   # the explorer's default runs

# %% [markdown]
# ## Questions
#
# 1. Per solve (last column of the timing table), how does a second-order cone program with (15) and
#    (21) compare with the quadratic program (14)? Where does the rest of the time per step go?
# 2. The paper needed a larger $N$ for classical NMPC to match its algorithm. Which ingredient of the
#    package's plain NMPC might make that unnecessary here? Try `PlainNMPC(..., terminal=...)` with a
#    weak terminal weight (lesson 2) and compare again.
# 3. Remark 2 argues that guaranteed stability lets $N$ shrink. Run plain and iterated robust NMPC at
#    $N = 2$ (below the "number of unstable modes plus one" of Sec. 5.1). What happens?
