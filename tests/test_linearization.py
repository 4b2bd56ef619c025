"""Claims about the LTV model (9)-(11) and the Taylor remainder bound (20) (contractive_mpc.linearization).

Tolerance convention for derivative checks: entry-wise ``|exact - fd| <= rtol * (|fd| + max|fd|)``, evaluated per
matrix (A, B_u, B_d or one Hessian block), i.e. a relative tolerance with an absolute floor equal to ``rtol`` times
the largest entry of that matrix. Central differences use the step ``h_a = 1e-5 * max(1, |z_a|)`` (rotor speeds
of about 200 rad/s get a proportionally larger step).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from conftest import OneDofForcePlant

from contractive_mpc.algorithms.tube import outer_tube, outer_tube_recursion
from contractive_mpc.discretization import DiscreteModel
from contractive_mpc.linearization import Linearization, RemainderBound, linearize, linearize_rollout
from contractive_mpc.models import Pendulum, Quadcopter

TS = 0.1
NX, NU, ND = 12, 4, 3
NZ = NX + NU + ND


@pytest.fixture(scope="module")
def quad() -> Quadcopter:
    return Quadcopter()


@pytest.fixture(scope="module")
def dm(quad) -> DiscreteModel:
    return DiscreteModel(quad, Ts=TS)


@pytest.fixture(scope="module")
def pend_dm() -> DiscreteModel:
    return DiscreteModel(Pendulum(), Ts=TS)


def _quad_envelope(quad: Quadcopter) -> tuple[np.ndarray, np.ndarray]:
    """The box of z = (x, u, d): Quadcopter.state_envelope, the input bounds U, wind +-1 N (Fig. 1)."""
    lo, hi = quad.state_envelope
    return np.r_[lo, quad.input_lower, -np.ones(ND)], np.r_[hi, quad.input_upper, np.ones(ND)]


def _pend_envelope(pend: Pendulum) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = pend.state_envelope
    return np.r_[lo, pend.input_lower, -1.0], np.r_[hi, pend.input_upper, 1.0]


@pytest.fixture(scope="module")
def quad_bound(dm, quad) -> RemainderBound:
    return RemainderBound.from_envelope(dm, *_quad_envelope(quad))


@pytest.fixture(scope="module")
def pend_bound(pend_dm) -> RemainderBound:
    return RemainderBound.from_envelope(pend_dm, *_pend_envelope(pend_dm.model))


def _flight_points(quad: Quadcopter, n: int, seed: int) -> np.ndarray:
    """Random z = (x, u, d) across the flight envelope: positions +-10 m, velocities +-3 m/s, roll/pitch +-0.5,
    any yaw, rates +-2 rad/s, rotors within U, wind +-1 N."""
    rng = np.random.default_rng(seed)
    lo = np.r_[[-10.0] * 3, [-3.0] * 3, -0.5, -0.5, -np.pi, [-2.0] * 3, quad.input_lower, [-1.0] * 3]
    hi = np.r_[[10.0] * 3, [3.0] * 3, 0.5, 0.5, np.pi, [2.0] * 3, quad.input_upper, [1.0] * 3]
    return rng.uniform(lo, hi, size=(n, NZ))


def _split(z: np.ndarray, nx: int = NX, nu: int = NU):
    return z[..., :nx], z[..., nx : nx + nu], z[..., nx + nu :]


def _assert_close_scaled(actual, desired, rtol, what):
    desired = np.asarray(desired)
    floor = rtol * np.abs(desired).max()
    err = np.abs(actual - desired) - rtol * np.abs(desired) - floor
    assert np.all(err <= 0), f"{what}: max excess {err.max():.3g} over rtol {rtol} (matrix scale {floor / rtol:.3g})"


def _fd_jacobian(dm: DiscreteModel, z: np.ndarray) -> np.ndarray:
    """Central differences of F at z by 2 * nz calls of DiscreteModel.step, shape (nx, nz)."""
    nx, nu = dm.nx, dm.nu
    J = np.empty((nx, dm.nz))
    for a in range(dm.nz):
        h = 1e-5 * max(1.0, abs(z[a]))
        zp, zm = z.copy(), z.copy()
        zp[a] += h
        zm[a] -= h
        J[:, a] = (dm.step(*_split(zp, nx, nu)) - dm.step(*_split(zm, nx, nu))) / (2 * h)
    return J


# --- Jacobians (11) ---------------------------------------------------------------------------


def test_jacobians_of_F_match_central_differences_across_the_flight_envelope(dm, quad):
    """A = dF/dx, B_u = dF/du, B_d = dF/dd (11) of the RK4 map equal its central differences (1e-6, see module
    docstring) at 20 random points of the flight envelope, and F itself equals DiscreteModel.step."""
    z = _flight_points(quad, 20, seed=0)
    F, A, Bu, Bd = dm.jacobians(*_split(z))
    for k in range(len(z)):
        np.testing.assert_allclose(F[k], dm.step(*_split(z[k])), rtol=1e-13, atol=1e-13)
        J = _fd_jacobian(dm, z[k])
        _assert_close_scaled(A[k], J[:, :NX], 1e-6, f"A at point {k}")
        _assert_close_scaled(Bu[k], J[:, NX : NX + NU], 1e-6, f"B_u at point {k}")
        _assert_close_scaled(Bd[k], J[:, NX + NU :], 1e-6, f"B_d at point {k}")


def test_linearize_returns_the_same_jacobians_as_discrete_model(dm, quad):
    """linearize (9)-(11) evaluates A_i, B_u,i, B_d,i at (x_i, u_i, d_i), i = 0..N-1 (not at x_{i+1})."""
    z = _flight_points(quad, 6, seed=1)
    x = z[:, :NX]
    u, d = z[:5, NX : NX + NU], z[:5, NX + NU :]
    lin = linearize(dm, x, u, d)
    F, A, Bu, Bd = dm.jacobians(x[:-1], u, d)
    np.testing.assert_array_equal(lin.A, A)
    np.testing.assert_array_equal(lin.B_u, Bu)
    np.testing.assert_array_equal(lin.B_d, Bd)
    assert lin.horizon == 5
    assert lin.A.shape == (5, NX, NX) and lin.B_u.shape == (5, NX, NU) and lin.B_d.shape == (5, NX, ND)


def test_pendulum_jacobians_match_central_differences(pend_dm):
    rng = np.random.default_rng(2)
    z = rng.uniform([-np.pi, -10, -5, -1], [np.pi, 10, 5, 1], size=(20, 4))
    _, A, Bu, Bd = pend_dm.jacobians(z[:, :2], z[:, 2:3], z[:, 3:])
    for k in range(20):
        J = _fd_jacobian(pend_dm, z[k])
        _assert_close_scaled(np.hstack([A[k], Bu[k], Bd[k]]), J, 1e-6, f"pendulum Jacobian at point {k}")


# --- trajectories and residuals ---------------------------------------------------------------


def _random_inputs(quad, n, seed):
    rng = np.random.default_rng(seed)
    u = quad.hover_speed * (1 + 0.05 * rng.standard_normal((n, NU)))
    d = rng.uniform(-1, 1, size=(n, ND))
    return u, d


def test_linearize_rollout_trajectory_is_the_rollout_and_its_residual_is_zero(dm, quad):
    """Algorithm 1, Step 1-2: the prediction of linearize_rollout is DiscreteModel.rollout, the residual is 0, and
    the matrices equal those of linearize along the same trajectory."""
    x0 = _flight_points(quad, 1, seed=3)[0, :NX]
    for n in (1, 3, 10):
        u, d = _random_inputs(quad, n, seed=n)
        lin = linearize_rollout(dm, x0, u, d)
        np.testing.assert_allclose(lin.x, dm.rollout(x0, u, d), rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(lin.residual, np.zeros((n, NX)))
        ref = linearize(dm, lin.x, u, d)
        np.testing.assert_allclose(ref.residual, 0.0, atol=1e-11)
        for name in ("A", "B_u", "B_d"):
            np.testing.assert_allclose(getattr(lin, name), getattr(ref, name), rtol=1e-11, atol=1e-13)


def test_linearize_on_a_non_solution_trajectory_reports_its_residual(dm, quad):
    """For an arbitrary trajectory the affine term of the LTV model is F(x_i, u_i, d_i) - x_{i+1}."""
    z = _flight_points(quad, 5, seed=4)
    x = z[:, :NX]
    u, d = z[:4, NX : NX + NU], z[:4, NX + NU :]
    lin = linearize(dm, x, u, d)
    expected = np.array([dm.step(x[i], u[i], d[i]) - x[i + 1] for i in range(4)])
    np.testing.assert_allclose(lin.residual, expected, rtol=1e-12, atol=1e-12)
    assert np.abs(lin.residual).max() > 1.0


def test_linearize_without_disturbance_means_zero_wind(dm, quad):
    u, _ = _random_inputs(quad, 3, seed=5)
    x = dm.rollout(np.zeros(NX), u)
    lin = linearize(dm, x, u)
    np.testing.assert_array_equal(lin.d, np.zeros((3, ND)))
    np.testing.assert_allclose(lin.residual, 0.0, atol=1e-12)


def test_predict_with_zero_deviations_reproduces_the_rollout(dm, quad):
    """(9) with dx0 = 0, du = 0, dd = 0 and zero residual leaves the trajectory unchanged."""
    u, d = _random_inputs(quad, 4, seed=6)
    lin = linearize_rollout(dm, np.zeros(NX), u, d)
    np.testing.assert_array_equal(lin.predict(np.zeros(NX), np.zeros((4, NU))), lin.x)
    np.testing.assert_array_equal(lin.predict(np.zeros(NX), np.zeros((4, NU)), np.zeros((4, ND))), lin.x)


def test_predict_with_zero_deviations_on_a_non_solution_trajectory_propagates_the_residual(dm, quad):
    """dx_{i+1} = A_i dx_i + residual_i: the first predicted state is exactly F(x_0, u_0, d_0), and the prediction
    is the residual propagated through the A_i."""
    z = _flight_points(quad, 4, seed=7)
    x = z[:, :NX]
    u, d = z[:3, NX : NX + NU], z[:3, NX + NU :]
    lin = linearize(dm, x, u, d)
    pred = lin.predict(np.zeros(NX), np.zeros((3, NU)))
    np.testing.assert_array_equal(pred[0], x[0])
    np.testing.assert_allclose(pred[1], dm.step(x[0], u[0], d[0]), rtol=1e-12, atol=1e-12)
    dx = np.zeros(NX)
    for i in range(3):
        dx = lin.A[i] @ dx + lin.residual[i]
        np.testing.assert_allclose(pred[i + 1], x[i + 1] + dx, rtol=1e-12, atol=1e-12)


def test_predict_error_against_the_nonlinear_rollout_is_second_order(dm, quad):
    """(20): the LTV prediction differs from F by R_1 = O(|deviation|^2): halving the deviations divides the
    error by about 4."""
    u, d = _random_inputs(quad, 5, seed=8)
    x0 = np.zeros(NX)
    x0[3:6] = [1.0, -0.5, 0.3]
    lin = linearize_rollout(dm, x0, u, d)
    rng = np.random.default_rng(9)
    dx0 = rng.standard_normal(NX) * np.r_[[0.1] * 6, [0.05] * 3, [0.1] * 3]
    du = rng.standard_normal((5, NU)) * 5.0
    dd = rng.standard_normal((5, ND)) * 0.2
    errors = []
    for s in (1.0, 0.5, 0.25):
        pred = lin.predict(s * dx0, s * du, s * dd)
        true = dm.rollout(x0 + s * dx0, u + s * du, d + s * dd)
        errors.append(np.abs(pred - true).max())
    assert errors[0] > 0
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.1)
    assert errors[1] / errors[2] == pytest.approx(4.0, rel=0.05)


def test_linearization_is_a_frozen_record(dm, quad):
    u, d = _random_inputs(quad, 2, seed=10)
    lin = linearize_rollout(dm, np.zeros(NX), u, d)
    assert isinstance(lin, Linearization)
    with pytest.raises(AttributeError):
        lin.A = None


# --- Hessians ---------------------------------------------------------------------------------


def test_hessians_of_F_match_finite_differences_of_the_jacobians(dm, quad):
    """H[k, j, a, b] = d^2 F_j / dz_a dz_b equals the central difference of the exact Jacobian dF_j/dz_a along z_b
    (1e-5, module convention, per Hessian H[k, j]), at 10 random flight points; and H[k, j] is symmetric."""
    z = _flight_points(quad, 10, seed=11)
    H = dm.hessians(*_split(z))
    assert H.shape == (10, NX, NZ, NZ)
    np.testing.assert_allclose(H, H.transpose(0, 1, 3, 2), rtol=1e-9, atol=1e-12)
    steps = 1e-5 * np.maximum(1.0, np.abs(z))  # (10, nz)
    plus = np.repeat(z[:, None, :], NZ, axis=1) + np.eye(NZ) * steps[:, None, :]
    minus = np.repeat(z[:, None, :], NZ, axis=1) - np.eye(NZ) * steps[:, None, :]
    pts = np.concatenate([plus.reshape(-1, NZ), minus.reshape(-1, NZ)])
    _, A, Bu, Bd = dm.jacobians(*_split(pts))
    J = np.concatenate([A, Bu, Bd], axis=2)  # (2 * 10 * nz, nx, nz)
    Jp, Jm = J[: 10 * NZ].reshape(10, NZ, NX, NZ), J[10 * NZ :].reshape(10, NZ, NX, NZ)
    # fd[k, b, j, a] = d/dz_b of dF_j/dz_a  ->  H[k, j, a, b]
    fd = ((Jp - Jm) / (2 * steps[:, :, None, None])).transpose(0, 2, 3, 1)
    for k in range(10):
        for j in range(NX):
            _assert_close_scaled(H[k, j], fd[k, j], 1e-5, f"Hessian of F_{j} at point {k}")


# --- remainder bound (20) ---------------------------------------------------------------------


QUAD_RHO = np.r_[np.full(NX, 0.05), np.full(NU, 10.0), np.full(ND, 0.5)]  # 0.05 per state, 10 rad/s, 0.5 N
PEND_RHO = np.array([0.2, 1.0, 1.0, 0.5])


def _deviations(rng, n_draws, rho):
    """|dz| <= rho: half uniform in the box, half at its corners (where 1/2 |dz|^T M |dz| is largest)."""
    dz = rng.uniform(-1, 1, size=(n_draws, rho.size)) * rho
    dz[::2] = rng.choice([-1.0, 1.0], size=dz[::2].shape) * rho
    return dz


def _remainder(dm, bound, zbar, dz):
    """|F(zbar + dz) - F(zbar) - A dx - B_u du - B_d dd|, the R_1 of (20), after checking that both the
    linearization points and the perturbed points lie in the envelope of the bound."""
    nx, nu = dm.nx, dm.nu
    assert bound.contains(*_split(zbar, nx, nu)) and bound.contains(*_split(zbar + dz, nx, nu))
    F0, A, Bu, Bd = dm.jacobians(*_split(zbar, nx, nu))
    F1, _, _, _ = dm.jacobians(*_split(zbar + dz, nx, nu))
    dx, du, dd = _split(dz, nx, nu)
    lin = F0 + np.einsum("kij,kj->ki", A, dx) + np.einsum("kij,kj->ki", Bu, du) + np.einsum("kij,kj->ki", Bd, dd)
    return np.abs(F1 - lin)


def test_remainder_bound_bounds_the_quadcopter_linearization_error_with_rotors_near_hover(dm, quad, quad_bound):
    """(20): |R_1,j| <= 1/2 |dz|^T M_j |dz| <= bound(rho)_j for 600 draws: states uniform in the state envelope
    shrunk by rho, rotors within +-25 % of hover, wind in [-0.5, 0.5] N, |dz| <= rho. (20000 draws and three
    other seeds give the same worst ratio, 0.37; the whole of U is the xfail test below.)"""
    lower, upper = _quad_envelope(quad)
    rng = np.random.default_rng(12)
    zbar = rng.uniform(lower + QUAD_RHO, upper - QUAD_RHO, size=(600, NZ))
    zbar[:, NX : NX + NU] = rng.uniform(0.75, 1.25, size=(600, NU)) * quad.hover_speed
    dz = _deviations(rng, 600, QUAD_RHO)
    err = _remainder(dm, quad_bound, zbar, dz)
    b_rho = quad_bound.bound(QUAD_RHO)
    ratio = err / b_rho
    print(f"\nquadcopter near hover: worst |R_1| / bound(rho) = {ratio.max():.3f}, per component "
          f"{np.round(ratio.max(0), 3)}")
    assert np.all(err <= b_rho), f"worst ratio {ratio.max():.3f}"
    assert np.all(err <= quad_bound.bound(np.abs(dz)) + 1e-15)  # the per-draw bound holds too
    assert ratio.max() > 0.05  # and is not vacuous


def test_remainder_bound_bounds_the_quadcopter_linearization_error_over_the_whole_envelope(dm, quad, quad_bound):
    """(20) over the envelope the bound was built on (state_envelope x U x wind +-1 N, shrunk by rho): 1000
    uniform linearization points and 500 at vertices of the shrunken box (positions uniform)."""
    lower, upper = _quad_envelope(quad)
    rng = np.random.default_rng(21)
    lo, hi = lower + QUAD_RHO, upper - QUAD_RHO
    uniform = rng.uniform(lo, hi, size=(1000, NZ))
    vertices = np.where(rng.random((500, NZ)) < 0.5, lo, hi)
    vertices[:, :3] = rng.uniform(-10, 10, size=(500, 3))
    zbar = np.vstack([uniform, vertices])
    dz = _deviations(rng, len(zbar), QUAD_RHO)
    err = _remainder(dm, quad_bound, zbar, dz)
    b_rho = quad_bound.bound(QUAD_RHO)
    print(f"\nquadcopter whole envelope: worst |R_1| / bound(rho) = {np.max(err / b_rho):.3g} (uniform "
          f"{np.max(err[:1000] / b_rho):.3g}, vertices {np.max(err[1000:] / b_rho):.3g})")
    assert np.all(err <= b_rho), f"worst ratio {np.max(err / b_rho):.3g}"


def test_remainder_bound_bounds_the_pendulum_linearization_error_over_its_envelope(pend_dm, pend_bound):
    """(20) for the pendulum, 500 draws uniform over its whole envelope (|theta| <= pi, |omega| <= 10, |tau| <= 5,
    |tau_d| <= 1) shrunk by rho = (0.2, 1, 1, 0.5); 4 dimensions are sampled densely (worst ratio 0.67 also
    at 20000 draws)."""
    lower, upper = _pend_envelope(pend_dm.model)
    rng = np.random.default_rng(13)
    zbar = rng.uniform(lower + PEND_RHO, upper - PEND_RHO, size=(500, 4))
    dz = _deviations(rng, 500, PEND_RHO)
    err = _remainder(pend_dm, pend_bound, zbar, dz)
    b_rho = pend_bound.bound(PEND_RHO)
    print(f"\npendulum: worst |R_1| / bound(rho) = {np.max(err / b_rho):.3f}")
    assert np.all(err <= b_rho), f"worst ratio {np.max(err / b_rho):.3f}"
    assert np.all(err <= pend_bound.bound(np.abs(dz)) + 1e-15)


def test_remainder_bound_is_quadratic_in_the_box_size(quad_bound, pend_bound):
    """bound(rho) = 1/2 rho^T M_j rho, so bound(2 rho) = 4 bound(rho) and bound(0) = 0."""
    rho = QUAD_RHO
    np.testing.assert_allclose(quad_bound.bound(2 * rho), 4 * quad_bound.bound(rho), rtol=1e-14)
    np.testing.assert_array_equal(quad_bound.bound(np.zeros(NZ)), np.zeros(NX))
    r = np.array([0.2, 1.0, 1.0, 0.5])
    np.testing.assert_allclose(pend_bound.bound(2 * r), 4 * pend_bound.bound(r), rtol=1e-14)
    # batched: one bound per row
    np.testing.assert_allclose(quad_bound.bound(np.stack([rho, 2 * rho])), [quad_bound.bound(rho),
                                                                            quad_bound.bound(2 * rho)], rtol=1e-14)


class _LinearOscillator(OneDofForcePlant):
    """A linear plant: xdot = [v, -x - 0.1 v + u + d]. RK4 of a linear system is linear in (x, u, d)."""

    def dynamics(self, x, u, d):
        return ca.vertcat(x[1], -x[0] - 0.1 * x[1] + u[0] + d[0])

    @property
    def state_envelope(self):
        return np.array([-1.0, -1.0]), np.array([1.0, 1.0])


def test_remainder_bound_of_a_linear_model_is_zero():
    """A linear F has R_1 = 0 in (20): every Hessian vanishes, so M = 0 and bound(rho) = 0 for any rho."""
    lin_dm = DiscreteModel(_LinearOscillator(), Ts=TS)
    b = RemainderBound.from_envelope(lin_dm, -np.ones(4), np.ones(4), n_samples=16)
    np.testing.assert_array_equal(b.M, np.zeros((2, 4, 4)))
    np.testing.assert_array_equal(b.bound(np.full(4, 3.0)), np.zeros(2))


def test_remainder_bound_matrix_is_safety_times_the_sampled_hessian_maximum(dm, quad):
    lower, upper = _quad_envelope(quad)
    b1 = RemainderBound.from_envelope(dm, lower, upper, n_samples=64, safety=1.0, seed=4)
    b2 = RemainderBound.from_envelope(dm, lower, upper, n_samples=64, safety=2.0, seed=4)
    np.testing.assert_allclose(b2.M, 2 * b1.M, rtol=1e-14)
    assert b1.M.shape == (NX, NZ, NZ)
    assert np.all(b1.M >= 0)
    H = dm.hessians(*_split(np.tile((lower + upper) / 2, (1, 1))))[0]
    assert np.all(b1.M >= np.abs(H) - 1e-12)  # the box centre is one of the samples


def test_remainder_bound_contains_points_of_its_envelope_only(quad, quad_bound):
    lower, upper = _quad_envelope(quad)
    x, u, d = _split((lower + upper) / 2)
    assert quad_bound.contains(x, u, d)  # 1-D arguments: one point
    assert quad_bound.contains(*_split(np.stack([lower, upper])))  # corners are inside (closed box)
    pts = _flight_points(quad, 30, seed=14)
    assert quad_bound.contains(*_split(pts))
    for a in (6, 12, 18):  # roll, rotor 0, vertical wind
        out = (lower + upper) / 2
        out[a] = upper[a] + 1e-6
        assert not quad_bound.contains(*_split(out))
        out[a] = lower[a] - 1e-6
        assert not quad_bound.contains(*_split(out))
    both = np.stack([(lower + upper) / 2, upper + 1.0])
    assert not quad_bound.contains(*_split(both))  # one row outside is enough


# --- the fast remainder bound and the outer tube (per-step path of the tube controllers) ------------------


def _einsum_bound(M, dz):
    """The definition, 1/2 dz^T M_j dz, as the package computed it before."""
    return 0.5 * np.einsum("jab,...a,...b->...j", M, dz, dz)


def test_bound_and_bound_many_equal_the_quadratic_form(quad_bound):
    rng = np.random.default_rng(30)
    dz = np.abs(rng.standard_normal((40, NZ))) * QUAD_RHO
    ref = _einsum_bound(quad_bound.M, dz)
    np.testing.assert_allclose(quad_bound.bound_many(dz), ref, rtol=1e-13, atol=0)
    np.testing.assert_allclose(quad_bound.bound(dz), ref, rtol=1e-13, atol=0)
    np.testing.assert_allclose(quad_bound.bound(dz.reshape(4, 10, NZ)), ref.reshape(4, 10, NX), rtol=1e-13, atol=0)
    for k in range(0, 40, 7):
        np.testing.assert_allclose(quad_bound.bound(dz[k]), ref[k], rtol=1e-13, atol=0)


@pytest.mark.parametrize("n", [1, 3, 10])
def test_tube_widths_equal_the_stage_by_stage_recursion(dm, quad, quad_bound, n):
    """RemainderBound.tube_widths (blocks of M, stage terms batched; tube.outer_tube) equals the readable loop
    tube.outer_tube_recursion, w_{i+1} = |A_i| w_i + |B_d,i| rho_i + bound((w_i, 0, rho_i)), to 1e-13, at
    disturbance radii that differ by stage."""
    u, d = _random_inputs(quad, n, seed=31 + n)
    x0 = np.zeros(NX)
    x0[3:6], x0[9:12] = [1.0, -0.5, 0.2], [0.2, -0.1, 0.3]
    lin = linearize_rollout(dm, x0, u, d)
    rho = 1.0 + np.abs(lin.d)
    ref = outer_tube_recursion(lin, quad_bound, rho)
    np.testing.assert_allclose(quad_bound.tube_widths(lin.A, lin.B_d, rho), ref, rtol=1e-13, atol=0)
    np.testing.assert_allclose(outer_tube(lin, quad_bound, rho), ref, rtol=1e-13, atol=0)
    assert ref[-1].min() >= 0 and ref[-1].max() > 0.01  # a tube, not zeros


def test_the_recursion_is_the_definition_of_the_bound_stage_by_stage(dm, quad, quad_bound):
    """outer_tube_recursion adds, at each stage, the remainder bound 1/2 dz^T M_j dz at dz = (w_i, 0, rho_i)."""
    u, d = _random_inputs(quad, 4, seed=41)
    x0 = np.zeros(NX)
    x0[3:6] = [0.8, 0.3, -0.4]
    lin = linearize_rollout(dm, x0, u, d)
    rho = 1.0 + np.abs(lin.d)
    w = outer_tube_recursion(lin, quad_bound, rho)
    nu = lin.B_u.shape[2]
    for i in range(lin.A.shape[0]):
        r = _einsum_bound(quad_bound.M, np.concatenate([w[i], np.zeros(nu), rho[i]]))
        np.testing.assert_allclose(w[i + 1], np.abs(lin.A[i]) @ w[i] + np.abs(lin.B_d[i]) @ rho[i] + r, rtol=1e-13)


def test_tube_widths_of_the_pendulum_with_an_asymmetric_bound(pend_dm, pend_bound):
    """The cross term takes M_xd and M_dx separately: a bound matrix that is not symmetric gives the recursion too."""
    rng = np.random.default_rng(32)
    M = pend_bound.M + np.abs(rng.standard_normal(pend_bound.M.shape))  # not symmetric in (a, b)
    bound = RemainderBound(M=M, lower=pend_bound.lower, upper=pend_bound.upper, safety=1.0)
    lin = linearize_rollout(pend_dm, np.array([0.3, -0.2]), rng.uniform(-2, 2, (6, 1)), rng.uniform(-0.5, 0.5, (6, 1)))
    rho = np.full((6, 1), 0.4)
    np.testing.assert_allclose(bound.tube_widths(lin.A, lin.B_d, rho), outer_tube_recursion(lin, bound, rho),
                               rtol=1e-13, atol=0)


# --- argument checks and typed errors (issue 14) ----------------------------------------------------------


def test_discrete_model_refuses_a_string_for_the_model_with_invalid_input_error_naming_model():
    from contractive_mpc.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match=r"^model: expected a contractive_mpc Model.*got str 'quad'"):
        DiscreteModel("quad")
    with pytest.raises(TypeError):  # a wrong type is also a TypeError
        DiscreteModel("quad")


def test_linearize_rollout_and_linearize_refuse_a_string_for_the_model(quad):
    from contractive_mpc.errors import InvalidInputError

    u = quad.equilibrium_input()[None]
    with pytest.raises(InvalidInputError, match=r"^model: expected a DiscreteModel.*got str 'm'"):
        linearize_rollout("m", np.zeros(NX), u)
    with pytest.raises(InvalidInputError, match=r"^model: expected a DiscreteModel"):
        linearize("m", np.zeros((2, NX)), u)
    with pytest.raises(InvalidInputError, match=r"^model: expected a DiscreteModel"):
        RemainderBound.from_envelope("m", np.zeros(NZ), np.ones(NZ))


@pytest.mark.parametrize("Ts", ["0.1", b"0.1", True, [0.1], 0.1j])
def test_discrete_model_refuses_a_sampling_period_that_is_not_a_real_number(quad, Ts):
    """No silent coercion: "0.1" is a string, not a sampling period."""
    from contractive_mpc.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match=r"^Ts: expected a positive number of seconds, got"):
        DiscreteModel(quad, Ts=Ts)


@pytest.mark.parametrize("Ts", [1, 0.05, np.float64(0.1), np.float32(0.1), np.int64(1)])
def test_discrete_model_accepts_a_real_sampling_period_of_any_numeric_type(quad, Ts):
    assert DiscreteModel(quad, Ts=Ts, compiled=False).Ts == float(Ts)


@pytest.mark.parametrize("compiled", ["yes", "True", 1, 0, None, "AUTO"])
def test_discrete_model_refuses_an_unknown_compiled_mode(quad, compiled):
    from contractive_mpc.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match=r"^compiled: expected 'auto', True or False"):
        DiscreteModel(quad, compiled=compiled)


@pytest.mark.parametrize("kwargs, name", [(dict(n_vertices=2.5), "n_vertices"), (dict(n_vertices="8"), "n_vertices"),
                                          (dict(n_vertices=-1), "n_vertices"), (dict(safety="2"), "safety"),
                                          (dict(seed="a"), "seed"), (dict(seed=1.5), "seed"), (dict(batch=0), "batch")])
def test_remainder_bound_refuses_non_integer_counts_and_non_numeric_factors(dm, kwargs, name):
    from contractive_mpc.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match=f"^{name}: expected"):
        RemainderBound.from_envelope(dm, np.zeros(NZ), np.ones(NZ), n_samples=2, **kwargs)


@pytest.mark.parametrize("rate", [1e5, 1e10, 1e300])
def test_huge_body_rates_raise_non_finite_prediction_error_not_a_numpy_error(dm, quad, rate):
    """A state whose RK4 prediction overflows is refused with the package's typed error, naming the step."""
    from contractive_mpc.errors import NonFinitePredictionError

    x0 = np.zeros(NX)
    x0[9:12] = rate
    u = np.tile(quad.equilibrium_input(), (3, 1))
    assert not np.all(np.isfinite(dm.rollout_jacobians(x0, u, np.zeros((3, ND)))[0]))  # the raw map overflows
    with pytest.raises(NonFinitePredictionError, match=r"not finite from x\[\d\] on"):
        linearize_rollout(dm, x0, u)
    with pytest.raises(NonFinitePredictionError, match="not finite"):
        dm.rollout(x0, u)


