"""The applied tube of decision 9 (the reported one) in one compiled CasADi call.

Why
---
The tube a step reports is the outer tube (20) around the nonlinear prediction under the
applied sequence ``u*`` (docs/design.md, decision 9). The applied sequence is the last pass's
solution, whose prediction no pass has linearized yet, so it took a fourth rollout with its
Jacobians (:meth:`DiscreteModel.rollout_jacobians` and a
:class:`~contractive_mpc.linearization.Linearization`) and a fourth evaluation of the pass
function (:mod:`.passdata`, with a terminal-weight lookup it does not need) for the
half-widths alone. Here the rollout, its Jacobians and the tube recursion are one function:
``(x_k, u, d) -> (x, w)``, the same rollout function (:meth:`DiscreteModel.rollout_function`)
and the same recursion (:func:`.passdata.tube_widths`), compiled like the pass function
(:mod:`.compiled`). Tested equal to the route through a linearization in
``tests/test_tube_containment.py``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..discretization import DiscreteModel
from .compiled import CompiledFunction
from .passdata import remainder_blocks, split_vector, tube_widths


def build_tube_function(model: DiscreteModel, N: int) -> ca.Function:
    """``(p, c) -> out``: the prediction and the tube half-widths (20) along it (module docstring).

    ``p`` holds ``x_k`` (nx), ``u`` (N, nu) and ``d`` (N, nd), ``c`` the wind bound ``b`` and the
    blocks of :func:`.passdata.remainder_blocks`, C-ordered numpy arrays one after the other;
    ``out`` the prediction (N + 1, nx) and the half-widths (N + 1, nx), the same way.

    Parameters
    ----------
    model : DiscreteModel
    N : int
        The horizon.

    Returns
    -------
    casadi.Function
        Named ``tube_N<N>`` (its serialization is its cache key, :mod:`.compiled`).
    """
    nx, nu, nd = model.nx, model.nu, model.nd
    p_shapes = {"x": (nx,), "u": (N, nu), "d": (N, nd)}
    c_shapes = {"wind_bound": (1,), "half_xx": (nx * nx, nx), "half_cross": (nx * nx, nd), "half_dd": (nx, nd * nd)}
    p = ca.MX.sym("p", sum(int(np.prod(s)) for s in p_shapes.values()))
    c = ca.MX.sym("c", sum(int(np.prod(s)) for s in c_shapes.values()))
    a = {**split_vector(p, p_shapes), **split_vector(c, c_shapes)}
    # The rollout function's outputs: x_1..x_N, and each Jacobian of (11) stage by stage side by side.
    X, Jx, _, Jd = model.rollout_function(N)(a["x"], a["u"], a["d"])
    A_i = [Jx[:, i * nx:(i + 1) * nx] for i in range(N)]
    Bd_i = [Jd[:, i * nd:(i + 1) * nd] for i in range(N)]
    w = tube_widths(A_i, Bd_i, a["d"], a["wind_bound"], a["half_xx"], a["half_cross"], a["half_dd"])
    out = ca.vertcat(ca.vec(ca.horzcat(a["x"], X)), ca.vec(ca.horzcat(*w)))
    return ca.Function(f"tube_N{N}", [p, c], [ca.densify(out)], ["p", "c"], ["out"])


class TubeFunction:
    """The prediction under an input sequence and the outer tube (20) around it, one call.

    Parameters
    ----------
    model : DiscreteModel
    horizon : int
    remainder_M : numpy.ndarray, shape (nx, nz, nz)
        ``RemainderBound.M`` of (20).
    wind_bound : float
        ``b`` of (19).
    compiled : {"auto", True, False}, optional
        As for :class:`DiscreteModel` (:mod:`.compiled`).
    """

    def __init__(self, model: DiscreteModel, horizon: int, remainder_M, wind_bound: float, compiled="auto"):
        N, nx, nd = int(horizon), model.nx, model.nd
        self.horizon, self.nx = N, nx
        blocks = remainder_blocks(np.asarray(remainder_M, dtype=float), nx, nd)
        self._constants = np.concatenate([[float(wind_bound)], *(b.ravel() for b in blocks)])
        self._p_size = nx + N * (model.nu + nd)
        self.compiled = CompiledFunction(build_tube_function(model, N), N, compiled, "tube function",
                                         nonzero=(None, self._constants != 0.0))

    def __call__(self, x, u, d) -> tuple[np.ndarray, np.ndarray]:
        """The prediction from ``x`` under ``u`` and ``d`` and the tube half-widths along it.

        Parameters
        ----------
        x : numpy.ndarray, shape (nx,)
        u : numpy.ndarray, shape (N, nu)
        d : numpy.ndarray, shape (N, nd)
            Checked by the caller's step (the per-step hot path checks no shape here).

        Returns
        -------
        x_pred, width : numpy.ndarray, shape (N + 1, nx)
            New arrays; non-finite where the prediction is (the caller checks).
        """
        b, new = self.compiled.buffer()
        if new:  # every pointer set once (a pointer set from Python costs more than a copy of these numbers)
            p, out = np.empty(self._p_size), np.empty(2 * (self.horizon + 1) * self.nx)
            b.buf.set_arg(0, memoryview(p))
            b.buf.set_arg(1, memoryview(self._constants))
            b.buf.set_res(0, memoryview(out))
            nx, nu = self.nx, u.shape[1]
            n_u = self.horizon * nu
            # the arguments' views of p, in their numpy shapes (an assignment into a view made once is cheap)
            b.arrays["views"] = (p[:nx], p[nx:nx + n_u].reshape(u.shape), p[nx + n_u:].reshape(d.shape), out)
        x_in, u_in, d_in, out = b.arrays["views"]
        x_in[...], u_in[...], d_in[...] = x, u, d
        b.run()
        x_pred, width = out.reshape(2, self.horizon + 1, self.nx).copy()
        return x_pred, width


__all__ = ["TubeFunction", "build_tube_function"]
