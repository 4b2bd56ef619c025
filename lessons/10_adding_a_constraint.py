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
# # Lesson 10: adding a constraint of your own
#
# The problems of the paper constrain the inputs only ($u \in \mathcal U$, a box on the rotor speeds).
# A practitioner adds state constraints: a camera that must stay level, a payload that must not swing,
# a safety envelope. This lesson adds one, a bound $\bar\phi$ on the roll angle $\phi$ (state 7 of (43),
# index 6) over the prediction,
#
# $$|\phi_{k+i|k}| \le \bar\phi = 0.1\ \mathrm{rad}\ (5.7^\circ), \qquad i = 1, \dots, N,$$
#
# to problem (14) and to the iterated robust NMPC of Algorithm 2 (problem (22)), on the maneuver of
# Sec. 5.1, where the east gusts roll the vehicle up to about 0.12 rad. `ctrl.add_constraint(label, rule)`
# (`contractive_mpc/algorithms/extension.py`, `docs/design.md`, decision 12) is the one public way.
# On the way:
#
# 1. why the rule must be written on the predicted states $x = x^r + \tilde x$ (`p.x`) and not on the
#    decision $\tilde x$ (`p.dx`);
# 2. why bounding stage $i = 0$ makes the problem infeasible whenever the measured roll already
#    exceeds the bound, and how a soft constraint (`soft=`) absorbs it;
# 3. what the bound does to the tracking, and to the contractive constraints (15) and (21): why
#    Remark 3's guarantee that the problem is feasible no longer holds, and when that matters;
# 4. a constraint that needs a cone, and the problem printed as math with the new group in it.

# %%
import warnings

import cvxpy as cp
import matplotlib.pyplot as plt
import numpy as np
from IPython.display import display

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
Q, R, b, N = scenario.Q, scenario.R, scenario.wind_bound, 3
ROLL, PHI_MAX = 6, 0.1                 # index of phi in x (43); the bound [rad]
n_steps = settings.steps(scenario.n_steps, 170)   # 40 s, or 17 s in fast mode (the first strong east gust)


def plain(**options):
    return cm.PlainNMPC(model, Q, R, horizon=N, **options)


def iterated(**options):
    return cm.IteratedRobustNMPC(model, Q, R, horizon=N, wind_bound=b, **options)


def roll_bound(p):
    """|phi| <= PHI_MAX on the predicted stages 1..N (stage 0 is the measured state)."""
    return cp.abs(p.x[1:, ROLL]) <= PHI_MAX


def report(label, r):
    s = r.summary()
    print(f"{label:<34} max |roll| {np.abs(r.x[:, ROLL]).max():.4f} rad, RMS error {s['rms_position_error']:.3f} m, "
          f"fallbacks {s['fallback_count']}, roll bound active at {sum('roll' in a for a in r.active):3d}, "
          f"(21) at {s['active_21_count']:3d} steps")


free = {"plain": simulate(plain(), scenario, n_steps=n_steps),
        "iterated": simulate(iterated(), scenario, n_steps=n_steps)}
for name, r in free.items():
    report(f"{name}, no roll bound", r)

# %% [markdown]
# ## 1. The rule is written on $x = x^r + \tilde x$
#
# The decision variables of every problem of the package are the deviations $\tilde x_i = x_i - x^r_i$,
# $\tilde u_i = u_i - u^r_i$ (10) from the *linearization trajectory* $(x^r, u^r)$: the nonlinear prediction
# under the warm start (16), which moves at every instant (`docs/design.md`, decision 1). A bound on the
# roll is a bound on $x^r_i + \tilde x_i$. The rule receives a `Prediction` `p` that holds both:
# `p.x` $= x^r + \tilde x$ and `p.u` $= u^r + \tilde u$ (cvxpy expressions, shapes $(N+1, 12)$ and $(N, 4)$,
# time-major), `p.dx`, `p.du` (the Variables), `p.x_lin`, `p.x_ref`, and the cost `p.J`. Since $x^r$ is a
# Parameter and $\tilde x$ a Variable, `p.x` is affine in the decision: the bound is two linear
# inequalities per stage and the problem stays a QP, compiled once (DPP).
#
# Written on `p.dx` instead, the "bound" limits how far the solution may move *from the warm start*, a
# trust region, and lets the roll itself go anywhere the warm start goes. One solve shows the difference:
# a state at $t = 20$ s rolled to 0.07 rad and rolling at 0.6 rad/s, which the free problem lets reach
# 0.10 rad.

