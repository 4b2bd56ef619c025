"""Everything one pass of Algorithm 2 needs, from one compiled CasADi function.

Why
---
A pass of the package's controllers linearizes along a rollout, sets a dozen cvxpy
Parameters, lets cvxpy's tensors re-form the data of a 120-variable program, condenses it
back to the 12 input moves (N = 3) and solves that; around the solve of microseconds this
is about a millisecond of Python (docs/design.md, "Where a step of the iterated controller
goes"). The arithmetic of a pass is a few thousand multiply-adds. Here, after the rollout
Jacobians (:meth:`DiscreteModel.rollout_jacobians`, the compiled function of decision 13,
unchanged: the linearization is the same bits), the rest of a pass is one CasADi function,
generated once per horizon, compiled with the package's code generator
(:mod:`contractive_mpc.codegen`: the same private cache, the same probe against the virtual
machine, :mod:`.compiled`) and called through a ``FunctionBuffer`` that reads and writes
numpy arrays in place. (The rollout is not inside it because a pass's linearization is
formed before its references are known, ``ConvexController.linearize(x, u, d)``; measured,
the two calls cost what the one did, within a few microseconds.)

What it computes
----------------
Inputs: the linearization (the rollout ``x^r`` from ``x_k`` under ``u`` and its Jacobians
``A, B_u, B_d`` (11), the disturbance estimate ``d``), the references ``x_ref, u_ref``, the
weight factors ``L_Q, L_R, L_P`` (``L'L`` = Q, R, P of (12)), the input box U, the wind bound
of (19) and the blocks of the remainder bound of (20). Outputs, with ``y`` the input moves
``du`` stacked stage by stage (``y[i nu + j] = du[i, j]``):

* the condensed prediction ``dx = S y`` of the LTV model (9) along that rollout (``dx_0 = 0``;
  the affine residual is zero along a rollout), ``S`` of shape ((N + 1) nx, N nu);
* the cost (12) as one residual ``r = M y + m`` in the order of cvxpy's ``cost_residual``
  (the stages ``L_Q (dx_i + e_i)``, the inputs ``L_R (du_i + g_i)``, the terminal
  ``L_P (dx_N + e_N)``), ``J = |r|^2``; the QP over the input moves
  ``min 1/2 y'Hy + f'y + J0`` with ``H = 2 M'M``, ``f = 2 M'm``, ``J0 = |m|^2`` (the cost of
  ``y = 0``), and its box ``U - u``;
* the tube half-widths ``w_i`` of (20) along the rollout (the recursion of
  :meth:`RemainderBound.tube_widths`), their weights ``c_i = |L_Q w_i|``, ``c_N = |L_P w_N|``,
  and ``J0^Delta``, the worst-case cost (21) at ``y = 0``;
* the minimizer of the QP without its box, ``y_free = -H^{-1} f`` (the Cholesky factor of
  ``H``, :func:`cholesky_solve_function`), and ``min(y_free - lower, upper - y_free)``: where
  ``y_free`` lies in the box it is the box QP's solution (its KKT conditions hold with zero
  multipliers), and the pass needs no QP solver (:mod:`.fastpass`).

The cone constraints on the condensed inputs are then (15) ``|M y + m|^2 <= bound`` and
(21) ``sum_i (|r_i| + c_i)^2 + |r_u|^2 <= bound`` with ``r_i`` the stage blocks of ``r``
(:mod:`.conesolve`). The test ``tests/test_fastpath.py`` checks every output against the
cvxpy problem of the controller (its compiled and condensed data) at recorded states of
both maneuvers.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..discretization import DiscreteModel
from ..errors import InvalidInputError
from ..linearization import Linearization
from .compiled import CompiledFunction, structural_nonzeros


class PassData:
    """The outputs of one evaluation: one new vector, and its parts as views (see the module docstring).

    Only ``lin``, ``flat`` and the three floats are stored; each array below is a view of
    ``flat`` made when it is read (a pass on the box QP reads four of the nine).

    Attributes
    ----------
    lin : Linearization
        The linearization the pass was evaluated at.
    S : numpy.ndarray, shape ((N + 1) nx, N nu)
        ``dx = S y`` (rows stage by stage).
    M : numpy.ndarray, shape (N nx + N nu + nx, N nu)
        The cost residual ``r = M y + m``.
    m : numpy.ndarray, shape (N nx + N nu + nx,)
    H : numpy.ndarray, shape (N nu, N nu)
        ``2 M'M``.
    f : numpy.ndarray, shape (N nu,)
        ``2 M'm``.
    lower, upper : numpy.ndarray, shape (N nu,)
        The input box ``U - u`` on ``y``.
    width : numpy.ndarray, shape (N + 1, nx)
        Tube half-widths ``w_i`` of (20).
    weights : numpy.ndarray, shape (N + 1,)
        ``|L_Q w_i|`` (i < N), ``|L_P w_N|``.
    J0, J0_delta : float
        Cost (12) and worst-case cost (21) at ``y = 0``.
    y_free : numpy.ndarray, shape (N nu,)
        The minimizer of the QP without its box, ``-H^{-1} f`` (Cholesky).
    free_margin : float
        ``min(y_free - lower, upper - y_free)``: >= 0 where ``y_free`` lies in the box (then it
        solves the box QP), NaN where ``H`` is not positive definite.
    flat : numpy.ndarray
        Every output in one vector, in the order of :func:`output_shapes`: the argument of the
        cone function (:mod:`.conefunction`).
    """

    __slots__ = ("lin", "flat", "J0", "J0_delta", "free_margin", "_layout")

    def __init__(self, lin: Linearization, flat: np.ndarray, layout: dict[str, tuple[int, int, tuple | None]]):
        self.lin, self.flat, self._layout = lin, flat, layout
        self.J0 = flat.item(layout["J0"][0])
        self.J0_delta = flat.item(layout["J0_delta"][0])
        self.free_margin = flat.item(layout["free_margin"][0])

    def _part(self, name: str) -> np.ndarray:
        start, size, shape = self._layout[name]
        part = self.flat[start:start + size]
        return part if shape is None else part.reshape(shape)

    S = property(lambda self: self._part("S"), doc="``dx = S y``.")
    M = property(lambda self: self._part("M"), doc="``r = M y + m``.")
    m = property(lambda self: self._part("m"), doc="``r`` at ``y = 0``.")
    H = property(lambda self: self._part("H"), doc="``2 M'M``.")
    f = property(lambda self: self._part("f"), doc="``2 M'm``.")
    lower = property(lambda self: self._part("lower"), doc="Lower bound of the box on ``y``.")
    upper = property(lambda self: self._part("upper"), doc="Upper bound of the box on ``y``.")
    width = property(lambda self: self._part("width"), doc="Tube half-widths of (20).")
    weights = property(lambda self: self._part("weights"), doc="``|L_Q w_i|``, ``|L_P w_N|``.")
    y_free = property(lambda self: self._part("y_free"), doc="The minimizer of the QP without its box, ``-H^{-1} f``.")


def remainder_blocks(M: np.ndarray, nx: int, nd: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The blocks of a remainder bound's ``M`` (nx, nz, nz) that the tube recursion of (20) uses.

    Parameters
    ----------
    M : numpy.ndarray, shape (nx, nz, nz)
        ``RemainderBound.M``.
    nx, nd : int
        Numbers of states and of disturbance components (the first and the last blocks of ``z``).

    Returns
    -------
    half_xx, half_cross, half_dd : numpy.ndarray
        ``1/2 M_xx`` with rows ``(j, a)``, shape (nx nx, nx); ``1/2 (M_xd + M_dx')`` with rows
        ``(j, a)``, shape (nx nx, nd); ``1/2 M_dd`` with columns ``(a, b)``, shape (nx, nd nd): the
        split of :meth:`RemainderBound.tube_widths` (the input block meets a zero input deviation).
    """
    nz = M.shape[1]
    xs, ds = slice(0, nx), slice(nz - nd, nz)
    half_xx = np.ascontiguousarray(0.5 * M[:, xs, xs].reshape(nx * nx, nx))
    half_cross = np.ascontiguousarray((0.5 * (M[:, xs, ds] + M[:, ds, xs].transpose(0, 2, 1))).reshape(nx * nx, nd))
    half_dd = np.ascontiguousarray(0.5 * M[:, ds, ds].reshape(nx, nd * nd))
    return half_xx, half_cross, half_dd


