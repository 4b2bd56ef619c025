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
# # Lesson 5: iterated robust NMPC against plain NMPC (Sec. 5.3, Fig. 5), and the warm start (16)
#
# Sec. 5.3 compares the iterated robust NMPC with "classical" NMPC on the maneuver of Sec. 5.1 and
# reports: with the same $N$ and without the contractive constraints the position errors grow; to
# match the iterated robust NMPC the classical one needs a larger $N$, hence more computation; the
# proposed algorithm needs at most three inner iterations.
#
# Here the classical controller is the package's plain NMPC, problem (14) with Algorithm 1: the same
# successive linearization (exact Jacobians along the nonlinear prediction of the warm start), one
# convex problem per instant, no contractive constraints and no inner iterations. Every run flies
# the same seed-0 wind. The comparison is one library call, `contractive_mpc.compare.compare`: it
# builds the controllers, flies every case on identical winds, and returns a `Comparison` with the
# table, a figure and the runs themselves.
#
# The second half of the lesson takes apart *why* plain NMPC loses here: the last move of the warm
# start (16), $\mathbf u^0_k = [u^*_{k|k-1}, \dots, u^*_{k+N-2|k-1}, 0]$, read literally (rotor speeds 0,
# `warm_start="paper"`, the package's default) or as hover (`warm_start="hover"`), `docs/design.md`,
# decision 7.

# %%
# %matplotlib inline
# (the inline backend loaded now: Comparison.plot() draws outside pyplot, and its figure shows as an image
# only once the backend is loaded)
import warnings

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import display

import contractive_mpc as cm
from contractive_mpc import plotting, settings
from contractive_mpc.compare import Comparison, compare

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
n_steps = settings.steps(scenario.n_steps, 80)      # 40 s, or 8 s in fast mode

# %% [markdown]
# ## Fig. 5: one call
#
# `compare` takes the algorithms by name (built from the scenario's $Q$, $R$ and wind bound), as
# factories `f(model, scenario, horizon)`, or as controller instances, which fly at their own horizon.
# Plain NMPC by name at $N = 3, 5, 10, 15, 20$, the iterated robust NMPC as an instance at $N = 3$:

# %%
fig5 = compare({"iterated": cm.IteratedRobustNMPC(model, Q, R, horizon=3, wind_bound=b), "plain": "plain"},
               horizons=(3, 5, 10, 15, 20), n_steps=n_steps)
print(fig5.format_table(title="Sec. 5.1, seed 0, warm start (16) read literally"))

# %% [markdown]
# "success" is the package's landing criterion, judged at the touchdown time (on the ground within
# 0.3 m, within 0.5 m of the pad, never lost; the footer of the table says it); a shortened run cannot be
# judged ("n/a"). `Comparison.plot()` returns a
# matplotlib figure: accuracy against computation on the left, the position error of each run against
# time on the right (the Fig. 5 of the paper).

# %%
display(fig5.plot(caption="Sec. 5.1 maneuver, seed-0 wind, warm start (16) read literally"))

# %% [markdown]
# The runs are in the comparison: `fig5.run(label, N=...)` is the `SimulationResult` of one case, with
# every logged state, input, cost and step time. The RMS error per axis, the computation, and Fig. 5 again
# with one colour per horizon:
# `result.solve_time[k]` is the wall time of control step $k$ (linearization, solves, bookkeeping),
# measured inside the controller; step 0 also compiles the problem and is left out.

# %%
configs = [("iterated", 3), ("plain", 3), ("plain", 5), ("plain", 10), ("plain", 15), ("plain", 20)]
runs = {(name, N): fig5.run(name, N=N) for name, N in configs}
print(f"{'controller':<16} {'RMS n':>6} {'RMS e':>6} {'RMS h':>6} {'RMS |p|':>8} {'median':>9} {'p95':>9} "
      f"{'solves':>7} {'per solve':>9}")
