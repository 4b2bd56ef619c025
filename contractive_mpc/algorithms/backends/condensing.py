"""Condensing: the equality rows of a compiled QP eliminated numerically, the small dense QP solved by DAQP.

Why
---
The QP of every controller (problem (14), and the problem without its cones that the
QP-first screening solves) compiles to ``n = 120`` variables and 108 equality rows at
N = 3 (initial state, LTV model (9), and one auxiliary definition per residual entry of
the ``sum_squares`` terms), yet its decision space is only ``du``: 12 numbers and their
24 bounds. Handed to DAQP whole, the equalities take nearly all of its time a solve
(measured: docs/design.md, "Facts measured"). Eliminating them
once per solve with triangular solves leaves a 12-variable dense QP.

How
---
Everything is derived from the compiled cvxpy data of
:class:`~contractive_mpc.algorithms.backends.compiled.CompiledProblem`
(``min 1/2 x'Px + q'x`` s.t. ``A_z x + b_z = 0``, ``A_n x + b_n >= 0``, variable bounds),
by generic linear algebra; nothing here knows the MPC problem.

*Structure, once* (:class:`CondensingPlan`). A pivot is an entry of an equality row whose
value does not depend on the Parameters (cvxpy's parameter tensor has only the constant
column in its row) and is nonzero: then the pivot block is nonsingular for every value of
the Parameters, e.g. when a thrust column of ``B_u`` vanishes (``2 b Omega`` at ``Omega =
0``). Rows are eliminated greedily: a column that occurs in exactly one remaining equality
row, with a constant coefficient there, becomes that row's dependent variable and the row
is removed. Columns of inequality rows and bounded variables are taken last, so that the
inputs stay free and their box stays a box. In removal order the dependent block ``T =
A_z[rows, D]`` is upper triangular (a pivot column occurs in no row removed after it),
with constant nonzero diagonal. For the package's problems every equality row is
eliminated: the auxiliary definitions first, then the model (9) from the last stage back,
then the initial state. Rows that cannot be eliminated this way stay as equality rows of
the condensed QP (DAQP takes them as equalities).

The dependent variables are then grouped in *levels* (a variable's level is one more than
the highest level among the dependent variables of its row): the rows of one level depend
only on lower levels, and within a level the pivot block is diagonal. For (14) there are
N + 2 levels: the initial state and the inputs' residuals, then each stage's state with the
residual of the stage before, then the terminal residual. The free variables are ordered by
how many dependent variables they reach (the first inputs first), so that each row of ``Z``
below is structurally zero beyond a prefix of its columns, computed once.

*Per solve* (:meth:`CondensingPlan.condense`). With ``y`` the free variables and ``x_D``
the dependent ones, the pivot rows ``T x_D + A_F y + b_piv = 0`` give ``x = Z [1; y]``
with ``Z_D = -T^{-1} [b_piv, A_F]`` and ``Z_F = [0, I]``, by forward substitution one level
at a time (one small dense product per level, on the prefix of the columns that can be
nonzero). The condensed QP is ``min 1/2 y'Hy + f'y`` with ``H = Z_y' P Z_y`` and
``f = Z_y'(P z_0 + q)`` (for a diagonal ``P``, as cvxpy's ``sum_squares`` gives, ``H = X'X``
with ``X = sqrt(P) Z`` over row groups of similar prefix width), and the kept rows
``A_r Z [1; y] + b_r``. Inequality rows with one constant entry in a free column are simple
bounds of ``y`` for DAQP (so are bounds of free variables); bounds of dependent variables
become two-sided rows. Measured against one dense triangular solve and one sparse one on
the same partition: ``benchmarks/bench_qp.py``, section 2.

*Duals.* The compiled QP's multipliers are those of cvxpy's QP-solver interfaces (the
convention of :class:`~contractive_mpc.algorithms.backends.daqp_solver.DaqpInPlace` and
``PiqpInPlace``): stationarity reads

    P x + q + A_z' z_z - A_n' z_n + mu = 0,        z_n >= 0,

with ``mu`` the bounds' multipliers (positive at an upper bound). The condensed QP's KKT
conditions are ``Z_y'`` times these, so DAQP's multipliers of the rows it keeps are the
compiled QP's multipliers of the same rows (a simple bound ``y_j >= -b_r / a_r`` taken from
a row ``a_r y_j + b_r >= 0`` gives ``z_r = -lam_j / a_r``). The eliminated rows' multipliers
follow from the stationarity rows of the dependent columns, where they are the only
unknowns: ``T' z_piv = -(P x + q + A_kept' (+-z_kept) + mu)_D``, back substitution through
the levels from the last one down. Stationarity on the free columns then holds by the
condensed KKT conditions, and primal feasibility of the eliminated rows by construction.
"""

