"""One BLAS thread on the solve path, so that wall time equals CPU time on a shared machine.

Why
---
numpy and scipy each load their own OpenBLAS, whose worker threads wake up on some of the
small dense products of a control step. On a machine where every core is busy (a shared
JupyterHub, a CI runner, two compare workers on two cores) the step then waits for its
worker threads to be scheduled: a tube solve took 3.7 ms wall against 1.5 ms of CPU, a
loaded closed-loop step 31 ms against 5.7 ms (issue 12). The problems here are small
(N = 3: matrices of 12 x 12), so one thread loses nothing; ``benchmarks/bench_threads.py``
measures both effects (docs/design.md, decision 14).

API
---
:func:`single_blas_thread` is a context manager for the per-step path: every BLAS library
loaded in the process runs one thread inside it, and the previous counts come back on
exit. It is re-entrant (an outer block owns the limit, inner ones cost a counter) and
costs a few microseconds per block: it reads each library's count through the handles of
one :class:`threadpoolctl.ThreadpoolController`, built once (about 2-10 ms) on first use,
and writes only the counts that are not already 1.

:func:`pin_blas_threads` is the one-shot, process-wide form: the limit stays until
:func:`restore_blas_threads`, and :func:`single_blas_thread` does nothing in between.

Threads: OpenBLAS's pthreads build has one process-wide thread pool. The blocks of all
Python threads share one nesting count under a lock: the first block to open sets the
limit, the last to close restores it.
"""

from __future__ import annotations

import threading

import threadpoolctl

from .errors import InvalidInputError

__all__ = ["blas_libraries", "blas_threads", "pin_blas_threads", "restore_blas_threads", "single_blas_thread"]

_lock = threading.Lock()
# (lib, get, set) of every BLAS library found, and of those that can run threads; see _accessors.
_libraries: list[tuple] | None = None
_threaded: list[tuple] = []
_depth = 0  # nesting depth of single_blas_thread blocks, over all Python threads
_saved: list[tuple] = []  # (set, count) of the libraries the outermost block changed
_pinned: list[tuple] | None = None  # (set, count) to restore after pin_blas_threads


def blas_libraries(*, refresh: bool = False) -> list:
    """The BLAS libraries loaded in this process, as threadpoolctl library controllers.

    Parameters
    ----------
    refresh : bool, optional
        Scan the loaded libraries again (a BLAS loaded after the first call, e.g. by a
        solver imported later, is seen only then).

    Returns
    -------
    list of threadpoolctl.LibController
        ``user_api == "blas"``; each has ``filepath``, ``get_num_threads()`` and
        ``set_num_threads(n)``.
    """
    global _libraries, _threaded
    if _libraries is None or refresh:
        # The scan walks every loaded shared object (dl_iterate_phdr): milliseconds, so once.
        controller = threadpoolctl.ThreadpoolController()
        _libraries = [(lib, *_accessors(lib)) for lib in controller.select(user_api="blas").lib_controllers]
        # A build without threading ("disabled", e.g. the OpenBLAS of SCS's wheel) never runs two.
        _threaded = [entry for entry in _libraries if getattr(entry[0], "threading_layer", None) != "disabled"]
    return [lib for lib, _, _ in _libraries]


def _accessors(lib) -> tuple:
    """``(get, set)`` thread-count functions of one library, the cheapest available.

    For OpenBLAS built with pthreads (numpy's and scipy's wheels) these are the library's
    own ``openblas_get/set_num_threads``, called through ctypes: about 0.3 us a call,
    against 1-2 us through threadpoolctl's methods, which look the symbol up and
    arbitrate between Python threads at every call (the lock of this module does that
    here). Any other library (MKL, BLIS, OpenBLAS on OpenMP, a threadpoolctl without the
    attributes used) goes through threadpoolctl's public methods.
    """
    if getattr(lib, "internal_api", None) == "openblas" and getattr(lib, "threading_layer", None) == "pthreads":
        try:
            prefix, suffix = lib._symbol_prefix, lib._symbol_suffix  # threadpoolctl >= 3.2
            get = getattr(lib.dynlib, f"{prefix}openblas_get_num_threads{suffix}")
            put = getattr(lib.dynlib, f"{prefix}openblas_set_num_threads{suffix}")
        except AttributeError:
            pass
        else:
            return get, put
    return lib.get_num_threads, lib.set_num_threads


def blas_threads() -> dict[str, int | None]:
    """Current thread count of every loaded BLAS library, by file path."""
    return {lib.filepath: lib.get_num_threads() for lib in blas_libraries()}


def _limit(n: int) -> list[tuple]:
    """Set every BLAS library above ``n`` threads to ``n``; return ``(set, count)`` of those changed."""
    if _libraries is None:
        blas_libraries()
    changed = []
    for _, get, put in _threaded:
        count = get()
        if count is not None and count > n:
            put(n)
            changed.append((put, count))
    return changed


def _restore(changed: list[tuple]) -> None:
    for put, count in changed:
        put(count)


class _SingleBlasThread:
    """The re-entrant context manager returned by :func:`single_blas_thread`."""

    __slots__ = ()

    def __enter__(self):
        global _depth, _saved
        with _lock:
            _depth += 1
            if _depth == 1 and _pinned is None:
                _saved = _limit(1)
        return self

    def __exit__(self, *exc) -> None:
        global _depth, _saved, _pinned
        with _lock:
            _depth -= 1
            if _depth == 0 and _saved:
                changed, _saved = _saved, []
                if _pinned is None:
                    _restore(changed)
                else:  # pinned inside the block: the pin owns the counts from before the block
                    _pinned = _pinned + changed  # restored last, so the originals win


_SINGLE = _SingleBlasThread()


def single_blas_thread() -> _SingleBlasThread:
    """Context manager: one thread in every BLAS library inside the block.

    Returns
    -------
    context manager
        Re-entrant; on exit of the outermost block the previous thread counts are
        restored. Inside a :func:`pin_blas_threads` period it does nothing.

    Examples
    --------
    >>> from contractive_mpc.threads import single_blas_thread
    >>> with single_blas_thread():
    ...     pass  # solve here
    """
    return _SINGLE


def pin_blas_threads(n: int = 1) -> None:
    """Limit every loaded BLAS library to ``n`` threads until :func:`restore_blas_threads`.

    Parameters
    ----------
    n : int, optional
        Threads per library (1: wall time equals CPU time on a busy machine).

    Raises
    ------
    InvalidInputError
        If ``n`` is not an integer >= 1.
    """
    global _pinned
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InvalidInputError(f"n: expected an integer >= 1, got {n!r}")
    with _lock:
        if _pinned is not None:  # a new limit: back to the original counts first
            _restore(_pinned)
            _pinned = None
        _pinned = _limit(n)


def restore_blas_threads() -> None:
    """Undo :func:`pin_blas_threads`: every library gets back the count it had before."""
    global _pinned
    with _lock:
        if _pinned is not None:
            changed, _pinned = _pinned, None
            _restore(changed)
