"""CasADi functions compiled to machine code, cached on disk, loaded only from a private folder.

Why
---
CasADi evaluates a :class:`casadi.Function` in its virtual machine (VM). For the per-step
rollout Jacobians of :class:`~contractive_mpc.discretization.DiscreteModel` the C code
CasADi generates for the same function, compiled by gcc, makes a call 6-11x faster
(quadcopter, CPU time on 2 cores, same FunctionBuffer path: 265 -> 45 us at N = 3,
850 -> 78 us at N = 10, 4340 -> 425 us at N = 50; ``benchmarks/bench_codegen.py``) and gives
bit-identical results (see "Flags"). docs/design.md, decision 13 records the measurements
and the choices below.

What this module does
---------------------
:func:`compile_function` generates C for a function (``casadi.CodeGenerator``), compiles
it with the system C compiler into a shared library in the cache folder, and loads it
with ``casadi.external``. :func:`load_cached` only loads, never compiles.
:func:`compile_in_background` runs the compiler in a worker thread and returns a future.

The cache
---------
* Folder: ``$CONTRACTIVE_MPC_CACHE`` if set, else ``$XDG_CACHE_HOME/contractive_mpc``,
  else ``~/.cache/contractive_mpc`` (:func:`cache_dir`); created with mode ``0o700``.
* Key (:func:`cache_key`): SHA-256 of the function's serialization (its content, which
  includes the horizon of a ``mapaccum``), the horizon, the CasADi version, the flags, the
  platform, and :data:`FORMAT` of this module. A library is found under
  ``<function name>_<key>.so``; a stale one is never picked up for changed content. The
  compiler is not part of the key (any C compiler gives the same arithmetic under these
  flags, and the probe below checks it), so a cache filled ahead of time serves a machine
  without one.
* Parallel workers: the compiler writes into a private build folder inside the cache and
  the library is moved into place with ``os.replace`` (atomic on one file system), under
  an advisory lock (``fcntl.flock`` on ``<library>.lock``) so that workers that want the
  same library wait for the first one instead of compiling it again; where ``flock`` is
  unavailable, the first rename wins and the others only repeat work.

Security
--------
The package also runs as root next to untrusted code (the autograder's sandbox user can
write every world-writable folder). Loading a shared library executes its code, so a
library is loaded only if, as ``ssh`` checks its keys (:func:`check_private_dir`,
:func:`check_private_file`):

* the cache folder is owned by this process's effective uid and is not writable by group
  or others;
* every folder above it is owned by this uid or by root and is not writable by group or
  others unless it has the sticky bit (``/tmp``): nobody else can rename the cache away
  and put another in its place;
* the library is a regular file (not a symlink, opened with ``O_NOFOLLOW``), owned by this
  uid and not writable by group or others.

A refused cache raises :class:`UnsafeCacheError` here; :class:`DiscreteModel` turns it into
a :class:`CompiledCodeWarning` and keeps the VM. A library that loads is also evaluated once
at a probe point against the VM and discarded unless the results are identical.

Flags
-----
``-O1`` (:data:`CFLAGS`), chosen by measurement (``benchmarks/bench_codegen.py``): the
generated code is straight-line scalar arithmetic, which -O1 already schedules; -O3 was
as fast (27.6 against 27.9 us per N = 3 evaluation), -O2 and -Os within the noise, and
they took 1.5-2x longer to compile (compiler CPU 3.1 s at -O1 on an idle machine, 3.8 s
against 5.7-5.9 s for -O2 and -O3 under load; nearly independent of N, the horizon being
a loop in the C code). ``-ffp-contract=off`` forbids fused multiply-adds, so the compiled
function rounds exactly as the VM does: the results are bit-identical (200 random points
at N = 3, 10 and 50 in the benchmark, 25 per horizon in the tests), and switching from the
VM to the library in the middle of a run changes no number.

Notices
-------
A fallback to the VM (no compiler, a compile failure, a folder that cannot be written or
is not private) is a :class:`CompiledCodeWarning` (``warnings.warn``), once per process
and reason: a visible, one-line notice that says how to fix or silence it. Progress
(compiling in the background, loaded) goes to the ``contractive_mpc.codegen`` logger at
INFO level, silent by default.

Ahead of time
-------------
``python -m contractive_mpc codegen --horizons 3 10`` compiles the quadcopter's rollout
Jacobians for those horizons into the cache (what a course would run once when it sets up
its image), ``--info`` prints the cache folder and what it holds.
"""

