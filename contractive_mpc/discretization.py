"""The one discrete map ``x+ = F(x, u, d)`` used for simulation and linearization.

docs/design.md, decision 6: a fixed-step classical Runge-Kutta (RK4) integration of the
model's ``f`` over one sampling period ``Ts``, split into ``substeps`` equal steps, with
``u`` and ``d`` held constant over the period (zero-order hold). The plant in the
simulator *is* this map, and the matrices of eq. (11) are its exact derivatives,
obtained by algorithmic differentiation of the same expression (CasADi), not by
finite differences.

Arrays are time-major: a trajectory ``x`` has shape ``(N + 1, nx)`` and ``x[i]`` is
``x_{k+i|k}``.

Evaluation (docs/design.md, decision 13)
---------------------------------------
The per-step rollout Jacobians are one CasADi function per horizon (``mapaccum``), called
through a ``casadi.FunctionBuffer`` that reads the numpy inputs and writes the outputs in
place: about 4 us of call overhead, against 90-200 us for ``Function.__call__`` with its
conversions to and from ``DM`` (N = 3, measured). Where a C compiler is present the same
function runs as compiled C (:mod:`contractive_mpc.codegen`), 6-11x faster per call on
the same path (10-14x against the former ``Function.__call__`` path) and bit-identical to
CasADi's virtual machine (VM):

* ``compiled="auto"`` (default): a library already in the cache is loaded at the first
  call of a horizon; otherwise the VM runs while the library is compiled in a background
  thread (about 3 s of one core, at low priority), and the first call after it is ready
  uses it. Nothing waits for the compiler, and since both give the same bits, when the
  switch happens changes no result. ``CONTRACTIVE_MPC_COMPILE=0`` keeps "auto" on the VM.
* ``compiled=True``: compile at the first call of a horizon and wait (benchmarks), or use
  :meth:`DiscreteModel.compile_rollouts` ahead of a run.
* ``compiled=False``: the VM only.

A fallback to the VM (no compiler, a failed compile, a cache folder that cannot be written
or that another user could write) is one :class:`~contractive_mpc.codegen.CompiledCodeWarning`
per process and reason; the results are the same, only slower.
"""

from __future__ import annotations

import numbers
import os
import threading
from functools import cached_property

import casadi as ca
import numpy as np

from .errors import InvalidInputError, InvalidTypeError, NonFinitePredictionError
from .models.base import Model
from .validation import all_finite, as_array, positive_float, positive_int

#: Values of ``DiscreteModel(..., compiled=...)``.
COMPILED_MODES = ("auto", True, False)


