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
# # Lesson 4: spiral descent with controlled yaw (Sec. 5.2, Figs. 3 and 4)
#
# The second maneuver: a spiral descent during which the yaw is controlled "in such a way that the
# quadcopter x-axis is always aligned with the circumference radius", so the vehicle always looks at
# the centre of the spiral (think of a camera inspecting a tower). The controller is again the
# iterated robust NMPC with $N = 3$ and $T_s = 0.1$ s, now with
#
# $$Q = \mathrm{diag}(100, 1, 100, 10, 0, 10, 0, 10, 0, 10, 0, 10), \qquad
#   R = \mathrm{diag}(0.1, 0.1, 0.1, 0.1). \tag{24}$$
#
# The paper gives the shape of the maneuver only. The package's choices (radius, rates, the hover
# before the spiral) are in `scenario.values`, and one departure from (24) is documented
# in `spiral_descent`: $Q_{\psi\psi} = 10$ instead of 0, because a cost that does not see $\psi$ does
# not control the yaw. The yaw reference points the body $x$-axis at the centre,
# $\psi^{\mathrm{ref}} = \operatorname{atan2}(e_c - e, n_c - n)$, and the reference body velocities are
# the path velocity rotated by $-\psi$. Sec. 5.2 and Fig. 4 mention no wind, so the spiral is flown in
# calm air (`docs/design.md`, decision 8), by the robust controller still designed for $|d| \le 1$ N;
# `scenarios.spiral_descent_gusts` is the same maneuver in the gusts of Sec. 5.1, flown beside it at the
# end of the lesson. The package's Figs. 3 and 4 (`contractive_mpc.figures.fig3_spiral_data`, `fig4_spiral_data`) come from the
# same run.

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
from contractive_mpc.scenarios import spiral_descent

scenario = spiral_descent(seed=0)
print(scenario.caption())
print("\nvalues the paper does not give (scenario.values):")
for key, (value, unit) in scenario.values.items():
    print(f"  {key:<24} {value:g} {unit}")
print("diag Q =", np.diag(scenario.Q))

# %%
model = cm.DiscreteModel(cm.Quadcopter())      # Appendix D, RK4 with Ts = 0.1 s

# %%
ctrl = cm.IteratedRobustNMPC(model, scenario.Q, scenario.R, horizon=3, wind_bound=scenario.wind_bound)
n_steps = settings.steps(scenario.n_steps, 200)     # 65 s, or 20 s in fast mode
result = simulate(ctrl, scenario, n_steps=n_steps)
for key, value in result.summary().items():
    print(f"  {key:<22} {value:.4g}")

# %% [markdown]
# ## Fig. 3: the path in 3-D
#
# The axes are a map (east to the right, north up the page, altitude up), the arrows the body
# $x$-axis every 4 s. Grey: after touchdown. The plant has no ground contact, so after touchdown the
# controller keeps "hovering" at $h \approx 0$, and in calm air nothing pushes it away.

# %%
touchdown = int(round(scenario.values["touchdown_time"][0] / scenario.Ts))
with plotting.style():
    fig = plt.figure(figsize=(11, 5))
    ax3d = fig.add_subplot(1, 2, 1, projection="3d")
    plotting.plot_path(ax3d, result, heading_every=40, touchdown_index=touchdown)
    ax3d.set_title("Fig. 3: spiral descent")
    ax_top = fig.add_subplot(1, 2, 2)
    plotting.plot_path(ax_top, result, heading_every=40, touchdown_index=touchdown)
    centre = (scenario.values["spiral_centre_east"][0], scenario.values["spiral_centre_north"][0])
    ax_top.plot(*centre, "k+", markersize=12, label="centre")
    ax_top.set_title("seen from above")
    ax_top.legend(loc="upper left", fontsize=8)
    plt.show()

# %% [markdown]
# ## The flight, animated
#
# The figure shows where the vehicle went; the animation shows how it was *oriented* on the way. Each
# frame draws the body at one sampling instant from the attitude $(\phi, \theta, \psi)$ of (43): the
# four arms (the front pair, rotors 0 and 3, in orange), the body $x$-axis (the heading, where a fixed
# camera would look) and the thrust axis $-z$. `contractive_mpc.animation.animate_flight` builds a
# `matplotlib.animation.FuncAnimation`; `animation.to_html` renders it into the notebook with play controls
# (matplotlib's `to_jshtml()` without its icon font from the internet).
# The arms are drawn larger than the model's $d = 0.24$ m so that the attitude is visible at this scale.
#
# Watch the heading arrow during the descent: does it point at the centre of the spiral (the black
# cross)? And the thrust axis: which way does it tilt on the circle, and why must it tilt at all when
# the vehicle flies at constant speed?