from __future__ import annotations

import heapq
import time

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from ...errors import InvalidInputError
from .adapter import InPlaceSolver, RawSolution
from .compiled import CompilationError, CompiledProblem
from .daqp_solver import _DAQP_STATUS, DAQP_RETRY_COLD, DaqpInPlace

#: DAQP's infinity (a bound beyond it is no bound).
_BIG = 1e30


def _constant_entries(compiled: CompiledProblem) -> tuple[np.ndarray, np.ndarray]:
    """Which nonzeros of ``A`` (in ``A_pattern`` order) do not depend on the Parameters, and their values.

    An entry of ``[A b]`` is ``T_A[row] @ [p; 1]``; it is constant when its row of cvxpy's
    parameter tensor has no nonzero outside the column of the constant 1.
    """
    try:
        T_A, order, const_col = compiled._T_A, compiled._A_order, compiled._prog.param_id_to_col[-1]
    except (AttributeError, KeyError) as exc:  # a CompiledProblem without the tensors it documents
        raise CompilationError(f"condensing: cannot read the parameter tensor of the compiled problem ({exc})") from exc
    T = sp.csr_array(T_A[order])
    row_of = np.repeat(np.arange(T.shape[0]), np.diff(T.indptr))
    depends = np.zeros(T.shape[0], dtype=bool)
    depends[row_of[(T.indices != const_col) & (T.data != 0)]] = True
    values = np.asarray(T[:, [const_col]].toarray()).ravel()
    return ~depends & (values != 0), values