rms_total, median = {}, {}
for (name, N), r in runs.items():
    rms = np.sqrt(np.mean((r.x[:-1, :3] - r.x_ref[:, :3]) ** 2, axis=0))
    times = 1e3 * r.solve_time[1:]
    rms_total[name, N], median[name, N] = r.summary()["rms_position_error"], np.median(times)
    per_solve = 1e3 * np.median(r.solve_time[1:] / r.iterations[1:])
    print(f"{name + ', N = ' + str(N):<16} {rms[0]:6.3f} {rms[1]:6.3f} {rms[2]:6.3f} {rms_total[name, N]:8.3f} "
          f"{median[name, N]:7.2f}ms {np.percentile(times, 95):7.2f}ms {r.iterations.mean():7.2f} {per_solve:7.2f}ms")
ratio = rms_total["plain", 3] / rms_total["iterated", 3]
print(f"\nRMS error of plain N = 3 / iterated robust N = 3: {ratio:.2f}")


def style(name, N):
    if name == "iterated":
        return plotting.algorithm_style("iterated", label=f"iterated robust NMPC, N = {N}", linewidth=2.4)
    if N == 3:
        return plotting.algorithm_style("plain", label="plain NMPC (14), N = 3")
    return plotting.horizon_style(N, label=f"plain NMPC (14), N = {N}")


with plotting.style():   # the same runs, one colour per horizon
    fig, ax = plt.subplots(figsize=(8, 3.8))
    for (name, N), r in runs.items():
        plotting.plot_position_errors(ax, r, **style(name, N))
    ax.legend(loc="upper left", fontsize=9)
    ax.set_title("Fig. 5: position error, Sec. 5.1 maneuver")
    plt.show()

# %% [markdown]
# ## Reading the numbers: the horizon at which plain NMPC matches
#
# The paper's picture: at the same $N = 3$ plain NMPC tracks about four times worse than the iterated
# robust NMPC, almost all of it in altitude (the axis of the thrust, see below); a longer horizon helps
# it, "in order to obtain a similar response [...] we had to use the NMPC technique with a larger value of
# $N$". How large? "Similar" needs a rule. The package's is `compare.equal_accuracy_ratio`: the smallest $N$
# whose RMS position error is at most the reference's times $1 +$ `compare.EQUAL_ACCURACY_TOLERANCE`
# (2 %: RMS errors of the same maneuver that differ by less move with the wind seed).

# %%
from contractive_mpc.compare import EQUAL_ACCURACY_TOLERANCE, equal_accuracy_ratio

match = equal_accuracy_ratio(fig5, reference="iterated", reference_horizon=3, peer="plain")
print(f"iterated robust NMPC, N = 3: RMS {match['reference_rms_m']:.3f} m; "
      f"within {100 * EQUAL_ACCURACY_TOLERANCE:g} %: RMS <= {match['reference_rms_m'] * (1 + EQUAL_ACCURACY_TOLERANCE):.3f} m")
for N, (rms_N, _) in match["peer_by_N"].items():
    verdict = "matches" if rms_N <= match["reference_rms_m"] * (1 + EQUAL_ACCURACY_TOLERANCE) else ""
    print(f"  plain NMPC, N = {N:2d}: RMS {rms_N:.3f} m, {rms_N / match['reference_rms_m']:.2f} x the iterated N = 3  {verdict}")
print("smallest matching horizon of plain NMPC:", match["peer_N"])

