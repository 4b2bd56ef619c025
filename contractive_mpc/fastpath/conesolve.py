"""The cone program of a pass on the condensed inputs, by a sequential QP, certified by its KKT conditions.

The program
-----------
With the input moves ``y`` (N nu of them; 12 at N = 3) and the pass's data of
:mod:`.passdata` (residual ``r = M y + m``, box ``lower <= y <= upper``, tube weights ``c``),
problem (22) on the condensed inputs is

    min J(y) = |r|^2   s.t.   lower <= y <= upper,
    (15)  J(y) <= b15,
    (21)  JD(y) = sum_i (|r_i| + c_i)^2 + |r_u|^2 = J(y) + 2 sum_i c_i |r_i| + sum_i c_i^2 <= b21,

with ``r_i`` the stage blocks of ``r`` (``L_Q (dx_i + e_i)``, ``i < N``, and the terminal
``L_P (dx_N + e_N)``) and ``r_u`` the inputs' block (tube.py: (21) is the triangle-inequality
bound of the worst cost in the tube, stage by stage). ``J`` is a strictly convex quadratic
(``R > 0``) and ``JD`` a convex function, smooth wherever no weighted ``r_i`` of positive
``c_i`` vanishes; its gradient and Hessian are

    grad JD = grad J + 2 sum_i c_i M_i' r_i / |r_i|,
    hess JD = H + 2 sum_i (c_i / |r_i|) (M_i'M_i - t_i t_i'),   t_i = M_i' r_i / |r_i|.

The method
----------
A sequential QP on the Lagrangian ``L = J + l15 (J - b15) + l21 (JD - b21)``: from ``y`` and
the multipliers, the step ``p`` solves the QP

    min grad J' p + 1/2 p' (hess J (1 + l15) + l21 hess JD) p
    s.t. lower - y <= p <= upper - y,   J + grad J' p <= b15,   JD + grad JD' p <= b21

(12 variables, 24 bounds, 2 rows: DAQP in about 5 us), whose multipliers of the two rows are
the next ``l15, l21``. Both constraints are convex, so their linearizations contain the
feasible set; near the solution the iteration is Newton's method on the KKT conditions and
converges quadratically. It stops at the first iterate that the certificate below accepts.
Where the subproblem's solution has one row active and the box inactive (the usual case: (21)
binds, the rotors stay inside U), the compiled cone function gives it in closed form and
checks its KKT conditions (:func:`~.conefunction.build_cone_function`): that point is then
what DAQP would return, and DAQP is not called; any other subproblem is DAQP's.

Exact by certificate
--------------------
The answer is accepted only if it satisfies the KKT conditions of the cone program, to the
tolerances Clarabel is run at by the package (``tol_feas`` = ``tol_gap`` = 1e-7,
:data:`KKT_TOL`): primal feasibility of the box (1e-9, DAQP's primal tolerance as the
package runs it), of (15) and (21) (relative); stationarity ``grad J (1 + l15) + l21 grad JD +
mu = 0`` (relative to ``|grad J|``); multipliers of the right sign; and complementarity of
every constraint relative to ``max(1, J)``. The program is convex, so such a point is its
optimum, and its duality gap is the sum of the complementarity products. Otherwise the
caller solves the whole problem by Clarabel (:class:`ConeSolution.certified` False).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: DAQP's infinity.
_BIG = 1e30

#: The KKT tolerance of the certificate: Clarabel's feasibility and gap tolerances as the package
#: runs it (``ClarabelInPlace.defaults``).
KKT_TOL = 1e-7

#: Primal tolerance on the box (DAQP's ``primal_tol`` as the package runs it).
BOX_TOL = 1e-9

#: Iterations of the sequential QP at most (measured: 2-5 suffice from the screening's QP point).
MAX_ITERATIONS = 30



@dataclass(frozen=True)
class ConeData:
    """The cone program of one pass on the condensed inputs (module docstring).

    Attributes
    ----------
    M : numpy.ndarray, shape (rows, n)
    m : numpy.ndarray, shape (rows,)
        The cost residual ``r = M y + m``: N stage blocks of ``nx`` rows, the inputs' block,
        the terminal block of ``nx`` rows.
    H, f : numpy.ndarray
        ``2 M'M`` and ``2 M'm``.
    lower, upper : numpy.ndarray, shape (n,)
        The box on ``y``.
    weights : numpy.ndarray, shape (N + 1,)
        ``c_i`` of the N stage blocks and the terminal block.
    nx : int
        Rows of a state block.
    """

    M: np.ndarray
    m: np.ndarray
    H: np.ndarray
    f: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    weights: np.ndarray
    nx: int

    @property
    def horizon(self) -> int:
        return self.weights.size - 1

    def blocks(self) -> tuple[np.ndarray, np.ndarray]:
        """The rows of ``M`` and ``m`` of the N stage blocks and the terminal block: (N + 1, nx, n), (N + 1, nx)."""
        N, nx = self.horizon, self.nx
        n = self.M.shape[1]
        Mb = np.concatenate([self.M[:N * nx].reshape(N, nx, n), self.M[None, -nx:]])
        mb = np.concatenate([self.m[:N * nx].reshape(N, nx), self.m[None, -nx:]])
        return Mb, mb


@dataclass(frozen=True)
class ConeValues:
    """``J``, ``J^Delta`` and their derivatives at a point (module docstring)."""

    J: float
    J_delta: float
    norms: np.ndarray  # |r_i| of the weighted blocks
    grad_J: np.ndarray  # noqa: N815 (the paper's J)
    grad_delta: np.ndarray
    hess_delta: np.ndarray | None


class ConeFunctions:
    """``J``, ``J^Delta`` (21) and their derivatives on one program (the blocks' products formed once)."""

    def __init__(self, data: ConeData):
        self.data = data
        self.Mb, self.mb = data.blocks()
        c = data.weights
        # A block of zero weight, or whose residual vanishes, does not enter J^Delta - J.
        self.use = c > 0.0
        self.c = c[self.use]
        self.Mu, self.mu = self.Mb[self.use], self.mb[self.use]
        self.K = np.einsum("kjn,kjp->knp", self.Mu, self.Mu)  # M_i' M_i
        self.const = float(c @ c)

    def norms(self, y: np.ndarray) -> np.ndarray:
        """``|r_i|`` of every block (stages, then the terminal state)."""
        rb = self.Mb @ y + self.mb
        return np.sqrt(np.einsum("kj,kj->k", rb, rb))

    def __call__(self, y: np.ndarray, *, hessian: bool = False) -> ConeValues:
        d = self.data
        r = d.M @ y + d.m
        J = float(r @ r)
        grad_J = d.H @ y + d.f
        rb = self.Mu @ y + self.mu
        norms = np.sqrt(np.einsum("kj,kj->k", rb, rb))
        J_delta = J + 2.0 * float(self.c @ norms) + self.const
        if not norms.size:
            return ConeValues(J, J_delta, norms, grad_J, grad_J, d.H if hessian else None)
        if np.any(norms == 0.0):  # not differentiable there: NaN derivatives, and the certificate fails
            nan = np.full_like(grad_J, np.nan)
            return ConeValues(J, J_delta, norms, grad_J, nan, np.full_like(d.H, np.nan) if hessian else None)
        t = np.einsum("kj,kjn->kn", rb, self.Mu) / norms[:, None]  # M_i' r_i / |r_i|
        s = self.c / norms
        grad_delta = grad_J + 2.0 * (self.c @ t)
        hess = None
        if hessian:
            hess = d.H + 2.0 * (np.tensordot(s, self.K, axes=1) - (t.T * s) @ t)
        return ConeValues(J, J_delta, norms, grad_J, grad_delta, hess)


def values(data: ConeData, y: np.ndarray, *, hessian: bool = False) -> ConeValues:
    """``J``, ``J^Delta`` (21) and their gradients (and the Hessian of ``J^Delta``) at ``y``.

    Parameters
    ----------
    data : ConeData
    y : numpy.ndarray
        The input moves.
    hessian : bool, optional
        Whether to form the Hessian of ``J^Delta`` too.

    Returns
    -------
    ConeValues
    """
    return ConeFunctions(data)(y, hessian=hessian)


def cone_values(data: ConeData, y: np.ndarray) -> tuple[float, float]:
    """``J`` and ``J^Delta`` (21) at ``y``, without derivatives.

    Parameters
    ----------
    data : ConeData
    y : numpy.ndarray
        The input moves.

    Returns
    -------
    J, J_delta : float
    """
    r = data.M @ y + data.m
    N, nx = data.horizon, data.nx
    stages = r[:N * nx].reshape(N, nx)
    norms = np.append(np.sqrt(np.einsum("kj,kj->k", stages, stages)), np.sqrt(r[-nx:] @ r[-nx:]))
    c = data.weights
    J = float(r @ r)
    return J, J + 2.0 * float(c @ norms) + float(c @ c)


def holds(data: ConeData, y: np.ndarray, b15: float, b21: float | None, rtol: float) -> tuple[bool, bool]:
    """Whether (15) and (21) hold at ``y`` in their cone form, ``|r| <= sqrt(b) (1 + rtol)``.

    The test of the QP-first screening (``backends.screening``).

    Parameters
    ----------
    data : ConeData
    y : numpy.ndarray
        The input moves.
    b15 : float
        Right-hand side of (15), ``J <= b15``.
    b21 : float or None
        Right-hand side of (21); None for a problem without (21) (its answer is then True).
    rtol : float
        Relative tolerance on the cone form.

    Returns
    -------
    tuple of bool
        Whether (15) and (21) hold.
    """
    r = data.M @ y + data.m
    J = float(r @ r)
    ok15 = np.sqrt(J) <= np.sqrt(b15) * (1.0 + rtol)
    if b21 is None:
        return bool(ok15), True
    N, nx = data.horizon, data.nx
    stages = r[:N * nx].reshape(N, nx)
    norms = np.append(np.sqrt(np.einsum("kj,kj->k", stages, stages)), np.sqrt(r[-nx:] @ r[-nx:]))
    c = data.weights
    J_delta = J + 2.0 * float(c @ norms) + float(c @ c)
    return bool(ok15), bool(np.sqrt(J_delta) <= np.sqrt(b21) * (1.0 + rtol))


@dataclass(frozen=True)
class ConeSolution:
    """The answer of :func:`solve`.

    Attributes
    ----------
    y : numpy.ndarray
        The input moves.
    value : float
        ``J(y)``.
    J_delta : float
        ``J^Delta(y)``.
    lam15, lam21 : float
        Multipliers of (15) and (21) in the paper's form ``J <= b`` (what
        ``PlainNMPC.dual`` reports).
    mu : numpy.ndarray
        Multipliers of the box (positive at an upper bound, negative at a lower one).
    iterations : int
        Sequential-QP iterations.
    certified : bool
        Whether the KKT conditions hold to :data:`KKT_TOL` (else the caller falls back).
    residuals : dict
        The certificate's residuals (``primal``, ``dual``, ``complementarity``, ``sign``).
    """

    y: np.ndarray
    value: float
    J_delta: float
    lam15: float
    lam21: float
    mu: np.ndarray
    iterations: int
    certified: bool
    residuals: dict


#: The names of the certificate's residuals, in the order the evaluators return them.
RESIDUALS = ("primal", "dual", "complementarity", "sign")


def _assemble(J, J_delta, dual, violation, comp_box, b15, b21, lam15, lam21) -> tuple[float, float, float, float]:
    """The certificate's residuals (:data:`RESIDUALS`) from the functions' values and the box's residuals."""
    if not (np.isfinite(J_delta) and np.isfinite(dual)):
        return (np.inf, np.inf, np.inf, np.inf)
    primal = max((J - b15) / max(1.0, b15), (J_delta - b21) / max(1.0, b21), violation * KKT_TOL / BOX_TOL, 0.0)
    comp = max(lam15 * abs(b15 - J), lam21 * abs(b21 - J_delta), comp_box) / max(1.0, J)
    return (primal, dual, comp, max(-lam15, -lam21, 0.0))


def _residuals(data: ConeData, b15, b21, y, lam15, lam21, mu, J, J_delta, grad_J, grad_delta) -> tuple:
    """The certificate's residuals from the functions' values at ``y``, the box's in numpy."""
    if not np.all(np.isfinite(grad_delta)):
        return _assemble(J, np.nan, np.nan, 0.0, 0.0, b15, b21, lam15, lam21)
    stationarity = grad_J * (1.0 + lam15) + lam21 * grad_delta + mu
    dual = float(np.max(np.abs(stationarity))) / max(1.0, float(np.max(np.abs(grad_J))))
    violation = max(float(np.max(data.lower - y)), float(np.max(y - data.upper)), 0.0)
    slack = np.where(mu > 0.0, data.upper - y, y - data.lower)  # the box side each multiplier belongs to
    comp_box = float(np.max(np.abs(mu) * np.abs(slack)))
    return _assemble(J, J_delta, dual, violation, comp_box, b15, b21, lam15, lam21)


def kkt_residuals(data: ConeData, b15: float, b21: float, y, lam15: float, lam21: float, mu) -> dict:
    """The KKT residuals of the cone program at a primal-dual point (module docstring), each relative.

    Parameters
    ----------
    data : ConeData
    b15, b21 : float
        Right-hand sides of (15) and (21), ``J <= b15``, ``J^Delta <= b21``.
    y : numpy.ndarray
        The input moves.
    lam15, lam21 : float
        Multipliers of (15) and (21) in that form.
    mu : numpy.ndarray
        Multipliers of the box (positive at an upper bound, negative at a lower one).

    Returns
    -------
    dict
        ``primal`` (worst relative violation of (15), (21), and of the box in absolute units
        scaled by ``KKT_TOL / BOX_TOL``), ``dual`` (stationarity relative to ``max(1, |grad J|)``),
        ``complementarity`` (relative to ``max(1, J)``) and ``sign`` (a negative multiplier of
        (15) or (21)), each to be compared with :data:`KKT_TOL`.
    """
    v = ConeFunctions(data)(np.asarray(y, dtype=float))
    residuals = _residuals(data, b15, b21, np.asarray(y, dtype=float), lam15, lam21, np.asarray(mu, dtype=float), v.J,
                           v.J_delta, v.grad_J, v.grad_delta)
    return dict(zip(RESIDUALS, residuals, strict=True))


def numpy_evaluator(data: ConeData, b15: float, b21: float):
    """``evaluate(y, l15, l21, mu)``: the values, the certificate and the next subproblem at an iterate, in numpy.

    The reference form of the compiled :class:`~.conefunction.ConeFunction`. It returns
    ``(J, J^Delta, residuals, W, q, A, upper, lower, candidate)``: the residuals of
    :data:`RESIDUALS` in that order; the subproblem of :func:`solve` in DAQP's form,
    ``min q'p + 1/2 p'Wp`` with ``lower <= (p, A p) <= upper``: ``W`` the Lagrangian's Hessian
    (None where it is not finite), ``q = grad J``, ``A`` the rows ``grad J``, ``grad J^Delta``,
    the box ``U - y`` and the rows' right-hand sides ``b15 - J``, ``b21 - J^Delta`` (no lower
    side); ``candidate`` None here (the compiled form gives the subproblem's solution where one
    row alone is active, ``(p, l15, l21)``, and :func:`solve` then skips DAQP).

    Parameters
    ----------
    data : ConeData
    b15, b21 : float
        Right-hand sides of (15) and (21).

    Returns
    -------
    callable
    """
    fn = ConeFunctions(data)
    n = data.H.shape[0]

    def evaluate(y, lam15=0.0, lam21=0.0, mu=None):
        v = fn(y, hessian=True)
        W = (1.0 + lam15) * data.H + lam21 * v.hess_delta
        mu = np.zeros(y.size) if mu is None else mu
        residuals = _residuals(data, b15, b21, y, lam15, lam21, mu, v.J, v.J_delta, v.grad_J, v.grad_delta)
        W = 0.5 * (W + W.T)
        upper = np.concatenate([data.upper - y, [b15 - v.J, b21 - v.J_delta]])
        lower = np.concatenate([data.lower - y, [-_BIG, -_BIG]])
        A = np.stack([v.grad_J, v.grad_delta]).reshape(2, n)
        return (v.J, v.J_delta, residuals, W if np.all(np.isfinite(W)) else None, v.grad_J, A, upper, lower, None)

    return evaluate


def compiled_evaluator(function, b15: float, b21: float):
    """:func:`numpy_evaluator` from a bound :class:`~.conefunction.ConeFunction` (one compiled call per iterate).

    Parameters
    ----------
    function : ConeFunction
        Bound to the pass (:meth:`~.conefunction.ConeFunction.bind`).
    b15, b21 : float
        Right-hand sides of (15) and (21).

    Returns
    -------
    callable
    """

    def evaluate(y, lam15=0.0, lam21=0.0, mu=None):
        return function(y, lam15, lam21, mu, b15, b21)

    return evaluate


def solve(data: ConeData, b15: float, b21: float, y0: np.ndarray, *, evaluate=None,
          max_iterations: int = MAX_ITERATIONS, daqp_settings: dict | None = None) -> ConeSolution:
    """The cone program (module docstring) by a sequential QP from ``y0``, with its certificate.

    Parameters
    ----------
    data : ConeData
        The pass's program.
    b15, b21 : float
        Right-hand sides of (15) and (21) in the paper's form (``J <= b15``, ``J^Delta <= b21``).
    y0 : numpy.ndarray
        Start (the screening's QP point, or 0).
    evaluate : callable, optional
        ``evaluate(y, l15, l21, mu) -> (J, J^Delta, residuals, W, q, A, upper, lower, candidate)`` on
        ``data`` (:func:`numpy_evaluator`, the default, says what each is):
        :func:`compiled_evaluator` of the compiled function bound to the pass, or the numpy form.
    max_iterations : int, optional
        Sequential-QP iterations (QP subproblems) at most.
    daqp_settings : dict, optional
        DAQP's settings of the subproblems (``primal_tol`` 1e-9 by default, as the package runs it).

    Returns
    -------
    ConeSolution
        ``certified`` says whether the answer may be used.

    Notes
    -----
    The iteration stops at the first iterate whose KKT residuals, with the multipliers of the
    subproblem that led to it, are within :data:`KKT_TOL`: the certificate is checked at
    every iterate, not after a separate convergence test.
    """
    import daqp

    settings = {"primal_tol": BOX_TOL, **(daqp_settings or {})}
    evaluate = numpy_evaluator(data, b15, b21) if evaluate is None else evaluate
    n = y0.size
    y = np.array(y0, dtype=float)
    lam15 = lam21 = 0.0
    mu = np.zeros(n)
    sense = np.zeros(n + 2, dtype=np.int32)
    residuals = (np.inf,) * len(RESIDUALS)
    certified, iterations = False, 0
    while True:
        J, J_delta, checked, W, q, A, upper, lower, candidate = evaluate(y, lam15, lam21, mu)
        if iterations:  # y0 violates a cone: only the iterates can be certified
            residuals = checked
            if max(residuals) <= KKT_TOL:
                certified = True
                break
        if iterations >= max_iterations or W is None:
            break
        iterations += 1
        if candidate is not None:  # the subproblem's solution, checked where it was formed: DAQP would return it
            p, lam15, lam21 = candidate
            mu = np.zeros(n)
        else:
            p, _, exitflag, info = daqp.solve(W, q, A, upper, lower, sense, **settings)
            if exitflag <= 0:
                break
            lam = info["lam"]
            mu, lam15, lam21 = lam[:n].copy(), max(float(lam[n]), 0.0), max(float(lam[n + 1]), 0.0)
        y = y + p
    return ConeSolution(y=y, value=J, J_delta=J_delta, lam15=lam15, lam21=lam21, mu=mu, iterations=iterations,
                        certified=certified, residuals=dict(zip(RESIDUALS, residuals, strict=True)))


__all__ = ["BOX_TOL", "KKT_TOL", "MAX_ITERATIONS", "RESIDUALS", "ConeData", "ConeFunctions", "ConeSolution",
           "ConeValues", "holds", "compiled_evaluator", "cone_values", "kkt_residuals", "numpy_evaluator", "solve",
           "values"]