class CondensingPlan:
    """The structural partition of a compiled QP into dependent and free variables, and its condensing.

    Built once from the sparsity pattern and the constant entries of the compiled data;
    :meth:`condense` and :meth:`recover` then work on the numbers of one solve.

    Parameters
    ----------
    compiled : CompiledProblem
        A QP (zero and non-negative rows only, optional variable bounds).

    Attributes
    ----------
    n_free : int
        Variables of the condensed QP (the free variables ``y``).
    n_pivots : int
        Equality rows eliminated (= dependent variables).
    leftover : numpy.ndarray
        Equality rows kept as equalities of the condensed QP (none for the package's problems).
    rest_rows : numpy.ndarray
        Rows of the compiled QP kept as rows of the condensed QP: the leftover equalities, then
        the inequality rows that are not simple bounds of ``y``.
    n_bounds : int
        Simple bounds given to DAQP: ``n_free`` (one lower and one upper bound per free
        variable, ``+-1e30`` where there is none) or 0.
    levels : int
        Number of dependency levels of the dependent variables (N + 2 for problem (14)).

    Raises
    ------
    CompilationError
        When the program has cones, or the equality rows leave no variable free.
    """

    def __init__(self, compiled: CompiledProblem):
        c = compiled
        cones = (c.dims.soc, getattr(c.dims, "exp", 0), getattr(c.dims, "psd", []), getattr(c.dims, "p3d", []))
        if any(cones):
            raise CompilationError("condensing: the program has cones; only a QP condenses")
        n, m, zero = c.n, c.m, c.dims.zero
        self.n, self.m, self.zero = n, m, zero
        rows, ptr = c.A_pattern
        rows = np.asarray(rows, dtype=np.int64)
        cols = np.repeat(np.arange(n), np.diff(ptr))
        constant, const_value = _constant_entries(c)

        lb = np.full(n, -np.inf) if c.lower_bounds is None else np.asarray(c.lower_bounds, dtype=float)
        ub = np.full(n, np.inf) if c.upper_bounds is None else np.asarray(c.upper_bounds, dtype=float)
        bounded = (lb > -_BIG) | (ub < _BIG)
        # Columns that should stay free: those of inequality rows and the bounded ones (the box
        # of a free variable stays a box: simple bounds of DAQP).
        protected = bounded.copy()
        protected[cols[rows >= zero]] = True

        pivot_rows, pivot_cols, pivot_entries = _eliminate(rows, cols, constant, const_value, protected, zero)
        k = pivot_rows.size
        is_dep = np.zeros(n, dtype=bool)
        is_dep[pivot_cols] = True
        if k == n:
            raise CompilationError("condensing: the equality rows fix every variable; nothing is left to optimize")
        self.n_pivots = k
        self.leftover = np.setdiff1d(np.arange(zero), pivot_rows)

        # ---- levels: a dependent variable depends on the dependent variables of its row.
        step_of_col = np.full(n, -1, dtype=np.int64)
        step_of_col[pivot_cols] = np.arange(k)
        step_of_row = np.full(m, -1, dtype=np.int64)
        step_of_row[pivot_rows] = np.arange(k)
        in_piv = step_of_row[rows] >= 0
        e_rows, e_cols = step_of_row[rows[in_piv]], cols[in_piv]
        dep_e = is_dep[e_cols] & (step_of_col[e_cols] != e_rows)
        deps = [[] for _ in range(k)]
        for s_, t_ in zip(e_rows[dep_e], step_of_col[e_cols[dep_e]], strict=True):
            if t_ <= s_:
                raise CompilationError("condensing: the pivot block is not triangular (internal error)")
            deps[s_].append(t_)
        level = np.zeros(k, dtype=np.int64)
        for s_ in range(k - 1, -1, -1):  # a row depends on pivots removed after it
            if deps[s_]:
                level[s_] = 1 + max(level[t_] for t_ in deps[s_])
        d_order = np.lexsort((np.arange(k), level))  # steps sorted by level
        self.levels = int(level.max()) + 1 if k else 0

        # ---- free variables. The structural support of each dependent variable's row of Z
        # (the free variables it depends on, through its row and the rows it depends on) is
        # computed once; the free variables are ordered by how many dependent variables they
        # reach (the earliest inputs first for (14)), so that each row of Z is zero beyond a
        # prefix of its columns: the products below use only that prefix.
        free = np.flatnonzero(~is_dep)
        nf = free.size
        free_index = np.full(n, -1, dtype=np.int64)
        free_index[free] = np.arange(nf)
        direct = np.zeros((k, nf), dtype=bool)
        f_e = ~is_dep[e_cols]
        direct[e_rows[f_e], free_index[e_cols[f_e]]] = True
        support = direct
        for s_ in d_order:  # by level: a row's dependencies are on lower levels
            for t_ in deps[s_]:
                support[s_] |= support[t_]
        order = np.lexsort((free, -support.sum(axis=0)))
        free = free[order]
        support = support[:, order]
        self.n_free = nf
        self.perm = np.concatenate([pivot_cols[d_order], free])  # permuted position -> variable
        pos = np.empty(n, dtype=np.int64)
        pos[self.perm] = np.arange(n)
        self._pos = pos
        self.pivot_rows = pivot_rows[d_order]  # the row of each dependent position
        piv_pos = np.empty(k, dtype=np.int64)  # step -> dependent position
        piv_pos[d_order] = np.arange(k)
        diag = const_value[pivot_entries[d_order]] if k else np.zeros(0)
        self._inv_diag = 1.0 / diag
        w = nf + 1  # Z's columns: the constant first, then y
        self.width = w
        self._Z = np.zeros((n, w))
        self._Z[k + np.arange(nf), 1 + np.arange(nf)] = 1.0
        # Columns of Z that can be nonzero in each row (the constant, then a prefix of y).
        support = support[d_order]
        last = np.where(support.any(axis=1), nf - np.argmax(support[:, ::-1], axis=1), 0)
        self._row_width = np.concatenate([1 + last, 2 + np.arange(nf)])

        # ---- per level: B_l (dependent columns of earlier levels) and [b | A_F] in one buffer.
        lev_sorted = level[d_order]
        bounds_of = np.searchsorted(lev_sorted, np.arange(self.levels + 1))
        e_dpos = piv_pos[e_rows]  # dependent position of each pivot-row entry
        e_cpos = pos[e_cols]
        blocks, dst_A, src_A, scale_A, dst_b, src_b = [], [], [], [], [], []
        offset = 0
        entries = np.flatnonzero(in_piv)
        # Each row is stored divided by minus its (constant) pivot, so that a level reads
        # Z_l = B_l Z_<l + R_l with B_l = -T_l,<l / diag and R_l = -[b A_F]_l / diag.
        row_scale = -1.0 / diag
        for lev in range(self.levels):
            s0, s1 = int(bounds_of[lev]), int(bounds_of[lev + 1])
            width = int(self._row_width[s0:s1].max())
            here = (e_dpos >= s0) & (e_dpos < s1)
            dcols = np.unique(e_cpos[here & (e_cpos < k) & (e_cpos != e_dpos)])
            nl = s1 - s0
            B_size = nl * dcols.size
            B = None
            if dcols.size:
                col_index = np.full(k, -1, dtype=np.int64)
                col_index[dcols] = np.arange(dcols.size)
                sel = here & (e_cpos < k) & (e_cpos != e_dpos)
                dst_A.append(offset + (e_dpos[sel] - s0) * dcols.size + col_index[e_cpos[sel]])
                src_A.append(entries[sel])
                scale_A.append(row_scale[e_dpos[sel]])
                B = (offset, nl, dcols.size)
            offset += B_size
            sel = here & (e_cpos >= k)
            dst_A.append(offset + (e_dpos[sel] - s0) * width + 1 + (e_cpos[sel] - k))
            src_A.append(entries[sel])
            scale_A.append(row_scale[e_dpos[sel]])
            dst_b.append(offset + np.arange(nl) * width)
            src_b.append(self.pivot_rows[s0:s1])
            R = (offset, nl, width)
            offset += nl * width
            if dcols.size and dcols[-1] - dcols[0] + 1 == dcols.size:
                dcols = slice(int(dcols[0]), int(dcols[-1]) + 1)
            blocks.append((s0, s1, width, dcols, B, R))
        self._buf = np.zeros(offset)
        self._dst_A = np.concatenate(dst_A) if dst_A else np.zeros(0, dtype=np.int64)
        self._src_A = np.concatenate(src_A) if src_A else np.zeros(0, dtype=np.int64)
        self._dst_b = np.concatenate(dst_b) if dst_b else np.zeros(0, dtype=np.int64)
        self._src_b = np.concatenate(src_b) if src_b else np.zeros(0, dtype=np.int64)
        self._scale_A = np.concatenate(scale_A) if scale_A else np.zeros(0)
        self._scale_b = row_scale[piv_pos[step_of_row[self._src_b]]] if k else np.zeros(0)
        buf = self._buf

        def view(spec):
            return None if spec is None else buf[spec[0]: spec[0] + spec[1] * spec[2]].reshape(spec[1], spec[2])

        self._levels = [(s0, s1, width, dcols, view(B), view(R)) for s0, s1, width, dcols, B, R in blocks]

        # ---- simple bounds of y: inequality rows with one constant entry in a free column.
        counts = np.bincount(rows, minlength=m)
        single = (rows >= zero) & (counts[rows] == 1) & constant & ~is_dep[cols]
        lower_src: dict[int, tuple[int, float]] = {}
        upper_src: dict[int, tuple[int, float]] = {}
        for e in np.flatnonzero(single):
            j, a = int(pos[cols[e]] - k), float(const_value[e])
            (lower_src if a > 0 else upper_src).setdefault(j, (int(rows[e]), a))
        for j in range(nf):  # a native bound keeps its slot (its multiplier is no row's)
            if lb[free[j]] > -_BIG:
                lower_src.pop(j, None)
            if ub[free[j]] < _BIG:
                upper_src.pop(j, None)
        bound_rows = {r for r, _ in lower_src.values()} | {r for r, _ in upper_src.values()}

        def arrays(src):
            js = np.array(sorted(src), dtype=np.int64)
            return (js, np.array([src[j][0] for j in js], dtype=np.int64),
                    np.array([src[j][1] for j in js], dtype=float))

        self._lower_j, self._lower_rows, self._lower_a = arrays(lower_src)
        self._upper_j, self._upper_rows, self._upper_a = arrays(upper_src)
        self.free_lower = np.maximum(lb[free], -_BIG)
        self.free_upper = np.minimum(ub[free], _BIG)
        self.n_bounds = nf if (lower_src or upper_src or np.any(bounded[free])) else 0

        # ---- rows kept: leftover equalities, then the inequalities that are not simple bounds.
        ineq = np.array([r for r in range(zero, m) if r not in bound_rows], dtype=np.int64)
        self.rest_rows = np.concatenate([self.leftover, ineq]).astype(np.int64)
        self.n_eq_rest = int(self.leftover.size)
        rest_pos = np.full(m, -1, dtype=np.int64)
        rest_pos[self.rest_rows] = np.arange(self.rest_rows.size)
        in_rest = rest_pos[rows] >= 0
        self._r_src = np.flatnonzero(in_rest)
        coded = sp.csr_array((np.arange(1.0, self._r_src.size + 1), (rest_pos[rows[in_rest]], pos[cols[in_rest]])),
                             shape=(self.rest_rows.size, n))
        self._r_src = self._r_src[coded.data.astype(np.int64) - 1]  # csr order
        self._A_rest = coded
        # Sign of a kept row in the stationarity residual: +z for equalities, -z for inequalities.
        self._rest_sign = np.where(self.rest_rows < zero, 1.0, -1.0)

        # ---- bounds of dependent variables: two-sided rows of the condensed QP.
        self.dep_bounded = np.flatnonzero(bounded[self.perm[:k]])
        self.dep_lower = np.maximum(lb[self.perm[self.dep_bounded]], -_BIG)
        self.dep_upper = np.minimum(ub[self.perm[self.dep_bounded]], _BIG)

        # ---- P in permuted order: a diagonal (weights d) or a general sparse matrix.
        self._diag = None
        self._P = None
        if c.P_pattern is not None:
            P_rows, P_ptr = c.P_pattern
            P_cols = np.repeat(np.arange(n), np.diff(P_ptr))
            if np.array_equal(P_rows, P_cols):
                self._diag_pos = pos[P_cols]
                self._diag = np.zeros(n)
                self._last_P = None
                self._H_groups = _width_groups(self._diag_pos, self._row_width[self._diag_pos])
            else:
                coded = sp.csr_array((np.arange(1.0, P_rows.size + 1), (pos[P_rows], pos[P_cols])), shape=(n, n))
                self._P_src = coded.data.astype(np.int64) - 1
                self._P = coded

    def condense(self, P_values, q, A_values, b):
        """The condensed QP of one instance.

        Parameters
        ----------
        P_values : numpy.ndarray
            The nonzeros of ``P`` in the compiled pattern.
        q : numpy.ndarray, shape (n,)
            The linear term.
        A_values : numpy.ndarray
            The nonzeros of ``A`` in the compiled pattern.
        b : numpy.ndarray, shape (m,)
            The rows' constants.

        Returns
        -------
        H : numpy.ndarray, shape (n_free, n_free)
        f : numpy.ndarray, shape (n_free,)
        G : numpy.ndarray, shape (len(rest_rows), n_free + 1)
            The kept rows' values ``A_r x + b_r = G [1; y]`` at ``x = Z [1; y]``.
        qp : numpy.ndarray, shape (n,)
            ``q`` in permuted order (for :meth:`recover`).
        """
        Z = self._Z
        buf = self._buf
        buf[self._dst_A] = A_values[self._src_A] * self._scale_A
        buf[self._dst_b] = b[self._src_b] * self._scale_b
        # Level by level (forward substitution through the triangular pivot block): the
        # rows of level l read diag_l x_l + T_l,<l x_<l + [b A_F]_l [1; y] = 0, i.e.
        # Z_l = B_l Z_<l + R_l with the rows divided by -diag_l (stored so).
        for s0, s1, width, dcols, B, R in self._levels:
            Zl = Z[s0:s1, :width]
            if B is None:
                Zl[...] = R
            else:
                np.matmul(B, Z[dcols, :width], out=Zl)
                Zl += R
        qp = q[self.perm]
        if self._diag is not None:
            # H = Z' diag(d) Z, row groups of similar width, each over its nonzero prefix.
            # P is positive semidefinite, so d >= 0 and Z'DZ = X'X with X = sqrt(d) Z. The
            # roots are kept while P does not change (cvxpy's sum_squares: P = 2 I, always).
            if self._last_P is None or not np.array_equal(P_values, self._last_P):
                self._diag[self._diag_pos] = P_values
                root = np.sqrt(np.maximum(self._diag, 0.0))
                self._group_roots = [root[where, None] for where, _ in self._H_groups]
                self._last_P = P_values.copy()
            groups = self._H_groups
            if len(groups) == 1 and groups[0][1] == self.width:
                X = Z[groups[0][0]] * self._group_roots[0]
                Hf = X.T @ X
            else:
                Hf = np.zeros((self.width, self.width))
                for (where, width), root in zip(groups, self._group_roots, strict=True):
                    X = Z[where, :width] * root
                    Hf[:width, :width] += X.T @ X
        elif self._P is not None:
            self._P.data[:] = P_values[self._P_src]
            Hf = Z.T @ (self._P @ Z)
        else:
            Hf = np.zeros((self.width, self.width))
        H = Hf[1:, 1:]
        # X'X is symmetric as computed; Z'(PZ) only up to rounding. (DAQP reads H's buffer as
        # C-contiguous without checking: never hand it the view.)
        H = 0.5 * (H + H.T) if self._P is not None else np.ascontiguousarray(H)
        f = Hf[1:, 0] + Z[:, 1:].T @ qp
        if self.rest_rows.size:
            self._A_rest.data[:] = A_values[self._r_src]
            G = self._A_rest @ Z
            G[:, 0] += b[self.rest_rows]
        else:
            G = np.zeros((0, self.width))
        return H, f, G, qp

    def recover(self, y, lam_bounds, lam_rows, lam_dep, P_values, qp):
        """``x``, the multipliers ``z`` of every row, and the objective without its offset.

        Parameters
        ----------
        y : numpy.ndarray
            The condensed QP's solution.
        lam_bounds, lam_rows, lam_dep : numpy.ndarray
            DAQP's multipliers of the simple bounds, of the kept rows, and of the rows
            bounding dependent variables (DAQP's sign: positive at an upper bound).
        P_values, qp : numpy.ndarray
            As given to and returned by :meth:`condense` for the same instance.
        """
        n, k = self.n, self.n_pivots
        Z = self._Z
        xp = Z[:, 1:] @ y + Z[:, 0]
        x = np.empty(n)
        x[self.perm] = xp
        z = np.zeros(self.m)
        z[self.rest_rows] = lam_rows
        # A row a y_j + b >= 0 taken as a simple bound: its part of stationarity, -a z, is
        # DAQP's bound multiplier lam_j (negative at a lower bound): z = -lam_j / a.
        if self._lower_j.size:
            z[self._lower_rows] = np.maximum(-lam_bounds[self._lower_j], 0.0) / self._lower_a
        if self._upper_j.size:
            z[self._upper_rows] = np.maximum(lam_bounds[self._upper_j], 0.0) / -self._upper_a
        if self._diag is not None:
            Px = self._diag * xp
        elif self._P is not None:
            Px = self._P @ xp
        else:
            Px = np.zeros(n)
        value = 0.5 * float(xp @ Px) + float(qp @ xp)
        if k:
            # Stationarity on the dependent columns, P x + q + A_z' z_z - A_n' z_n + mu = 0,
            # with the pivot rows' z unknown: T' z_piv = -(P x + q + sum over kept rows + mu)_D.
            acc = -(Px[:k] + qp[:k])
            if self.rest_rows.size:
                acc -= (self._A_rest.T @ (self._rest_sign * lam_rows))[:k]
            if self.dep_bounded.size:
                acc[self.dep_bounded] -= lam_dep
            # Back substitution through T' level by level, from the last level down. With
            # B_l = -T_l,<l / diag_l and u = diag z: u_j = acc_j + sum_i (B_l)_ij u_i over the
            # rows i of later levels that use x_j.
            for s0, s1, _, dcols, B, _ in reversed(self._levels):
                if B is not None:
                    acc[dcols] += B.T @ acc[s0:s1]
            z[self.pivot_rows] = acc * self._inv_diag
        return x, z, value