# %% [markdown]
# Over the whole maneuver (full mode) plain NMPC flies 1.054, 0.800, 0.384, 0.173 and 0.204 m at
# $N = 3, 5, 10, 15, 20$ against 0.236 m for the iterated controller at $N = 3$: $N = 10$ is still 1.6 times
# worse, and $N = 15$ is the smallest horizon that matches (it is even better; $N = 20$ is a little worse
# again, lesson 3 shows the same for the iterated controller and the full NLP). Fast mode flies the first
# 8 s, the take-off and the climb, where the numbers differ. Whether that larger $N$ costs "more online
# computational workload" is the next question; the step times of the table above come from runs flown one
# after the other, on a machine whose load changes, so they are not the way to answer it.
#
# ## The cost per step, measured in lockstep
#
# To compare computation fairly, every controller must see the same machine: `contractive_mpc.timing.lockstep`
# flies several closed loops of the same scenario *side by side*, one step of each in turn (in an order drawn
# anew every step: a fixed rotation would let each controller run after the same neighbour and pay for its
# cache-cold work), and times each `solve` with `time.process_time` (the CPU time of this process, which a
# loaded machine inflates much less than the wall time) under one BLAS thread. What a controller computes once
# per maneuver is done before the clock starts: the terminal weights of every heading (`precompute`), the
# compiled rollout Jacobians of each horizon (`model.compile_rollouts`, `docs/design.md`, decision 13) and the
# compiled functions of the fast route (`FastRoute.compile`, decision 17); otherwise a first run compiles them
# in a background thread and runs the slower virtual machine meanwhile, and the steps would be charged for it.
# The loop is that of `simulate`: the disturbance estimate is the last measured wind (footnote 1). Beside
# the time it counts what no machine changes: the rollouts linearized (and their stage Jacobians), the passes
# by the route that settled them (`"qp"`: the QP without the cone constraints; `"sqp"`: the cone program on
# the condensed inputs by the certified sequential QP; `"socp"`: Clarabel), and IPOPT's iterations.
# Its loop is short; read it in `contractive_mpc/timing.py`.
#
# `figures.sec53_cost_data` flies everything Sec. 5.3 talks about in one such run: plain NMPC at
# $N = 3, 5, 10, 15, 20$; the iterated controller at $N = 3$ stopped after 1, 2 or 3 passes (the paper: "the
# iteration loop could have been stopped with fewer iterations"); the tube robust NMPC; the full NLP by IPOPT
# at $N = 3$ and $10$ (`contractive_mpc.baselines.IpoptNMPC`); and the robust tube NMPC of Cannon et al.
# (reference [24] of the paper, `contractive_mpc.baselines.CannonTubeNMPC`), which Sec. 5.3 finds "three or
# four times" more expensive than the iterated controller. Its module docstring lists what is implemented
# and what is simplified (box tubes with a pre-stabilizing feedback, a cone per state and stage for the
# linearization error, no terminal set, $N \le 4$). Every controller runs with its default solvers, the ones
# a user gets. The CPU statistics leave out the first 10 steps (the first solves compile the problems).

# %%
from contractive_mpc import figures

sec53 = figures.sec53_cost_data()      # 400 steps, or the first 60 in fast mode
labels = [str(s) for s in sec53["labels"]]
reference = labels.index("iterated, N = 3, 3 passes")
print(f"{int(sec53['n_steps'])} steps in lockstep; CPU ms per step over steps {int(sec53['timed_from'])}+; "
      "counts per step (means)")
print(f"{'controller':<28} {'RMS |p|':>8} {'mean':>7} {'median':>7} {'p90':>7} {'ratio':>6} "
      f"{'rollouts':>8} {'stages':>6} {'qp':>5} {'sqp':>5} {'socp':>5} {'iter.':>6}")
for i, label in enumerate(labels):
    print(f"{label:<28} {sec53['rms'][i]:8.3f} {sec53['cpu_mean_ms'][i]:7.2f} {sec53['cpu_median_ms'][i]:7.2f} "
          f"{sec53['cpu_p90_ms'][i]:7.2f} {sec53['cpu_mean_ms'][i] / sec53['cpu_mean_ms'][reference]:6.2f} "
          f"{sec53['linearizations'][i]:8.2f} {sec53['stages'][i]:6.1f} {sec53['qp'][i]:5.2f} {sec53['sqp'][i]:5.2f} "
          f"{sec53['socp'][i]:5.2f} {sec53['iterations'][i]:6.2f}")
print(f"\nplain NMPC matches the iterated N = 3 from N = {int(sec53['matching_horizon'])}; the iterated step costs "
      f"{float(sec53['cost_ratio_plain']):.2f} x its mean CPU; IPOPT at N = 3 costs {float(sec53['cost_ratio_ipopt']):.1f} x "
      "the iterated step")
display(figures.sec53_cost_figure(sec53))