from __future__ import annotations

import atexit
import hashlib
import logging
import os
import platform
import shlex
import shutil
import signal
import stat
import subprocess
import sys
import sysconfig
import tempfile
import threading
import time
import warnings
from concurrent.futures import Future
from pathlib import Path

import casadi as ca
import numpy as np

from .errors import ContractiveMPCError

__all__ = [
    "CACHE_ENV", "CFLAGS", "COMPILE_ENV", "CompileError", "CompiledCodeWarning", "UnsafeCacheError", "cache_dir",
    "cache_key", "check_private_dir", "check_private_file", "compile_function", "compile_in_background",
    "compiler", "load_cached",
]

#: Environment variable naming the cache folder.
CACHE_ENV = "CONTRACTIVE_MPC_CACHE"
#: Environment variable: ``0``, ``off``, ``false`` or ``no`` keep ``compiled="auto"`` on the VM.
COMPILE_ENV = "CONTRACTIVE_MPC_COMPILE"
#: Compiler flags (see "Flags" in the module docstring).
CFLAGS = ("-O1", "-ffp-contract=off", "-fPIC", "-shared")
#: Version of the cache layout and of the way code is generated; part of every key.
FORMAT = 1
#: Seconds a compile may take before it is abandoned (a loaded machine took 35 s at -O3).
COMPILE_TIMEOUT = 600.0
# Set to "1" by the autograder for a submission (contractive_mpc/grader/public.py, SANDBOX_ENV;
# tests/test_codegen.py checks that the two agree). There HOME is a fresh folder per run, so a
# compile would be thrown away and would spend the submission's time: "auto" stays on the VM.
_SANDBOX_ENV = "CONTRACTIVE_MPC_GRADER_SANDBOX"

log = logging.getLogger(__name__)


class CompiledCodeWarning(UserWarning):
    """Compiled code is not used and CasADi's virtual machine runs instead (slower, same results)."""


class CompileError(ContractiveMPCError, RuntimeError):
    """The C compiler is missing or failed, or the cache folder cannot be written.

    Attributes
    ----------
    reason : str
        A short category (``"no compiler"``, ``"compile failed"``, ``"cache not writable"``,
        ``"library differs"``), one notice per process each.
    """

    def __init__(self, message: str, reason: str = "compile failed"):
        super().__init__(message)
        self.reason = reason


class UnsafeCacheError(ContractiveMPCError, PermissionError):
    """The cache folder or a library in it could be written by another user: nothing is loaded from it."""


# ---------------------------------------------------------------------------------------------
# Configuration
# ---------------------------------------------------------------------------------------------


def cache_dir() -> Path:
    """The cache folder: ``$CONTRACTIVE_MPC_CACHE``, else ``$XDG_CACHE_HOME/contractive_mpc``, else ``~/.cache/...``.

    Returns
    -------
    pathlib.Path
        Absolute; not created here.
    """
    explicit = os.environ.get(CACHE_ENV, "").strip()
    if explicit:
        return Path(explicit).expanduser().absolute()
    xdg = os.environ.get("XDG_CACHE_HOME", "").strip()
    base = Path(xdg) if xdg and os.path.isabs(xdg) else Path.home() / ".cache"  # the XDG spec ignores relative paths
    return (base / "contractive_mpc").absolute()


def compiler() -> list[str] | None:
    """The C compiler command: ``$CC`` (split like a shell word list), else ``gcc``, else ``cc``; None if absent."""
    cc = os.environ.get("CC", "").strip()
    if cc:
        words = shlex.split(cc)
        return words if shutil.which(words[0]) else None
    for name in ("gcc", "cc"):
        if shutil.which(name):
            return [name]
    return None


def compile_disabled() -> bool:
    """Whether ``compiled="auto"`` should stay on the VM (``$CONTRACTIVE_MPC_COMPILE`` off, or the grader's sandbox)."""
    off = os.environ.get(COMPILE_ENV, "").strip().lower() in {"0", "off", "false", "no"}
    return off or os.environ.get(_SANDBOX_ENV) == "1"