# %%
x_ref, u_ref = scenario.reference(scenario.Ts * (200 + np.arange(N + 1)))
u_ref = u_ref[:N]
x_rolling = x_ref[0].copy()
x_rolling[[ROLL, 9]] = 0.07, 0.6           # phi [rad], roll rate p [rad/s]
d_zero = np.zeros((N, 3))

one_solve = {}
for label, rule in {"free": None, "on p.x": roll_bound, "on p.dx": lambda p: cp.abs(p.dx[1:, ROLL]) <= PHI_MAX}.items():
    ctrl = plain()
    if rule is not None:
        ctrl.add_constraint("roll", rule)
    one_solve[label] = res = ctrl.solve(x_rolling, x_ref, u_ref, d_zero)
    print(f"{label:>8}: {res.status}, predicted roll {res.x[:, ROLL].round(4)}, active {res.active}")
lin = cm.linearize_rollout(model, x_rolling, plain().warm_start(u_ref), d_zero)   # x^r: under u^0 of a first instant
print("roll of the warm start's prediction x^r:", lin.x[:, ROLL].round(4))

# %% [markdown]
# The bound on `p.dx` is active, yet the predicted roll reaches 0.15 rad: the warm start's prediction
# (the reference inputs of a first instant, last move 0) rolls on to 0.25 rad, and the rule only keeps
# the solution within 0.1 rad of it. In closed loop the wrong rule is worse than wrong, it is silent: the
# warm start is then the previous plan, from which the solution never moves by 0.1 rad of roll, so the
# "bound" is never active and the flight is the free one, roll and all:

# %%
wrong = plain()
wrong.add_constraint("roll on dx", lambda p: cp.abs(p.dx[1:, ROLL]) <= PHI_MAX)
report("plain, |dx roll| <= 0.1 (wrong)", simulate(wrong, scenario, n_steps=n_steps))

# %% [markdown]
# ## 2. The bound in closed loop
#
# `add_constraint` must come before the first solve: the problem is compiled once, with the new group
# (it refuses afterwards, `ProblemCompiledError`). The group joins `ctrl.constraints` under its label, its
# multipliers are `ctrl.dual("roll")`, it is reported in `SolveResult.active` and in the run's log like the
# paper's constraints.

# %%
bounded = {}
for name, make in (("plain", plain), ("iterated", iterated)):
    ctrl = make()
    group = ctrl.add_constraint("roll", roll_bound)
    print(f"{name}: added {len(group)} constraints; groups {list(ctrl.constraints)}")
    bounded[name] = simulate(ctrl, scenario, n_steps=n_steps)
for name in bounded:
    report(f"{name}, no roll bound", free[name])
    report(f"{name}, |roll| <= 0.1 on stages 1..N", bounded[name])

with plotting.style():
    fig, axes = plt.subplots(1, 2, figsize=(12, 3.8), sharey=True)
    for ax, name in zip(axes, bounded, strict=True):
        ax.plot(free[name].t, free[name].x[:-1, ROLL], color="0.6", linewidth=1.2, label="no bound")
        ax.plot(bounded[name].t, bounded[name].x[:-1, ROLL], **plotting.algorithm_style(name, label="bounded"))
        for bound in (-PHI_MAX, PHI_MAX):
            ax.axhline(bound, color="0.3", linestyle=":", linewidth=1)
        ax.set_title(f"{name}: roll of the plant")
        ax.set_xlabel("time $t$ [s]")
        ax.legend(loc="lower left", fontsize=9)
    axes[0].set_ylabel(r"roll $\phi$ [rad]")
    plt.show()

# %% [markdown]
# The bound holds on the plant too, up to a rounding: the controller bounds the *prediction*, made with
# the last measured wind held over the horizon (footnote 1), and the next gust differs from it. It costs
# little tracking: the roll is how the vehicle fights the east gust, so the bound trades a little east
# error for it.
#
# ## 3. Stage 0 is the measured state
#
# `p.x[0]` is $x_k$ itself: (14) fixes $\tilde x_{k|k} = 0$, so a bound on stage 0 is a bound on data, not
# on the decision. When a gust has already rolled the vehicle beyond $\bar\phi$, nothing the controller
# chooses satisfies it, and the problem is infeasible. One instant, rolled to $2\bar\phi$:

