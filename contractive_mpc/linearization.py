"""The one linearization module: the LTV model (9)-(11) and the Taylor remainder (20).

Every algorithm obtains its model here; none differentiates the plant itself.

* :func:`linearize` returns the matrices of the LTV model (9) along a trajectory, the
  exact derivatives (11) of the discrete map of :mod:`contractive_mpc.discretization`,
  and the affine residual ``F(x_i, u_i, d_i) - x_{i+1}``, which is zero when the
  trajectory is a solution of ``F`` (the case of every controller here, docs/design.md,
  decision 1) and non-zero for an arbitrary reference.
* :func:`linearize_rollout` does the same along the nonlinear prediction from ``x_k``
  under an input sequence, in one call: the per-step hot path of the controllers.
* :class:`RemainderBound` bounds the second-order Taylor remainder ``R_1`` of (20).

How ``R_1`` is maximized (footnote 4 of the paper leaves it open)
------------------------------------------------------------------
For each component ``F_j`` and a deviation ``z = (dx, du, dd)`` from the linearization
point, Taylor's theorem with the Lagrange remainder gives
``R_1,j = 1/2 z^T H_j(xi) z`` for some ``xi`` on the segment. If the point and ``z`` keep
``xi`` inside a box (the *envelope*), then

    |R_1,j| <= 1/2 |z|^T M_j |z|,   M_j = sup_{envelope} |H_j|   (element-wise),

and this is maximal over ``|z| <= rho`` at ``|z| = rho``. We estimate ``M_j`` once per
model by evaluating the exact Hessians (CasADi) at random points of the envelope and at
random vertices of it, and multiplying the element-wise maximum by a safety factor: a
sampled, not an interval-arithmetic, supremum. Computing ``M`` once keeps it off the per-step path;
the tests and the tube lesson check the bound against the true remainder.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .discretization import DiscreteModel
from .errors import InvalidInputError
from .validation import as_array, positive_float, positive_int


@dataclass(frozen=True)
class Linearization:
    """The LTV model (9) along a trajectory, time-major.

    Attributes
    ----------
    x : numpy.ndarray, shape (N + 1, nx)
        Linearization states ``x^r_{k|k} .. x^r_{k+N|k}``.
    u : numpy.ndarray, shape (N, nu)
        Linearization inputs.
    d : numpy.ndarray, shape (N, nd)
        Disturbance the trajectory was computed with.
    A : numpy.ndarray, shape (N, nx, nx)
        ``A_{k+i|k} = dF/dx`` of (11).
    B_u : numpy.ndarray, shape (N, nx, nu)
        ``B_u,{k+i|k} = dF/du``.
    B_d : numpy.ndarray, shape (N, nx, nd)
        ``B_d,{k+i|k} = dF/dd``.
    residual : numpy.ndarray, shape (N, nx)
        ``F(x_i, u_i, d_i) - x_{i+1}``; the LTV model reads
        ``dx_{i+1} = A_i dx_i + B_u,i du_i + B_d,i dd_i + residual_i``.
    """

    x: np.ndarray
    u: np.ndarray
    d: np.ndarray
    A: np.ndarray
    B_u: np.ndarray
    B_d: np.ndarray
    residual: np.ndarray

    @property
    def horizon(self) -> int:
        """Number of steps N."""
        return self.u.shape[0]

    def predict(self, dx0, du, dd=None) -> np.ndarray:
        """States predicted by the LTV model (9) for given deviations.

        Parameters
        ----------
        dx0 : array_like, shape (nx,)
            Initial deviation from ``x[0]``.
        du : array_like, shape (N, nu)
            Input deviations from ``u``.
        dd : array_like, shape (N, nd), optional
            Disturbance deviations from ``d``; zero when omitted.

        Returns
        -------
        numpy.ndarray, shape (N + 1, nx)
            ``x + dx`` with ``dx`` propagated by (9).
        """
        n, nx = self.horizon, self.x.shape[1]
        dx = np.empty((n + 1, nx))
        dx[0] = as_array("dx0", dx0, (nx,))
        du = as_array("du", du, (n, self.u.shape[1]))
        dd = np.zeros_like(self.d) if dd is None else as_array("dd", dd, self.d.shape)
        for i in range(n):
            dx[i + 1] = self.A[i] @ dx[i] + self.B_u[i] @ du[i] + self.B_d[i] @ dd[i] + self.residual[i]
        return self.x + dx


def _check_model(model) -> None:
    if not isinstance(model, DiscreteModel):
        raise TypeError(f"model: expected a DiscreteModel, got {type(model).__name__}")


def _input_sequence(u, model: DiscreteModel) -> np.ndarray:
    u = as_array("u", u, (None, model.nu))
    if u.shape[0] == 0:
        raise InvalidInputError("u: expected at least one step (N >= 1), got an empty sequence")
    return u


def linearize(model: DiscreteModel, x, u, d=None) -> Linearization:
    """Linearize the discrete map along a given trajectory, eq. (9)-(11).

    Parameters
    ----------
    model : DiscreteModel
        The discrete map ``F``.
    x : array_like, shape (N + 1, nx)
        States of the trajectory.
    u : array_like, shape (N, nu)
        Inputs of the trajectory.
    d : array_like, shape (N, nd), optional
        Disturbance estimate; zero when omitted.

    Returns
    -------
    Linearization
        Exact Jacobians at ``(x[i], u[i], d[i])`` and the residual of the trajectory.
    """
    _check_model(model)
    u = _input_sequence(u, model)
    n = u.shape[0]
    x = as_array("x", x, (n + 1, model.nx))
    d = np.zeros((n, model.nd)) if d is None else as_array("d", d, (n, model.nd))
    F, A, Bu, Bd = model.jacobians(x[:-1], u, d)
    return Linearization(x=x, u=u, d=d, A=A, B_u=Bu, B_d=Bd, residual=F - x[1:])


def linearize_rollout(model: DiscreteModel, x0, u, d=None) -> Linearization:
    """Linearize along the nonlinear prediction from ``x0`` under ``u`` (Algorithm 1, Step 1-2).

    Parameters
    ----------
    model : DiscreteModel
        The discrete map ``F``.
    x0 : array_like, shape (nx,)
        Current state ``x_{k|k}``.
    u : array_like, shape (N, nu)
        Input sequence, e.g. the warm start ``u^0`` of (16).
    d : array_like, shape (N, nd), optional
        Disturbance estimate over the horizon; zero when omitted.

    Returns
    -------
    Linearization
        With ``x`` the prediction and a residual that is exactly zero.
    """
    _check_model(model)
    x0 = as_array("x0", x0, (model.nx,))
    u = _input_sequence(u, model)
    n = u.shape[0]
    d = np.zeros((n, model.nd)) if d is None else as_array("d", d, (n, model.nd))
    x, A, Bu, Bd = model.rollout_jacobians(x0, u, d)
    return Linearization(x=x, u=u, d=d, A=A, B_u=Bu, B_d=Bd, residual=np.zeros((n, model.nx)))


@dataclass(frozen=True)
class RemainderBound:
    """Element-wise bound of the Hessians of ``F`` over an envelope, for ``R_1`` of (20).

    Attributes
    ----------
    M : numpy.ndarray, shape (nx, nz, nz)
        ``M[j] >= |d^2 F_j / dz^2|`` over the envelope (sampled supremum times ``safety``).
    lower, upper : numpy.ndarray, shape (nz,)
        The envelope of ``z = (x, u, d)`` the supremum was taken over.
    safety : float
        Factor applied to the sampled maximum.
    """

    M: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    safety: float

    @classmethod
    def from_envelope(
        cls,
        model: DiscreteModel,
        lower,
        upper,
        *,
        n_samples: int = 256,
        n_vertices: int = 256,
        seed: int = 0,
        safety: float = 1.5,
        batch: int = 64,
    ) -> RemainderBound:
        """Sample the Hessians of ``F`` over a box of ``z = (x, u, d)``.

        Parameters
        ----------
        model : DiscreteModel
            The discrete map.
        lower, upper : array_like, shape (nz,)
            Box of states, inputs and disturbances the trajectories stay in.
        n_samples : int, optional
            Number of points drawn uniformly inside the box (the centre is added).
        n_vertices : int, optional
            Number of vertices of the box drawn at random (each coordinate at its lower or
            upper end). The Hessians of the quadcopter grow towards the vertices (``tan``
            and ``sec`` of the pitch, products of rates and rotor speeds), where uniform
            draws in 19 dimensions almost never go: without them the supremum is missed
            by factors of 1e3 (``tests/test_linearization.py``).
        seed : int, optional
            Seed of the draw.
        safety : float, optional
            Factor (>= 1) on the sampled element-wise maximum.
        batch : int, optional
            Points per vectorized Hessian evaluation.

        Returns
        -------
        RemainderBound
        """
        nz, nx, nu = model.nz, model.nx, model.nu
        lower = as_array("lower", lower, (nz,))
        upper = as_array("upper", upper, (nz,))
        if np.any(upper < lower):
            raise InvalidInputError("upper: expected upper >= lower element-wise")
        n_samples = positive_int("n_samples", n_samples)
        n_vertices = int(n_vertices)
        if n_vertices < 0:
            raise InvalidInputError(f"n_vertices: expected an integer >= 0, got {n_vertices}")
        safety = positive_float("safety", safety)
        if safety < 1.0:
            raise InvalidInputError(f"safety: expected a factor >= 1, got {safety}")
        rng = np.random.default_rng(seed)
        vertices = np.where(rng.random((n_vertices, nz)) < 0.5, lower, upper)
        points = np.vstack([(lower + upper) / 2, rng.uniform(lower, upper, size=(n_samples, nz)), vertices])
        M = np.zeros((nx, nz, nz))
        for start in range(0, len(points), batch):
            z = points[start : start + batch]
            if len(z) < batch:  # keep one compiled map size
                z = np.vstack([z, np.repeat(z[-1:], batch - len(z), axis=0)])
            H = model.hessians(z[:, :nx], z[:, nx : nx + nu], z[:, nx + nu :])
            M = np.maximum(M, np.abs(H).max(axis=0))
        return cls(M=safety * M, lower=lower, upper=upper, safety=safety)

    def bound(self, dz) -> np.ndarray:
        """Bound ``|R_1|`` for deviations inside a box.

        Parameters
        ----------
        dz : array_like, shape (..., nz)
            Non-negative half-widths of ``(dx, du, dd)``.

        Returns
        -------
        numpy.ndarray, shape (..., nx)
            ``1/2 dz^T M_j dz`` for each component ``j``.
        """
        dz = np.asarray(dz, dtype=float)
        return 0.5 * np.einsum("jab,...a,...b->...j", self.M, dz, dz)

    def contains(self, x, u, d) -> bool:
        """Whether the points ``(x, u, d)`` (rows) lie inside the envelope."""
        z = np.concatenate([np.atleast_2d(x), np.atleast_2d(u), np.atleast_2d(d)], axis=1)
        return bool(np.all((z >= self.lower - 1e-12) & (z <= self.upper + 1e-12)))
