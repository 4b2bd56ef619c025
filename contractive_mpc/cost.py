"""The quadratic cost (12) and its terminal weight (13).

``J(k) = sum_{i=0}^{N-1} [ x~_i^T Q x~_i + u~_i^T R u~_i ] + x~_N^T P x~_N`` (12), with
``x~ = x - x_ref`` and ``u~ = u - u_ref`` the deviations from the maneuver's reference
(docs/design.md, decision 1: the reference, not the linearization trajectory).

Why (13) fails for the quadcopter
---------------------------------
(13), ``P - A^T P A = Q``, has a positive definite solution for every ``Q > 0`` only if
``A`` is Schur stable (all eigenvalues strictly inside the unit circle): the solution is
``P = sum_k (A^T)^k Q A^k``, which diverges otherwise. Linearized at hover, the
quadcopter is a chain of integrators: positions integrate velocities, the attitude
integrates the body rates, and the drag terms that would damp velocities and rates are
tiny (``mu/m = 1e-5``, ``k rho A / I = 3e-4``). All 12 eigenvalues of the discrete ``A``
lie on or within 3e-5 of the unit circle, and ``scipy.linalg.solve_discrete_lyapunov``
returns entries of size 1e65. :func:`terminal_weight` therefore refuses (13) when ``A``
is not Schur stable (``method="lyapunov"``) and offers ``method="dare"``: the solution
of the discrete algebraic Riccati equation, i.e. the cost-to-go of the LQR controller
``u = K x``. It satisfies ``P - (A+BK)^T P (A+BK) = Q + K^T R K``, which is (13) written
for the closed loop that stabilizes the integrators, so it plays the role the paper gives
(13): the terminal cost approximates the infinite-horizon tail.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from .errors import IllPosedTerminalWeightError, InvalidInputError
from .linearization import linearize
from .validation import as_array, choice, nonnegative_float, weight_matrix

TERMINAL_WEIGHT_METHODS = ("lyapunov", "dare")

#: ``epsilon`` of the Riccati equation with ``Q + epsilon I`` (``method="dare"``). Chosen by a
#: sweep of 10 wind seeds (1 N) on both maneuvers with plain and iterated NMPC at N = 3, with
#: the warm start (16) read as hover: epsilon = 1 lost 4-6 of 10 flights in each of the four
#: cases (lateral divergence), 3, 10 and 30 lost none, and the RMS position error of the climb
#: fell from 0.46 m (1) to 0.29 (3), 0.23 (10), 0.19 m (30). Re-measured with the paper's
#: reading of (16), the default (lesson 2; plain NMPC, N = 3, seeds 0-9): epsilon = 1 and 3
#: lose all 10 flights, 10 none. 10 is the size of the weights (23) gives the states it does
#: weigh; the terminal cost then weighs every state at least that much.
DARE_REGULARIZATION = 10.0


def trajectory_cost(x, u, x_ref, u_ref, Q, R, P) -> float:
    """Evaluate the cost (12) along a trajectory.

    Parameters
    ----------
    x : array_like, shape (N + 1, nx)
        States ``x_{k|k} .. x_{k+N|k}``.
    u : array_like, shape (N, nu)
        Inputs ``u_{k|k} .. u_{k+N-1|k}``.
    x_ref : array_like, shape (N + 1, nx)
        Reference states.
    u_ref : array_like, shape (N, nu)
        Reference inputs.
    Q, R, P : array_like
        Stage, input and terminal weights.

    Returns
    -------
    float
        ``J = sum_i [ (x_i - xr_i)^T Q (x_i - xr_i) + (u_i - ur_i)^T R (u_i - ur_i) ]
        + (x_N - xr_N)^T P (x_N - xr_N)``.

    Notes
    -----
    Fed the warm start ``u^0`` of (16) and its prediction, this is ``J0(k)``.
    """
    u = as_array("u", u, (None, None))
    n, nu = u.shape
    x = as_array("x", x, (n + 1, None))
    nx = x.shape[1]
    ex = x - as_array("x_ref", x_ref, (n + 1, nx))
    eu = u - as_array("u_ref", u_ref, (n, nu))
    Q = weight_matrix("Q", Q, nx, definite=False)
    R = weight_matrix("R", R, nu, definite=True)
    P = weight_matrix("P", P, nx, definite=True)
    return quadratic_cost(ex, eu, Q, R, P)


def quadratic_cost(ex: np.ndarray, eu: np.ndarray, Q: np.ndarray, R: np.ndarray, P: np.ndarray) -> float:
    """(12) from the deviations ``ex`` (N + 1, nx) and ``eu`` (N, nu), without checks.

    The per-step path of the controllers; :func:`trajectory_cost` is the checked entry point.
    """
    stage = np.einsum("ij,jk,ik->", ex[:-1], Q, ex[:-1]) + np.einsum("ij,jk,ik->", eu, R, eu)
    return float(stage + ex[-1] @ P @ ex[-1])


def terminal_weight(A, B, Q, R, method: str = "dare", *, regularization: float = DARE_REGULARIZATION) -> np.ndarray:
    """Terminal weight ``P`` of the cost (12).

    Parameters
    ----------
    A : array_like, shape (nx, nx)
        State matrix of the LTV model (9) at the point of interest.
    B : array_like, shape (nx, nu)
        Input matrix ``B_u``; used by ``"dare"`` only.
    Q : array_like, shape (nx, nx)
        Stage weight (symmetric positive semidefinite).
    R : array_like, shape (nu, nu)
        Input weight (symmetric positive definite).
    method : {"lyapunov", "dare"}
        ``"lyapunov"`` solves (13) as the paper states it; it is refused when ``A`` is
        not Schur stable (see the module docstring). ``"dare"`` solves the discrete
        algebraic Riccati equation with ``Q + regularization * I``.
    regularization : float, optional
        Added to the diagonal of ``Q`` for ``"dare"``. The weights (23) put zero on
        ``v``, ``phi``, ``psi`` and ``q``; yaw is then an undamped integrator the cost
        does not see, so ``(A, Q^(1/2))`` is not detectable and the Riccati equation has
        no stabilizing solution. A tiny value (1e-6) makes it solvable but leaves yaw
        drifting, and on the Sec. 5.1 maneuver with 1 N gusts the N = 3 controllers then
        diverge. The default :data:`DARE_REGULARIZATION` (10) was chosen by a closed-loop
        sweep over wind seeds (its comment gives the numbers); 1.0, the default before,
        flies seed 0 but loses half of the seeds laterally.

    Returns
    -------
    numpy.ndarray, shape (nx, nx)
        Symmetric positive definite ``P``.

    Raises
    ------
    IllPosedTerminalWeightError
        If ``method="lyapunov"`` and ``A`` has an eigenvalue of modulus >= 1 - 1e-9,
        or if the solution found is not positive definite.
    """
    A = as_array("A", A, (None, None))
    nx = A.shape[0]
    A = as_array("A", A, (nx, nx))
    Q = weight_matrix("Q", Q, nx, definite=False)
    method = choice("method", method, TERMINAL_WEIGHT_METHODS)
    regularization = nonnegative_float("regularization", regularization)
    if method == "lyapunov":
        rho = float(np.abs(np.linalg.eigvals(A)).max())
        if rho >= 1.0 - 1e-9:
            raise IllPosedTerminalWeightError(
                f"eq. (13) P - A^T P A = Q has no positive definite solution: A has spectral radius {rho:.6f} >= 1 "
                "(at hover the quadcopter is a chain of integrators). Use method='dare'."
            )
        P = scipy.linalg.solve_discrete_lyapunov(A.T, Q)
    elif method == "dare":
        B = as_array("B", B, (nx, None))
        R = weight_matrix("R", R, B.shape[1], definite=True)
        try:
            P = scipy.linalg.solve_discrete_are(A, B, Q + regularization * np.eye(nx), R)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise IllPosedTerminalWeightError(
                f"the Riccati equation has no stabilizing solution with Q + {regularization} I: a mode the cost "
                "does not see is not damped (for (23), yaw). Use regularization > 0."
            ) from exc
    else:
        raise InvalidInputError(f"method: expected one of {TERMINAL_WEIGHT_METHODS}, got {method!r}")
    P = 0.5 * (P + P.T)
    if np.linalg.eigvalsh(P).min() <= 0:
        raise IllPosedTerminalWeightError(f"terminal weight ({method}) is not positive definite")
    return P


def weight_factor(W: np.ndarray) -> np.ndarray:
    """Return ``L`` with ``L^T L = W`` for a symmetric positive semidefinite ``W``."""
    vals, vecs = np.linalg.eigh(W)
    return np.sqrt(np.clip(vals, 0.0, None))[:, None] * vecs.T


#: At most this many exact equilibria are remembered beside the rounded keys (``TerminalWeights``).
_EXACT_KEYS = 4096


class TerminalWeights:
    """``P`` of (12) at the equilibrium nearest a predicted terminal state, with its factor.

    Sec. 5.1 computes ``P`` "at each sampling interval". Here it is the solution of
    :func:`terminal_weight` at :meth:`Model.equilibrium_near` of the predicted terminal
    state (hover at the predicted heading for the quadcopter), computed once per
    equilibrium and cached. The cache is shared by every controller of the same model,
    weights and method in the process, so a second controller does not pay again. A
    matrix fixes ``P`` instead.

    Parameters
    ----------
    model : DiscreteModel
        The discrete map (linearized at the equilibria).
    Q, R : numpy.ndarray
        Weights of (12).
    terminal : {"dare", "lyapunov"} or array_like
        Method of :func:`terminal_weight`, or a fixed matrix.
    """

    # (id(model), Q, R, method) -> {equilibrium: (P, L_P)}; the model is kept alive with it.
    _shared: dict[tuple, tuple[object, dict]] = {}

    def __init__(self, model, Q, R, terminal="dare"):
        self.model, self.Q, self.R, self.terminal = model, Q, R, terminal
        self._exact: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}  # exact equilibrium -> the weight of its key
        if not isinstance(terminal, str):
            P = weight_matrix("terminal", terminal, model.nx, definite=True)
            self._cache = {(): (P, weight_factor(P))}
            return
        if terminal not in TERMINAL_WEIGHT_METHODS:
            raise InvalidInputError(
                f"terminal: expected one of {TERMINAL_WEIGHT_METHODS} or a matrix, got {terminal!r}")
        key = (id(model), np.asarray(Q).tobytes(), np.asarray(R).tobytes(), terminal)
        entry = self._shared.get(key)
        if entry is None or entry[0] is not model:
            entry = self._shared[key] = (model, {})
        self._cache = entry[1]

    def __len__(self) -> int:
        """Number of terminal weights computed so far."""
        return len(self._cache)

    def __call__(self, x_terminal) -> tuple[np.ndarray, np.ndarray]:
        """``(P, L_P)`` for a predicted terminal state, ``L_P^T L_P = P``."""
        if not isinstance(self.terminal, str):
            return self._cache[()]
        m = self.model.model
        x_eq = m.equilibrium_near(np.asarray(x_terminal, dtype=float))
        # A lookup per pass of every step: the equilibrium's exact bytes first, then its rounded bytes (+ 0.0
        # makes -0.0 and 0.0 one key), under which the weight is computed and kept.
        exact = x_eq.tobytes()
        weights = self._exact.get(exact)
        if weights is not None:
            return weights
        key = (x_eq.round(9) + 0.0).tobytes()
        weights = self._cache.get(key)
        if weights is None:
            lin = linearize(self.model, np.tile(x_eq, (2, 1)), m.equilibrium_input()[None, :], np.zeros((1, m.nd)))
            P = terminal_weight(lin.A[0], lin.B_u[0], self.Q, self.R, method=self.terminal)
            weights = self._cache[key] = (P, weight_factor(P))
        if len(self._exact) < _EXACT_KEYS:  # bounded: a model whose equilibria vary continuously fills no memory
            self._exact[exact] = weights
        return weights
