"""The functions of the cone program of a pass and their derivatives, in one compiled CasADi call.

The sequential QP of :mod:`.conesolve` needs, at every iterate ``y`` with multipliers
``l15, l21, mu``: ``J``, ``J^Delta`` (21), the KKT residuals of its certificate and the next
subproblem (the Hessian of the Lagrangian ``W = (1 + l15) H + l21 hess J^Delta``, the
linearized rows of (15) and (21) and their bounds; the formulas are in :mod:`.conesolve`).
Formed in numpy that is two dozen small array operations; here it is one call of a CasADi
function of the pass's output vector (:attr:`PassData.flat`) and the point, compiled like the
pass function (:mod:`.compiled`), whose outputs are DAQP's arguments as they are.
``tests/test_fastpath.py`` checks it against the numpy form. :class:`ValueFunction` is the
values alone, for the checks at the box QP's point.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .compiled import CompiledFunction
from .conesolve import _BIG, BOX_TOL, KKT_TOL
from .passdata import cholesky_solve_function, output_shapes, split_vector


def _data_symbol(N: int, nx: int, nu: int, nd: int) -> tuple[ca.MX, dict[str, ca.MX]]:
    """The pass function's output vector as a symbol, and its named blocks (:func:`.passdata.split_vector`)."""
    shapes = output_shapes(N, nx, nu, nd)
    data = ca.MX.sym("data", sum(int(np.prod(v)) for v in shapes.values()))
    return data, split_vector(data, shapes)


