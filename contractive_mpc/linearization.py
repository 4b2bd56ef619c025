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
from functools import cached_property

import numpy as np

from .discretization import DiscreteModel, check_finite_prediction, check_model_type, check_real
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
    check_model_type(model, DiscreteModel, "a DiscreteModel, e.g. DiscreteModel(Quadcopter())")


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

    Raises
    ------
    InvalidInputError
        ``model`` not a :class:`DiscreteModel` (also a ``TypeError``), or an array of the
        wrong shape or with NaN/inf.
    NonFinitePredictionError
        If ``F`` or its Jacobians overflow at a point of the trajectory.
    """
    _check_model(model)
    u = _input_sequence(u, model)
    n = u.shape[0]
    x = as_array("x", x, (n + 1, model.nx))
    d = np.zeros((n, model.nd)) if d is None else as_array("d", d, (n, model.nd))
    F, A, Bu, Bd = model.jacobians(x[:-1], u, d)
    check_finite_prediction(x, n, F, A, Bu, Bd)
    return Linearization(x=x, u=u, d=d, A=A, B_u=Bu, B_d=Bd, residual=F - x[1:])


def linearize_rollout(model: DiscreteModel, x0, u, d=None, *, check_inputs: bool = True) -> Linearization:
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
    check_inputs : bool, optional
        Validate ``model``, ``x0``, ``u`` and ``d``. The controllers pass False on their
        per-step path, where the state and the disturbance were checked once at the entry
        point and the inputs are their own; the prediction is checked finite either way.

    Returns
    -------
    Linearization
        With ``x`` the prediction and a residual that is exactly zero.

    Raises
    ------
    InvalidInputError
        ``model`` not a :class:`DiscreteModel` (also a ``TypeError``), or an array of the
        wrong shape or with NaN/inf.
    NonFinitePredictionError
        If the prediction or its Jacobians overflow: a state far outside the model's range
        (body rates of thousands of rad/s) diverges within the horizon. Raised here, before
        anything downstream (the terminal weight's equilibrium, the solver) meets a NaN.
    """
    if check_inputs:
        _check_model(model)
        x0 = as_array("x0", x0, (model.nx,))
        u = _input_sequence(u, model)
    n = u.shape[0]
    if d is None:
        d = np.zeros((n, model.nd))
    elif check_inputs:
        d = as_array("d", d, (n, model.nd))
    x, A, Bu, Bd = model.rollout_jacobians(x0, u, d)
    check_finite_prediction(x, n, A, Bu, Bd)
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
        _check_model(model)
        nz, nx, nu = model.nz, model.nx, model.nu
        lower = as_array("lower", lower, (nz,))
        upper = as_array("upper", upper, (nz,))
        if np.any(upper < lower):
            raise InvalidInputError("upper: expected upper >= lower element-wise")
        n_samples = positive_int("n_samples", n_samples)
        if isinstance(n_vertices, (bool, np.bool_)) or not isinstance(n_vertices, (int, np.integer)) or n_vertices < 0:
            raise InvalidInputError(f"n_vertices: expected an integer >= 0, got {n_vertices!r}")  # 2.7 is not 2
        safety = positive_float("safety", check_real("safety", safety, "a factor >= 1"))
        if safety < 1.0:
            raise InvalidInputError(f"safety: expected a factor >= 1, got {safety}")
        if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise InvalidInputError(f"seed: expected an integer >= 0, got {seed!r}")
        batch = positive_int("batch", batch)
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

    @cached_property
    def _rows(self) -> np.ndarray:
        """``M`` as an (nx, nz * nz) C-contiguous matrix: ``bound`` is one matrix product with ``vec(dz dz^T)``."""
        return np.ascontiguousarray(self.M.reshape(self.M.shape[0], -1))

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

        Notes
        -----
        Computed as ``1/2 M_rows vec(dz dz^T)``, one (nx, nz^2) matrix-vector product: 3 us
        for the quadcopter against 6 us for the equivalent ``einsum`` (same value to
        rounding, 1e-15 relative). Not validated: it is on the per-step path of the tube
        controllers.
        """
        dz = np.asarray(dz, dtype=float)
        if dz.ndim == 1:
            return 0.5 * (self._rows @ np.multiply.outer(dz, dz).ravel())
        return self.bound_many(dz.reshape(-1, dz.shape[-1])).reshape(*dz.shape[:-1], -1)

    def bound_many(self, dz) -> np.ndarray:
        """:meth:`bound` for K boxes at once.

        Parameters
        ----------
        dz : array_like, shape (K, nz)
            Non-negative half-widths, one box per row.

        Returns
        -------
        numpy.ndarray, shape (K, nx)
            Row ``k`` is ``bound(dz[k])``.
        """
        dz = np.asarray(dz, dtype=float)
        outer = (dz[:, :, None] * dz[:, None, :]).reshape(dz.shape[0], -1)  # rows vec(dz_k dz_k^T)
        return 0.5 * (outer @ self._rows.T)

    @cached_property
    def _tube_blocks(self) -> dict:
        """Blocks of ``M`` for :meth:`tube_widths`, by the number of disturbance components."""
        return {}

    def _blocks(self, nd: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The blocks of ``M`` that the outer tube needs, for ``nd`` disturbance components (computed once)."""
        blocks = self._tube_blocks.get(nd)
        if blocks is None:
            nx, nz = self.M.shape[0], self.M.shape[1]
            xs, ds = slice(0, nx), slice(nz - nd, nz)
            half_xx = np.ascontiguousarray(0.5 * self.M[:, xs, xs].reshape(nx * nx, nx))  # 1/2 M_xx, rows (j, a)
            half_cross = 0.5 * (self.M[:, xs, ds] + self.M[:, ds, xs].transpose(0, 2, 1))  # (nx_j, nx_a, nd)
            half_dd = np.ascontiguousarray(0.5 * self.M[:, ds, ds].reshape(nx, nd * nd))
            blocks = self._tube_blocks[nd] = (half_xx, np.ascontiguousarray(half_cross.reshape(nx * nx, nd)), half_dd)
        return blocks

    def tube_widths(self, A, B_d, disturbance_radius) -> np.ndarray:
        """Half-widths of the outer tube along a linearization, with no input deviation.

        The recursion of :func:`contractive_mpc.algorithms.tube.outer_tube`::

            w_{i+1} = |A_i| w_i + |B_d,i| rho_i + bound((w_i, 0, rho_i)),    w_0 = 0,

        with the bound split by blocks of ``M`` (``x`` and ``d`` rows and columns; the
        input block meets a zero deviation):
        ``bound = 1/2 w^T M_xx w + 1/2 w^T (M_xd + M_dx^T) rho + 1/2 rho^T M_dd rho``. Every
        term linear in ``w`` or free of it is formed for all stages at once; what is left per
        stage is ``G_i w + (1/2 M_xx w) w`` with ``G_i = |A_i| + cross_i``: three small
        matrix-vector products.

        Parameters
        ----------
        A : numpy.ndarray, shape (N, nx, nx)
            ``A_i`` of (11).
        B_d : numpy.ndarray, shape (N, nx, nd)
            ``B_d,i`` of (11).
        disturbance_radius : numpy.ndarray, shape (N, nd)
            ``rho_d`` at each stage (non-negative).

        Returns
        -------
        numpy.ndarray, shape (N + 1, nx)
            ``w_0 .. w_N``; equal to ``outer_tube`` to rounding (1e-15 relative, tested).
        """
        A = np.asarray(A, dtype=float)
        B_d = np.asarray(B_d, dtype=float)
        rho = np.asarray(disturbance_radius, dtype=float)
        N, nx, nd = A.shape[0], A.shape[1], B_d.shape[2]
        half_xx, half_cross, half_dd = self._blocks(nd)
        # Stage terms without w: |B_d,i| rho_i + 1/2 rho_i^T M_dd,j rho_i, all stages in two products.
        rho_outer = (rho[:, :, None] * rho[:, None, :]).reshape(N, -1)
        free = np.einsum("ijd,id->ij", np.abs(B_d), rho) + rho_outer @ half_dd.T
        G = np.abs(A) + (rho @ half_cross.T).reshape(N, nx, nx)  # the terms linear in w
        width = np.zeros((N + 1, nx))
        if N:
            width[1] = free[0]  # w_0 = 0
        for i in range(1, N):
            w = width[i]
            width[i + 1] = G[i] @ w + (half_xx @ w).reshape(nx, nx) @ w + free[i]
        return width

    def contains(self, x, u, d) -> bool:
        """Whether the points ``(x, u, d)`` (rows) lie inside the envelope.

        Parameters
        ----------
        x : array_like, shape (K, nx) or (nx,)
            States of the points.
        u : array_like, shape (K, nu) or (nu,)
            Inputs of the points.
        d : array_like, shape (K, nd) or (nd,)
            Disturbances of the points.

        Returns
        -------
        bool
            True if every point lies in the box ``[lower, upper]`` (to 1e-12).
        """
        z = np.concatenate([np.atleast_2d(x), np.atleast_2d(u), np.atleast_2d(d)], axis=1)
        return bool(np.all((z >= self.lower - 1e-12) & (z <= self.upper + 1e-12)))