def cache_key(fn: ca.Function, horizon: int, flags=CFLAGS) -> str:
    """SHA-256 naming the library of ``fn`` (see "The cache" in the module docstring).

    Parameters
    ----------
    fn : casadi.Function
        The function; its serialization is its content.
    horizon : int
        Horizon the function was mapped over (also inside the serialization; kept explicit).
    flags : sequence of str, optional
        Compiler flags.

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    h = hashlib.sha256()
    for part in (f"format {FORMAT}", f"casadi {ca.__version__}", f"horizon {int(horizon)}", "flags " + " ".join(flags),
                 f"platform {sys.platform} {platform.machine()} {sysconfig.get_platform()}", "function"):
        h.update(part.encode() + b"\0")
    h.update(fn.serialize().encode())
    return h.hexdigest()


def library_path(fn: ca.Function, key: str, directory: Path) -> Path:
    """Where the library of ``fn`` under ``key`` lives in ``directory``."""
    return directory / f"{fn.name()}_{key[:32]}.so"


# ---------------------------------------------------------------------------------------------
# Ownership checks (what ssh's StrictModes checks for ~/.ssh)
# ---------------------------------------------------------------------------------------------


def _euid() -> int:
    """The effective uid whose files may be loaded (a function, so that a test can pretend to be another user)."""
    return os.geteuid()


def check_private_dir(path) -> Path:
    """Refuse a folder another user could write into or replace.

    Parameters
    ----------
    path : str or os.PathLike
        An existing folder.

    Returns
    -------
    pathlib.Path
        The resolved folder.

    Raises
    ------
    UnsafeCacheError
        If the folder is not owned by the effective uid or is writable by group or others,
        or if a folder above it is owned by another user (root excepted) or is writable by
        group or others without the sticky bit.
    """
    if not hasattr(os, "geteuid"):  # no POSIX ownership to check (Windows): only a private path would help
        raise UnsafeCacheError(f"{path}: cannot check the owner of a folder on this platform")
    real = Path(os.path.realpath(path))
    st = os.stat(real)
    uid = _euid()
    if not stat.S_ISDIR(st.st_mode):
        raise UnsafeCacheError(f"{real}: expected a folder")
    if st.st_uid != uid:
        raise UnsafeCacheError(f"{real}: owned by uid {st.st_uid}, not by this user (uid {uid})")
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise UnsafeCacheError(f"{real}: writable by group or others (mode {stat.S_IMODE(st.st_mode):o}); "
                               f"chmod 700 it or set {CACHE_ENV} to a private folder")
    for parent in real.parents:
        pst = os.stat(parent)
        if pst.st_uid not in (0, uid):
            raise UnsafeCacheError(f"{parent}: a folder above the cache is owned by uid {pst.st_uid}")
        if pst.st_mode & (stat.S_IWGRP | stat.S_IWOTH) and not pst.st_mode & stat.S_ISVTX:
            raise UnsafeCacheError(f"{parent}: a folder above the cache is writable by group or others "
                                   "without the sticky bit, so the cache could be replaced")
    return real


def check_private_file(path) -> None:
    """Refuse a library that is a symlink, not a regular file, not ours, or writable by group or others.

    Raises
    ------
    UnsafeCacheError
        As described; ``FileNotFoundError`` if it does not exist.
    """
    if stat.S_ISLNK(os.lstat(path).st_mode):
        raise UnsafeCacheError(f"{path}: a symbolic link, not the library itself")
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))  # and if it became one since: ELOOP
    except OSError as exc:
        raise UnsafeCacheError(f"{path}: cannot be opened as a regular file ({exc.strerror or exc})") from exc
    try:
        st = os.fstat(fd)
    finally:
        os.close(fd)
    uid = _euid()
    if not stat.S_ISREG(st.st_mode):
        raise UnsafeCacheError(f"{path}: not a regular file")
    if st.st_uid != uid:
        raise UnsafeCacheError(f"{path}: owned by uid {st.st_uid}, not by this user (uid {uid})")
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise UnsafeCacheError(f"{path}: writable by group or others (mode {stat.S_IMODE(st.st_mode):o})")


def _private_dir(directory: Path, *, create: bool) -> Path:
    """The cache folder, created with mode 0o700 when asked, after :func:`check_private_dir`."""
    if create:
        try:
            os.makedirs(directory, mode=0o700, exist_ok=True)
        except OSError as exc:
            raise CompileError(f"cache folder {directory}: cannot be created ({exc.strerror or exc}); "
                               f"set {CACHE_ENV} to a writable private folder", "cache not writable") from exc
    return check_private_dir(directory)


# ---------------------------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------------------------


def _probe_inputs(fn: ca.Function) -> list[np.ndarray]:
    rng = np.random.default_rng(20240611)
    return [rng.uniform(-1.0, 1.0, fn.sparsity_in(i).nnz()) for i in range(fn.n_in())]


def _evaluate(fn: ca.Function, args: list[np.ndarray]) -> list[np.ndarray]:
    buf, run = fn.buffer()
    outs = [np.empty(fn.sparsity_out(i).nnz()) for i in range(fn.n_out())]
    for i, a in enumerate(args):
        buf.set_arg(i, memoryview(a))
    for i, o in enumerate(outs):
        buf.set_res(i, memoryview(o))
    run()
    return outs


def _load(fn: ca.Function, path: Path) -> ca.Function:
    """Load a checked library and verify it against the VM at a probe point."""
    check_private_file(path)
    try:
        loaded = ca.external(fn.name(), str(path))
    except RuntimeError as exc:  # not a library of this function (no such symbol), or not loadable
        raise CompileError(f"{path}: cannot be loaded as {fn.name()} ({str(exc).splitlines()[-1][:160]})",
                           "library differs") from exc
    same_signature = (loaded.n_in() == fn.n_in() and loaded.n_out() == fn.n_out()
                      and all(loaded.sparsity_in(i) == fn.sparsity_in(i) for i in range(fn.n_in()))
                      and all(loaded.sparsity_out(i) == fn.sparsity_out(i) for i in range(fn.n_out())))
    if not same_signature:
        raise CompileError(f"{path}: the library's signature differs from {fn.name()}'s", "library differs")
    args = _probe_inputs(fn)
    if not all(np.array_equal(a, b, equal_nan=True) for a, b in zip(_evaluate(loaded, args), _evaluate(fn, args),
                                                                     strict=True)):
        raise CompileError(f"{path}: the library's results differ from the virtual machine's at a probe point",
                           "library differs")
    return loaded


def load_cached(fn: ca.Function, horizon: int, directory=None) -> ca.Function | None:
    """The compiled form of ``fn`` if the cache holds it, without compiling.

    Parameters
    ----------
    fn : casadi.Function
        The function (evaluated once by the VM at a probe point to check the library).
    horizon : int
        Its horizon (part of the key).
    directory : str or os.PathLike, optional
        Cache folder; :func:`cache_dir` by default.

    Returns
    -------
    casadi.Function or None
        None when the cache has no library for this key (or no cache folder exists).

    Raises
    ------
    UnsafeCacheError
        If the folder or the library could be written by another user (nothing is loaded).
    CompileError
        If the library does not reproduce the VM (it is then removed).
    """
    directory = cache_dir() if directory is None else Path(directory)
    path = library_path(fn, cache_key(fn, horizon), directory)
    if not os.path.lexists(path):
        return None
    real = _private_dir(directory, create=False)
    path = real / path.name
    try:
        return _load(fn, path)
    except CompileError:
        _remove(path)
        raise
    except UnsafeCacheError:
        raise
    except OSError as exc:  # unreadable, or removed meanwhile
        raise CompileError(f"{path}: cannot be read ({exc.strerror or exc})", "cache not readable") from exc


def _remove(path: Path) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


# ---------------------------------------------------------------------------------------------
# Compiling
# ---------------------------------------------------------------------------------------------

_children: set[subprocess.Popen] = set()  # compilers running now, killed at exit
_builds: set[Path] = set()  # build folders in use, removed at exit
_state_lock = threading.Lock()


def _kill(child: subprocess.Popen) -> None:
    """Stop a compiler and every process it started (its own process group)."""
    try:
        if hasattr(os, "killpg"):
            os.killpg(child.pid, signal.SIGKILL)  # the group id is the driver's pid (start_new_session)
        else:
            child.kill()
    except OSError:
        pass


def _at_exit() -> None:
    with _state_lock:
        for child in list(_children):
            _kill(child)
        for folder in list(_builds):
            shutil.rmtree(folder, ignore_errors=True)


atexit.register(_at_exit)


class _Lock:
    """``fcntl.flock`` on a file next to the library; a no-op where flock is unavailable."""

    def __init__(self, path: Path):
        self.path, self.fd = path, None

    def __enter__(self):
        try:
            import fcntl
        except ImportError:  # Windows: first rename wins
            return self
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o600)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX)
        except OSError:  # a file system without locks
            pass
        return self

    def __exit__(self, *exc):
        if self.fd is not None:
            os.close(self.fd)  # releases the lock


def _clean_stale_builds(directory: Path, age: float = 86400.0) -> None:
    """Remove build folders a killed process left behind (older than a day)."""
    now = time.time()
    for entry in directory.glob(".build-*"):
        try:
            if now - entry.lstat().st_mtime > age and entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry, ignore_errors=True)
        except OSError:
            pass


def _generate(fn: ca.Function, build: Path) -> Path:
    """Write the C source of ``fn`` into ``build`` (CasADi's CodeGenerator)."""
    source = f"{fn.name()}.c"
    gen = ca.CodeGenerator(source, {"with_header": False})
    gen.add(fn)
    gen.generate(str(build) + os.sep)
    return build / source


def _run_compiler(command: list[str], source: Path, target: Path, *, nice: bool) -> None:
    """Compile ``source`` into the shared library ``target``; raise CompileError on failure."""
    argv = [*command, *CFLAGS, "-o", str(target), str(source), "-lm"]
    if nice and shutil.which("nice"):
        argv = ["nice", "-n", "10", *argv]  # a background compile yields the cores to the user's run
    # Its own process group, so that _at_exit can stop the driver and what it started (cc1, as, ld) together;
    # TMPDIR in the build folder, so that its temporary files go when the folder goes.
    env = {**os.environ, "TMPDIR": str(target.parent)}
    try:
        child = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                 env=env, start_new_session=hasattr(os, "killpg"))
    except OSError as exc:
        raise CompileError(f"{command[0]}: cannot be run ({exc.strerror or exc})") from exc
    with _state_lock:
        _children.add(child)
    try:
        output, _ = child.communicate(timeout=COMPILE_TIMEOUT)
    except subprocess.TimeoutExpired as exc:
        _kill(child)
        child.communicate()
        raise CompileError(f"{command[0]}: no result after {COMPILE_TIMEOUT:.0f} s") from exc
    finally:
        with _state_lock:
            _children.discard(child)
    if child.returncode != 0:
        first = next((line for line in output.decode(errors="replace").splitlines() if line.strip()), "")
        raise CompileError(f"{command[0]} exited with status {child.returncode}: {first[:200]}")


