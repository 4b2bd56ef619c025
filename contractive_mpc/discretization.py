"""The one discrete map ``x+ = F(x, u, d)`` used for simulation and linearization.

docs/design.md, decision 6: a fixed-step classical Runge-Kutta (RK4) integration of the
model's ``f`` over one sampling period ``Ts``, split into ``substeps`` equal steps, with
``u`` and ``d`` held constant over the period (zero-order hold). The plant in the
simulator *is* this map, and the matrices of eq. (11) are its exact derivatives,
obtained by algorithmic differentiation of the same expression (CasADi), not by
finite differences.

Arrays are time-major: a trajectory ``x`` has shape ``(N + 1, nx)`` and ``x[i]`` is
``x_{k+i|k}``.
"""

from __future__ import annotations

from functools import cached_property

import casadi as ca
import numpy as np

from .models.base import Model
from .validation import as_array, positive_float, positive_int


class DiscreteModel:
    """RK4 discretization of a :class:`~contractive_mpc.models.base.Model`.

    Parameters
    ----------
    model : Model
        The continuous-time plant.
    Ts : float, optional
        Sampling period in seconds (the paper's 0.1 s by default).
    substeps : int, optional
        RK4 steps per sampling period.

    Notes
    -----
    CasADi builds the map and its first and second derivatives once, as expression graphs
    of the same RK4 recursion; every evaluation afterwards is a compiled virtual-machine
    call, batched over the horizon with ``Function.map``.
    """

    def __init__(self, model: Model, Ts: float = 0.1, substeps: int = 2):
        if not isinstance(model, Model):
            raise TypeError(f"model: expected a contractive_mpc Model, got {type(model).__name__}")
        self.model = model
        self.Ts = positive_float("Ts", Ts)
        self.substeps = positive_int("substeps", substeps)
        self._maps: dict[tuple[str, int], ca.Function] = {}

    @property
    def nx(self) -> int:
        return self.model.nx

    @property
    def nu(self) -> int:
        return self.model.nu

    @property
    def nd(self) -> int:
        return self.model.nd

    @property
    def nz(self) -> int:
        """Size of the stacked argument ``z = (x, u, d)``."""
        return self.nx + self.nu + self.nd

    @cached_property
    def _symbolic(self) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        x, u, d, _ = self.model.symbols
        f = ca.Function("f", [x, u, d], [self.model.symbols[3]])
        h = self.Ts / self.substeps
        xn = x
        for _ in range(self.substeps):
            k1 = f(xn, u, d)
            k2 = f(xn + h / 2 * k1, u, d)
            k3 = f(xn + h / 2 * k2, u, d)
            k4 = f(xn + h * k3, u, d)
            xn = xn + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x, u, d, xn

    @cached_property
    def _step(self) -> ca.Function:
        x, u, d, xn = self._symbolic
        return ca.Function("F", [x, u, d], [xn])

    @cached_property
    def _jacobian(self) -> ca.Function:
        x, u, d, xn = self._symbolic
        return ca.Function(
            "F_jac", [x, u, d], [xn, ca.jacobian(xn, x), ca.jacobian(xn, u), ca.jacobian(xn, d)]
        )

    @cached_property
    def _hessian(self) -> ca.Function:
        x, u, d, xn = self._symbolic
        z = ca.vertcat(x, u, d)
        jac = ca.jacobian(xn, z)  # (nx, nz)
        # Column-major vec: row a * nx + j of the result holds d/dz of J[j, a].
        return ca.Function("F_hess", [x, u, d], [ca.jacobian(ca.vec(jac), z)])

    def _mapped(self, kind: str, n: int) -> ca.Function:
        key = (kind, n)
        if key not in self._maps:
            if kind == "rollout_jac":
                # mapaccum feeds output 0 (x_{i+1}) back as input 0: one call simulates
                # the horizon and returns every Jacobian along it.
                self._maps[key] = self._jacobian.mapaccum("F_rollout_jac", n)
            else:
                base = self._jacobian if kind == "jac" else self._hessian  # build only the one asked for
                self._maps[key] = base.map(n) if n > 1 else base
        return self._maps[key]

    def step(self, x, u, d=None) -> np.ndarray:
        """One sampling period of the plant, ``x_{k+1} = F(x_k, u_k, d_k)`` (1).

        Parameters
        ----------
        x : array_like, shape (nx,)
        u : array_like, shape (nu,)
        d : array_like, shape (nd,), optional
            Disturbance held over the period; zero when omitted.

        Returns
        -------
        numpy.ndarray, shape (nx,)
        """
        x = as_array("x", x, (self.nx,))
        u = as_array("u", u, (self.nu,))
        d = np.zeros(self.nd) if d is None else as_array("d", d, (self.nd,))
        return self._step(x, u, d).full().ravel()

    def rollout(self, x0, u, d=None) -> np.ndarray:
        """Simulate ``F`` from ``x0`` under an input sequence.

        Parameters
        ----------
        x0 : array_like, shape (nx,)
        u : array_like, shape (N, nu)
        d : array_like, shape (N, nd), optional

        Returns
        -------
        numpy.ndarray, shape (N + 1, nx)
            ``x[0] = x0`` and ``x[i + 1] = F(x[i], u[i], d[i])``.
        """
        x0 = as_array("x0", x0, (self.nx,))
        u = as_array("u", u, (None, self.nu))
        n = u.shape[0]
        d = np.zeros((n, self.nd)) if d is None else as_array("d", d, (n, self.nd))
        out = np.empty((n + 1, self.nx))
        out[0] = x0
        for i in range(n):
            out[i + 1] = self._step(out[i], u[i], d[i]).full().ravel()
        return out

    def rollout_jacobians(self, x0, u, d) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Simulate ``F`` from ``x0`` and return the Jacobians along the result.

        Parameters
        ----------
        x0 : numpy.ndarray, shape (nx,)
        u : numpy.ndarray, shape (N, nu)
        d : numpy.ndarray, shape (N, nd)

        Returns
        -------
        x : numpy.ndarray, shape (N + 1, nx)
            The nonlinear prediction, ``x[0] = x0``.
        A, B_u, B_d : numpy.ndarray
            Shapes (N, nx, nx), (N, nx, nu), (N, nx, nd): eq. (11) at ``(x[i], u[i], d[i])``.

        Notes
        -----
        Inputs are not validated here: this is the per-step hot path of every controller,
        whose public entry points validate once.
        """
        n = u.shape[0]
        X, A, Bu, Bd = self._mapped("rollout_jac", n)(x0, u.T, d.T)
        x = np.empty((n + 1, self.nx))
        x[0] = x0
        x[1:] = X.full().T
        return (x, *self._unstack(n, A, Bu, Bd))

    def jacobians(self, x, u, d) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``F`` and its exact Jacobians at a batch of points, eq. (11).

        Parameters
        ----------
        x : array_like, shape (N, nx)
        u : array_like, shape (N, nu)
        d : array_like, shape (N, nd)

        Returns
        -------
        F : numpy.ndarray, shape (N, nx)
        A : numpy.ndarray, shape (N, nx, nx)
            ``dF/dx`` at each point.
        B_u : numpy.ndarray, shape (N, nx, nu)
        B_d : numpy.ndarray, shape (N, nx, nd)
        """
        x, u, d = (np.asarray(a, dtype=float) for a in (x, u, d))
        n = x.shape[0]
        Fv, A, Bu, Bd = self._mapped("jac", n)(x.T, u.T, d.T)
        return (Fv.full().T.reshape(n, self.nx), *self._unstack(n, A, Bu, Bd))

    def _unstack(self, n: int, A, Bu, Bd) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(N, nx, ·) arrays from CasADi's horizontal stack of n Jacobians, (nx, n * ncols)."""
        nx = self.nx
        return tuple(M.full().reshape(nx, n, cols).transpose(1, 0, 2) if cols else np.zeros((n, nx, 0))
                     for M, cols in ((A, nx), (Bu, self.nu), (Bd, self.nd)))

    def hessians(self, x, u, d) -> np.ndarray:
        """Second derivatives of every component of ``F`` w.r.t. ``z = (x, u, d)``.

        Parameters
        ----------
        x : array_like, shape (K, nx)
        u : array_like, shape (K, nu)
        d : array_like, shape (K, nd)

        Returns
        -------
        numpy.ndarray, shape (K, nx, nz, nz)
            ``H[k, j]`` is the Hessian of ``F_j`` at point ``k``.
        """
        n = x.shape[0]
        H = self._mapped("hess", n)(x.T, u.T, d.T).full()  # (nz * nx, n * nz)
        nx, nz = self.nx, self.nz
        # Rows a * nx + j  ->  H[k, j, a, b].
        return H.reshape(nz, nx, n, nz).transpose(2, 1, 0, 3)