# %% [markdown]
# "ratio" is the mean CPU per step over the iterated controller's at $N = 3$ with 3 passes (the paper's
# controller); "iter." is the passes per step for the package's controllers and the Newton iterations for
# IPOPT. Measured on the whole maneuver (400 steps; a 2-core host at load 1, the controllers in an order
# drawn anew every step; the ratios, not the milliseconds, are what carries over to another machine;
# `figures/sec53_cost.png` is this run):
#
# | controller | N | RMS error | CPU ms per step, mean | median | p90 | mean, ratio to iterated N = 3 | rollouts / stage Jacobians | passes by route (qp, sqp, socp) |
# |---|---:|---:|---:|---:|---:|---:|---:|---|
# | plain NMPC (14) | 3 | 1.054 m | 0.33 | 0.32 | 0.48 | 0.39 | 1 / 3 | 1, 0, 0 |
# | plain NMPC (14) | 5 | 0.800 m | 0.44 | 0.40 | 0.63 | 0.51 | 1 / 5 | 1, 0, 0 |
# | plain NMPC (14) | 10 | 0.384 m | 0.95 | 0.89 | 1.23 | 1.12 | 1 / 10 | 1, 0, 0 |
# | plain NMPC (14) | 15 | 0.173 m | 1.58 | 1.44 | 2.09 | 1.86 | 1 / 15 | 1, 0, 0 |
# | plain NMPC (14) | 20 | 0.204 m | 2.06 | 1.78 | 2.67 | 2.43 | 1 / 20 | 1, 0, 0 |
# | iterated robust NMPC, 1 pass | 3 | 1.054 m | 0.43 | 0.41 | 0.65 | 0.51 | 1 / 3 | 1, 0, 0 |
# | iterated robust NMPC, 2 passes | 3 | 0.240 m | 0.59 | 0.57 | 0.85 | 0.70 | 2 / 6 | 2, 0, 0 |
# | iterated robust NMPC, 3 passes (Algorithm 2) | 3 | 0.236 m | 0.85 | 0.79 | 1.24 | 1 | 3 / 9 | 2.43, 0.57, 0 |
# | tube robust NMPC | 3 | 1.054 m | 0.40 | 0.38 | 0.63 | 0.47 | 1 / 3 | 1, 0, 0 |
# | CasADi + IPOPT (the full NLP) | 3 | 0.244 m | 14.2 | 13.3 | 17.0 | 16.7 | - (6.0 iterations) | - |
# | CasADi + IPOPT (the full NLP) | 10 | 0.112 m | 44.3 | 41.9 | 52.4 | 52.1 | - (6.3 iterations) | - |
# | Cannon et al. | 3 | 0.244 m | 61.3 | 56.5 | 77.8 | 72.1 | 4 / 12 | 0, 0, 4 |
#
# The robust controllers linearize one rollout per pass; the reported tube (20) of the applied sequence
# (`docs/design.md`, decision 9) comes with the fast route's one compiled call.
#
# What holds of Sec. 5.3, from these numbers:
#
# - **The accuracy half holds.** At the same $N = 3$ plain NMPC tracks 4.5 times worse; it needs $N = 15$ to
#   match the iterated controller (the rule above: RMS within 2 %). The iterated controller stopped after
#   one pass is plain NMPC (the same 1.054 m: at a first pass (15) and (21) do not bind); the second pass is
#   what gains the factor, the third adds 2 % of accuracy.
# - **The cost half holds too, now.** With the paper's three passes the iterated step at $N = 3$ costs 0.54
#   times plain NMPC at $N = 15$ in this run (mean CPU; 3.9 times before the fast route of issue 19;
#   `benchmarks/bench_speed.py`, which times each controller alone, finds 0.50): three rollouts with their
#   Jacobians, three QPs of 12 variables (here settled by their minimizer without the input box, which never
#   binds in Sec. 5.1) and, at 19 % of its passes, a cone program on the same 12 inputs, against one rollout
#   of 15 stages and one QP of 60 variables. Stopped after two passes, as the paper suggests it could be, it
#   flies 0.240 m, within the 2 % of the three-pass controller, at 0.37 times plain NMPC $N = 15$'s cost.
#   Plain NMPC at $N = 15$ is still more accurate (0.173 m).
# - **Against the full NLP it holds clearly**: IPOPT at $N = 3$ (same accuracy, 0.244 m) costs 16.7 times the
#   iterated step (27 times in `bench_speed.py`'s run, which times each controller alone; the lockstep run
#   of twelve controllers leaves every one of them with colder caches, which the small steps feel most).
# - **Cannon et al.'s algorithm is 72 times dearer, not "three or four"**: its tube adds $N n_x = 36$
#   second-order cones that bind at every solve, so each of its 4 passes is a cone program for Clarabel (no
#   pass is settled by the QP).
#
# The milliseconds are this host's in one run; the accuracies and the counts do not depend on it. Question 4
# asks why a pass costs what it costs.
#
# A caution about the baseline: Cannon et al.'s controller as implemented here is fragile. With the reference
# times of the loop written `Ts * (k + i)` instead of `k * Ts + Ts * i` (the same numbers up to the last bit)
# it falls back 7 times by $t = 33$ s and then loses the flight (RMS 41 m); `lockstep` therefore computes
# them exactly as `simulate` does, so that every run here is the run `simulate` flies.
#
# But *why* is plain NMPC at $N = 3$ so much worse? It has the same model, the same cost and the same
# terminal weight. The difference is the last move of the warm start.
#
# ## The warm start (16) and the thrust column of $B_u$
#
# The paper writes the last move of $\mathbf u^0_k$ as $0$. Read literally, it is rotor speeds $0$. The
# thrust enters (45) as $-\frac{b}{m}\sum_i \Omega_i^2$ and the torques as differences of $\Omega_i^2$,
# so every column of $B_u = \partial F/\partial u$ carries a factor $2 b\,\Omega_i$: it vanishes at
# $\Omega = 0$. Linearized along $\mathbf u^0_k$, the last stage of the LTV model (9) has
# $B_{u,k+N-1|k} = 0$ (up to the gyroscopic term $J_r\,q\,\Omega$, which is tiny): the decision
# $\tilde u_{k+N-1}$ cannot move the predicted states. Its optimum is pulled to hover by $R$ alone, and
# the predicted $x_{k+N|k}$ is a state that has fallen without thrust for one step. Linearizing along
# a sequence whose last move is hover (Algorithm 2's second pass does exactly this) gives the last move
# its thrust back. `linearize_rollout` along both warm starts, at a state of the flight:

# %%
k = min(60, n_steps - 1)                               # t = 6 s: climbing
x_k = runs["plain", 3].x[k]
x_ref_k, u_ref_k = scenario.reference(scenario.Ts * (k + np.arange(4)))
u_ref_k, d_k = u_ref_k[:3], np.tile(scenario.wind[k - 1], (3, 1))
names = model.model.state_names
lins = {}
for reading in ("paper", "hover"):
    u0 = cm.PlainNMPC(model, Q, R, horizon=3, warm_start=reading).warm_start(u_ref_k)   # a first instant's (16)
    lins[reading] = lin = cm.linearize_rollout(model, x_k, u0, d_k)
    print(f"warm start {reading!r}: last move u0[N-1] = {u0[-1].round(1)} rad/s")
    for i in range(3):
        print(f"   B_u[{i}], row w (thrust): {' '.join(f'{v:9.2e}' for v in lin.B_u[i][names.index('w')])}"
              f"   max |B_u[{i}]| over all rows {np.abs(lin.B_u[i]).max():.1e}")
    print(f"   predicted vertical speed w at stage N: {lin.x[-1, names.index('w')]:.3f} m/s (w points down)")

# %% [markdown]
# Under the paper's reading the thrust row of $B_u$ for the last stage is zero up to the gyroscopic
# coupling, a thousandth of its value under hover (the torque rows too), and the predicted vehicle ends the
# horizon falling at about $g T_s \approx 1$ m/s.
# $\mathcal J_0$, the cost of that warm start, is then large, far above the optimal cost $\mathcal J$
# (Fig. 2(c)); under the hover reading $\mathcal J_0$ sits just above $\mathcal J$.
#
# ### Both readings side by side
#
# The same comparison with both controllers built with `warm_start="hover"`, as instances; the runs
# under the paper's reading are those above, joined into one `Comparison` (its constructor takes rows and
# runs).

# %%
hover = compare({"iterated, hover": cm.IteratedRobustNMPC(model, Q, R, horizon=3, wind_bound=b, warm_start="hover"),
                 "plain, hover": cm.PlainNMPC(model, Q, R, horizon=3, warm_start="hover")}, n_steps=n_steps)
