"""Claims of the paper's Sec. 5, under its own reading of the warm start (16).

(16) writes the last move of u^0 as 0; the package takes it literally by default
(``warm_start="paper"``: rotor speeds 0, docs/design.md, decision 7). Under it, one linearization
along u^0 cannot use the last move, since the thrust column of B_u is 2 b Omega, and J0 is the
cost of a last step without thrust: a relaxed bound far above J (Figs. 2(c), 4(b)), and plain NMPC
at the paper's N = 3 is clearly worse than the iterated controller, which gets the thrust back by
re-linearizing (Fig. 5, Sec. 5.3). Sec. 5.2 is flown without wind (decision 8): the rotor speeds
are constant while spiralling and J tends to zero on the ground (Fig. 4). The hover reading keeps
its own test: plain and iterated NMPC then track alike at N = 3.

The closed loops are those of the figures (``figures.closed_loop``, cached per process and shared
with ``tests/test_figures.py`` and ``tests/test_tube_containment.py``): Sec. 5.1 with the seed-0
gusts, 400 steps; Sec. 5.2, 650 steps. Every margin below comes from the measured value in its
comment (``tools/paper_results.py`` prints them all).
"""

from __future__ import annotations

import numpy as np
import pytest

from contractive_mpc import figures
from contractive_mpc.discretization import DiscreteModel
from contractive_mpc.linearization import linearize_rollout
from contractive_mpc.models import Quadcopter
from contractive_mpc.scenarios import climb_forward_land

CLIMB = "climb_forward_land"


def _rms(result) -> float:
    return float(np.sqrt(np.mean(result.position_error**2)))


def _median_J0_over_J(result) -> float:
    return float(np.median(result.J0 / result.J))


@pytest.fixture(scope="module")
def climb_runs():
    """Sec. 5.1 at N = 3: plain NMPC (14) and the iterated robust NMPC, under both readings of (16)."""
    figures.precompute(["fig5_comparison"], fast=False)  # the iterated N = 3 and plain N = 3-20 runs
    return {(name, reading): figures.closed_loop(CLIMB, name, 3, fast=False,
                                                 **({} if reading == "paper" else {"warm_start": reading}))
            for name in ("plain", "iterated") for reading in ("paper", "hover")}


# ---------------------------------------------------------------- the mechanism, without a closed loop
def test_the_thrust_column_of_B_u_vanishes_at_rotor_speed_zero():
    # The w row of (45) has -b/m sum(Omega_i^2), so dF_w/dOmega_i = -2 b Omega_i Ts/m to first order: at
    # hover 2.3e-3 m/s per rad/s, at Omega = 0 nothing. With q = 0 the gyroscopic terms J_r q (...) vanish
    # too: a move whose linearization point is Omega = 0 has no effect at all on the LTV prediction (9).
    model = DiscreteModel(Quadcopter())
    quad = model.model
    x = np.zeros(model.nx)
    hover = linearize_rollout(model, x, quad.equilibrium_input()[None, :])
    off = linearize_rollout(model, x, np.zeros((1, model.nu)))
    b, m, omega = quad.params.b, quad.params.m, quad.hover_speed
    np.testing.assert_allclose(hover.B_u[0][5], -2 * b * omega * model.Ts / m * np.ones(4), rtol=0.02)
    assert np.max(np.abs(off.B_u[0])) == 0.0


def test_plain_nmpc_leaves_its_last_move_to_R_under_the_paper_reading():
    # With B_u = 0 on the last stage the only term of (12) that sees u_{N-1} is R (u - u_ref)^2, so the
    # optimal last move is the reference input itself, wherever the vehicle is.
    from contractive_mpc.algorithms import PlainNMPC

    scenario = climb_forward_land(seed=0)
    model = DiscreteModel(Quadcopter())
    ctrl = PlainNMPC(model, scenario.Q, scenario.R, horizon=3)
    x_ref, u_ref = scenario.reference(scenario.Ts * np.arange(4))
    x = np.array(scenario.x0, dtype=float)
    x[2] = 0.4  # 0.4 m above the reference: the first moves must act, the last cannot
    res = ctrl.solve(x, x_ref, u_ref[:3], np.zeros((3, 3)))
    assert ctrl.warm_start_reading == "paper" and not res.fallback
    np.testing.assert_allclose(res.u[-1], u_ref[2], rtol=1e-6)
    assert np.max(np.abs(res.u[0] - u_ref[0])) > 1.0  # while the first move does act (rad/s)


# ---------------------------------------------------------------- Sec. 5.1 and 5.3 under the paper's reading
def test_paper_reading_iterated_tracks_far_better_than_plain_at_N3(climb_runs):
    # Fig. 5 / Sec. 5.3: measured RMS position error 0.236 m (iterated) against 1.054 m (plain, which flies
    # about 1 m above the reference: altitude 1.04 m at touchdown); ratio 0.22.
    it, plain = climb_runs["iterated", "paper"], climb_runs["plain", "paper"]
    ratio = _rms(it) / _rms(plain)
    print(f"RMS iterated {_rms(it):.4f} m, plain {_rms(plain):.4f} m, ratio {ratio:.3f}")
    assert it.fallback_count == 0 and plain.fallback_count == 0
    assert ratio <= 0.35
    assert _rms(plain) >= 0.7