# %%
x_over = x_ref[0].copy()
x_over[ROLL] = 2 * PHI_MAX
stage0 = plain()
stage0.add_constraint("roll", lambda p: cp.abs(p.x[:, ROLL]) <= PHI_MAX)     # stages 0..N
res_stage0 = stage0.solve(x_over, x_ref, u_ref, d_zero)
print(f"bound on stages 0..N: {res_stage0.status}, fallback {res_stage0.fallback} (the warm start u^0 is applied)")
stage1 = plain()
stage1.add_constraint("roll", roll_bound)                                   # stages 1..N
res_stage1 = stage1.solve(x_over, x_ref, u_ref, d_zero)
print(f"bound on stages 1..N: {res_stage1.status}, predicted roll {res_stage1.x[:, ROLL].round(4)}")

# %% [markdown]
# In closed loop, stage 0 makes every instant whose measured roll exceeds the bound (by however little:
# the plant's roll is the prediction's plus the gust's effect) fall back to the warm start (Remark 3).
#
# ### Softening
#
# `add_constraint(label, rule, soft=w)` replaces each inequality $g \le h$ of the group by $g \le h + s$,
# $s \ge 0$, and adds $w \sum s$ to the objective. This is an *exact* penalty: as long as the hard
# constraint can hold and $w$ exceeds its multiplier, the softened problem has the same solution;
# when it cannot hold, the slack takes up the violation instead of the solve failing. The slacks enter
# the objective linearly, with no curvature. An active-set solver can cycle on such a problem (DAQP on
# the whole QP, `solver_options={"condense": False}`, did so at 26 of 400 instants with a 0.05 rad bound
# when it started from the last instant's working set); the package then repeats the solve once from a
# cold start (`DAQP_RETRY_COLD` in `contractive_mpc/algorithms/backends/daqp_solver.py`), and the default,
# DAQP on the condensed QP, flew every instant. Any QP solver by name works here: try `solver="PIQP"`
# (interior point) in `plain(...)` below and compare.

# %%
stage0_runs = {}
for label, soft in (("hard", None), ("soft, w = 1e3", 1e3)):
    ctrl = plain()
    ctrl.add_constraint("roll", lambda p: cp.abs(p.x[:, ROLL]) <= PHI_MAX, soft=soft)
    stage0_runs[label] = simulate(ctrl, scenario, n_steps=n_steps)
    report(f"plain, stages 0..N, {label}", stage0_runs[label])
fell = np.flatnonzero(stage0_runs["hard"].fallback)
print("hard: fallbacks at steps", fell, "where the measured |roll| exceeds the bound by",
      [f"{excess:.1e}" for excess in np.abs(stage0_runs["hard"].x[fell, ROLL]) - PHI_MAX], "rad")

# %% [markdown]
# How large must $w$ be? At an instant where the hard bound is active, its multiplier $\lambda$ is the
# price of the bound: with $w > \lambda$ the softened problem returns the hard solution, with $w < \lambda$
# it prefers to pay the penalty and roll beyond. The state rolling at 0.6 rad/s of section 1:

# %%
hard_ctrl = plain()
hard_ctrl.add_constraint("roll", roll_bound)
hard = hard_ctrl.solve(x_rolling, x_ref, u_ref, d_zero)
lam = np.abs(hard_ctrl.dual("roll")).max()
print(f"hard: largest multiplier of the roll bound {lam:.3g}; predicted roll {hard.x[1:, ROLL].round(4)}")
softened = {}
for w in (10 * lam, lam / 10):
    soft_ctrl = plain()
    soft_ctrl.add_constraint("roll", roll_bound, soft=w)
    softened[w] = soft_ctrl.solve(x_rolling, x_ref, u_ref, d_zero)
    print(f"soft, w = {w:8.3g}: predicted roll {softened[w].x[1:, ROLL].round(4)}, "
          f"max |u - u_hard| = {np.abs(softened[w].u - hard.u).max():.2e} rad/s")

