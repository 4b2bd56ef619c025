"""Claims about the cost (12) and the terminal weight (13) (contractive_mpc.cost), and the hover linearization.

Q23, R23 are the weights of eq. (23): Q = diag(10, 1, 100, 10, 0, 10, 0, 10, 0, 10, 0, 10), R = 0.1 I_4.
"""

from __future__ import annotations

import numpy as np
import pytest

from contractive_mpc.cost import terminal_weight, trajectory_cost
from contractive_mpc.discretization import DiscreteModel
from contractive_mpc.errors import IllPosedTerminalWeightError, InvalidInputError
from contractive_mpc.linearization import linearize
from contractive_mpc.models import Pendulum, Quadcopter

Q23 = np.diag([10.0, 1, 100, 10, 0, 10, 0, 10, 0, 10, 0, 10])
R23 = 0.1 * np.eye(4)


def _hover_linearization(dm: DiscreteModel):
    m = dm.model
    x = np.tile(m.equilibrium_state(), (2, 1))
    return linearize(dm, x, m.equilibrium_input()[None, :], np.zeros((1, m.nd)))


@pytest.fixture(scope="module")
def hover_AB() -> tuple[np.ndarray, np.ndarray]:
    lin = _hover_linearization(DiscreteModel(Quadcopter(), Ts=0.1))
    return lin.A[0], lin.B_u[0]


@pytest.fixture(scope="module")
def pendulum_A() -> np.ndarray:
    return _hover_linearization(DiscreteModel(Pendulum(), Ts=0.1)).A[0]


def _random_spd(rng, n, scale=1.0):
    M = rng.standard_normal((n, n))
    return scale * (M @ M.T + n * np.eye(n))


# --- the cost (12) ----------------------------------------------------------------------------


def test_trajectory_cost_equals_a_hand_written_loop_of_eq_12():
    """J = sum_{i<N} [x~_i' Q x~_i + u~_i' R u~_i] + x~_N' P x~_N with x~ = x - x_ref, u~ = u - u_ref (12)."""
    rng = np.random.default_rng(0)
    for n, nx, nu in ((1, 2, 1), (3, 12, 4), (7, 5, 3)):
        x, xr = rng.standard_normal((n + 1, nx)), rng.standard_normal((n + 1, nx))
        u, ur = rng.standard_normal((n, nu)), rng.standard_normal((n, nu))
        Q, R, P = _random_spd(rng, nx), _random_spd(rng, nu), _random_spd(rng, nx, 3.0)
        expected = 0.0
        for i in range(n):
            ex, eu = x[i] - xr[i], u[i] - ur[i]
            expected += ex @ Q @ ex + eu @ R @ eu
        expected += (x[n] - xr[n]) @ P @ (x[n] - xr[n])
        assert trajectory_cost(x, u, xr, ur, Q, R, P) == pytest.approx(expected, rel=1e-12)


def test_trajectory_cost_with_the_paper_weights_matches_the_loop():
    rng = np.random.default_rng(1)
    x, xr = rng.standard_normal((4, 12)), np.zeros((4, 12))
    hover = Quadcopter().hover_speed
    u, ur = hover + rng.standard_normal((3, 4)), np.full((3, 4), hover)
    P = np.eye(12)
    expected = sum(x[i] @ Q23 @ x[i] + (u[i] - hover) @ R23 @ (u[i] - hover) for i in range(3)) + x[3] @ P @ x[3]
    assert trajectory_cost(x, u, xr, ur, Q23, R23, P) == pytest.approx(expected, rel=1e-12)


def test_trajectory_cost_is_zero_on_the_reference_and_positive_off_it():
    rng = np.random.default_rng(2)
    x, u = rng.standard_normal((4, 3)), rng.standard_normal((3, 2))
    Q, R, P = _random_spd(rng, 3), _random_spd(rng, 2), _random_spd(rng, 3)
    assert trajectory_cost(x, u, x, u, Q, R, P) == 0.0
    assert trajectory_cost(x + 1e-3, u, x, u, Q, R, P) > 0
    assert trajectory_cost(x, u + 1e-3, x, u, Q, R, P) > 0


def test_trajectory_cost_terminal_term_uses_P_not_Q():
    """Only the last state x~_N is weighted by P."""
    x, xr = np.zeros((3, 2)), np.zeros((3, 2))
    x[2] = [1.0, 0.0]
    u = np.zeros((2, 1))
    assert trajectory_cost(x, u, xr, u, np.eye(2), np.eye(1), 7.0 * np.eye(2)) == pytest.approx(7.0)
    x[1] = [1.0, 0.0]
    assert trajectory_cost(x, u, xr, u, np.eye(2), np.eye(1), 7.0 * np.eye(2)) == pytest.approx(8.0)


# --- hover linearization (docs/design.md, decision 2) -----------------------------------------------


def test_hover_linearization_has_all_eigenvalues_on_the_unit_circle(hover_AB):
    """At hover the discrete A is a chain of near-frictionless integrators: all 12 |lambda| within 1e-4 of 1
    (the largest gap, 3e-5, is the rate damping exp(-k rho A / I_x Ts))."""
    A, _ = hover_AB
    moduli = np.abs(np.linalg.eigvals(A))
    assert moduli.shape == (12,)
    np.testing.assert_allclose(moduli, 1.0, atol=1e-4)
    assert moduli.max() <= 1.0 + 1e-9  # damping only: nothing grows