def test_paper_reading_J0_is_far_above_J(climb_runs):
    # Fig. 2(c): J0(k) a relaxed bound. Measured median J0/J 456 (iterated) and 16.7 (plain); J <= J0 at
    # every step of both (du = 0 is feasible with cost J0).
    for name, floor in (("iterated", 100.0), ("plain", 5.0)):
        r = climb_runs[name, "paper"]
        print(f"{name}: median J0/J = {_median_J0_over_J(r):.1f}")
        assert _median_J0_over_J(r) >= floor
        assert np.all(r.J <= r.J0 * (1 + 1e-6))


def test_sec53_plain_nmpc_needs_N15_to_match_the_iterated_N3(climb_runs):
    # Sec. 5.3: "we had to use the NMPC technique with a larger value of N". Measured RMS of plain NMPC
    # (paper reading) at N = 3, 5, 10, 15, 20: 1.054, 0.800, 0.384, 0.173, 0.204 m against 0.236 m for the
    # iterated N = 3; N = 15 is the smallest within 2 % (compare.equal_accuracy_ratio's rule), N = 10 is
    # 1.6 times worse.
    d = figures.fig5_comparison_data(fast=False)
    rms = dict(zip(d["plain_horizons"].tolist(), d["plain_rms"].tolist(), strict=True))
    print(f"iterated N = 3: {float(d['iterated_rms']):.4f} m; plain: {rms}")
    assert bool(d["matched"]) and int(d["matching_horizon"]) == 15
    assert rms[10] >= 1.3 * float(d["iterated_rms"])


# ---------------------------------------------------------------- the hover reading
def test_hover_reading_plain_and_iterated_track_alike_at_N3(climb_runs):
    # Measured RMS 0.2437 m (plain) against 0.2430 m (iterated), 0.3 % apart; median J0/J 1.1 for both:
    # with the last move at hover one linearization already uses every move.
    it, plain = climb_runs["iterated", "hover"], climb_runs["plain", "hover"]
    gap = abs(_rms(plain) - _rms(it)) / _rms(it)
    print(f"hover reading: RMS plain {_rms(plain):.4f} m, iterated {_rms(it):.4f} m, gap {100 * gap:.2f} %")
    assert gap <= 0.05
    assert _median_J0_over_J(it) <= 1.5 and _median_J0_over_J(plain) <= 1.5


# ---------------------------------------------------------------- Sec. 5.2 without wind (Fig. 4)
@pytest.fixture(scope="module")
def spiral():
    return figures.fig4_spiral_data(fast=False)


def test_windless_spiral_rotor_speeds_are_constant_while_spiralling(spiral):
    # Sec. 5.2: "control inputs practically vary at the beginning and at the end of the maneuver, staying
    # constant while the quadcopter is performing the spiral descent". Measured from t = 17 s to 53 s: a
    # standard deviation of at most 0.016 rad/s per rotor (range 0.094 rad/s, of 219 rad/s), against
    # 1.34 rad/s during the climb and hover before the spiral (0-15 s).
    t, u = spiral["times"], spiral["u"]
    before = t < float(spiral["spiral_window"][0]) - 2.0
    std_spiral = float(np.max(spiral["rotor_std_spiral"]))
    std_before = float(np.max(np.std(u[before], axis=0)))
    print(f"rotor speed std: spiral {std_spiral:.4f} rad/s, before {std_before:.3f} rad/s")
    assert tuple(spiral["spiral_window"]) == (17.0, 53.0)
    assert std_spiral <= 0.05
    assert float(np.max(spiral["rotor_range_spiral"])) <= 0.3
    assert std_before >= 10 * std_spiral


def test_windless_spiral_cost_is_steady_while_spiralling(spiral):
    # Sec. 5.2: "when the spiral descend is being performed, the cost is constant". Measured 5th, 50th and
    # 95th percentiles of J over 17-53 s: 0.023, 0.030, 0.058.
    p5, p50, p95 = (float(v) for v in spiral["J_percentiles_spiral"])
    print(f"J while spiralling: p5 {p5:.4f}, median {p50:.4f}, p95 {p95:.4f}")
    assert p95 <= 4.0 * p5


def test_windless_spiral_J_tends_to_zero_after_touchdown(spiral):
    # Sec. 5.2: "when the quadcopter reaches the ground, J(k) effectively tends to zero". Measured: J = 6.0
    # at touchdown (t = 55 s, the descent stops), 1.1e-3 at 60 s, 5.6e-7 at the end (65 s); the median
    # while spiralling is 0.030.
    t, J = spiral["times"], spiral["J"]
    late = t >= float(spiral["touchdown_time"]) + 5.0 - 1e-9
    p50 = float(spiral["J_percentiles_spiral"][1])
    print(f"J from 5 s after touchdown: max {J[late].max():.3g}; last {J[-1]:.3g}")
    assert J[late].max() <= 0.1 * p50
    assert J[-1] <= 1e-5
    assert np.all(np.diff(J[late]) <= 0)  # and it falls at every step