# %% [markdown]
# ## 4. The contractive constraints with a state constraint
#
# Remark 3 guarantees that (15) and (21) never make the problem infeasible: $\tilde{\mathbf u} = 0$, the
# warm start itself, costs exactly $\mathcal J_0(k)$ and $\mathcal J^\Delta_0(k)$ and satisfies $\mathcal U$.
# A state constraint breaks the argument. $\tilde{\mathbf u} = 0$ satisfies the roll bound only if the
# warm start's own prediction does, and after a gust it may not; then every sequence that satisfies the
# bound is one the controller had not planned, and nothing says it costs less than $\mathcal J_0(k)$.
# The set $\{\mathcal J \le \mathcal J_0\} \cap \{|\phi_i| \le \bar\phi\}$ can be empty although each
# constraint alone can hold: the problem is infeasible and the controller falls back.
#
# How often that happens depends on how much room $\mathcal J_0$ leaves, i.e. on the warm start
# (lesson 5). Under the paper's reading of (16) the last move of $\mathbf u^0$ has no thrust and
# $\mathcal J_0$ is tens to hundreds of times $\mathcal J$: plenty of room. Under the hover reading
# $\mathcal J_0$ is about $1.1\,\mathcal J$. Problem (17) (`ContractiveNMPC`: (14) plus (15), one solve per
# instant) shows it most plainly; a tighter bound, 0.08 rad, makes the gust at $t \approx 15$ s
# count.

# %%
class Recorder:
    """A controller for simulate() that wraps another and keeps, per step, the state and the warm start."""

    def __init__(self, ctrl):
        self.ctrl, self.model, self.horizon, self.name = ctrl, ctrl.model, ctrl.horizon, ctrl.name
        self.log = []

    def reset(self):
        self.ctrl.reset()
        self.log = []

    def solve(self, x, x_ref, u_ref, d):
        u0 = self.ctrl.warm_start(u_ref)
        res = self.ctrl.solve(x, x_ref, u_ref, d)
        self.log.append({"x": x.copy(), "x_ref": x_ref, "u_ref": u_ref, "d": d, "u0": u0, "result": res})
        return res


PHI_TIGHT = 0.08
tight = {}
for reading in ("paper", "hover"):
    for name in ("plain", "contractive"):
        ctrl = cm.ALGORITHMS[name](model, Q, R, horizon=N, warm_start=reading)
        ctrl.add_constraint("roll", lambda p: cp.abs(p.x[1:, ROLL]) <= PHI_TIGHT)
        tight[name, reading] = Recorder(ctrl)
        r = simulate(tight[name, reading], scenario, n_steps=n_steps)
        print(f"{name:>11}, warm start {reading!r}: |roll| <= {PHI_TIGHT} on stages 1..N, "
              f"fallbacks {r.fallback_count} {r.fallback_reasons}")

# %% [markdown]
# Take the first instant at which (17) fell back under the hover reading and look at its three sets:
# the roll of the warm start's prediction (is $\tilde{\mathbf u} = 0$ inside the bound?), the best cost
# with the roll bound alone (problem (14) with the bound, from the same warm start: `iterate(...,
# max_iterations=1, u_init=u0)` is exactly one solve from a given $\mathbf u^0$), and $\mathcal J_0(k)$.
# Then the same instant under the paper's reading, whose warm start differs only in its last move.

# %%
log = tight["contractive", "hover"].log
k = next(i for i, entry in enumerate(log) if entry["result"].fallback)
entry = log[k]
x_k, x_ref_k, u_ref_k, d_k = entry["x"], entry["x_ref"], entry["u_ref"], entry["d"]
instant = {}
for reading in ("hover", "paper"):
    u0 = entry["u0"].copy()
    if reading == "paper":
        u0[-1] = 0.0                                     # (16) read literally: the last move is 0
    lin_k = cm.linearize_rollout(model, x_k, u0, d_k)
    alone = plain(warm_start=reading)
    alone.add_constraint("roll", lambda p: cp.abs(p.x[1:, ROLL]) <= PHI_TIGHT)
    best = cm.iterate(alone, x_k, x_ref_k, u_ref_k, d_k, max_iterations=1, u_init=u0)
    both = cm.ContractiveNMPC(model, Q, R, horizon=N, warm_start=reading)
    both.add_constraint("roll", lambda p: cp.abs(p.x[1:, ROLL]) <= PHI_TIGHT)
    with_15 = cm.iterate(both, x_k, x_ref_k, u_ref_k, d_k, max_iterations=1, u_init=u0)
    instant[reading] = (lin_k, best, with_15)
    print(f"{reading}: roll of u^0's prediction {lin_k.x[:, ROLL].round(4)}; with the roll bound alone "
          f"J* = {best.J:.3f} ({best.status}); J0 = {best.J0:.3f}; with (15) too: {with_15.status}")
print(f"(step k = {k}, t = {k * scenario.Ts:.1f} s)")