# %%
from IPython.display import HTML

from contractive_mpc import animation

with plotting.style():
    fig, ax = plotting.new_figure(figsize=(5.8, 4.8), subplot_kw={"projection": "3d"})
    ax.plot([scenario.values["spiral_centre_east"][0]], [scenario.values["spiral_centre_north"][0]], [0.0],
            "k+", markersize=10)                    # the centre, on the ground
anim = animation.animate_flight(result, ax=ax, max_frames=settings.steps(60, 20), title="Sec. 5.2: spiral descent")
print(f"{len(anim.frame_indices)} frames, one every {np.diff(anim.frame_indices).mean() * scenario.Ts:.1f} s of flight")
HTML(animation.to_html(anim))

# %% [markdown]
# ## The heading
#
# Does the vehicle look at the centre? Compare the yaw with its reference, and with the bearing of
# the centre seen from where the vehicle actually *is* (which is what a camera would care about).

# %%
K = result.n_steps
n, e, psi = result.x[:K, 0], result.x[:K, 1], result.x[:K, 8]
c_n, c_e = scenario.values["spiral_centre_north"][0], scenario.values["spiral_centre_east"][0]
bearing = np.unwrap(np.arctan2(c_e - e, c_n - n))
bearing += 2 * np.pi * np.round((psi[0] - bearing[0]) / (2 * np.pi))

def wrap(angle):
    return (angle + np.pi) % (2 * np.pi) - np.pi

heading_error = wrap(psi - result.x_ref[:, 8])
look_error = wrap(psi - bearing)
t_start = scenario.values["spiral_start_time"][0]
on_spiral = (result.t >= t_start) & (result.t < scenario.values["touchdown_time"][0])
if on_spiral.any():
    print(f"on the spiral: max |psi - psi_ref| = {np.abs(heading_error[on_spiral]).max():.4f} rad, "
          f"max |psi - bearing of the centre| = {np.abs(look_error[on_spiral]).max():.4f} rad")

with plotting.style():
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(8, 5.5))
    ax1.plot(result.t, result.x_ref[:, 8], **plotting.REFERENCE_STYLE)
    ax1.plot(result.t, psi, **plotting.algorithm_style("iterated", label=r"$\psi$"))
    ax1.set_ylabel(r"yaw $\psi$ [rad]")
    ax1.legend(loc="upper left")
    ax2.plot(result.t, heading_error, **plotting.algorithm_style("iterated", label=r"$\psi - \psi^{ref}$"))
    ax2.plot(result.t, look_error, color="0.3", linestyle="--", linewidth=1.2, label=r"$\psi$ - bearing of the centre")
    ax2.set_ylabel("angle error [rad]")
    ax2.set_xlabel("time $t$ [s]")
    ax2.legend(loc="upper left", fontsize=9)
    plt.show()

# %% [markdown]
# ## Fig. 4(a): rotor speeds, Fig. 4(b): cost and bound
#
# The paper observes that opposite propellers vary alike and that the inputs stay nearly constant
# during the descent, and that $\mathcal J(k)$ is nearly constant on the spiral and tends to zero
# on the ground.

# %%
with plotting.style():
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.2))
    plotting.plot_rotor_speeds(ax1, result)
    ax1.legend(loc="upper right", ncols=3, fontsize=8)
    ax1.set_title("Fig. 4(a): rotor speeds")
    plotting.plot_costs(ax2, result)
    ax2.legend(loc="upper right", fontsize=8)
    ax2.set_title(r"Fig. 4(b): $\mathcal{J}(k)$ and $\mathcal{J}_0(k)$")
    for ax in (ax1, ax2):
        ax.axvline(t_start, color="0.5", linewidth=0.8, linestyle=":")
    plt.show()
rms_axes = np.sqrt(np.mean((result.x[:K, :3] - result.x_ref[:, :3])[result.t < scenario.values["touchdown_time"][0]] ** 2, axis=0))
print("RMS error before touchdown, (n, e, h) =", rms_axes.round(3), "m")
u = result.u
print("mean |Omega_0 - Omega_2| =", np.mean(np.abs(u[:, 0] - u[:, 2])).round(3),
      "rad/s;  mean |Omega_0 - Omega_1| =", np.mean(np.abs(u[:, 0] - u[:, 1])).round(3), "rad/s")