def _new_build(directory: Path) -> Path:
    """A private build folder inside the cache (mode 0o700), removed at exit if still there."""
    try:
        build = Path(tempfile.mkdtemp(prefix=".build-", dir=directory))
    except OSError as exc:
        raise CompileError(f"cache folder {directory}: cannot be written ({exc.strerror or exc})",
                           "cache not writable") from exc
    with _state_lock:
        _builds.add(build)
    return build


def _build_library(source: Path, path: Path, command: list[str], *, nice: bool) -> None:
    """Make ``path`` exist: wait for another worker's compile, or compile ``source`` and move it into place.

    ``source`` lies in a build folder of :func:`_new_build`, which is removed here.
    """
    build = source.parent
    try:
        with _Lock(path.with_name(path.name + ".lock")):
            if os.path.lexists(path):  # another worker finished it while we waited
                return
            target = build / path.name
            _run_compiler(command, source, target, nice=nice)
            os.chmod(target, 0o700)
            os.replace(target, path)  # atomic: a reader sees no library or the whole one
    except OSError as exc:  # the lock file, chmod or the rename: a folder we cannot write
        raise CompileError(f"cache folder {path.parent}: cannot be written ({exc.strerror or exc})",
                           "cache not writable") from exc
    finally:
        shutil.rmtree(build, ignore_errors=True)
        with _state_lock:
            _builds.discard(build)