# %% [markdown]
# Under the hover reading the warm start's prediction ends beyond $-0.08$ rad at stage $N$, so
# $\tilde{\mathbf u} = 0$ is cut off; the cheapest sequence that respects the bound costs a little more than
# $\mathcal J_0(k)$, and (15) and the bound together leave nothing. Under the paper's reading the same
# instant has a $\mathcal J_0(k)$ far above that cost (the warm start's last move has no thrust): (15)
# leaves room. The loose bound that made (15) useless in lesson 5 is what keeps it feasible here.
#
# The iterated controller inherits this on its first pass (its later passes are bounded by the previous
# pass, `docs/design.md`, decision 10, and a failed later pass only stops the iteration). Under the
# hover reading with the tight bound it falls back at the same instants; softened, it does not:

# %%
tight_iterated = {}
for label, soft in (("hard", None), ("soft, w = 1e3", 1e3)):
    ctrl = iterated(warm_start="hover")
    ctrl.add_constraint("roll", lambda p: cp.abs(p.x[1:, ROLL]) <= PHI_TIGHT, soft=soft)
    tight_iterated[label] = simulate(ctrl, scenario, n_steps=n_steps)
    report(f"iterated, hover, 0.08, {label}", tight_iterated[label])

# %% [markdown]
# With the bound of section 2 (0.1 rad, the paper's reading) the iterated controller never fell back, and
# the count of instants with (21) active, printed there, changed little: over the whole maneuver the roll
# bound is active at 17 instants around the strong east gusts, (21) at more than half of them (227 of 400
# without the bound, 225 with it, at the accepted pass). (15) does not bind in either run: its relative
# margin stays at $7 \cdot 10^{-5}$ or more. Without the roll bound the log never flags it; with it, once, with
# a multiplier of $1.3 \cdot 10^{-4}$, just above `ACTIVE_DUAL_TOL` $= 10^{-4}$: a residue of the solver's
# tolerance that lesson 6 takes apart.
#
# ## 5. A constraint that needs a cone, and the problem as math
#
# The tilt of the thrust axis is about $\sqrt{\phi^2 + \theta^2}$ for small angles. Bounding it,
# $\|(\phi_i, \theta_i)\|_2 \le 0.1$, is a second-order cone per stage: the plain problem is no longer a QP.
# `solver="auto"` then picks the cone solver CLARABEL for the whole problem and keeps DAQP for the
# *QP-first screening*: each solve is tried without the cone first, and the cone solver runs only when
# the QP's point violates it (`docs/design.md`, decision 11; lesson 9). `SolveResult.path` says which
# settled the solve.

# %%
tilt = plain()
tilt.add_constraint("tilt", lambda p: cp.norm(p.x[1:, 6:8], 2, axis=1) <= PHI_MAX)
print(f"solver {tilt.solver}, screening with {tilt.qp_solver}")
for label, x in (("level, at the reference", x_ref[0]), ("rolling at 0.6 rad/s", x_rolling)):
    tilt.reset()
    res = tilt.solve(x, x_ref, u_ref, d_zero)
    angles = np.linalg.norm(res.x[1:, 6:8], axis=1)
    print(f"{label:<24}: {res.status}, path {res.path!r}, predicted tilt {angles.round(4)}, active {res.active}")

# %% [markdown]
# `describe()` prints the whole problem, the groups you added included (as cvxpy prints them), and the
# controller displays it as a table in a notebook. The iterated controller with the roll bound; read
# cvxpy's `abs(x_lin + dx[1:4, 6])` as $|(x^r + \tilde x)_{i,6}|$ for $i = 1, 2, 3$: cvxpy prints the index
# of the sum `p.x[1:, 6]` without the parentheses.

# %%
shown = iterated()
shown.add_constraint("roll", roll_bound)
print(shown.describe())
display(shown)

# %% [markdown]
# ### Your turn: a pitch bound
#
# Write `pitch_rule`, a rule for `add_constraint` that bounds the pitch $\theta$ (state index 7) to
# $|\theta| \le 0.08$ rad on the predicted stages, the way section 1 and section 3 say it must be written.
# The check adds it to a plain controller and solves at two states: one whose measured pitch is already
# 0.1 rad, and one pitching at 0.6 rad/s toward the bound.

# %% tags=["your-turn"]
pitch_rule = ...  # a function p -> cvxpy constraint(s), for ctrl.add_constraint("pitch", pitch_rule)

# %% tags=["check"]
if pitch_rule is ...:
    print("not attempted yet: replace ... in the cell above by your answer, then run it and this cell again")