kept = [i for i, row in enumerate(fig5.rows) if row["N"] == 3]
readings = Comparison([fig5.rows[i] for i in kept] + hover.rows, [fig5.runs[i] for i in kept] + hover.runs)
print(readings.format_table(title="N = 3, both readings of (16)"))
display(readings.plot(caption="N = 3: the warm start (16) read literally (iterated, plain) and as hover"))

side = {("paper", "plain"): runs["plain", 3], ("paper", "iterated"): runs["iterated", 3],
        ("hover", "plain"): hover.run("plain, hover"), ("hover", "iterated"): hover.run("iterated, hover")}
print(f"{'reading':<8} {'controller':<10} {'RMS |p|':>8} {'median J0/J':>12} {'min J0/J':>9} {'passes/instant':>15}")
summary = {}
for (reading, name), r in side.items():
    j0_over_j = r.J0 / r.J
    summary[reading, name] = (r.summary()["rms_position_error"], np.median(j0_over_j), r.iterations.mean())
    print(f"{reading:<8} {name:<10} {summary[reading, name][0]:8.3f} {summary[reading, name][1]:12.3g} "
          f"{j0_over_j.min():9.3g} {summary[reading, name][2]:15.2f}")

with plotting.style():
    fig, axes = plt.subplots(1, 2, figsize=(12, 3.8), sharey=True)
    for ax, reading in zip(axes, ("paper", "hover"), strict=True):
        r = side[reading, "plain"]
        ax.semilogy(r.t, r.J0, color="0.2", linestyle=(0, (4, 2)), linewidth=1.4, label=r"$\mathcal{J}_0(k)$, plain")
        ax.semilogy(r.t, r.J, **plotting.algorithm_style("plain", label=r"$\mathcal{J}(k)$, plain"))
        ax.semilogy(side[reading, "iterated"].t, side[reading, "iterated"].J,
                    **plotting.algorithm_style("iterated", label=r"$\mathcal{J}(k)$, iterated"))
        ax.set_title(f'warm_start="{reading}"')
        ax.set_xlabel("time $t$ [s]")
        ax.legend(fontsize=9, loc="upper right")
    axes[0].set_ylabel("cost (12)")
    plt.show()

# %% [markdown]
# Under the hover reading plain NMPC at $N = 3$ tracks as well as the iterated controller, with one solve
# per instant instead of about two or three, and $\mathcal J_0$ is within a few percent of $\mathcal J$.
# Under the paper's reading the iterated controller is unchanged in tracking (its second pass repairs the
# warm start) while plain NMPC loses a factor of four or more. The paper's Fig. 5 and Sec. 5.3 are
# reproduced under its own reading, and they measure the warm start as much as the algorithm.
#
# What a practitioner should take from it:
#
# - **The tail of the warm start is a design choice, and it matters as much as the horizon.** A last move
#   without control authority (here: rotor speeds 0, where $\partial F/\partial u = 0$) silently shortens
#   the horizon by one move and makes the predicted end state wrong. Fill the tail with something the
#   linearization can use: the reference input, or a terminal control law $u = K x$ as in standard MPC.
# - **Re-linearizing (Algorithm 2) is a remedy for a bad linearization point**, at two to three times the
#   solves; with a good warm start, one pass already sits near its fixed point.
# - **A contractive bound is only as tight as the warm start it is computed from.** $\mathcal J_0 \approx
#   400\,\mathcal J$ bounds nothing; $\mathcal J_0 \approx 1.1\,\mathcal J$ does (and then a new constraint
#   can make it infeasible, lesson 10).
# - **Compare controllers under the same conventions**: an algorithm's advantage measured against a
#   baseline with a worse warm start is partly the warm start's.

# %% [markdown]
# ## Explore: horizon, wind, terminal weight, warm start
#
# The comparison above fixes four choices the paper makes or leaves open: the horizon $N = 3$, the
# wind bound $b = 1$ N of Sec. 5.1, the terminal weight $P$, here the DARE solution with
# $Q + \varepsilon I$ and $\varepsilon = 10$ (`cost.DARE_REGULARIZATION`, lesson 2), and the reading of
# (16). `compare_at` flies both controllers with other values, through `compare` with factories: the
# wind of the same seed scaled to the bound $b$ (`wind_amplitudes=`, and the robust controller told that
# bound), $P$ computed at hover with the chosen $\varepsilon$ and passed as `terminal=` (a fixed matrix; the
# yaw reference of Sec. 5.1 is 0, so hover at heading 0 is the equilibrium the default would use), and
# `warm_start=`. Runs are cached, so going back to a setting is free.
#
# Before you move the controls, predict: at which $N$ does plain NMPC stop profiting from a longer
# horizon, under each reading? Does a stronger wind hurt the iterated controller more or less than the
# plain one? And what happens to both below $\varepsilon = 1$?