#: The per-call arguments of the pass function, in order, and the controller's constants (set once).
ARGUMENTS = ("x", "A", "B_u", "B_d", "u", "d", "x_ref", "u_ref", "L_P")
CONSTANTS = ("L_Q", "L_R", "u_lower", "u_upper", "wind_bound", "half_xx", "half_cross", "half_dd")


def jacobian_nonzeros(model: DiscreteModel, N: int) -> dict[str, np.ndarray]:
    """Which entries of ``A, B_u, B_d`` (11) may be nonzero: the structural pattern of the rollout function.

    Parameters
    ----------
    model : DiscreteModel
    N : int
        Horizon.

    Returns
    -------
    dict of str to numpy.ndarray of bool
        ``"A"``, ``"B_u"``, ``"B_d"``, of shapes (N, nx, nx), (N, nx, nu), (N, nx, nd): the
        entries the rollout Jacobians can write (:meth:`DiscreteModel.rollout_jacobians` leaves
        the others at 0).
    """
    fn, nx = model.rollout_function(N), model.nx
    out = {}
    for k, (name, cols) in enumerate((("A", nx), ("B_u", model.nu), ("B_d", model.nd)), start=1):
        mask = np.zeros((N, nx, cols), dtype=bool)
        rows, stacked = (np.asarray(v, dtype=np.int64) for v in fn.sparsity_out(k).get_triplet())
        if cols:
            mask[stacked // cols, rows, stacked % cols] = True
        out[name] = mask
    return out


def _argument_shapes(N: int, nx: int, nu: int, nd: int) -> dict[str, tuple[int, ...]]:
    """numpy shape of each argument and constant, by name."""
    return {"x": (N + 1, nx), "A": (N, nx, nx), "B_u": (N, nx, nu), "B_d": (N, nx, nd), "u": (N, nu), "d": (N, nd),
            "x_ref": (N + 1, nx), "u_ref": (N, nu), "L_P": (nx, nx),
            "L_Q": (nx, nx), "L_R": (nu, nu), "u_lower": (nu,), "u_upper": (nu,), "wind_bound": (1,),
            "half_xx": (nx * nx, nx), "half_cross": (nx * nx, nd), "half_dd": (nx, nd * nd)}


def output_shapes(N: int, nx: int, nu: int, nd: int) -> dict[str, tuple[int, ...]]:
    """numpy shape of each output (the fields of :class:`PassData`), by name, in the order of the output vector.

    Parameters
    ----------
    N, nx, nu, nd : int
        Horizon and the model's numbers of states, inputs and disturbance components.

    Returns
    -------
    dict of str to tuple of int
    """
    n, rows = N * nu, N * nx + N * nu + nx
    return {"S": ((N + 1) * nx, n),
            "M": (rows, n), "m": (rows,), "H": (n, n), "f": (n,), "lower": (n,), "upper": (n,),
            "width": (N + 1, nx), "weights": (N + 1,), "J0": (1,), "J0_delta": (1,), "y_free": (n,),
            "free_margin": (1,)}


def split_vector(vector: ca.MX, shapes: dict[str, tuple[int, ...]]) -> dict[str, ca.MX]:
    """The named blocks of a flat vector of C-ordered numpy arrays, as CasADi matrices.

    CasADi reads a matrix column-major, so the C-ordered numpy array of shape (a, b) is the
    CasADi (b, a) matrix: each block is the transpose of its numpy array (a vector is itself;
    an (N, a, b) array is the (b, N a) matrix of the N transposed blocks side by side).

    Parameters
    ----------
    vector : casadi.MX
        The flat vector.
    shapes : dict of str to tuple of int
        The numpy shape of each block, in order.

    Returns
    -------
    dict of str to casadi.MX
    """
    out, start = {}, 0
    for name, shape in shapes.items():
        size = int(np.prod(shape))
        block = vector[start:start + size]
        out[name] = block if len(shape) == 1 else ca.reshape(block, shape[-1], size // shape[-1])
        start += size
    return out


def tube_widths(A_i: list, Bd_i: list, D: ca.MX, wind: ca.MX, Mxx_t: ca.MX, Mxd_t: ca.MX, Mdd_t: ca.MX) -> list:
    """The half-widths ``w_0 .. w_N`` of the outer tube (20) as CasADi expressions.

    :meth:`RemainderBound.tube_widths` in block form:
    ``w_{i+1} = (|A_i| + cross_i) w_i + (1/2 M_xx w_i) w_i + |B_d,i| rho_i + 1/2 rho_i' M_dd rho_i``
    with ``rho_i = b + |d_i|`` (the true disturbance is anywhere in ``[-b, b]`` around the estimate).

    Parameters
    ----------
    A_i, Bd_i : list of casadi.MX
        The Jacobians of (11) stage by stage, (nx, nx) and (nx, nd).
    D : casadi.MX, shape (nd, N)
        The disturbance estimate, a column a stage.
    wind : casadi.MX
        ``b`` of (19).
    Mxx_t, Mxd_t, Mdd_t : casadi.MX
        The blocks of :func:`remainder_blocks` as :func:`split_vector` reads them.

    Returns
    -------
    list of casadi.MX
        ``N + 1`` columns (nx, 1).
    """
    nx = A_i[0].shape[0]
    # A (nx*nx)-vector v with numpy rows (j, a) is the CasADi matrix reshape(v, nx, nx).T.
    w = [ca.MX(nx, 1)]
    for i in range(len(A_i)):
        rho = wind + ca.fabs(D[:, i])
        free = ca.mtimes(ca.fabs(Bd_i[i]), rho) + ca.mtimes(Mdd_t.T, ca.vec(ca.mtimes(rho, rho.T)))
        if i == 0:
            w.append(free)  # w_0 = 0
            continue
        G = ca.fabs(A_i[i]) + ca.reshape(ca.mtimes(Mxd_t.T, rho), nx, nx).T
        quad = ca.reshape(ca.mtimes(Mxx_t.T, w[i]), nx, nx).T
        w.append(ca.mtimes(G, w[i]) + ca.mtimes(quad, w[i]) + free)
    return w


def cholesky_solve_function(n: int, k: int = 1) -> ca.Function:
    """``(H, F) -> Y = -H^{-1} F`` by the Cholesky factor of a positive definite ``H``, as scalar expressions.

    With ``F = f`` one column, the minimizer of ``1/2 y'Hy + f'y`` without constraints:
    ``H = L L'`` column by column, then ``L Z = -F`` and ``L' Y = Z``. A ``H`` that is not positive
    definite gives NaN (the square root of a non-positive pivot), which the caller reads as "no
    answer here".

    Parameters
    ----------
    n : int
        Size of ``H``.
    k : int, optional
        Columns of ``F``.

    Returns
    -------
    casadi.Function
    """
    H, F = ca.SX.sym("H", n, n), ca.SX.sym("F", n, k)
    zero = ca.SX(0)
    L = [[zero] * n for _ in range(n)]
    for j in range(n):
        L[j][j] = ca.sqrt(H[j, j] - sum((L[j][i] ** 2 for i in range(j)), zero))
        for i in range(j + 1, n):
            L[i][j] = (H[i, j] - sum((L[i][t] * L[j][t] for t in range(j)), zero)) / L[j][j]
    columns = []
    for col in range(k):
        z = []
        for i in range(n):
            z.append((-F[i, col] - sum((L[i][t] * z[t] for t in range(i)), zero)) / L[i][i])
        y = [zero] * n
        for i in reversed(range(n)):
            y[i] = (z[i] - sum((L[t][i] * y[t] for t in range(i + 1, n)), zero)) / L[i][i]
        columns.append(ca.vertcat(*y))
    return ca.Function("cholesky_solve", [H, F], [ca.horzcat(*columns)])


def build_pass_function(N: int, nx: int, nu: int, nd: int) -> ca.Function:
    """The CasADi function of one pass (module docstring) at horizon ``N``.

    ``(p, c) -> out``: ``p`` the per-call arguments (:data:`ARGUMENTS`) and ``c`` the constants
    (:data:`CONSTANTS`), each the C-ordered numpy arrays of :func:`_argument_shapes` one after
    the other; ``out`` the outputs of :func:`output_shapes` the same way. One input vector, one
    constant vector and one output vector keep a call to one pointer each (a ``FunctionBuffer``
    pointer costs about 1 us to set from Python, as much as the arithmetic of a small output).

    Parameters
    ----------
    N, nx, nu, nd : int
        Horizon and the model's numbers of states, inputs and disturbance components.

    Returns
    -------
    casadi.Function
        Named ``pass_N<N>`` (its serialization is its cache key, :mod:`.compiled`).
    """
    n = N * nu
    shapes = _argument_shapes(N, nx, nu, nd)
    p = ca.MX.sym("p", sum(int(np.prod(shapes[k])) for k in ARGUMENTS))
    c = ca.MX.sym("c", sum(int(np.prod(shapes[k])) for k in CONSTANTS))
    a = {**split_vector(p, {k: shapes[k] for k in ARGUMENTS}), **split_vector(c, {k: shapes[k] for k in CONSTANTS})}
    X, U, D, Xref, Uref = a["x"], a["u"], a["d"], a["x_ref"], a["u_ref"]  # X is (nx, N + 1): columns are stages
    LQ, LR, LP = a["L_Q"].T, a["L_R"].T, a["L_P"].T
    ulo, uhi, wind = a["u_lower"], a["u_upper"], a["wind_bound"]
    Mxx_t, Mxd_t, Mdd_t = a["half_xx"], a["half_cross"], a["half_dd"]

    # An (N, a, b) numpy array is the (b, N a) CasADi matrix of the transposed blocks (split_vector).
    A_i = [a["A"][:, i * nx:(i + 1) * nx].T for i in range(N)]
    Bu_i = [a["B_u"][:, i * nx:(i + 1) * nx].T for i in range(N)]
    Bd_i = [a["B_d"][:, i * nx:(i + 1) * nx].T for i in range(N)]

    # dx_{i+1} = A_i dx_i + B_i du_i with dx_0 = 0 (9): S_{i+1} = [A_i S_i, B_i, 0]; S_i is zero
    # beyond its first i blocks of columns.
    S = [ca.MX(nx, n)]
    for i in range(N):
        left = ca.mtimes(A_i[i], S[i][:, :i * nu]) if i else ca.MX(nx, 0)
        S.append(ca.horzcat(left, Bu_i[i], ca.MX(nx, (N - i - 1) * nu)))
    e = [X[:, i] - Xref[:, i] for i in range(N + 1)]
    g = [U[:, i] - Uref[:, i] for i in range(N)]
    stage_M = [ca.mtimes(LQ, S[i]) for i in range(N)]
    stage_m = [ca.mtimes(LQ, e[i]) for i in range(N)]
    input_M = ca.diagcat(*([LR] * N))
    input_m = ca.vertcat(*[ca.mtimes(LR, g[i]) for i in range(N)])
    term_M, term_m = ca.mtimes(LP, S[N]), ca.mtimes(LP, e[N])
    M = ca.vertcat(*stage_M, input_M, term_M)
    m = ca.vertcat(*stage_m, input_m, term_m)
    H = 2.0 * ca.mtimes(M.T, M)
    f = 2.0 * ca.mtimes(M.T, m)
    J0 = ca.sumsqr(m)
    lower = ca.vertcat(*[ulo - U[:, i] for i in range(N)])
    upper = ca.vertcat(*[uhi - U[:, i] for i in range(N)])

    w = tube_widths(A_i, Bd_i, D, wind, Mxx_t, Mxd_t, Mdd_t)
    cw = [ca.norm_2(ca.mtimes(LQ, w[i])) for i in range(N)] + [ca.norm_2(ca.mtimes(LP, w[N]))]
    J0_delta = (sum((ca.norm_2(stage_m[i]) + cw[i]) ** 2 for i in range(N)) + ca.sumsqr(input_m)
                + (ca.norm_2(term_m) + cw[N]) ** 2)

    # The minimizer of the QP without its box, and how far inside the box it lies (< 0: outside; NaN: H not
    # positive definite): where it is inside, it solves the box QP (FastPass.solve).
    y_free = cholesky_solve_function(n)(H, f)
    # + 0 * sum: NaN where an entry is (the minimum, C's fmin, passes over a NaN)
    free_margin = ca.mmin(ca.vertcat(y_free - lower, upper - y_free)) + 0 * ca.sum1(y_free)

    outputs = [ca.vertcat(*S).T, M.T, m, H, f, lower, upper,
               ca.horzcat(*w), ca.vertcat(*cw), J0, J0_delta, y_free, free_margin]
    return ca.Function(f"pass_N{N}", [p, c], [ca.densify(ca.vertcat(*[ca.vec(v) for v in outputs]))],
                       ["p", "c"], ["out"])


class PassFunction:
    """One pass's data (:class:`PassData`) from one call of a compiled CasADi function.

    Parameters
    ----------
    model : DiscreteModel
        The discrete map.
    horizon : int
        N.
    L_Q, L_R : numpy.ndarray
        Factors of the weights of (12) (``L'L = Q, R``), fixed for the controller.
    u_lower, u_upper : numpy.ndarray, shape (nu,)
        The input box U.
    remainder_M : numpy.ndarray, shape (nx, nz, nz), optional
        ``RemainderBound.M`` of (20); without it the tube outputs are those of a zero remainder.
    wind_bound : float, optional
        ``b`` of (19) (the tube's disturbance radius is ``b + |d|``).
    compiled : {"auto", True, False}, optional
        As for :class:`DiscreteModel` (:mod:`.compiled`).

    Attributes
    ----------
    mode : str
        ``"compiled"`` or ``"vm"`` (``"vm, compiling"`` while a background compile runs).
    """

    def __init__(self, model: DiscreteModel, horizon: int, L_Q, L_R, u_lower, u_upper, *, remainder_M=None,
                 wind_bound: float = 0.0, compiled="auto"):
        if not isinstance(model, DiscreteModel):
            raise InvalidInputError(f"model: expected a DiscreteModel, got {type(model).__name__}")
        self.model, self.horizon = model, int(horizon)
        N, nx, nu, nd = self.horizon, model.nx, model.nu, model.nd
        shapes = _argument_shapes(N, nx, nu, nd)
        if remainder_M is None:
            blocks = (np.zeros(shapes["half_xx"]), np.zeros(shapes["half_cross"]), np.zeros(shapes["half_dd"]))
        else:
            blocks = remainder_blocks(np.asarray(remainder_M, dtype=float), nx, nd)
        constants = dict(zip(CONSTANTS, (L_Q, L_R, u_lower, u_upper, [float(wind_bound)], *blocks), strict=True))
        for name, value in constants.items():
            if np.shape(value) != shapes[name]:
                raise InvalidInputError(f"{name}: expected shape {shapes[name]}, got {np.shape(value)}")
        self._constants = np.concatenate([np.ravel(np.asarray(v, dtype=float)) for v in constants.values()])
        self._sizes = [int(np.prod(shapes[k])) for k in ARGUMENTS]
        self._shapes = {k: shapes[k] for k in ARGUMENTS}
        self._p_size = sum(self._sizes)
        # Where each output lies in the one flat array, in the order of output_shapes: name -> (offset, size,
        # shape); the vectors are slices as they are (shape None), the matrices reshaped (PassData).
        self._layout, offset = {}, 0
        for name, shape in output_shapes(N, nx, nu, nd).items():
            size = int(np.prod(shape))
            self._layout[name] = (offset, size, shape if len(shape) > 1 else None)
            offset += size
        self._out_size = offset
        # The rollout's one vector [x | A | B_u | B_d] (DiscreteModel.rollout_jacobians) is the argument vector's
        # first block as it is: copied in one piece when a linearization's arrays are its views.
        self._rollout_size = sum(self._sizes[:4])
        # The zeros compiled in (compiled.scalar_form): the Jacobians' structural zeros and the constants' zeros.
        jac = jacobian_nonzeros(model, N)
        p_nonzero = np.concatenate([jac[k].ravel() if k in jac else np.ones(size, dtype=bool)
                                    for k, size in zip(ARGUMENTS, self._sizes, strict=True)])
        self.compiled = CompiledFunction(build_pass_function(N, nx, nu, nd), N, compiled, "pass function",
                                         nonzero=(p_nonzero, self._constants != 0.0))
        #: Which entries of the output vector are not identically zero (the cone function's zeros), or None
        #: above SCALAR_MAX_HORIZON (the MX form).
        self.nonzero_out = structural_nonzeros(self.compiled.vm) if self.compiled.vm.is_a("SXFunction") else None

    @property
    def mode(self) -> str:
        """``"compiled"``, ``"vm"`` or ``"vm, compiling"``."""
        return self.compiled.mode

    # ------------------------------------------------------------------ evaluation
    def __call__(self, lin: Linearization, x_ref, u_ref, L_P) -> PassData:
        """Evaluate one pass (module docstring).

        Parameters
        ----------
        lin : Linearization
            The rollout and its Jacobians (:meth:`DiscreteModel.rollout_jacobians`); its
            residual is zero (a rollout), as (9) is condensed here.
        x_ref : numpy.ndarray, shape (N + 1, nx)
        u_ref : numpy.ndarray, shape (N, nu)
        L_P : numpy.ndarray, shape (nx, nx)
            Factor of the terminal weight ``P`` (``L_P' L_P = P``).

        Notes
        -----
        The per-step hot path: the shapes are not checked here (the caller's step validated
        its inputs); every returned array is new.
        """
        b, new = self.compiled.buffer()
        if new:
            p = np.empty(self._p_size)
            b.arrays["p"], b.arrays["out"] = p, np.empty(self._out_size)
            b.buf.set_arg(0, memoryview(p))
            b.buf.set_arg(1, memoryview(self._constants))
            b.buf.set_res(0, memoryview(b.arrays["out"]))
            # Each argument's view of p, in its numpy shape: an assignment into a view made once costs a third
            # of np.concatenate's call; the rollout's first four in one piece besides (below).
            views, start = {}, 0
            for name, size in zip(ARGUMENTS, self._sizes, strict=True):
                views[name] = p[start:start + size].reshape(self._shapes[name])
                start += size
            b.arrays["views"] = (p[:self._rollout_size], *(views[k] for k in ARGUMENTS))
        rollout, x, A, B_u, B_d, u, d, x_ref_in, u_ref_in, L_P_in = b.arrays["views"]
        base = lin.x.base
        if base is not None and base.size == rollout.size and lin.B_d.base is base:  # a rollout's views, in order
            rollout[...] = base
        else:
            x[...], A[...], B_u[...], B_d[...] = lin.x, lin.A, lin.B_u, lin.B_d
        u[...], d[...], x_ref_in[...], u_ref_in[...], L_P_in[...] = lin.u, lin.d, x_ref, u_ref, L_P
        b.run()
        # new for the caller, who keeps it (a pass's data outlives the next call)
        return PassData(lin, b.arrays["out"].copy(), self._layout)

__all__ = [
    "ARGUMENTS", "CONSTANTS", "PassData", "PassFunction", "build_pass_function", "jacobian_nonzeros", "output_shapes",
    "remainder_blocks",
    "split_vector", "tube_widths",
]
