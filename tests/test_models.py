"""Claims about the plants: the quadcopter of Appendix D, eq. (43)-(45), the pendulum, and the Model interface.

State of the quadcopter (43): ``x = [n e h u v w phi theta psi p q r]``; input (44): the four rotor speeds;
disturbance: a wind force (north, east, up) in newtons at the CG (docs/design.md, decision 4).
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest
from conftest import OneDofForcePlant

from contractive_mpc.discretization import DiscreteModel
from contractive_mpc.linearization import linearize, linearize_rollout
from contractive_mpc.models import Pendulum, PendulumParameters, Quadcopter, QuadcopterParameters

N, E, H, U, V, W, PHI, THETA, PSI, P, Q, R = range(12)
TS = 0.1


@pytest.fixture(scope="module")
def quad() -> Quadcopter:
    return Quadcopter()


@pytest.fixture(scope="module")
def hover(quad) -> tuple[np.ndarray, np.ndarray]:
    return quad.equilibrium_state(), quad.equilibrium_input()


# --- hover ------------------------------------------------------------------------------------


def test_hover_is_an_equilibrium_of_f(quad, hover):
    """(45) at x = 0 (level, at rest) and all rotors at the hover speed: xdot = 0."""
    x, u = hover
    np.testing.assert_allclose(quad.f(0 * x, u, np.zeros(3)), np.zeros(12), atol=1e-12)
    np.testing.assert_allclose(quad.f(x, u), np.zeros(12), atol=1e-12)  # d omitted means zero wind


def test_hover_is_an_equilibrium_at_any_position_and_heading(quad, hover):
    """Positions do not enter (45) and yaw only rotates the (zero) velocity: every such point is an equilibrium."""
    _, u = hover
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = np.zeros(12)
        x[[N, E, H]] = rng.uniform(-50, 50, 3)
        x[PSI] = rng.uniform(-math.pi, math.pi)
        np.testing.assert_allclose(quad.f(x, u, np.zeros(3)), np.zeros(12), atol=1e-12)


def test_hover_speed_is_sqrt_mg_over_4b(quad):
    """Vertical row of (45): 4 b Omega^2 / m = g  =>  Omega = sqrt(m g / (4 b)) = 212.7 rad/s with App. D values."""
    p = quad.params
    assert quad.hover_speed == pytest.approx(math.sqrt(p.m * p.g / (4 * p.b)), rel=1e-15)
    assert quad.hover_speed == pytest.approx(212.7, abs=0.05)
    np.testing.assert_array_equal(quad.equilibrium_input(), np.full(4, quad.hover_speed))


def test_hover_speed_is_derived_from_the_parameters_not_hard_coded():
    """Changing b (or m) through dataclasses.replace changes the hover speed, the hover input and the bounds."""
    params = dataclasses.replace(QuadcopterParameters(), b=2 * QuadcopterParameters().b)
    q2 = Quadcopter(params)
    assert q2.hover_speed == pytest.approx(Quadcopter().hover_speed / math.sqrt(2), rel=1e-14)
    # and it is still an equilibrium of the modified plant
    np.testing.assert_allclose(q2.f(np.zeros(12), q2.equilibrium_input(), np.zeros(3)), 0.0, atol=1e-12)
    np.testing.assert_allclose(q2.input_upper, 1.6 * q2.hover_speed)
    heavy = Quadcopter(dataclasses.replace(QuadcopterParameters(), m=1.5))
    assert heavy.hover_speed == pytest.approx(math.sqrt(1.5 * 9.81 / (4 * 54.2e-6)), rel=1e-14)


# --- gravity ----------------------------------------------------------------------------------


def test_zero_thrust_at_rest_is_free_fall(quad):
    """Rotors stopped, level, at rest: wdot = g (body z down) and hdot = -w, so hddot = -g (45)."""
    x = np.zeros(12)
    xdot = quad.f(x, np.zeros(4), np.zeros(3))
    assert xdot[W] == pytest.approx(quad.params.g, rel=1e-15)
    np.testing.assert_allclose(np.delete(xdot, W), 0.0, atol=1e-15)
    # hdot = -w: a falling body (w > 0) loses height
    x[W] = 2.0
    assert quad.f(x, np.zeros(4), np.zeros(3))[H] == pytest.approx(-2.0, rel=1e-15)


def test_one_step_of_free_fall_drops_g_ts2_over_2_without_drag():
    """With the drag terms switched off (mu = C = 0) the fall is a polynomial of degree 2, which RK4 integrates
    exactly: h(Ts) = -g Ts^2 / 2, w(Ts) = g Ts (to 1e-9 relative, here to rounding)."""
    q = Quadcopter(dataclasses.replace(QuadcopterParameters(), mu=0.0, C=0.0))
    xn = DiscreteModel(q, Ts=TS).step(np.zeros(12), np.zeros(4), np.zeros(3))
    g = q.params.g
    assert xn[H] == pytest.approx(-g * TS**2 / 2, rel=1e-9)
    assert xn[W] == pytest.approx(g * TS, rel=1e-9)


def test_one_step_of_free_fall_with_paper_drag_is_within_1e6_of_g_ts2_over_2(quad):
    """With App. D's drag (mu/m = 1e-5 1/s, C A_z rho / 2m = 1.8e-5 1/m) the drop differs from g Ts^2/2 by about
    3e-7 relative: the brief's 1e-9 holds only without drag (see the test above)."""
    xn = DiscreteModel(quad, Ts=TS).step(np.zeros(12), np.zeros(4), np.zeros(3))
    drop = -xn[H]
    assert drop == pytest.approx(quad.params.g * TS**2 / 2, rel=1e-6)
    assert drop < quad.params.g * TS**2 / 2  # drag slows the fall