def _prepare(fn: ca.Function, horizon: int, directory):
    """Compiler, key, library path and the private cache folder for ``fn``."""
    command = compiler()
    if command is None:
        raise CompileError("no C compiler found (gcc, cc or $CC)", "no compiler")
    directory = _private_dir(cache_dir() if directory is None else Path(directory), create=True)
    _clean_stale_builds(directory)
    return command, directory, library_path(fn, cache_key(fn, horizon), directory)


def compile_function(fn: ca.Function, horizon: int, directory=None) -> ca.Function:
    """The compiled form of ``fn``: from the cache, or compiled now (blocking) and cached.

    Parameters
    ----------
    fn : casadi.Function
        The function to compile.
    horizon : int
        Its horizon (part of the key).
    directory : str or os.PathLike, optional
        Cache folder; :func:`cache_dir` by default.

    Returns
    -------
    casadi.Function
        A ``casadi.external`` function with the signature of ``fn``.

    Raises
    ------
    CompileError
        No compiler, a failed compile, or a cache folder that cannot be written.
    UnsafeCacheError
        The cache folder or the library is not private (nothing is loaded).
    """
    command, directory, path = _prepare(fn, horizon, directory)
    if not os.path.lexists(path):
        start = time.perf_counter()
        _build_library(_generate(fn, _new_build(directory)), path, command, nice=False)
        log.info("compiled %s (N = %d) in %.1f s into %s", fn.name(), horizon, time.perf_counter() - start, path)
    try:
        return _load(fn, path)
    except CompileError:
        _remove(path)
        raise