settled = ((result.t >= t_start + 2.0 - 1e-9)                                               # on the spiral, 2 s in,
           & (result.t <= scenario.values["touchdown_time"][0] - 2.0 + 1e-9))                 # until 2 s before the stop
if settled.any():
    print(f"on the spiral: std of each rotor speed {u[settled].std(axis=0).round(3)} rad/s "
          f"(hover {model.model.hover_speed:.1f} rad/s); median J = {np.median(result.J[settled]):.3g}")
landed = result.t >= scenario.values["touchdown_time"][0] + 5.0                            # 5 s after touchdown
if landed.any():
    print(f"on the ground: J from {result.J[landed].max():.2g} down to {result.J[-1]:.2g}")

# %% [markdown]
# ### Your turn: the rotor speeds that hold the yaw rate
#
# On the spiral the yaw rate is constant, $r = 2\pi/40$ rad/s (`scenario.values["spiral_angular_rate"]`),
# so the last row of (45) needs a yaw torque that balances the rotational drag:
#
# $$\frac{\epsilon}{I_z}\left(\Omega_0^2 - \Omega_1^2 + \Omega_2^2 - \Omega_3^2\right) = \frac{k\rho A}{I_z}\, r .$$
#
# Let rotors 0 and 2 spin at $\bar\Omega + \delta$ and rotors 1 and 3 at $\bar\Omega - \delta$, with
# $\bar\Omega$ the hover speed (`model.model.hover_speed`). How large is $\Omega_0 - \Omega_1 = 2\delta$,
# in rad/s? The parameters are in `model.model.params` (`k`, `rho`, `A`, `eps`). Replace `...` by your
# expression, run the cell, then run the check.

# %% tags=["your-turn"]
yaw_rotor_difference = ...  # Omega_0 - Omega_1 [rad/s]

# %% tags=["check"]
if yaw_rotor_difference is ...:
    print("not attempted yet: replace ... in the cell above by your answer, then run it and this cell again")
else:
    def yaw_acceleration(delta):  # r' of (45) on the spiral with rotors 0, 2 at hover + delta, 1, 3 at hover - delta
        x_spin = model.model.equilibrium_state()
        x_spin[11] = scenario.values["spiral_angular_rate"][0]
        u_spin = model.model.hover_speed + np.array([delta, -delta, delta, -delta])
        return model.model.f(x_spin, u_spin, np.zeros(3))[11]

    # r' is affine in delta ((O + d)^2 - (O - d)^2 = 4 O d): its root is the delta that holds the rate
    expected = 2 * yaw_acceleration(0.0) / (yaw_acceleration(0.0) - yaw_acceleration(1.0))
    assert np.isclose(yaw_rotor_difference, expected, rtol=0.02), (
        f"not quite: {yaw_rotor_difference!r} rad/s; with (O + d)^2 - (O - d)^2 = 4 O d, the left-hand side "
        "is 8 O d eps / I_z")
    print(f"correct: Omega_0 - Omega_1 = {expected:.2e} rad/s holds the yaw rate. In the flight above the mean "
          f"|Omega_0 - Omega_1| is {np.mean(np.abs(u[:, 0] - u[:, 1])):.3f} rad/s.")

# %% [markdown] tags=["solution"]
# <details><summary>Solution</summary>
#
# With $(\bar\Omega + \delta)^2 - (\bar\Omega - \delta)^2 = 4\bar\Omega\delta$ for each pair, the balance
# reads $8\bar\Omega\delta\,\epsilon = k\rho A\, r$, so $\Omega_0 - \Omega_1 = 2\delta = k\rho A\, r / (4\bar\Omega\epsilon)$:
#
# ```python
# params = model.model.params
# r_spiral = scenario.values["spiral_angular_rate"][0]
# yaw_rotor_difference = params.k * params.rho * params.A * r_spiral / (4 * model.model.hover_speed * params.eps)
# ```
#
# </details>