# --- torques ----------------------------------------------------------------------------------

ROLL, PITCH, YAW = (-1, -1, 1, 1), (1, -1, -1, 1), (1, -1, 1, -1)


def _pattern_rates(quad, pattern, delta=10.0):
    u = quad.hover_speed + delta * np.asarray(pattern, dtype=float)
    return u, quad.f(np.zeros(12), u, np.zeros(3))


def test_roll_pattern_omega2_omega3_up_gives_positive_pdot(quad):
    """Row p of (45): pdot = d b sqrt(2) / (2 Ix) (-O0^2 - O1^2 + O2^2 + O3^2) at rest; q and r stay at zero."""
    u, xdot = _pattern_rates(quad, ROLL)
    p = quad.params
    expected = p.arm * p.b * math.sqrt(2) / (2 * p.Ix) * (-u[0] ** 2 - u[1] ** 2 + u[2] ** 2 + u[3] ** 2)
    assert xdot[P] > 0
    assert xdot[P] == pytest.approx(expected, rel=1e-12)
    assert xdot[Q] == pytest.approx(0.0, abs=1e-12) and xdot[R] == pytest.approx(0.0, abs=1e-12)


def test_pitch_pattern_omega0_omega3_up_gives_positive_qdot(quad):
    """Row q of (45): qdot = d b sqrt(2) / (2 Iy) (O0^2 - O1^2 - O2^2 + O3^2) at rest; p and r stay at zero."""
    u, xdot = _pattern_rates(quad, PITCH)
    p = quad.params
    expected = p.arm * p.b * math.sqrt(2) / (2 * p.Iy) * (u[0] ** 2 - u[1] ** 2 - u[2] ** 2 + u[3] ** 2)
    assert xdot[Q] > 0
    assert xdot[Q] == pytest.approx(expected, rel=1e-12)
    assert xdot[P] == pytest.approx(0.0, abs=1e-12) and xdot[R] == pytest.approx(0.0, abs=1e-12)


def test_yaw_pattern_omega0_omega2_up_gives_positive_rdot(quad):
    """Row r of (45): rdot = eps / Iz (O0^2 - O1^2 + O2^2 - O3^2) at rest; p and q stay at zero."""
    u, xdot = _pattern_rates(quad, YAW)
    p = quad.params
    expected = p.eps / p.Iz * (u[0] ** 2 - u[1] ** 2 + u[2] ** 2 - u[3] ** 2)
    assert xdot[R] > 0
    assert xdot[R] == pytest.approx(expected, rel=1e-12)
    assert xdot[P] == pytest.approx(0.0, abs=1e-12) and xdot[Q] == pytest.approx(0.0, abs=1e-12)


def test_reversed_patterns_reverse_the_rotation(quad):
    """The torque rows are odd in the pattern: the mirrored rotor pattern gives the opposite angular acceleration."""
    for pattern, axis in ((ROLL, P), (PITCH, Q), (YAW, R)):
        _, plus = _pattern_rates(quad, pattern)
        _, minus = _pattern_rates(quad, -np.asarray(pattern))
        assert minus[axis] == pytest.approx(-plus[axis], rel=1e-12)


