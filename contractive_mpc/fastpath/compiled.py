"""A CasADi function of the fast path, compiled as the rollout Jacobians are, and called in place.

docs/design.md, decision 13: a function is compiled to C by :mod:`contractive_mpc.codegen`
(the private on-disk cache, ``-O1 -ffp-contract=off``, checked bit for bit against the virtual
machine at a probe point before it is used). ``compiled="auto"`` loads a cached library, or
runs the virtual machine while one worker thread compiles it; ``True`` compiles and waits;
``False`` is the virtual machine only. The results are the same bits either way.

A call goes through a ``casadi.FunctionBuffer`` (one per thread): the caller's numpy arrays
are read and written in place, each pointer set from Python at about 1 us, so the fast
path's functions take few, flat arguments.
"""

from __future__ import annotations

import os
import threading

import casadi as ca

from ..errors import InvalidInputError

#: As for :class:`~contractive_mpc.discretization.DiscreteModel`: compiled C when cached (else compiled
#: in the background meanwhile, "auto"), compiled and waited for (True), the virtual machine (False).
COMPILED_MODES = ("auto", True, False)


class Buffer:
    """One thread's ``casadi.FunctionBuffer`` (``buf``), its ``run``, and the arrays its pointers point into."""

    def __init__(self, fn: ca.Function):
        self.buf, self.run = fn.buffer()
        self.arrays: dict = {}  # kept alive here: the buffer holds raw pointers into them


class CompiledFunction:
    """A CasADi function evaluated compiled or by the virtual machine (module docstring).

    Parameters
    ----------
    fn : casadi.Function
        The function (its own virtual-machine form).
    key : int
        The number the cache key adds to the function's serialization (the horizon).
    compiled : {"auto", True, False}
    what : str
        The function's name in notices.

    Attributes
    ----------
    mode : str
        ``"compiled"``, ``"vm"`` or ``"vm, compiling"``.
    """

    def __init__(self, fn: ca.Function, key: int, compiled="auto", what: str = "function"):
        if not (compiled is True or compiled is False or (isinstance(compiled, str) and compiled == "auto")):
            raise InvalidInputError(f"compiled: expected 'auto', True or False, got {compiled!r}")
        self.vm, self.key, self.what = fn, int(key), what
        self.fn, self.mode, self._pending = fn, "vm", None
        self._local = threading.local()
        self._setup(compiled)

    def _setup(self, compiled) -> None:
        from .. import codegen

        if compiled is False or (compiled == "auto" and codegen.compile_disabled()):
            return
        try:
            fn = codegen.load_cached(self.vm, self.key)
            if fn is None and compiled is True:
                fn = codegen.compile_function(self.vm, self.key)
            elif fn is None:
                self._pending = (os.getpid(), codegen.compile_in_background(self.vm, self.key))
                self.mode = "vm, compiling"
                return
        except codegen.UnsafeCacheError as exc:
            if compiled is True:
                raise
            codegen.notice("unsafe cache", f"compiled code not loaded, the cache is not private: {exc}")
            return
        except codegen.CompileError as exc:
            if compiled is True:
                raise
            codegen.notice(exc.reason, f"{self.what} not compiled ({exc})")
            return
        self._use(fn)

    def _use(self, fn: ca.Function) -> None:
        self.fn, self.mode = fn, "compiled"
        self._local = threading.local()  # buffers belong to one function

    def _poll(self) -> None:
        """Pick up a finished background compile (in the thread that evaluates)."""
        from .. import codegen

        pid, future = self._pending
        if pid != os.getpid():  # a forked child: the compile ran in the parent's worker thread
            self._pending, self.mode = None, "vm"
            return
        if not future.done():
            return
        self._pending, self.mode = None, "vm"
        try:
            future.result()
            fn = codegen.load_cached(self.vm, self.key)
        except (codegen.CompileError, codegen.UnsafeCacheError) as exc:
            codegen.notice(getattr(exc, "reason", "unsafe cache"), f"{self.what} not compiled ({exc})")
            return
        if fn is not None:
            self._use(fn)

    def buffer(self) -> tuple[Buffer, bool]:
        """This thread's :class:`Buffer` of the function in use, and whether it is new.

        A new buffer has no pointer set; the caller sets every pointer it needs before ``run``
        and keeps the arrays of pointers it sets once in ``Buffer.arrays``.
        """
        if self._pending is not None:
            self._poll()
        buffer = getattr(self._local, "buffer", None)
        if buffer is None:
            buffer = self._local.buffer = Buffer(self.fn)
            return buffer, True
        return buffer, False


__all__ = ["COMPILED_MODES", "Buffer", "CompiledFunction"]