# %% [markdown]
# ## Calm air against gusts
#
# The paper flies Sec. 5.2 without wind (it mentions none), and the constant inputs and the vanishing cost
# of Fig. 4 are what calm air gives. How much of it survives the 1 N gusts of Sec. 5.1? The same controller
# flies `scenarios.SCENARIOS["spiral_descent_gusts"]`, the same maneuver in the gusts of Fig. 1 (the
# controller is designed for 1 N in both cases; calm air is one admissible wind among many). The
# statistics use the windows of `figures/README.md`: *while spiralling* is from 2 s after the spiral starts
# to 2 s before touchdown (the turn-in and the stop left out), the heading error (the body $x$-axis against
# the bearing of the centre) from 2 s after the start to touchdown, *on the ground* from touchdown to the end.

# %%
from contractive_mpc import figures  # figures.heading_error: the angle to the bearing of the centre
from contractive_mpc.scenarios import SCENARIOS

gusts = SCENARIOS["spiral_descent_gusts"](seed=0)
print(gusts.caption())
gust_ctrl = cm.IteratedRobustNMPC(model, gusts.Q, gusts.R, horizon=3, wind_bound=gusts.wind_bound)
result_gusts = simulate(gust_ctrl, gusts, n_steps=n_steps)
t_touchdown = scenario.values["touchdown_time"][0]


def spiral_statistics(r):
    """The numbers of Sec. 5.2's observations for one run (NaN where the run is too short)."""
    t, K = r.t, r.n_steps
    spiralling = (t >= t_start + 2.0 - 1e-9) & (t <= t_touchdown - 2.0 + 1e-9)
    looking = (t >= t_start + 2.0 - 1e-9) & (t <= t_touchdown + 1e-9)
    ground = t >= t_touchdown - 1e-9
    look = np.degrees(figures.heading_error(r.x[:K, :2], r.x[:K, 8], (c_n, c_e)))

    def on(mask, fn, values):
        return fn(values[mask]) if mask.any() else np.nan

    return {
        "rotor std while spiralling [rad/s]": on(spiralling, lambda u: np.std(u, axis=0).max(), r.u),
        "J while spiralling, 5th pct": on(spiralling, lambda J: np.percentile(J, 5), r.J),
        "J while spiralling, median": on(spiralling, np.median, r.J),
        "J while spiralling, 95th pct": on(spiralling, lambda J: np.percentile(J, 95), r.J),
        "J on the ground, median": on(ground, np.median, r.J),
        "J at the end": r.J[-1] if ground.any() else np.nan,
        "heading error, RMS [deg]": on(looking, lambda a: np.sqrt(np.mean(a**2)), look),
        "heading error, max [deg]": on(looking, np.max, look),
        "RMS position error [m]": r.summary()["rms_position_error"],
    }


calm_stats, gust_stats = spiral_statistics(result), spiral_statistics(result_gusts)
print(f"\n{result.n_steps} steps ({result.n_steps * scenario.Ts:g} s of {scenario.n_steps * scenario.Ts:g} s)")
print(f"{'':<36} {'calm (spiral_descent)':>22} {'gusts (spiral_descent_gusts)':>29}")
for key in calm_stats:
    print(f"{key:<36} {calm_stats[key]:22.3g} {gust_stats[key]:29.3g}")

with plotting.style():
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.2))
    for r, label, alpha in ((result_gusts, "gusts", 0.8), (result, "calm", 1.0)):
        ax1.plot(r.t, r.u[:, 0], **plotting.rotor_style(0, label=rf"$\Omega_0$, {label}", alpha=alpha,
                                                      linestyle="-" if label == "calm" else ":"))
        ax2.semilogy(r.t, r.J, **plotting.algorithm_style("iterated", label=rf"$\mathcal{{J}}(k)$, {label}",
                                                        alpha=alpha, linestyle="-" if label == "calm" else ":"))
    for ax in (ax1, ax2):
        ax.axvspan(t_start + 2.0, t_touchdown - 2.0, color="0.9", zorder=0)
        ax.set_xlabel("time $t$ [s]")
        ax.legend(loc="upper right", fontsize=9)
    ax1.set_ylabel(r"rotor speed $\Omega_0$ [rad/s]")
    ax1.set_title("rotor 0, calm air and gusts (grey: while spiralling)")
    ax2.set_title(r"$\mathcal{J}(k)$, calm air and gusts")
    plt.show()