else:
    THETA_MAX = 0.08

    def solve_with(rule, x):
        ctrl = plain()
        ctrl.add_constraint("pitch", rule)
        return ctrl.solve(x, x_ref, u_ref, d_zero)

    x_over_pitch, x_pitching = x_ref[0].copy(), x_ref[0].copy()
    x_over_pitch[7] = 0.1
    x_pitching[[7, 10]] = 0.07, 0.6
    over = solve_with(pitch_rule, x_over_pitch)
    assert not over.fallback, (
        f"not quite: with the measured pitch at 0.1 rad your problem is {over.status}; which stage is x_k itself?")
    pitching = solve_with(pitch_rule, x_pitching)
    reference = solve_with(lambda p: cp.abs(p.x[1:, 7]) <= THETA_MAX, x_pitching)
    worst = np.abs(pitching.x[1:, 7]).max()
    assert worst <= THETA_MAX + 1e-6, (
        f"not quite: the predicted pitch reaches {worst:.4f} rad; is your rule on the pitch, or on its deviation "
        "from the warm start?")
    assert np.allclose(pitching.u, reference.u, atol=1e-3), "not quite: the bound holds but the solution differs"
    print(f"correct: |theta| <= {THETA_MAX} on stages 1..N; at the pitching state the bound is active "
          f"({'pitch' in pitching.active}) and the predicted pitch is {pitching.x[:, 7].round(4)}")

# %% [markdown] tags=["solution"]
# <details><summary>Solution</summary>
#
# On the absolute predicted pitch `p.x`, stages 1 to N:
#
# ```python
# def pitch_rule(p):
#     return cp.abs(p.x[1:, 7]) <= 0.08
# ```
#
# </details>

# %%
assert all(r.completed for r in (*free.values(), *bounded.values()))
assert all(np.abs(r.x[:, ROLL]).max() > 1.1 * PHI_MAX for r in free.values())          # the bound matters
assert all(np.abs(r.x[:, ROLL]).max() <= PHI_MAX * (1 + 1e-2) for r in bounded.values())
assert all(r.fallback_count == 0 for r in bounded.values())
assert one_solve["free"].x[1:, ROLL].max() > PHI_MAX * (1 + 1e-3) > one_solve["on p.x"].x[1:, ROLL].max()
assert one_solve["on p.dx"].x[1:, ROLL].max() > 1.4 * PHI_MAX                          # the wrong rule
assert res_stage0.fallback and res_stage0.status == "infeasible" and not res_stage1.fallback
assert stage0_runs["hard"].fallback_count > 0 and stage0_runs["soft, w = 1e3"].fallback_count == 0
assert np.abs(softened[10 * lam].u - hard.u).max() < 1e-3 < np.abs(softened[lam / 10].u - hard.u).max()
hover_lin, hover_best, hover_15 = instant["hover"]
paper_lin, paper_best, paper_15 = instant["paper"]
assert hover_15.fallback and not hover_best.fallback and hover_best.J > hover_best.J0   # (15) and the bound: empty
assert np.abs(hover_lin.x[1:, ROLL]).max() > PHI_TIGHT                                  # du = 0 violates the bound
assert not paper_15.fallback and paper_best.J < paper_best.J0
fallbacks_tight = {key: int(sum(e["result"].fallback for e in rec.log)) for key, rec in tight.items()}
assert fallbacks_tight["plain", "paper"] == fallbacks_tight["plain", "hover"] == 0     # the bound alone can hold
assert fallbacks_tight["contractive", "paper"] == 0 < fallbacks_tight["contractive", "hover"]
assert tight_iterated["hard"].fallback_count > 0 and tight_iterated["soft, w = 1e3"].fallback_count == 0

# %% [markdown]
# ## Questions
#
# 1. The bound holds on the prediction, but the plant's roll can exceed it by the effect of one gust.
#    How would you make the bound robust to every admissible wind, using the outer tube of lesson 7
#    (`ctrl.tube(lin)`)? Which Parameter would the rule need, and why does the problem then stay DPP?
# 2. Section 4 found (15) and a state constraint together infeasible while each alone could hold. Which
#    bound of (15) would keep the guarantee of Remark 3 with a state constraint? (Hint: a warm start that
#    satisfies the new constraint.) What does softening the roll bound do to the guarantee of Theorem 1?
# 3. With `soft=w` the penalty is exact only for $w$ above the multiplier. Where in a closed loop would you
#    read the multiplier to choose $w$, and why is a very large $w$ not free either (think of the solver)?