def build_cone_function(N: int, nx: int, nu: int, nd: int) -> ca.Function:
    """``(data, z) -> out``: at one primal-dual point, the cone program's values, certificate and next subproblem.

    ``data`` is the pass function's output vector, ``z = (y, l15, l21, mu, b15, b21)`` (``mu``
    the box's multipliers, positive at an upper bound; ``b15, b21`` the right-hand sides of
    (15) and (21)). ``out`` stacks what :func:`.conesolve.numpy_evaluator` returns: ``J``,
    ``J^Delta``, the residuals of :data:`.conesolve.RESIDUALS` (``primal``: the worst relative
    violation of (15), (21) and of the box scaled by ``KKT_TOL / BOX_TOL``; ``dual``:
    ``max |grad J (1 + l15) + l21 grad J^Delta + mu| / max(1, max |grad J|)``;
    ``complementarity``: the largest multiplier-slack product relative to ``max(1, J)``;
    ``sign``: a negative multiplier of (15) or (21)), a sum of ``|W|``, ``|grad J^Delta|``,
    ``|J^Delta|`` and the dual residual (not finite where one of them is not), then DAQP's
    subproblem: ``W = (1 + l15) H + l21 hess J^Delta`` (n x n, symmetric),
    ``q = grad J``, the rows ``A = (grad J, grad J^Delta)`` (2 x n, C order), ``upper`` (the
    box ``upper - y``, then ``b15 - J``, ``b21 - J^Delta``) and ``lower`` (``lower - y``, then
    no bound). The stage-0 block has no tube weight (``w_0 = 0``) and is left out; a block whose
    residual vanishes gives NaN derivatives (``J^Delta`` is not differentiable there; the
    certificate then fails).

    Parameters
    ----------
    N, nx, nu, nd : int
        Horizon and the model's numbers of states, inputs and disturbance components.

    Returns
    -------
    casadi.Function
        Named ``cone_N<N>``.
    """
    n = N * nu
    data, a = _data_symbol(N, nx, nu, nd)
    z = ca.MX.sym("z", 2 * n + 4)
    M, m, H, f, c = a["M"].T, a["m"], a["H"], a["f"], a["weights"]
    lower, upper = a["lower"], a["upper"]
    y, lam15, lam21, mu, b15, b21 = z[:n], z[n], z[n + 1], z[n + 2:2 * n + 2], z[2 * n + 2], z[2 * n + 3]
    r = ca.mtimes(M, y) + m
    J = ca.sumsqr(r)
    grad_J = ca.mtimes(H, y) + f
    rows = M.shape[0]
    blocks = [(slice(i * nx, (i + 1) * nx), i) for i in range(1, N)] + [(slice(rows - nx, rows), N)]
    J_delta = J + ca.sumsqr(c)
    grad_delta = grad_J
    hess = H
    for rows_i, i in blocks:
        Mi, ri = M[rows_i, :], r[rows_i]
        ni = ca.norm_2(ri)
        t = ca.mtimes(Mi.T, ri) / ni
        J_delta = J_delta + 2 * c[i] * ni
        grad_delta = grad_delta + 2 * c[i] * t
        hess = hess + (2 * c[i] / ni) * (ca.mtimes(Mi.T, Mi) - ca.mtimes(t, t.T))
    W = (1 + lam15) * H + lam21 * hess
    W = 0.5 * (W + W.T)  # symmetric to the last bit (DAQP factors it as it is)
    # The certificate (conesolve._assemble, the numpy form).
    stationarity = grad_J * (1 + lam15) + lam21 * grad_delta + mu
    dual = ca.mmax(ca.fabs(stationarity)) / ca.fmax(1, ca.mmax(ca.fabs(grad_J)))
    violation = ca.fmax(0, ca.fmax(ca.mmax(lower - y), ca.mmax(y - upper)))
    primal = ca.fmax(ca.fmax((J - b15) / ca.fmax(1, b15), (J_delta - b21) / ca.fmax(1, b21)),
                     ca.fmax(violation * (KKT_TOL / BOX_TOL), 0))
    slack = ca.if_else(mu > 0, upper - y, y - lower)
    comp_box = ca.mmax(ca.fabs(mu) * ca.fabs(slack))
    comp = ca.fmax(ca.fmax(lam15 * ca.fabs(b15 - J), lam21 * ca.fabs(b21 - J_delta)), comp_box) / ca.fmax(1, J)
    sign = ca.fmax(ca.fmax(-lam15, -lam21), 0)
    subproblem = [ca.vec(W), grad_J, grad_J, grad_delta, upper - y, b15 - J, b21 - J_delta, lower - y,
                  ca.DM([-_BIG, -_BIG])]
    # The subproblem's solution where one of its two rows is active and nothing else: from W p + q + l a = 0,
    # a'p = beta, p = -W^{-1}(q + l a) and l = -(beta + a'W^{-1}q) / (a'W^{-1}a). It is the solution where it
    # keeps the box and the other row and l >= 0 (the subproblem's KKT conditions): its margin, the least of
    # these, is >= 0 (NaN where W is not positive definite); the caller uses DAQP otherwise (conesolve.solve).
    # W^{-1} (q, a21); the row of (15) is q = grad J itself, so W^{-1} a15 = W^{-1} q.
    inv = -cholesky_solve_function(n, 2)(W, ca.horzcat(grad_J, grad_delta))
    Wq = inv[:, 0]
    candidates = []
    for a_on, w_on, beta_on, a_off, beta_off in ((grad_J, Wq, b15 - J, grad_delta, b21 - J_delta),
                                                 (grad_delta, inv[:, 1], b21 - J_delta, grad_J, b15 - J)):
        lam = -(beta_on + ca.dot(a_on, Wq)) / ca.dot(a_on, w_on)
        step = -Wq - lam * w_on
        margin = ca.mmin(ca.vertcat(lam, step - (lower - y), (upper - y) - step, beta_off - ca.dot(a_off, step)))
        candidates += [step, lam, margin + 0 * (lam + ca.sum1(step))]  # + 0 * ...: NaN where they are
    # Not finite where any of these is: C's fmax and the maxima above pass over a NaN, this sum does not.
    total = ca.sum1(ca.fabs(ca.vec(W))) + ca.sum1(ca.fabs(grad_delta)) + ca.fabs(J_delta) + ca.fabs(dual)
    out = ca.vertcat(J, J_delta, primal, dual, comp, sign, total, *subproblem, *candidates)
    return ca.Function(f"cone_N{N}", [data, z], [ca.densify(out)], ["data", "z"], ["out"])