# %% [markdown]
# Measured over the whole maneuver (full mode; `docs/design.md`, decision 8):
#
# | | calm (`spiral_descent`) | 1 N gusts (`spiral_descent_gusts`) |
# |---|---:|---:|
# | rotor speed std while spiralling (17-53 s), largest rotor | 0.016 rad/s | 4.09 rad/s |
# | $\mathcal J$ while spiralling, 5th / 50th / 95th percentile | 0.023 / 0.030 / 0.058 | 6.0 / 38 / 199 |
# | median $\mathcal J$ on the ground (55-65 s) | 1.2e-3 | 53 |
# | $\mathcal J$ at the end (65 s) | 5.6e-7 | 10 |
# | heading error, RMS / max | 0.25 / 1.1 deg | 4.2 / 9.4 deg |
# | RMS position error | 0.021 m | 0.189 m |
#
# **Takeaway.** The paper's observations on Fig. 4, inputs that stay constant while the vehicle spirals
# and a cost that tends to zero on the ground, are what the controller does in calm air. In the gusts the
# rotor speeds vary 250 times more while spiralling, $\mathcal J$ is about a thousand times larger and
# does not fall on the ground (the model has no ground contact: the gusts keep pushing the vehicle, and
# the controller keeps correcting), and the camera looks up to 9 deg off the centre. Neither result is
# wrong; the windy one says what the calm one cannot: how much of the actuators' range a real spiral in
# wind would use. In fast mode the flights stop at 20 s, 5 s into the spiral and long before touchdown (NaN above).

# %%
assert result.completed and result.fallback_count == 0
assert np.all(result.J <= result.J0 * (1 + 1e-6) + 1e-8)                 # (15)
assert np.all(result.J_delta <= result.J0_delta * (1 + 1e-6) + 1e-8)     # (21)
flying = result.t < scenario.values["touchdown_time"][0]
rms_flying = np.sqrt(np.mean(result.position_error[flying] ** 2))
print(f"before touchdown: RMS position error {rms_flying:.3f} m, max {result.position_error[flying].max():.3f} m")
assert rms_flying < 0.5 and result.position_error[flying].max() < 1.5
if on_spiral.any():
    assert np.abs(heading_error[on_spiral]).max() < 0.2
if result.n_steps > touchdown:
    assert abs(result.x[touchdown, 2]) <= 0.05, "on the ground at touchdown"
if settled.any():
    assert u[settled].std(axis=0).max() < 0.05          # Sec. 5.2: the inputs stay constant while spiralling (0.016 rad/s)
if landed.any():
    assert result.J[landed].max() < 0.1 and result.J[-1] < 1e-4      # ... and J tends to zero on the ground
assert result_gusts.completed and result_gusts.fallback_count == 0
if settled.any():   # calm: constant inputs, a small steady cost (measured ratios 250 and 1260; fast mode 69 and 168)
    assert gust_stats["rotor std while spiralling [rad/s]"] > 20 * calm_stats["rotor std while spiralling [rad/s]"]
    assert gust_stats["J while spiralling, median"] > 30 * calm_stats["J while spiralling, median"]
    assert calm_stats["heading error, max [deg]"] < 3.0
if landed.any():
    assert gust_stats["J on the ground, median"] > 1e3 * calm_stats["J on the ground, median"]
assert gust_stats["RMS position error [m]"] > 3 * calm_stats["RMS position error [m]"]

# %% [markdown]
# ## Questions
#
# 1. Compare the rotor difference that holds the yaw rate (the exercise above) with
#    `mean |Omega_0 - Omega_2|` and `mean |Omega_0 - Omega_1|` printed under Fig. 4: what are the
#    rotor differences of Fig. 4(a) mostly doing, if not turning the vehicle?
# 2. With $Q_{\psi\psi} = 0$, as printed in (24), what would the controller do with the yaw? Try it:
#    `dataclasses.replace(scenario, Q=...)` gives a variant of the scenario.
# 3. On a circle north and east play symmetric roles, yet the printed RMS error of $e$ is much larger
#    than that of $n$. Find the reason in (24). The heading error and the error to the bearing of the
#    centre differ for the same reason: when can the vehicle have $\psi = \psi^{\mathrm{ref}}$ and still
#    not look at the centre? Which weights would you choose for this maneuver?
# 4. In the gusts the robust controller is designed for exactly the wind it meets (1 N), in calm air for
#    1 N it never meets. Fly the calm spiral with `wind_bound=0.1` (or 0): which numbers of the table
#    change, and why so little? What does the robust design cost when the air is calm?