# %%
import functools

import ipywidgets as widgets

from contractive_mpc import cost

x_hover, u_hover = model.model.equilibrium_state(), model.model.equilibrium_input()
lin_hover = cm.linearize(model, np.vstack([x_hover, x_hover]), u_hover[None, :], np.zeros((1, model.model.nd)))
explore_steps = settings.steps(scenario.n_steps, 40)      # the whole maneuver, or 4 s in fast mode


def factory(name, P, warm_start):
    """factory(model, scenario, horizon) for compare: the controller `name` with this P and warm start."""
    def build(model, scenario, horizon):
        extra = {"wind_bound": scenario.wind_bound} if name == "iterated" else {}
        return cm.ALGORITHMS[name](model, scenario.Q, scenario.R, horizon=horizon, terminal=P,
                                   warm_start=warm_start, **extra)
    return build


@functools.lru_cache(maxsize=64)
def fly(N, wind_bound, epsilon, warm_start):
    """The comparison of both controllers with the given settings (cached)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # a weak P may make the Riccati solver warn
        P = cm.terminal_weight(lin_hover.A[0], lin_hover.B_u[0], Q, R, regularization=epsilon)
    return compare({name: factory(name, P, warm_start) for name in ("iterated", "plain")}, horizons=(N,),
                   wind_amplitudes=(wind_bound,), n_steps=explore_steps)


def compare_at(N=3, wind_bound=1.0, epsilon=cost.DARE_REGULARIZATION, warm_start="paper"):
    """Fly iterated robust and plain NMPC with these settings; plot the position errors, print a table."""
    flown = fly(int(N), float(wind_bound), float(epsilon), warm_start)
    runs_at = {name: flown.run(name) for name in ("iterated", "plain")}
    with plotting.style():
        fig, ax = plt.subplots(figsize=(8, 3.4))
        for name, r in runs_at.items():
            plotting.plot_position_errors(ax, r, **plotting.algorithm_style(name, label=f"{name}, N = {int(N)}"))
        ax.set_title(f'N = {int(N)}, wind bound {wind_bound:g} N, epsilon = {epsilon:.3g}, warm_start="{warm_start}"')
        ax.legend(loc="upper left", fontsize=9)
        plt.show()
    print(f"{'controller':<10} {'steps':>6} {'RMS |p|':>8} {'max |p|':>8} {'median step':>12} {'fallbacks':>9}  error")
    for name, r in runs_at.items():
        s = r.summary()
        print(f"{name:<10} {s['n_steps']:6d} {s['rms_position_error']:8.3f} {s['max_position_error']:8.3f} "
              f"{1e3 * s['solve_time_median']:9.1f} ms {s['fallback_count']:9d}  {r.error or 'none'}")
    return {"settings": {"N": int(N), "wind_bound": float(wind_bound), "epsilon": float(epsilon),
                         "warm_start": warm_start}, **runs_at}


explored = compare_at()    # the default settings: the comparison above, over the first steps in fast mode

# %% [markdown]
# The controls below call `compare_at` again when you release them (in a running kernel; a notebook
# viewer without a kernel shows only the cell above).

# %%
controls = {
    "N": widgets.IntSlider(value=3, min=2, max=10, description="horizon N", continuous_update=False),
    "wind_bound": widgets.FloatSlider(value=1.0, min=0.1, max=2.0, step=0.1, description="wind [N]",
                                      continuous_update=False),
    "epsilon": widgets.FloatLogSlider(value=cost.DARE_REGULARIZATION, base=10, min=-6, max=2, step=0.5,
                                      description="epsilon", readout_format=".1e", continuous_update=False),
    "warm_start": widgets.ToggleButtons(options=["paper", "hover"], value="paper", description="warm start"),
}
explore_output = widgets.Output()
explore_history = []   # the runs of every setting explored with the controls, newest last


def on_change(_change):
    with explore_output:   # an error inside is shown in the output area
        explore_output.clear_output(wait=True)
        explore_history.append(compare_at(**{name: control.value for name, control in controls.items()}))


for control in controls.values():
    control.observe(on_change, names="value")
display(widgets.VBox([*controls.values(), explore_output]))

# %%
assert all(r.completed and r.fallback_count == 0 and not r.lost for r in (*runs.values(), *side.values()))
assert rms_total["plain", 3] > 3.0 * rms_total["iterated", 3]                   # Fig. 5 under the paper's reading
assert rms_total["plain", 10] < 0.5 * rms_total["plain", 3]                    # a longer horizon helps plain NMPC
assert rms_total["plain", 10] > 1.2 * rms_total["iterated", 3]                 # ... but N = 10 is not enough
assert abs(summary["hover", "plain"][0] / summary["hover", "iterated"][0] - 1) < 0.05   # hover: alike
assert summary["paper", "plain"][1] > 10 and summary["paper", "iterated"][1] > 10      # J0 far above J
assert summary["hover", "plain"][1] < 1.5 and summary["hover", "iterated"][1] < 1.5    # J0 just above J
assert summary["paper", "iterated"][2] > 2.9 > summary["hover", "iterated"][2]          # the passes it needs
thrust_row = {reading: np.abs(lin.B_u[-1][names.index("w")]) for reading, lin in lins.items()}
assert thrust_row["paper"].max() < 1e-3 * thrust_row["hover"].min()             # no thrust on the last move
assert match["peer_N"] is not None and match["peer_N"] > 3                    # plain NMPC needs a longer horizon
if n_steps == scenario.n_steps:                                                   # the whole maneuver: N = 15 (0.173 m)
    assert match["peer_N"] == 15
row = {label: i for i, label in enumerate(labels)}                                # counts, which no load changes:
assert sec53["qp"][row["Cannon et al., N = 3"]] == 0                               # a cone program at each pass
assert sec53["linearizations"][reference] == sec53["iterations"][reference]      # one rollout a pass (the tube: compiled)
assert sec53["stages"][row["plain NMPC, N = 15"]] == 15
assert sec53["rms"][reference] < 0.35 * sec53["rms"][row["plain NMPC, N = 3"]]       # the accuracy half, in one run
assert np.all(sec53["rms"] < 1.5) and np.all(sec53["fallbacks"] == 0)
assert all(r.completed and r.fallback_count == 0 for r in (explored["iterated"], explored["plain"]))

# %% [markdown]
# ## Questions
#
# 1. Per solve (last column of the first table), how does a pass of the iterated controller compare with
#    a solve of the plain problem (14)? Where does the rest of the time per step go?
# 2. Under the paper's reading, plain NMPC at $N = 10$ still has the $\Omega = 0$ last move. Why does a
#    longer horizon help it anyway? Predict the effect of the last move on $N = 3$ and on $N = 10$ from
#    "the horizon is one move shorter".
# 3. Remark 2 argues that guaranteed stability lets $N$ shrink. Run plain and iterated robust NMPC at
#    $N = 2$ under both readings with the controls. With $N = 2$ and the paper's reading, how many moves
#    does plain NMPC really decide?
# 4. Which of the paper's computational claims carry over here, and why? Read the columns qp, sqp and
#    socp of the lockstep table with lesson 9's QP-first screening: a pass whose QP optimum satisfies every
#    cone constraint is settled without the cone solver. How often does that happen for the iterated
#    controller, and for Cannon et al., whose cones bound the linearization error of the tube at every state
#    and stage? What would have to be true of the paper's implementation for its "three or four times" to
#    hold? The iterated step at $N = 3$ is three passes of 12 inputs and plain NMPC at $N = 15$ one of 60:
#    count the multiply-adds of each (a pass is a rollout with Jacobians and a condensed QP) and compare the
#    ratio with the CPU ratio measured above; what does the difference say about where a pass's time goes
#    (`benchmarks/README.md`, `bench_step_parts.py`)?