def check_real(name: str, value, what: str = "a number"):
    """Refuse strings, bools and other non-numbers before a numeric check (no silent ``float("0.1")``).

    Parameters
    ----------
    name : str
        Argument name for the message.
    value : object
        The value.
    what : str, optional
        What was expected, for the message (e.g. ``"a positive number of seconds"``).

    Returns
    -------
    numbers.Real
        ``value`` itself: an ``int``, ``float`` or numpy real scalar, not a ``bool``.

    Raises
    ------
    InvalidInputError
        Otherwise; the error is also a ``TypeError``.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise InvalidTypeError(f"{name}: expected {what}, got {type(value).__name__} {value!r:.60}")
    return value


def check_model_type(model, cls: type, expected: str):
    """Return ``model`` if it is a ``cls``; else raise naming the argument and what was expected.

    Raises
    ------
    InvalidInputError
        Also a ``TypeError``.
    """
    if not isinstance(model, cls):
        raise InvalidTypeError(f"model: expected {expected}, got {type(model).__name__} {model!r:.60}")
    return model


def check_finite_prediction(x: np.ndarray, n: int, *arrays: np.ndarray) -> None:
    """Raise :class:`~contractive_mpc.errors.NonFinitePredictionError` unless ``x`` and ``arrays`` are finite.

    Parameters
    ----------
    x : numpy.ndarray, shape (N + 1, nx)
        A prediction.
    n : int
        Its horizon N, for the message.
    *arrays : numpy.ndarray
        Further arrays that must be finite (the Jacobians along ``x``).
    """
    base, size = x.base, x.size
    for a in arrays:  # views of one vector (DiscreteModel.rollout_jacobians)? Then one pass over it
        if base is None or a.base is not base:
            base = None
            break
        size += a.size
    if base is not None and base.size == size:
        if all_finite(base):
            return
    elif np.isfinite(x).all() and all(np.isfinite(a).all() for a in arrays):
        return
    bad = np.flatnonzero(~np.isfinite(x).all(axis=1))
    where = f"from x[{int(bad[0])}] on" if bad.size else "in its Jacobians"
    raise NonFinitePredictionError(
        f"the nonlinear prediction over the horizon (N = {n}) is not finite {where}: the model diverges, the state "
        "or the inputs are far outside the model's range (such as body rates of thousands of rad/s)")


class _StackedCall:
    """Evaluate ``(x, u, d) -> (X, A, B_u, B_d)`` over N stages in place, through a ``FunctionBuffer``.

    The CasADi function returns ``X`` as an (nx, N) matrix and each Jacobian as the
    horizontal stack of N blocks, column-major, with structural zeros left out. In C order
    an (nx, N) column-major matrix is the (N, nx) array the package uses. The outputs are
    written into one vector the buffer owns (its pointers set once); a call scatters every
    nonzero (``X``'s and the Jacobians') into one new zero vector, by one index map computed
    once from the sparsity patterns, whose (N, nx, ncols) views are returned.

    One buffer per Python thread (creating one costs about 3.5 us, a tenth of a compiled
    N = 3 call), its pointers set once into arrays it owns; every call copies its arguments
    in, and every returned array is new (callers keep them, e.g. one
    :class:`~contractive_mpc.linearization.Linearization` per pass of Algorithm 2).
    """

    def __init__(self, fn: ca.Function, n: int, nx: int, cols: tuple[int, int, int], mode: str):
        self.fn, self.mode = fn, mode
        self._local = threading.local()
        self.nnz = [fn.sparsity_out(k).nnz() for k in range(fn.n_out())]
        self.shapes = [(n, nx, c) for c in cols]
        self.sizes = [n * nx * c for c in cols]
        # Where each Jacobian nonzero goes in the one vector of the three (N, nx, ncols) arrays, in order.
        offsets = np.cumsum([0, *self.sizes[:-1]])
        self.scatter = np.concatenate([offset + self._destinations(fn.sparsity_out(k + 1), nx, c)
                                       for k, (c, offset) in enumerate(zip(cols, offsets, strict=True))])
        out0 = fn.sparsity_out(0)
        x_dest = np.arange(n * nx) if out0.is_dense() else self._destinations(out0, nx, 1)  # a sparse X too
        # Where every output nonzero goes in the one new vector [x0 | X | A | B_u | B_d], by whether x0 leads it.
        self.dest = {lead: np.concatenate([lead + x_dest, lead + n * nx + self.scatter]) for lead in (0, nx)}
        self.total = {lead: lead + n * nx + sum(self.sizes) for lead in (0, nx)}

    @staticmethod
    def _destinations(sp: ca.Sparsity, nx: int, cols: int) -> np.ndarray:
        """Flat C-order index in an (N, nx, cols) array of each nonzero of an (nx, N * cols) stack."""
        rows, stacked = (np.asarray(v, dtype=np.int64) for v in sp.get_triplet())
        if cols == 0:
            return np.zeros(0, dtype=np.int64)
        stage, col = np.divmod(stacked, cols)
        return stage * nx * cols + rows * cols + col

    def _buffer(self):
        """This thread's ``(run, arguments, nonzeros of X, nonzeros of the Jacobians)``, every pointer set once.

        The arguments are copied into arrays the buffer owns: a pointer costs about 1.5 us to set from
        Python (SWIG), a copy of a few dozen numbers a third of that.
        """
        state = getattr(self._local, "buffer", None)
        if state is None:
            buf, run = self.fn.buffer()
            args = [np.empty(self.fn.nnz_in(i)) for i in range(3)]
            for i, arg in enumerate(args):
                buf.set_arg(i, memoryview(arg))
            out = np.empty(sum(self.nnz))
            start = 0
            for i, k in enumerate(self.nnz):
                buf.set_res(i, memoryview(out[start:start + k]))
                start += k
            # buf is kept: the run function evaluates through it
            state = self._local.buffer = (run, args, out, buf)
        return state

    def __call__(self, a0: np.ndarray, a1: np.ndarray, a2: np.ndarray, x0: np.ndarray | None = None) -> tuple:
        """``(X, A, B_u, B_d)``: views of one new vector, ``X`` (N, nx), or (N + 1, nx) led by ``x0`` when given.

        Inputs float64 of the function's sizes (copied in). One vector holds the four arrays, so that
        one finiteness check covers them (:func:`check_finite_prediction`).
        """
        run, args, out, _ = self._buffer()
        args[0][:] = a0.reshape(-1)
        args[1][:] = a1.reshape(-1)
        args[2][:] = a2.reshape(-1)
        run()
        nx = self.shapes[0][1]
        lead = 0 if x0 is None else nx
        flat = np.zeros(self.total[lead])
        if x0 is not None:
            flat[:nx] = x0
        flat[self.dest[lead]] = out
        start = self.total[lead] - sum(self.sizes)
        a, b = start + self.sizes[0], start + self.sizes[0] + self.sizes[1]
        return (flat[:start].reshape(-1, nx), flat[start:a].reshape(self.shapes[0]), flat[a:b].reshape(self.shapes[1]),
                flat[b:].reshape(self.shapes[2]))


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
    compiled : {"auto", True, False}, optional
        How the per-step rollout Jacobians are evaluated: compiled C when available, else
        compiled in the background meanwhile ("auto"); compiled and waited for (True);
        CasADi's virtual machine only (False). The results are the same bits either way
        (module docstring).

    Raises
    ------
    InvalidInputError
        ``model`` not a :class:`~contractive_mpc.models.base.Model` (the error is also a
        ``TypeError``); ``Ts`` not a positive finite number (a string such as ``"0.1"`` is
        refused, not converted); ``substeps`` not an integer >= 1; ``compiled`` not one of
        :data:`COMPILED_MODES`.

    Notes
    -----
    CasADi builds the map and its first and second derivatives once, as expression graphs
    of the same RK4 recursion, batched over the horizon with ``Function.map`` and
    ``Function.mapaccum``.
    """

    def __init__(self, model: Model, Ts: float = 0.1, substeps: int = 2, *, compiled="auto"):
        self.model = check_model_type(model, Model, "a contractive_mpc Model, e.g. Quadcopter()")
        self.Ts = positive_float("Ts", check_real("Ts", Ts, "a positive number of seconds"))
        self.substeps = positive_int("substeps", substeps)
        if not (compiled is True or compiled is False or (isinstance(compiled, str) and compiled == "auto")):
            raise InvalidInputError(f"compiled: expected 'auto', True or False, got {compiled!r}")
        self.compiled = compiled
        self._maps: dict[tuple[str, int], ca.Function] = {}
        self._calls: dict[tuple[str, int], _StackedCall] = {}  # evaluators by (kind, N)
        self._pending: dict[int, tuple[int, object]] = {}  # N -> (pid, Future) of a background compile

    @property
    def nx(self) -> int:
        """Number of states of the model."""
        return self.model.nx

    @property
    def nu(self) -> int:
        """Number of inputs of the model."""
        return self.model.nu

    @property
    def nd(self) -> int:
        """Number of disturbance inputs of the model."""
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
        nx, nu = self.nx, self.nu
        # Reverse mode (ad_weight 1): one adjoint sweep per state, nx = 12, for the nz = 19 columns of
        # (11) at once; forward mode sweeps per column (docs/design.md, decision 13: the operation counts).
        jac = ca.jacobian(xn, ca.vertcat(x, u, d), {"helper_options": {"ad_weight": 1.0}})
        return ca.Function("F_jac", [x, u, d], [xn, jac[:, :nx], jac[:, nx:nx + nu], jac[:, nx + nu:]])

    @cached_property
    def _hessian(self) -> ca.Function:
        x, u, d, xn = self._symbolic
        z = ca.vertcat(x, u, d)
        jac = ca.jacobian(xn, z)  # (nx, nz)
        # Column-major vec: row a * nx + j of the result holds d/dz of J[j, a].
        return ca.Function("F_hess", [x, u, d], [ca.jacobian(ca.vec(jac), z)])

    def rollout_function(self, n: int) -> ca.Function:
        """The CasADi function of the rollout Jacobians at horizon ``n``, the one the compiled code is built from.

        One call simulates the horizon from ``x_0`` and returns every Jacobian (11) along it
        (CasADi's ``mapaccum``); :meth:`rollout_jacobians` evaluates it, as compiled C when
        :meth:`compile_rollouts` (or ``compiled=``) has built it. For the cache key and the
        library path of :mod:`contractive_mpc.codegen`.

        Parameters
        ----------
        n : int
            Horizon N.

        Returns
        -------
        casadi.Function
        """
        return self._mapped("rollout_jac", positive_int("n", n))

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
            State at the start of the period.
        u : array_like, shape (nu,)
            Input held over the period (zero-order hold).
        d : array_like, shape (nd,), optional
            Disturbance held over the period; zero when omitted.

        Returns
        -------
        numpy.ndarray, shape (nx,)
            Not checked for finiteness: the closed-loop simulator detects a diverging plant
            itself and keeps the log up to that step.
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
            Initial state.
        u : array_like, shape (N, nu)
            Input sequence, ``u[i]`` held over period ``i``.
        d : array_like, shape (N, nd), optional
            Disturbance sequence; zero when omitted.

        Returns
        -------
        numpy.ndarray, shape (N + 1, nx)
            ``x[0] = x0`` and ``x[i + 1] = F(x[i], u[i], d[i])``.

        Raises
        ------
        NonFinitePredictionError
            If the prediction overflows (a state or inputs far outside the model's range).
        """
        x0 = as_array("x0", x0, (self.nx,))
        u = as_array("u", u, (None, self.nu))
        n = u.shape[0]
        d = np.zeros((n, self.nd)) if d is None else as_array("d", d, (n, self.nd))
        out = np.empty((n + 1, self.nx))
        out[0] = x0
        for i in range(n):
            out[i + 1] = self._step(out[i], u[i], d[i]).full().ravel()
        check_finite_prediction(out, n)
        return out

    def rollout_jacobians(self, x0, u, d) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Simulate ``F`` from ``x0`` and return the Jacobians along the result.

        Parameters
        ----------
        x0 : numpy.ndarray, shape (nx,)
            Initial state.
        u : numpy.ndarray, shape (N, nu)
            Input sequence.
        d : numpy.ndarray, shape (N, nd)
            Disturbance sequence.

        Returns
        -------
        x : numpy.ndarray, shape (N + 1, nx)
            The nonlinear prediction, ``x[0] = x0``.
        A, B_u, B_d : numpy.ndarray
            Shapes (N, nx, nx), (N, nx, nu), (N, nx, nd): eq. (11) at ``(x[i], u[i], d[i])``.

        Notes
        -----
        The per-step hot path of every controller, whose public entry points validate their
        inputs once. Here only the shapes are checked (the evaluation reads the arrays'
        memory), not the values. The four arrays are views of one new vector (one finiteness
        check covers them, :func:`check_finite_prediction`); a non-finite prediction is returned as it is
        (:func:`~contractive_mpc.linearization.linearize_rollout` raises on it). Compiled
        or VM: see the module docstring and :meth:`rollout_mode`.
        """
        n = u.shape[0]
        call = self._calls.get(("rollout", n))
        if call is None or self._pending:
            call = self._rollout_call(n)
        x0, u, d = self._buffers(("x0", x0, (self.nx,)), ("u", u, (n, self.nu)), ("d", d, (n, self.nd)))
        return call(x0, u, d, x0)

    def jacobians(self, x, u, d) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``F`` and its exact Jacobians at a batch of points, eq. (11).

        Parameters
        ----------
        x : array_like, shape (N, nx)
            States of the ``N`` points.
        u : array_like, shape (N, nu)
            Inputs of the points.
        d : array_like, shape (N, nd)
            Disturbances of the points.

        Returns
        -------
        F : numpy.ndarray, shape (N, nx)
        A : numpy.ndarray, shape (N, nx, nx)
            ``dF/dx`` at each point.
        B_u : numpy.ndarray, shape (N, nx, nu)
        B_d : numpy.ndarray, shape (N, nx, nd)
        """
        x = as_array("x", x, (None, self.nx))
        u, d = as_array("u", u, (x.shape[0], self.nu)), as_array("d", d, (x.shape[0], self.nd))
        n = x.shape[0] if x.shape[0] > 0 else 1
        x, u, d = self._buffers(("x", x, (n, self.nx)), ("u", u, (n, self.nu)), ("d", d, (n, self.nd)))
        key = ("jac", n)
        if key not in self._calls:
            self._calls[key] = _StackedCall(self._mapped("jac", n), n, self.nx, self._cols(), "vm")
        return self._calls[key](x, u, d)

    def hessians(self, x, u, d) -> np.ndarray:
        """Second derivatives of every component of ``F`` w.r.t. ``z = (x, u, d)``.

        Parameters
        ----------
        x : array_like, shape (K, nx)
            States of the ``K`` points.
        u : array_like, shape (K, nu)
            Inputs of the points.
        d : array_like, shape (K, nd)
            Disturbances of the points.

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

    # ------------------------------------------------------------------ compiled or VM
    @staticmethod
    def _buffers(*specs) -> list[np.ndarray]:
        """C-contiguous float64 arrays of exactly the given shapes (a buffer reads their memory as it is)."""
        out = []
        for name, value, shape in specs:
            arr = np.ascontiguousarray(value, dtype=float)
            if arr.shape != shape:
                raise InvalidInputError(f"{name}: expected shape {shape}, got {arr.shape}")
            out.append(arr)
        return out

    def _cols(self) -> tuple[int, int, int]:
        return (self.nx, self.nu, self.nd)

    def _rollout_call(self, n: int) -> _StackedCall:
        """The evaluator of the rollout Jacobians at horizon ``n`` (module docstring: which one)."""
        # Imported here, off the per-step path: `import contractive_mpc` does not load the compiler
        # machinery, and `python -m contractive_mpc codegen` loads it only when it compiles.
        from . import codegen

        key = ("rollout", n)
        pending = self._pending.get(n)
        if pending is not None:
            pid, future = pending
            # pop, not del: two threads sharing a model may both get here
            if pid != os.getpid():  # a forked child: the compile ran in the parent's worker thread
                self._pending.pop(n, None)
                self._calls.pop(key, None)
            elif not future.done():
                return self._calls[key]  # the VM until the library is ready
            else:
                self._pending.pop(n, None)
                self._use_library(n, future)
                return self._calls[key]
        if key in self._calls:
            return self._calls[key]
        vm = self._mapped("rollout_jac", n)
        self._calls[key] = _StackedCall(vm, n, self.nx, self._cols(), "vm")
        if self.compiled is True or (self.compiled == "auto" and not codegen.compile_disabled()):
            self._try_compiled(n, wait=self.compiled is True)
        return self._calls[key]

    def _try_compiled(self, n: int, *, wait: bool, quiet: bool = False) -> None:
        """Install the compiled evaluator: from the cache, compiled now (``wait``) or in the background.

        A failure is a notice and the VM stays, unless ``quiet`` (then it is raised).
        """
        from . import codegen

        vm = self._mapped("rollout_jac", n)
        try:
            fn = codegen.load_cached(vm, n)
            if fn is None and wait:
                fn = codegen.compile_function(vm, n)
            elif fn is None:
                self._pending[n] = (os.getpid(), codegen.compile_in_background(vm, n))
                return
        except codegen.UnsafeCacheError as exc:
            if quiet:
                raise
            codegen.notice("unsafe cache", f"compiled code not loaded, the cache is not private: {exc}")
            return
        except codegen.CompileError as exc:
            if quiet:
                raise
            codegen.notice(exc.reason, f"rollout Jacobians not compiled ({exc})")
            return
        self._calls[("rollout", n)] = _StackedCall(fn, n, self.nx, self._cols(), "compiled")

    def _use_library(self, n: int, future) -> None:
        """Load what a background compile produced (here, in the thread that evaluates the function)."""
        from . import codegen

        try:
            future.result()
        except codegen.CompileError as exc:
            codegen.notice(exc.reason, f"rollout Jacobians not compiled ({exc})")
            return
        self._try_compiled(n, wait=False)
        self._pending.pop(n, None)  # loaded, or nothing left to wait for

    def rollout_mode(self, n: int) -> str:
        """How :meth:`rollout_jacobians` evaluates at horizon ``n`` now.

        Parameters
        ----------
        n : int
            Horizon N.

        Returns
        -------
        str
            ``"compiled"``, ``"vm"`` (CasADi's virtual machine), ``"vm, compiling"`` (a
            background compile is under way) or ``"not built"`` (no call at this horizon yet).
        """
        n = positive_int("n", n)
        if n in self._pending:
            self._rollout_call(n)  # picks up a finished compile
        call = self._calls.get(("rollout", n))
        if call is None:
            return "not built"
        return call.mode + (", compiling" if n in self._pending else "")

    def compile_rollouts(self, horizons, *, wait: bool = True) -> dict[int, str]:
        """Compile the rollout Jacobians of these horizons now, ahead of a timed or a long run.

        Parameters
        ----------
        horizons : int or iterable of int
            Horizons N.
        wait : bool, optional
            Wait for the compiler (True) or compile in the background (False).

        Returns
        -------
        dict of int to str
            :meth:`rollout_mode` of each horizon afterwards.

        Raises
        ------
        contractive_mpc.codegen.CompileError
            No compiler, a failed compile, or a cache folder that cannot be written.
        contractive_mpc.codegen.UnsafeCacheError
            A cache folder or library that another user could write (nothing is loaded).
        """
        horizons = [horizons] if isinstance(horizons, (int, np.integer)) else list(horizons)
        horizons = [positive_int("horizons", n) for n in horizons]
        for n in horizons:
            call = self._rollout_call(n)
            if call.mode == "compiled":
                continue
            if n in self._pending:
                if not wait:
                    continue
                self._pending.pop(n)[1].result()  # the background compile, finished here (or its error)
            self._try_compiled(n, wait=wait, quiet=True)
        return {n: self.rollout_mode(n) for n in horizons}