def build_value_function(N: int, nx: int, nu: int, nd: int) -> ca.Function:
    """``(data, z) -> (J, J^Delta, x)``: the costs and the prediction at the input moves ``y``, ``z = (y, x^r)``.

    The checks of (15) and (21) at the box QP's point (:mod:`.fastpass`, step 3) and the cost
    of a pass without cones: ``J = |M y + m|^2`` and
    ``J^Delta = J + 2 sum_i c_i |r_i| + sum_i c_i^2`` (:mod:`.conesolve`), ``data`` the pass
    function's output vector; and the pass's prediction ``x = x^r + S y`` (the LTV model (9)
    along the rollout ``x^r``, (N + 1, nx) C order), which the pass reports.

    Parameters
    ----------
    N, nx, nu, nd : int
        Horizon and the model's numbers of states, inputs and disturbance components.

    Returns
    -------
    casadi.Function
        Named ``values_N<N>``.
    """
    n = N * nu
    data, a = _data_symbol(N, nx, nu, nd)
    z = ca.MX.sym("z", n + (N + 1) * nx)
    y, x_lin = z[:n], z[n:]
    r = ca.mtimes(a["M"].T, y) + a["m"]
    c = a["weights"]
    rows = r.shape[0]
    J = ca.sumsqr(r)
    blocks = [r[i * nx:(i + 1) * nx] for i in range(N)] + [r[rows - nx:rows]]
    J_delta = J + 2 * sum(c[i] * ca.norm_2(b) for i, b in enumerate(blocks)) + ca.sumsqr(c)
    x = x_lin + ca.mtimes(a["S"].T, y)  # a["S"] is S' (split_vector), S stage by stage
    return ca.Function(f"values_N{N}", [data, z], [ca.vertcat(J, J_delta, x)], ["data", "z"], ["out"])


class ValueFunction:
    """:func:`build_value_function`, compiled: ``J``, ``J^Delta`` and the prediction at one point, one call.

    Parameters
    ----------
    N, nx, nu, nd : int
        Horizon and sizes of the model.
    compiled : {"auto", True, False}
        As for :class:`DiscreteModel` (:mod:`.compiled`).
    data_nonzero : numpy.ndarray of bool, optional
        As for :class:`ConeFunction`.
    """

    def __init__(self, N: int, nx: int, nu: int, nd: int, compiled="auto", data_nonzero=None):
        self.n, self.shape = N * nu, (N + 1, nx)
        self.size = sum(int(np.prod(v)) for v in output_shapes(N, nx, nu, nd).values())
        self.compiled = CompiledFunction(build_value_function(N, nx, nu, nd), N, compiled, "value function",
                                         nonzero=None if data_nonzero is None else (data_nonzero, None))

    def __call__(self, flat: np.ndarray, y: np.ndarray, x_lin: np.ndarray) -> tuple[float, float, np.ndarray]:
        """``(J, J_delta, x)`` at ``y`` for the pass whose output vector is ``flat`` (:attr:`PassData.flat`).

        Parameters
        ----------
        flat : numpy.ndarray
        y : numpy.ndarray, shape (N nu,)
        x_lin : numpy.ndarray, shape (N + 1, nx)
            The rollout the pass is linearized along (``PassData.lin.x``).

        Returns
        -------
        J, J_delta : float
        x : numpy.ndarray, shape (N + 1, nx)
            ``x^r + S y``, a new array.
        """
        b, new = self.compiled.buffer()
        if new:  # every pointer set once; the arguments are copied in (a pointer costs more from Python)
            n = self.n
            data, z, out = np.empty(self.size), np.empty(n + x_lin.size), np.empty(2 + x_lin.size)
            b.buf.set_arg(0, memoryview(data))
            b.buf.set_arg(1, memoryview(z))
            b.buf.set_res(0, memoryview(out))
            b.arrays["views"] = (data, z[:n], z[n:].reshape(self.shape), out)
        data, y_in, x_in, out = b.arrays["views"]
        data[...], y_in[...], x_in[...] = flat, y, x_lin
        b.run()
        J, J_delta = out[:2].tolist()
        return J, J_delta, out[2:].reshape(self.shape).copy()