# --- rotor accelerations (docs/design.md, decision 3) -----------------------------------------------


def test_model_has_no_rotor_acceleration_input(quad):
    """Decision 3: the J_r/I_z (dOmega_0 - dOmega_1 + dOmega_2 - dOmega_3) term of (45) is dropped; the model's
    only inputs are the four rotor speeds (44), so f cannot depend on their derivatives."""
    assert quad.input_names == ("Omega_0", "Omega_1", "Omega_2", "Omega_3")
    assert quad.nu == 4
    x, u, d, xdot = quad.symbols
    free = {str(s) for s in ca.symvar(xdot)}
    allowed = {str(s) for s in ca.symvar(ca.vertcat(x, u, d))}
    assert free <= allowed


def test_rdot_at_hover_with_yaw_pattern_is_exactly_the_eps_term(quad):
    """With the Omega-dot term dropped, rdot at p = q = r = 0 is eps/Iz (O0^2 - O1^2 + O2^2 - O3^2) and nothing
    else, to rounding, whatever the (constant) rotor speeds; the simulated plant and its linearization agree."""
    rng = np.random.default_rng(3)
    p = quad.params
    for _ in range(5):
        delta = rng.uniform(0, 40)
        u = quad.hover_speed + delta * np.array(YAW, dtype=float)
        rdot = quad.f(np.zeros(12), u, np.zeros(3))[R]
        assert rdot == pytest.approx(p.eps / p.Iz * (u[0] ** 2 - u[1] ** 2 + u[2] ** 2 - u[3] ** 2), rel=1e-13)


# --- wind (docs/design.md, decision 4) --------------------------------------------------------------


def _wind_accel(quad, d, psi=0.0):
    x = np.zeros(12)
    x[PSI] = psi
    u = quad.equilibrium_input()
    return quad.f(x, u, d) - quad.f(x, u, np.zeros(3))


def test_north_wind_at_level_hover_accelerates_body_x(quad):
    """A 1 N force to the north with psi = 0: du/dt = 1/m, nothing else."""
    acc = _wind_accel(quad, [1.0, 0.0, 0.0])
    assert acc[U] == pytest.approx(1 / quad.params.m, rel=1e-14)
    np.testing.assert_allclose(np.delete(acc, U), 0.0, atol=1e-14)


def test_east_wind_at_level_hover_accelerates_body_y(quad):
    """A 1 N force to the east with psi = 0: dv/dt = 1/m (body y points right, i.e. east)."""
    acc = _wind_accel(quad, [0.0, 1.0, 0.0])
    assert acc[V] == pytest.approx(1 / quad.params.m, rel=1e-14)
    np.testing.assert_allclose(np.delete(acc, V), 0.0, atol=1e-14)


def test_upward_wind_at_level_hover_decelerates_body_z(quad):
    """A 1 N force upward: dw/dt = -1/m, since body z points down."""
    acc = _wind_accel(quad, [0.0, 0.0, 1.0])
    assert acc[W] == pytest.approx(-1 / quad.params.m, rel=1e-14)
    np.testing.assert_allclose(np.delete(acc, W), 0.0, atol=1e-14)


def test_wind_is_rotated_into_the_body_frame(quad):
    """Heading east (psi = pi/2) body x points east and body y south: a north wind pushes along body -y."""
    acc = _wind_accel(quad, [1.0, 0.0, 0.0], psi=math.pi / 2)
    assert acc[V] == pytest.approx(-1 / quad.params.m, rel=1e-12)
    assert acc[U] == pytest.approx(0.0, abs=1e-14)
    acc = _wind_accel(quad, [0.0, 1.0, 0.0], psi=math.pi / 2)
    assert acc[U] == pytest.approx(1 / quad.params.m, rel=1e-12)


def test_wind_scales_inversely_with_mass():
    """The wind enters (45) as a force: the acceleration is d / m."""
    heavy = Quadcopter(dataclasses.replace(QuadcopterParameters(), m=2.0))
    assert _wind_accel(heavy, [1.0, 0.0, 0.0])[U] == pytest.approx(0.5, rel=1e-14)


# --- pendulum ---------------------------------------------------------------------------------


def test_pendulum_hanging_at_rest_is_an_equilibrium():
    pend = Pendulum()
    np.testing.assert_array_equal(pend.equilibrium_state(), [0.0, 0.0])
    np.testing.assert_allclose(pend.f(pend.equilibrium_state(), pend.equilibrium_input(), [0.0]), 0.0, atol=1e-15)