# --- the terminal weight (13) -----------------------------------------------------------------


def test_lyapunov_terminal_weight_at_hover_is_refused_as_ill_posed(hover_AB):
    """(13) P - A'PA = Q has no positive definite solution when A is not Schur stable: refused, citing (13) and
    the spectral radius."""
    A, B = hover_AB
    with pytest.raises(IllPosedTerminalWeightError, match=r"\(13\)") as info:
        terminal_weight(A, B, Q23, R23, method="lyapunov")
    assert "spectral radius" in str(info.value)
    assert isinstance(info.value, ValueError)


def test_dare_terminal_weight_at_hover_solves_the_riccati_equation(hover_AB):
    """method="dare": P symmetric positive definite with P = A'PA - A'PB (R + B'PB)^-1 B'PA + Q + reg I (1e-6
    relative, Frobenius), and the LQR gain K = -(R + B'PB)^-1 B'PA makes A + BK Schur stable."""
    A, B = hover_AB
    for reg in (1.0, 0.1):
        P = terminal_weight(A, B, Q23, R23, method="dare", regularization=reg)
        np.testing.assert_array_equal(P, P.T)
        assert np.linalg.eigvalsh(P).min() > 0
        S = R23 + B.T @ P @ B
        rhs = A.T @ P @ A - A.T @ P @ B @ np.linalg.solve(S, B.T @ P @ A) + Q23 + reg * np.eye(12)
        assert np.linalg.norm(P - rhs) <= 1e-6 * np.linalg.norm(P)
        K = -np.linalg.solve(S, B.T @ P @ A)
        assert np.abs(np.linalg.eigvals(A + B @ K)).max() < 1.0 - 1e-6
        # (13) written for the closed loop: P - (A+BK)' P (A+BK) = Q + reg I + K'RK
        Acl = A + B @ K
        lhs = P - Acl.T @ P @ Acl
        np.testing.assert_allclose(lhs, Q23 + reg * np.eye(12) + K.T @ R23 @ K, atol=1e-6 * np.linalg.norm(P))


def test_dare_is_the_default_method(hover_AB):
    A, B = hover_AB
    np.testing.assert_array_equal(terminal_weight(A, B, Q23, R23), terminal_weight(A, B, Q23, R23, method="dare"))


def test_lyapunov_terminal_weight_of_the_damped_pendulum_solves_eq_13(pendulum_A):
    """The hanging pendulum with damping is Schur stable (|lambda| = 0.995), so (13) has the solution
    P = sum_k (A')^k Q A^k, positive definite, with P - A'PA = Q (1e-8)."""
    A = pendulum_A
    assert np.abs(np.linalg.eigvals(A)).max() < 1.0
    Q = np.diag([10.0, 1.0])
    P = terminal_weight(A, np.zeros((2, 1)), Q, np.eye(1), method="lyapunov")
    np.testing.assert_allclose(P - A.T @ P @ A, Q, atol=1e-8 * max(1.0, np.abs(P).max()))
    np.testing.assert_array_equal(P, P.T)
    assert np.linalg.eigvalsh(P).min() > 0


def test_lyapunov_terminal_weight_of_a_random_schur_matrix_solves_eq_13():
    rng = np.random.default_rng(3)
    for n in (3, 6, 12):
        M = rng.standard_normal((n, n))
        A = 0.9 * M / np.abs(np.linalg.eigvals(M)).max()
        Q = _random_spd(rng, n)
        P = terminal_weight(A, np.zeros((n, 1)), Q, np.eye(1), method="lyapunov")
        np.testing.assert_allclose(P - A.T @ P @ A, Q, atol=1e-8 * max(1.0, np.abs(P).max()))
        # it is the series sum_k (A')^k Q A^k
        series, term = np.zeros((n, n)), Q.copy()
        for _ in range(400):
            series += term
            term = A.T @ term @ A
        np.testing.assert_allclose(P, series, rtol=1e-8, atol=1e-10 * np.abs(P).max())


def test_lyapunov_refuses_a_matrix_with_spectral_radius_at_or_above_one():
    A = np.diag([0.5, 1.0])
    with pytest.raises(IllPosedTerminalWeightError, match="spectral radius"):
        terminal_weight(A, np.zeros((2, 1)), np.eye(2), np.eye(1), method="lyapunov")
    with pytest.raises(IllPosedTerminalWeightError, match="spectral radius"):
        terminal_weight(np.diag([0.5, 1.2]), np.zeros((2, 1)), np.eye(2), np.eye(1), method="lyapunov")


def test_unknown_terminal_weight_method_is_refused_naming_method(hover_AB):
    A, B = hover_AB
    with pytest.raises(InvalidInputError, match="method") as info:
        terminal_weight(A, B, Q23, R23, method="riccati")
    assert "lyapunov" in str(info.value) and "dare" in str(info.value)