class ConeFunction:
    """:func:`build_cone_function`, compiled, bound to one pass's data at a time.

    Parameters
    ----------
    N, nx, nu, nd : int
        Horizon and sizes of the model.
    compiled : {"auto", True, False}
        As for :class:`DiscreteModel` (:mod:`.compiled`).
    data_nonzero : numpy.ndarray of bool, optional
        Which entries of the pass's output vector may be nonzero
        (:attr:`.passdata.PassFunction.nonzero_out`); compiled in as zeros (:func:`.compiled.scalar_form`).

    Notes
    -----
    :meth:`bind` sets the data; every call then writes into one output vector owned by the
    buffer, and returns views of it, valid until the next call.
    """

    def __init__(self, N: int, nx: int, nu: int, nd: int, compiled="auto", data_nonzero=None):
        self.n = N * nu
        self.compiled = CompiledFunction(build_cone_function(N, nx, nu, nd), N, compiled, "cone function",
                                         nonzero=None if data_nonzero is None else (data_nonzero, None))
        self._data = None
        self._binding = 0

    @property
    def mode(self) -> str:
        return self.compiled.mode

    def bind(self, flat: np.ndarray) -> None:
        """Evaluate at the pass whose output vector is ``flat`` (kept alive here).

        Parameters
        ----------
        flat : numpy.ndarray
            :attr:`PassData.flat` of the pass.
        """
        self._data = flat
        self._binding += 1  # each buffer copies the data in at its next call

    def __call__(self, y: np.ndarray, lam15: float = 0.0, lam21: float = 0.0, mu: np.ndarray | None = None,
                 b15: float = _BIG, b21: float = _BIG):
        """``(J, J_delta, residuals, W, q, A, upper, lower, candidate)`` at ``(y, l15, l21, mu)``.

        As :func:`.conesolve.numpy_evaluator` returns them; ``candidate`` is the subproblem's
        solution ``(p, l15, l21)`` where one of its rows alone is active there (its KKT conditions
        checked in the compiled function, :func:`build_cone_function`), else None.

        The arrays are views, valid until the next call; ``mu`` 0 when omitted. Where the sum of
        :func:`build_cone_function` is not finite, the residuals are inf and ``W`` None (the
        certificate fails and the iteration stops), as the numpy form says.
        """
        b, new = self.compiled.buffer()
        n = self.n
        if new:
            # the values and residuals, W, q, A, upper, lower, and the two closed-form candidates
            b.arrays["z"], b.arrays["out"] = np.zeros(2 * n + 4), np.empty(7 + n * n + 3 * n + 4 * (n + 2))
            b.arrays["data"] = np.empty(self._data.size)
            b.buf.set_arg(0, memoryview(b.arrays["data"]))
            b.buf.set_arg(1, memoryview(b.arrays["z"]))
            b.buf.set_res(0, memoryview(b.arrays["out"]))
            out = b.arrays["out"]
            o = 7 + n * n
            c = o + 5 * n + 4  # the candidates: (step, l, margin) with (15) active, then with (21) active
            b.arrays["views"] = (out[7:o].reshape(n, n), out[o:o + n], out[o + n:o + 3 * n].reshape(2, n),
                                 out[o + 3 * n:o + 4 * n + 2], out[o + 4 * n + 2:c], out[c:c + n],
                                 out[c + n + 2:c + 2 * n + 2])
            b.arrays["at"] = (c + n, c + n + 1, c + 2 * n + 2, c + 2 * n + 3)
        if b.arrays.get("binding") != self._binding:  # copied in once per bind (a pointer costs more to set)
            b.arrays["data"][...] = self._data
            b.arrays["binding"] = self._binding
        z = b.arrays["z"]
        z[:n] = y
        z[n], z[n + 1] = lam15, lam21
        if mu is None:
            z[n + 2:2 * n + 2] = 0.0
        else:
            z[n + 2:2 * n + 2] = mu
        z[2 * n + 2], z[2 * n + 3] = b15, b21
        b.run()
        out = b.arrays["out"]
        J, J_delta, primal, dual, comp, sign, total = out[:7].tolist()
        W, q, A, upper, lower, step15, step21 = b.arrays["views"]
        at_l15, at_m15, at_l21, at_m21 = b.arrays["at"]
        if out.item(at_m21) >= 0.0:  # the subproblem's solution with (21) its one active row (build_cone_function)
            candidate = (step21.copy(), 0.0, out.item(at_l21))
        elif out.item(at_m15) >= 0.0:
            candidate = (step15.copy(), out.item(at_l15), 0.0)
        else:
            candidate = None
        if not math.isfinite(total):
            return J, J_delta, (math.inf,) * 4, None, q, A, upper, lower, None
        return J, J_delta, (primal, dual, comp, sign), W, q, A, upper, lower, candidate


__all__ = ["ConeFunction", "ValueFunction", "build_cone_function", "build_value_function"]