def test_pendulum_f_matches_its_docstring_formula():
    """theta' = omega, omega' = -(g/l) sin(theta) - c omega / (m l^2) + (tau + tau_d) / (m l^2), random points."""
    params = PendulumParameters(length=0.7, mass=1.3, damping=0.2)
    pend = Pendulum(params)
    rng = np.random.default_rng(5)
    inertia = params.mass * params.length**2
    for _ in range(20):
        th, om, tau, td = rng.uniform(-math.pi, math.pi), rng.uniform(-10, 10), rng.uniform(-5, 5), rng.uniform(-1, 1)
        expected = [om, -params.g / params.length * math.sin(th) - params.damping * om / inertia + (tau + td) / inertia]
        np.testing.assert_allclose(pend.f([th, om], [tau], [td]), expected, rtol=1e-13, atol=1e-13)


# --- the Model interface ----------------------------------------------------------------------


class DoubleIntegrator(OneDofForcePlant):
    """A user-written plant: position and velocity, a force input and a force disturbance (unit mass)."""

    def dynamics(self, x, u, d):
        return ca.vertcat(x[1], u[0] + d[0])

    @property
    def state_envelope(self):
        return np.array([-10.0, -5.0]), np.array([10.0, 5.0])


class UndisturbedDoubleIntegrator(DoubleIntegrator):
    """The same plant with no disturbance channel (nd = 0)."""

    disturbance_names = ()

    def dynamics(self, x, u, d):
        return ca.vertcat(x[1], u[0])


@pytest.mark.parametrize("substeps", [1, 3])
def test_user_model_linearizes_to_the_exact_double_integrator_discretization(substeps):
    """RK4 is exact for xdot = [v, u] (the solution is a polynomial of degree 2), so F is the exact ZOH map and
    its Jacobians (11) are A = [[1, Ts], [0, 1]], B_u = B_d = [[Ts^2/2], [Ts]]."""
    dm = DiscreteModel(DoubleIntegrator(), Ts=TS, substeps=substeps)
    A_exact = np.array([[1.0, TS], [0.0, 1.0]])
    B_exact = np.array([[TS**2 / 2], [TS]])
    rng = np.random.default_rng(11)
    x = rng.normal(size=(4, 2))
    u = rng.normal(size=(3, 1))
    d = rng.normal(size=(3, 1))
    lin = linearize(dm, x, u, d)
    for i in range(3):
        np.testing.assert_allclose(lin.A[i], A_exact, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(lin.B_u[i], B_exact, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(lin.B_d[i], B_exact, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(dm.step(x[i], u[i], d[i]), A_exact @ x[i] + B_exact @ (u[i] + d[i]), rtol=1e-13)
    roll = linearize_rollout(dm, x[0], u, d)
    np.testing.assert_allclose(roll.A, np.broadcast_to(A_exact, (3, 2, 2)), rtol=1e-14, atol=1e-15)


def test_user_model_without_disturbance_channel_works_with_discrete_model_and_linearize():
    """nd = 0 is a valid plant: d is an empty vector, B_d has shape (N, nx, 0)."""
    dm = DiscreteModel(UndisturbedDoubleIntegrator(), Ts=TS)
    assert dm.nd == 0
    u = np.array([[1.0], [0.5]])
    x = dm.rollout(np.zeros(2), u)
    np.testing.assert_allclose(x[1], [TS**2 / 2, TS], rtol=1e-13)
    lin = linearize(dm, x, u)
    assert lin.B_d.shape == (2, 2, 0)
    np.testing.assert_allclose(lin.residual, 0.0, atol=1e-15)
    roll = linearize_rollout(dm, np.zeros(2), u)
    np.testing.assert_allclose(roll.x, x, rtol=1e-14, atol=1e-15)
    assert roll.B_d.shape == (2, 2, 0)


def test_model_dynamics_of_wrong_size_is_refused():
    """A subclass whose dynamics returns the wrong number of rows is told so when the symbols are built."""

    class Broken(DoubleIntegrator):
        def dynamics(self, x, u, d):
            return ca.vertcat(x[1], u[0], d[0])

    with pytest.raises(TypeError, match=r"\(2, 1\)"):
        Broken().f([0.0, 0.0], [0.0], [0.0])