#: What one more product costs in Python overhead, in multiply-adds of BLAS (docs/design.md, "Facts measured").
_GROUP_OVERHEAD = 50_000


def _width_groups(positions: np.ndarray, widths: np.ndarray) -> list[tuple[np.ndarray | slice, int]]:
    """Rows of ``Z`` grouped for ``Z' diag(d) Z``: each group over the widest prefix of its rows.

    The groups are contiguous runs of the rows sorted by width, chosen by dynamic programming
    to minimize ``sum(rows * width**2) + _GROUP_OVERHEAD * groups``.
    """
    if positions.size == 0:
        return []
    order = np.argsort(widths, kind="stable")
    positions, widths = positions[order], widths[order]
    values, ends = np.unique(widths, return_index=False, return_counts=True)
    ends = np.cumsum(ends)  # rows with width <= values[i]: positions[:ends[i]]
    g = values.size
    best = np.full(g + 1, np.inf)
    best[0] = 0.0
    cut = np.zeros(g + 1, dtype=np.int64)
    starts = np.concatenate([[0], ends])
    for j in range(1, g + 1):  # best[j]: the first j distinct widths grouped; the last group from i
        cost = best[:j] + (ends[j - 1] - starts[:j]) * float(values[j - 1]) ** 2 + _GROUP_OVERHEAD
        cut[j] = int(np.argmin(cost))
        best[j] = cost[cut[j]]
    groups = []
    j = g
    while j > 0:
        i = cut[j]
        rows = np.sort(positions[starts[i]: ends[j - 1]])
        if rows[-1] - rows[0] + 1 == rows.size:
            rows = slice(int(rows[0]), int(rows[-1]) + 1)
        groups.append((rows, int(values[j - 1])))
        j = i
    return groups[::-1]