class _Worker:
    """One daemon thread that runs queued compiles one after the other (one core at most)."""

    def __init__(self):
        self.jobs: list = []
        self.cond = threading.Condition()
        self.thread: threading.Thread | None = None
        self.futures: dict[Path, Future] = {}

    def submit(self, path: Path, job) -> Future:
        with self.cond:
            future = self.futures.get(path)
            if future is not None:  # the same library is already on its way
                return future
            future = self.futures[path] = Future()
            self.jobs.append((future, job))
            if self.thread is None or not self.thread.is_alive():
                # A daemon thread: the interpreter does not wait for a compile at exit (atexit kills it).
                self.thread = threading.Thread(target=self._run, name="contractive_mpc-codegen", daemon=True)
                self.thread.start()
            self.cond.notify()
        return future

    def _run(self) -> None:
        while True:
            with self.cond:
                while not self.jobs:
                    self.cond.wait()
                future, job = self.jobs.pop(0)
            if not future.set_running_or_notify_cancel():
                continue
            try:
                future.set_result(job())
            except BaseException as exc:  # handed to whoever reads the future
                future.set_exception(exc)


_worker = _Worker()


def _reset_after_fork() -> None:
    """A forked child has no worker thread and no compiler children of its own."""
    global _worker, _state_lock
    _worker = _Worker()
    _state_lock = threading.Lock()
    _children.clear()
    _builds.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_reset_after_fork)


def compile_in_background(fn: ca.Function, horizon: int, directory=None) -> Future:
    """Start compiling ``fn`` in a worker thread; the future's result is the library's path.

    The C source is generated here, in the calling thread (about 0.1 s; CasADi's objects are
    not touched from another thread); only the compiler runs in the worker, at ``nice 10``.
    Load the library with :func:`load_cached` (or :func:`compile_function`) once the future is
    done, in the thread that evaluates the function.

    Returns
    -------
    concurrent.futures.Future
        Its result is the library's path; its exception a :class:`CompileError`.

    Raises
    ------
    CompileError, UnsafeCacheError
        As :func:`compile_function`, for what can be checked before the compile starts.
    """
    command, directory, path = _prepare(fn, horizon, directory)
    if os.path.lexists(path):
        done = Future()
        done.set_result(path)
        return done
    source = _generate(fn, _new_build(directory))

    def job() -> Path:
        start = time.perf_counter()
        _build_library(source, path, command, nice=True)
        log.info("compiled %s (N = %d) in the background in %.1f s", fn.name(), horizon, time.perf_counter() - start)
        return path

    log.info("compiling %s (N = %d) in the background into %s", fn.name(), horizon, path)
    return _worker.submit(path, job)


# ---------------------------------------------------------------------------------------------
# Notices
# ---------------------------------------------------------------------------------------------

_warned: set[str] = set()


def notice(reason: str, message: str, stacklevel: int = 3) -> None:
    """One :class:`CompiledCodeWarning` per process and ``reason`` (e.g. ``"no compiler"``)."""
    if reason in _warned:
        return
    _warned.add(reason)
    warnings.warn(f"contractive_mpc: {message}; CasADi's virtual machine is used instead (same results, slower). "
                  f"Set {COMPILE_ENV}=0 to silence.", CompiledCodeWarning, stacklevel=stacklevel)


# ---------------------------------------------------------------------------------------------
# The former command line: python -m contractive_mpc.codegen (now python -m contractive_mpc codegen)
# ---------------------------------------------------------------------------------------------

if __name__ == "__main__":
    import runpy

    warnings.warn("python -m contractive_mpc.codegen is now python -m contractive_mpc codegen", DeprecationWarning,
                  stacklevel=1)
    sys.argv = ["python -m contractive_mpc", "codegen", *sys.argv[1:]]
    runpy.run_module("contractive_mpc", run_name="__main__", alter_sys=True)