def test_linearize_along_a_trajectory_where_f_overflows_raises_non_finite_prediction_error(dm, quad):
    from contractive_mpc.errors import NonFinitePredictionError

    x = np.zeros((2, NX))
    x[:, 9:12] = 1e300
    with pytest.raises(NonFinitePredictionError, match="not finite"):
        linearize(dm, x, quad.equilibrium_input()[None])


def test_the_rollout_jacobians_check_shapes_because_they_read_memory_directly(dm, quad):
    from contractive_mpc.errors import InvalidInputError

    u = np.tile(quad.equilibrium_input(), (3, 1))
    with pytest.raises(InvalidInputError, match=r"^d: expected shape \(3, 3\)"):
        dm.rollout_jacobians(np.zeros(NX), u, np.zeros((3, 2)))
    with pytest.raises(InvalidInputError, match=r"^x0: expected shape \(12,\)"):
        dm.rollout_jacobians(np.zeros(NX + 1), u, np.zeros((3, 3)))
    with pytest.raises(InvalidInputError, match=r"^u: expected shape"):
        dm.jacobians(np.zeros((2, NX)), u, np.zeros((3, 3)))


@pytest.mark.parametrize("controller, rate", [("plain", 1e20), ("tube", 1e20), ("ipopt", 1e5), ("ipopt", 1e20)])
def test_a_controller_given_huge_body_rates_raises_non_finite_prediction_error(dm, quad, controller, rate):
    """Issue 14: a yaw rate of 1e20 rad/s reached the terminal weight's equilibrium_near as NaN ("ValueError:
    cannot convert float NaN to integer"), and the IPOPT baseline fell back silently at 1e5; the prediction is now
    refused first, with the package's typed error."""
    from contractive_mpc import PlainNMPC, TubeRobustNMPC
    from contractive_mpc.baselines.ipopt import IpoptNMPC
    from contractive_mpc.errors import NonFinitePredictionError

    cls = {"plain": PlainNMPC, "tube": TubeRobustNMPC, "ipopt": IpoptNMPC}[controller]
    ctrl = cls(dm, np.ones(NX), np.full(NU, 1e-3), horizon=3)
    x = np.zeros(NX)
    x[9:12] = rate
    x_ref, u_ref = np.zeros((4, NX)), np.tile(quad.equilibrium_input(), (3, 1))
    with pytest.raises(NonFinitePredictionError, match="not finite"):
        ctrl.solve(x, x_ref, u_ref, np.zeros((3, ND)))