def _eliminate(rows, cols, constant, const_value, protected, zero):
    """Greedy singleton-column elimination of the equality rows (see the module docstring).

    Returns
    -------
    pivot_rows, pivot_cols, pivot_entries : numpy.ndarray
        The eliminated rows, their dependent columns and the pivot entries (indices of the
        CSC entries), in removal order.
    """
    eq = np.flatnonzero(rows < zero)
    col_rows: dict[int, list[tuple[int, int]]] = {}
    row_entries: dict[int, list[int]] = {}
    for e in eq:
        col_rows.setdefault(int(cols[e]), []).append((int(rows[e]), int(e)))
        row_entries.setdefault(int(rows[e]), []).append(int(e))
    count = {col: len(v) for col, v in col_rows.items()}
    removed = np.zeros(zero, dtype=bool)
    heap: list = []

    def push(col):
        # The one remaining row of this column is a candidate if the entry there is constant.
        for r, e in col_rows[col]:
            if not removed[r]:
                if constant[e]:
                    # Unprotected columns first, then the larger pivot, then a stable order.
                    heapq.heappush(heap, (bool(protected[col]), -abs(float(const_value[e])), col, r, e))
                return

    for col, cnt in count.items():
        if cnt == 1:
            push(col)
    pivot_rows, pivot_cols, pivot_entries = [], [], []
    while heap:
        _, _, col, r, e = heapq.heappop(heap)
        if removed[r]:
            continue
        removed[r] = True
        pivot_rows.append(r)
        pivot_cols.append(col)
        pivot_entries.append(e)
        for e2 in row_entries[r]:
            c2 = int(cols[e2])
            count[c2] -= 1
            if count[c2] == 1:
                push(c2)
    as_int = lambda v: np.asarray(v, dtype=np.int64)  # noqa: E731
    return as_int(pivot_rows), as_int(pivot_cols), as_int(pivot_entries)


class DaqpCondensed(InPlaceSolver):
    """DAQP on the condensed QP (:class:`CondensingPlan`), warm-started from the last active set.

    Options are DAQP's settings plus ``condense`` (default True). With ``condense=False``,
    or for a problem the plan refuses (cones, no free variable), the adapter runs
    :class:`~contractive_mpc.algorithms.backends.daqp_solver.DaqpInPlace` (the whole QP, DAQP's
    own equality reduction) instead; :attr:`condensed` says which and :attr:`reason` why not.

    The condensed QP handed to DAQP is ``min 1/2 y'Hy + f'y`` subject to, in DAQP's order:
    simple bounds on ``y`` (when any), the leftover equality rows ``G y = -g`` (sense 5; the
    multiplier is ``z``, as in ``DaqpInPlace``), the kept inequality rows ``-G y <= g``, and
    the bounds of dependent variables as two-sided rows.

    Both DAQP routes start from the active set of the previous solve (the same iteration
    counts, measured): up to :attr:`MODEL_MAX_FREE` free variables a ``daqp.Model`` set up
    once and updated in place (its working set carries over), which saves the set-up of a
    fresh call; above it one ``daqp.solve`` per solve whose ``sense`` marks the constraints
    active at the previous solve, because ``Model.update`` of ``H`` grows beyond a fresh set-up
    for large problems (benchmarks/bench_qp.py, sections 1 and 2b; the numbers in
    docs/design.md, "Facts measured"). :meth:`reset` forgets the active set.

    Parameters
    ----------
    compiled : CompiledProblem
        The problem compiled for DAQP.
    options : dict or None, optional
        DAQP's settings by name and ``condense``, over :attr:`defaults` (checked now).
    """

    name = "DAQP"
    defaults = {**DaqpInPlace.defaults, "condense": True}
    #: Largest number of free variables for the ``daqp.Model`` route (N = 12 for (14)), between
    #: the horizons where it is faster and slower than ``daqp.solve`` (docs/design.md, "Facts measured").
    MODEL_MAX_FREE = 48

    def __init__(self, compiled, options=None):
        super().__init__(compiled, options)
        import daqp

        self._daqp = daqp
        self._settings = {key: value for key, value in self.options.items() if key != "condense"}
        self.plan = None
        self.reason = "" if self.options["condense"] else "condense=False"
        if self.options["condense"]:
            try:
                self.plan = CondensingPlan(compiled)
            except CompilationError as exc:
                self.reason = str(exc)
        self.condensed = self.plan is not None
        if not self.condensed:
            self._dense = DaqpInPlace(compiled, self._settings)
            return
        plan = self.plan
        nb, n_eq, n_rest, n_dep = plan.n_bounds, plan.n_eq_rest, plan.rest_rows.size, plan.dep_bounded.size
        self._nb = nb
        mA = n_rest + n_dep
        self._A = np.zeros((mA, plan.n_free))
        self._upper = np.empty(nb + mA)
        self._lower = np.empty(nb + mA)
        self._cold = np.zeros(nb + mA, dtype=np.int32)
        self._cold[nb: nb + n_eq] = 5  # equalities
        self._warm = self._cold
        self._free_rows = self._cold != 5  # the bounds and rows that may be inactive
        self._lower[nb + n_eq: nb + n_rest] = -_BIG
        if nb:
            self._lower[:nb] = plan.free_lower
            self._upper[:nb] = plan.free_upper

    @classmethod
    def check_options(cls, options):
        condense = options.get("condense", True)
        if not isinstance(condense, bool):
            raise InvalidInputError(f"solver_options: DAQP setting 'condense' must be True or False, got {condense!r}")
        DaqpInPlace.check_options({key: value for key, value in options.items() if key != "condense"})

    def reset(self) -> None:
        """Forget the active set: the DAQP workspace or the warm ``sense`` (or the dense adapter's)."""
        super().reset()
        if self.condensed:
            self._warm = self._cold
        else:
            self._dense.reset()

    def _daqp_solve(self, H, f, A, upper, lower):
        """One DAQP solve from the last active set: ``(y, exitflag, info, lam)``."""
        if self.plan.n_free <= self.MODEL_MAX_FREE:
            if self._solver is None:
                self._solver = self._daqp.Model()
                self._solver.settings = dict(self._settings)
                self._solver.setup(H, f, A, upper, lower, self._cold.copy())
            else:
                # update refuses an empty A (every row a simple bound): leave it out then.
                self._solver.update(H=H, f=f, A=A if A.size else None, bupper=upper, blower=lower)
            y, _, exitflag, info = self._solver.solve()
            if exitflag <= 0:
                self._solver = None  # a failed solve leaves no working set worth keeping
            return np.asarray(y, dtype=float), int(exitflag), info, np.asarray(info["lam"], dtype=float)
        y, _, exitflag, info = self._daqp.solve(H, f, A, upper, lower, self._warm, **self._settings)
        lam = np.asarray(info["lam"], dtype=float)
        if exitflag > 0:
            # DAQP's sense bits: 1 active, 2 at the lower bound, 4 immutable (5: equality).
            warm = self._cold | (lam != 0.0)
            warm[self._free_rows & (lam < 0.0)] |= 2
            self._warm = warm
        else:
            self._warm = self._cold
        return np.asarray(y, dtype=float), int(exitflag), info, lam

    def solve(self) -> RawSolution:
        if not self.condensed:
            return self._dense.solve()
        c, plan = self.compiled, self.plan
        c.read_parameters()
        P_values, q, A_values, b, offset = c.form_values()
        start = time.perf_counter()
        H, f, G, qp = plan.condense(P_values, q, A_values, b)
        nb, n_eq, n_rest = self._nb, plan.n_eq_rest, plan.rest_rows.size
        A, upper, lower = self._A, self._upper, self._lower
        if n_rest:
            A[:n_eq] = G[:n_eq, 1:]
            upper[nb: nb + n_eq] = -G[:n_eq, 0]
            lower[nb: nb + n_eq] = -G[:n_eq, 0]
            np.negative(G[n_eq:, 1:], out=A[n_eq:n_rest])
            upper[nb + n_eq: nb + n_rest] = G[n_eq:, 0]
        if plan.dep_bounded.size:
            Zd = plan._Z[plan.dep_bounded]
            A[n_rest:] = Zd[:, 1:]
            upper[nb + n_rest:] = plan.dep_upper - Zd[:, 0]
            lower[nb + n_rest:] = plan.dep_lower - Zd[:, 0]
        if plan._lower_j.size:
            lower[plan._lower_j] = -b[plan._lower_rows] / plan._lower_a
        if plan._upper_j.size:
            upper[plan._upper_j] = -b[plan._upper_rows] / plan._upper_a
        if np.any(lower > upper):
            # An empty box or row range: infeasible as it stands. daqp.solve says so, but a
            # daqp.Model updated to such bounds reports its previous point optimal (DAQP
            # 0.11.0, measured), so the check is made here for both routes.
            return RawSolution(status=cp.INFEASIBLE, x=None, z=None, value=float("nan"), iterations=0,
                               solver_time=time.perf_counter() - start)
        warm = self._solver is not None or self._warm is not self._cold
        y, exitflag, info, lam = self._daqp_solve(H, f, A, upper, lower)
        if warm and exitflag in DAQP_RETRY_COLD:  # a failed solve left the cold start: once more from it
            y, exitflag, info, lam = self._daqp_solve(H, f, A, upper, lower)
        status = _DAQP_STATUS.get(exitflag, cp.SOLVER_ERROR)
        iterations = int(info["iterations"])
        if status not in cp.settings.SOLUTION_PRESENT:
            return RawSolution(status=status, x=None, z=None, value=float("nan"), iterations=iterations,
                               solver_time=time.perf_counter() - start)
        x, z, value = plan.recover(y, lam[:nb], lam[nb: nb + n_rest], lam[nb + n_rest:], P_values, qp)
        return RawSolution(status=status, x=x, z=z, value=value + offset, iterations=iterations,
                           solver_time=time.perf_counter() - start)
