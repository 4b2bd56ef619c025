"""Run a submission in a separate, limited process and collect what it sends back.

What the sandbox is
-------------------
* **A separate process**: ``python -I -S -B -u -c <harness>`` (isolated mode: no
  ``PYTHON*`` variables, no user site, the working directory not on ``sys.path``), started
  in its own session so that the whole process group can be killed, with a minimal
  environment (no variable of the grader's is passed on, except the two OpenBLAS settings
  this machine needs; no path of another submission).
* **A private copy**: a fresh working directory in a new temporary folder holds only the
  submission's bytes as the grader read them (never the grader's path to the original);
  ``HOME`` and ``TMPDIR`` point to a sibling folder. Both are deleted afterwards.
* **Limits** set by the harness before any submission code runs (soft = hard, so they
  cannot be raised again): wall time (the grader kills the process group, and every
  process of the sandbox user, when it is exceeded), address space (``RLIMIT_AS``), CPU
  time, file size, open files, and, with a dedicated user, the number of processes.
* **Its own view of the machine** (:mod:`~contractive_mpc.grader.isolation.bwrap`, where bubblewrap is
  installed and the machine allows namespaces): a mount namespace in which only the
  interpreter, its packages, the grader's own ``contractive_mpc`` and the run's two folders
  are visible (``/tmp``, ``/var/tmp``, ``/dev/shm`` private and empty; no home folder, no other
  checkout, no answer key), a PID namespace with its own ``/proc`` (no other process in
  sight, none left when it ends) and a network namespace. ``SandboxRun.view`` says whether it
  had one and, if not, why.
* **Captured output**: stdout and stderr go to one pipe; the first ``output_bytes`` and the
  last part are kept, the rest is counted and dropped, so megabytes of printing cost
  nothing but time.
* **Results only over a dedicated channel**: a second pipe, whose lines must carry a random
  per-run token. Printed text is never parsed as results. The channel carries plain JSON
  data (no pickles), capped at ``answer_bytes``.

**Never untrusted code as root**: when the grader is root and the sandbox user can run no
interpreter with the grader's packages (a venv inside ``/root`` or a ``0700`` home folder, and
no bubblewrap to show it read-only), :func:`plan` raises
:class:`~contractive_mpc.grader.errors.SandboxUnavailableError` saying what to do
(:data:`NO_SANDBOX_USER`) instead of running the submission as root.

Privileges are dropped without ``preexec_fn`` (unsafe in a threaded process such as a Dask
worker): as root by the launcher (:mod:`~contractive_mpc.grader.isolation.launcher`), a separate tiny
program that unshares the network namespace and then sets the groups, gid and uid before it
executes the harness; otherwise by ``Popen(user=, group=, extra_groups=[])``. The resource
limits are set by the harness itself as soon as it has read the job.

When the grader runs as root
----------------------------
The child runs as a fresh unprivileged user and group (a uid from :data:`UID_RANGE` that no
running process uses, no supplementary groups), so it cannot read files that are not
readable by "others": the grader makes the answer key (``grader_key/``: reference
solutions, hidden checks, grader-side seeds) mode ``0700`` before each run, cannot write the
results file or the grader's folders, and cannot see another submission's working
directory in ``grade-all`` (each run has its own uid). It has a network namespace of its
own when ``unshare`` is permitted. After the run every process of that uid is killed, so
nothing the submission forked survives to write later, and every file it left in the
world-writable folders is deleted (:mod:`~contractive_mpc.grader.isolation.scrub`; in its own view it
could write there only into its private copies). The interpreter is found by a probe run as
the sandbox user, which must import numpy and the grader's own ``contractive_mpc`` (not
another copy): in bubblewrap's view, the grader's own interpreter and venv, bound read-only at
their paths through new ``0755`` folders (so a venv in ``/root`` or a ``0700`` home folder
works); without the view, ``sys.executable`` if the sandbox user can reach it, else an
interpreter of the same ``major.minor`` that it can (e.g. ``/usr/bin/python3.11``) with the
grader's site-packages; none of them: refused, as above.

When the grader does not run as root
------------------------------------
The child runs as the grader's own user. Still in force: the separate process, the limits,
the private copy, the token channel, the import hook, the audit hook (which refuses to open
the key), and the fact that scores are computed in the grader's process; where the kernel
allows unprivileged user namespaces, also bubblewrap's view (the key, the other files of the
grader's user and its processes out of sight; the network blocked). Not in force: the
cleanup of leftovers, and without the view, file permissions (``ctypes`` can read the key
past the audit hook), the network namespace; the submission can then write wherever the
grader's user can, and a process it detaches with ``setsid`` escapes the process-group kill.
Grade untrusted work as root, or in a container that gives the same separation.
"""

from __future__ import annotations

import json
import os
import secrets
import selectors
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from ..errors import GraderUsageError, SandboxUnavailableError
from . import SANDBOX_ENV, bwrap
from .launcher import launcher_command, network_isolation
from .scrub import scrub_uid

#: Range of the per-run user and group ids used when the grader runs as root.
UID_RANGE = (610_000, 630_000)
_PASS_THROUGH_ENV = ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")


@dataclass(frozen=True)
class SandboxConfig:
    """Limits and isolation of one run.

    Attributes
    ----------
    timeout : float
        Wall-time limit of the whole run in seconds (import, cells, every call).
    memory_mb : int
        Address-space limit (``RLIMIT_AS``) in MiB.
    cpu_seconds : int or None
        CPU-time limit; ``timeout + 10`` when None.
    file_mb : int
        Largest file the submission may write, MiB.
    processes : int
        Process limit of the dedicated user (root only).
    output_bytes : int
        Bytes of stdout/stderr kept (head and tail).
    answer_bytes : int
        Largest size of the answers channel.
    drop_privileges : bool or None
        Run as a dedicated unprivileged user; by default when the grader is root.
    uid : int or None
        That user's id; a fresh one from :data:`UID_RANGE` per run when None. Only the
        processes of a fresh uid are all killed after the run (a given uid may be shared);
        with a given uid only the process group is.
    python : str or None
        Interpreter of the child; found automatically when None.
    block_network : bool
        Give the child a network namespace of its own when the machine allows it (root, and
        ``unshare`` permitted; or bubblewrap's, see ``view``); the results say whether it did.
    view : bool
        Give the child its own mount, PID, IPC and UTS namespaces (:mod:`~contractive_mpc.grader.isolation.bwrap`:
        it sees only the interpreter, its packages and its private copy) when bubblewrap is
        installed and the machine allows namespaces; the results say whether it did.
    scrub : bool
        After the run, delete what a fresh sandbox uid left in the world-writable folders
        (:mod:`contractive_mpc.grader.isolation.scrub`).
    """

    timeout: float = 60.0
    memory_mb: int = 2048
    cpu_seconds: int | None = None
    file_mb: int = 64
    processes: int = 64
    output_bytes: int = 12_000
    answer_bytes: int = 32_000_000
    drop_privileges: bool | None = None
    uid: int | None = None
    python: str | None = None
    block_network: bool = True
    scrub: bool = True
    view: bool = True

    def __post_init__(self):
        def positive(name, value, kind=(int, float)):
            if isinstance(value, bool) or not isinstance(value, kind) or not value > 0:
                raise GraderUsageError(f"SandboxConfig.{name}: expected a positive number, got {value!r}")

        positive("timeout", self.timeout)
        for name in ("memory_mb", "file_mb", "processes", "output_bytes", "answer_bytes"):
            positive(name, getattr(self, name), int)
        if self.memory_mb < 256:
            raise GraderUsageError(f"SandboxConfig.memory_mb: expected at least 256 MiB (numpy alone needs about "
                                   f"100), got {self.memory_mb}")
        if self.cpu_seconds is not None:
            positive("cpu_seconds", self.cpu_seconds, int)
        if self.uid is not None and (not isinstance(self.uid, int) or self.uid <= 0):
            raise GraderUsageError(f"SandboxConfig.uid: expected a positive uid (not root), got {self.uid!r}")

    def limits(self) -> dict:
        """The limits as the harness reads them."""
        cpu = self.cpu_seconds if self.cpu_seconds is not None else int(self.timeout) + 10
        return {"memory_mb": self.memory_mb, "cpu_seconds": cpu, "file_mb": self.file_mb,
                "answer_bytes": self.answer_bytes}


@dataclass
class SandboxRun:
    """What came back from one run.

    Attributes
    ----------
    events : list of dict
        Channel messages that carried the run's token, in order.
    output : str
        Captured stdout and stderr (truncated).
    output_bytes : int
        Bytes printed in total.
    returncode : int or None
        Exit status of the child (negative: killed by that signal).
    timed_out : bool
        Whether the wall-time limit was reached.
    elapsed : float
        Seconds.
    isolation : str
        How the child was isolated, in words.
    ignored_lines : int
        Channel lines without the token (or not JSON).
    overflow : bool
        Whether the channel exceeded ``answer_bytes``.
    channel_closed : bool
        Whether the results channel was closed and the child went on running until it was
        killed (the submission closed the grader's file descriptors, e.g. with
        ``os.closerange``, and never reached the harness's next message).
    network : str
        Whether the network was blocked, in words.
    view : str
        What the child could see of the machine (its own mount and PID namespaces, or why not), in words.
    scrubbed : list of str
        What the sandbox user left in world-writable folders and was deleted afterwards.
    scrub_errors : list of str
        What could not be deleted.
    """

    events: list[dict] = field(default_factory=list)
    output: str = ""
    output_bytes: int = 0
    returncode: int | None = None
    timed_out: bool = False
    elapsed: float = 0.0
    isolation: str = ""
    ignored_lines: int = 0
    overflow: bool = False
    channel_closed: bool = False
    network: str = ""
    view: str = ""
    scrubbed: list[str] = field(default_factory=list)
    scrub_errors: list[str] = field(default_factory=list)


def site_dirs() -> list[str]:
    """The grader's site-packages folders (the child adds them to its ``sys.path``)."""
    out = []
    for p in sys.path:
        if p and os.path.basename(p.rstrip("/")) in ("site-packages", "dist-packages") and os.path.isdir(p):
            out.append(os.path.abspath(p))
    return list(dict.fromkeys(out))


def _running_uids() -> dict[int, list[int]]:
    """Live processes by real uid (zombies, already dead and waiting for their parent, are left out)."""
    pids: dict[int, list[int]] = {}
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            with open(f"/proc/{entry.name}/status", encoding="ascii", errors="replace") as f:
                for line in f:
                    if line.startswith("State:") and line.split()[1] in ("Z", "X"):
                        break
                    if line.startswith("Uid:"):
                        pids.setdefault(int(line.split()[1]), []).append(int(entry.name))
                        break
        except (OSError, IndexError, ValueError):
            continue
    return pids


def _fresh_uid() -> int:
    used = _running_uids()
    lo, hi = UID_RANGE
    for _ in range(200):
        uid = lo + secrets.randbelow(hi - lo)
        if uid not in used:
            return uid
    raise RuntimeError(f"no free sandbox uid in {UID_RANGE}")


def _kill_uid(uid: int) -> None:
    """SIGKILL every process of ``uid`` (repeated, in case one was forking)."""
    for _ in range(50):
        pids = _running_uids().get(uid, [])
        if not pids:
            return
        for pid in pids:
            try:
                os.kill(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        time.sleep(0.01)


def _minimal_env(home: Path) -> dict[str, str]:
    env = {
        "PATH": "/usr/local/bin:/usr/bin:/bin", "HOME": str(home), "TMPDIR": str(home), "LANG": "C.UTF-8",
        "LC_ALL": "C.UTF-8", "MPLBACKEND": "Agg", "MPLCONFIGDIR": str(home / ".matplotlib"),
        "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "NUMEXPR_NUM_THREADS": "1",
        SANDBOX_ENV: "1",
    }
    for key in _PASS_THROUGH_ENV:
        if key in os.environ:
            env[key] = os.environ[key]
    return env


# find_spec locates the package without running it (its import takes seconds: cvxpy).
_PROBE = ("import os, sys, site, importlib.util\nfor d in sys.argv[1:]: site.addsitedir(d)\nimport numpy\n"
          "print('{}.{}'.format(*sys.version_info[:2]))\n"
          "print(os.path.realpath(os.path.dirname(importlib.util.find_spec('contractive_mpc').origin)))")


def package_dir() -> str:
    """The real folder of the grader's own ``contractive_mpc``: the sandbox must import this one."""
    import contractive_mpc

    return os.path.realpath(os.path.dirname(contractive_mpc.__file__))


@lru_cache(maxsize=8)
def sandbox_python(drop: bool, dirs: tuple[str, ...], hidden: tuple[str, ...] | None = None) -> str | None:
    """An interpreter the sandbox user can run with the grader's packages, or None.

    Parameters
    ----------
    drop : bool
        Whether the child runs as an unprivileged user (then it is probed as one).
    dirs : tuple of str
        The grader's site-packages folders.
    hidden : tuple of str or None
        With the view of :mod:`~contractive_mpc.grader.isolation.bwrap` (paths it must not show): the
        probe runs inside that view, where the grader's own interpreter is bound at a path the
        sandbox user can traverse. None: without the view.

    Returns
    -------
    str or None
        ``sys.executable`` when usable, else (without the view) another interpreter of the same
        version; usable means that, run as a sandbox user with ``dirs``, it imports numpy and
        the grader's own ``contractive_mpc`` (:func:`package_dir`).
    """
    if not drop and hidden is None:
        return sys.executable
    version = "{}.{}".format(*sys.version_info[:2])
    candidates = [sys.executable]
    if hidden is None:
        candidates += [os.path.realpath(sys.executable), shutil.which(f"python{version}"),
                       f"/usr/bin/python{version}", f"/usr/local/bin/python{version}"]
    uid = _fresh_uid() if drop else None
    with tempfile.TemporaryDirectory(prefix="cmpc-probe-") as root:
        work, home = Path(root) / "work", Path(root) / "home"
        work.mkdir()
        home.mkdir()
        if drop:
            os.chmod(root, 0o711)
            for q in (work, home):
                os.chown(q, uid, uid)
        for exe in dict.fromkeys(c for c in candidates if c and os.path.isfile(c)):
            probe = [exe, "-I", "-S", "-B", "-c", _PROBE, *dirs]
            fds: tuple[int, ...] = ()
            kwargs: dict = {"user": uid, "group": uid, "extra_groups": []} if drop else {}
            if hidden is not None:
                inner = launcher_command(sys.executable, uid, False, probe) if drop else probe
                options = bwrap.arguments(bwrap.read_only_paths(exe, dirs, package_dir(), hidden), str(work),
                                          str(home), net=False, tmp_bytes=1 << 20)
                probe, fd = bwrap.wrap(bwrap.bwrap_path() or "bwrap", options, inner)
                fds, kwargs = (fd,), {}
            try:
                r = subprocess.run(probe, cwd=work, env=_minimal_env(Path(bwrap.HOME if hidden is not None else home)),
                                   pass_fds=fds, stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=60,
                                   **kwargs)
            except (OSError, subprocess.SubprocessError):
                continue
            finally:
                for fd in fds:
                    os.close(fd)
            # The same Python and the grader's own package (an unreachable checkout would let the
            # child import another copy, say the one of an editable install, and grade with it).
            if r.returncode == 0 and r.stdout.split() == [version, package_dir()]:
                return exe
    return None


@dataclass(frozen=True)
class Plan:
    """How a run is isolated on this machine (worked out once per configuration).

    Attributes
    ----------
    drop : bool
        The child runs as a fresh unprivileged user.
    python : str
        Its interpreter.
    view : bool
        It has the view of :mod:`~contractive_mpc.grader.isolation.bwrap` (own mount and PID namespaces).
    view_why : str
        Why not, when it has not (empty otherwise).
    net : bool
        It has a network namespace of its own.
    network : str
        Whether the network is blocked, in words.
    """

    drop: bool
    python: str
    view: bool
    view_why: str
    net: bool
    network: str


#: What the grader says when it would have to run a submission as root (it never does).
NO_SANDBOX_USER = (
    "refusing to grade: the grader runs as root and no interpreter with its packages can be run by an "
    "unprivileged user, so the submission would run as root. Either install bubblewrap (Debian/Ubuntu: "
    "apt-get install bubblewrap; the sandbox then shows the grader's own venv read-only to the sandbox user), "
    "or put the venv where every user can reach it (each folder on the way o+x, e.g. python3 -m venv "
    "/opt/contractive-mpc-venv, not inside /root or a 0700 home folder; docs/instructor.md, 'Where the venv "
    "goes')")


def plan(config: SandboxConfig | None = None, hidden: tuple[str, ...] = ()) -> Plan:
    """How a run with ``config`` is isolated here; raises instead of running untrusted code as root.

    Parameters
    ----------
    config : SandboxConfig, optional
        Limits and isolation.
    hidden : tuple of str, optional
        Paths the child must never see (the answer key).

    Returns
    -------
    Plan

    Raises
    ------
    contractive_mpc.grader.errors.SandboxUnavailableError
        If the grader is root, the child is to run as another user, and no interpreter with
        the grader's packages is usable by that user (:data:`NO_SANDBOX_USER` says what to do).
    """
    config = SandboxConfig() if config is None else config
    return _plan(config.drop_privileges, config.python, config.view, config.block_network,
                 tuple(os.path.realpath(h) for h in hidden))


@lru_cache(maxsize=16)
def _plan(drop_privileges, python, want_view, block_network, hidden) -> Plan:
    is_root = hasattr(os, "geteuid") and os.geteuid() == 0
    drop = is_root if drop_privileges is None else bool(drop_privileges and is_root)
    dirs = tuple(site_dirs())
    view, view_why = False, "not asked for (view=False)"
    if want_view:
        view, view_why = bwrap.available(sys.executable, dirs, package_dir(), hidden, bool(block_network))
        if view and python is None:
            found = sandbox_python(drop, dirs, hidden)
            if found is None:
                view, view_why = False, ("in bubblewrap's view the sandbox user could not import numpy and the "
                                         "grader's contractive_mpc")
            python = found or python
    if view and python is None:
        python = sys.executable
    if not view:
        python = python or sandbox_python(drop, dirs)
    if python is None:
        raise SandboxUnavailableError(NO_SANDBOX_USER + f" (own mount namespace: no, {view_why})")
    if view:
        net, net_why = bool(block_network), ""
    elif block_network and is_root:
        net, net_why = network_isolation()
    else:
        net, net_why = False, ""
    if not block_network:
        network = "network not blocked (block_network=False)"
    elif net:
        network = ("network blocked (a network namespace of its own, " +
                   ("only its own loopback)" if view else "loopback down)"))
    else:
        network = "network not blocked: " + (net_why or "the grader is not root")
    return Plan(drop, python, view, "" if view else view_why, net, network)


def _traversable(path: str) -> bool:
    """Whether every folder on the way to ``path`` lets others through (o+x)."""
    p = Path(path).resolve()
    return all(os.stat(q).st_mode & 0o001 for q in (p, *p.parents))


#: Where the run folders may go when the child is another user, after ``tempfile.gettempdir()``.
_BASE_CANDIDATES = ("/tmp", "/var/tmp", "/dev/shm")


def _sandbox_base() -> str:
    """A folder for the run folders that the sandbox user can reach (o+x all the way).

    The child starts in its working directory (``Popen`` changes into it before dropping
    privileges), so even an unreachable base would let it run, but every absolute path to its
    own files (``os.getcwd()``, ``__file__``) would then fail with ``PermissionError``. So the
    first traversable one of ``tempfile.gettempdir()`` and :data:`_BASE_CANDIDATES` is used
    (a ``/tmp`` that is not ``1777``, e.g. ``1700``, is skipped).
    """
    tried = list(dict.fromkeys((tempfile.gettempdir(), *_BASE_CANDIDATES)))
    for base in tried:
        try:
            if os.path.isdir(base) and _traversable(base):
                return base
        except OSError:
            continue
    raise RuntimeError("no temporary folder is reachable by an unprivileged user (tried "
                       f"{', '.join(tried)}); make one of them mode 1777 or set TMPDIR to one that is")


def _safe_name(name: str) -> str:
    stem = "".join(c if c.isalnum() or c in "._-" else "_" for c in Path(name).name).lstrip(".")
    return stem or "submission.py"


def _write_private(path: Path, data: bytes) -> None:
    """The submission's private copy: a new file (``O_EXCL | O_NOFOLLOW``) in the run's own folder."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def run_in_sandbox(submission, job: dict, config: SandboxConfig | None = None, *,
                   program: str | os.PathLike, hidden: tuple[str, ...] = ()) -> SandboxRun:
    """Run the harness on a submission and collect the channel messages and the output.

    Parameters
    ----------
    submission : object with ``name`` (str) and ``data`` (bytes)
        The file's name and bytes (e.g. :class:`contractive_mpc.grader.engine.intake.Submission`);
        the child gets a private copy in a folder of its own, never the grader's path to it.
    job : dict
        What the harness reads (plain data): for the grader, exercise, handout, forbidden and
        allowed modules, code cells, instances.
    config : SandboxConfig, optional
        Limits and isolation.
    program : path-like
        The harness: the Python file the child executes with ``-c`` (the grader's is
        :data:`contractive_mpc.grader.engine.grading.HARNESS`).
    hidden : tuple of str, optional
        Paths the child must never see (the grader's: the answer key): in bubblewrap's view no
        folder that holds one is shown.

    Returns
    -------
    SandboxRun

    Raises
    ------
    contractive_mpc.grader.errors.SandboxUnavailableError
        Instead of running the submission as root (:func:`plan`).
    """
    config = SandboxConfig() if config is None else config
    is_root = hasattr(os, "geteuid") and os.geteuid() == 0
    dirs = tuple(site_dirs())
    own_package = package_dir()
    p = plan(config, tuple(hidden))
    drop, python = p.drop, p.python
    uid = (config.uid if config.uid is not None else _fresh_uid()) if drop else None
    # Every process of a fresh uid is ours to kill, and its files ours to delete; a configured
    # uid (say 65534) may be shared with others.
    own_uid = uid if drop and config.uid is None else None
    token = secrets.token_hex(16)
    # Inside the view the run's folders are bound at fixed paths, so the host's folders on the way
    # need not let the sandbox user through.
    base = _sandbox_base() if drop and not p.view else tempfile.gettempdir()
    root = Path(tempfile.mkdtemp(prefix="cmpc-grade-", dir=base))
    proc = None
    run = SandboxRun()
    fds: list[int] = []
    try:
        os.chmod(root, 0o700 if p.view else 0o711)
        work, home = root / "work", root / "home"
        work.mkdir(mode=0o700)
        home.mkdir(mode=0o700)
        if p.view:  # bwrap changes into WORK as a root without capabilities; nobody else reaches root/
            os.chmod(work, 0o711)
        name = _safe_name(submission.name)
        _write_private(work / name, submission.data)
        if drop:
            for q in (work, home, work / name):
                os.chown(q, uid, uid, follow_symlinks=False)
        full_job = dict(job, token=token, submission=name, site_dirs=list(dirs), package_dir=own_package,
                        limits=dict(config.limits(), processes=config.processes if drop else 0))
        r_chan, w_chan = os.pipe()
        fds.append(w_chan)
        harness = [python, "-I", "-S", "-B", "-u", "-c", Path(program).read_text(encoding="utf-8"), str(w_chan)]
        kwargs: dict = {}
        if p.view:
            # bwrap makes the namespaces as root; the launcher inside drops to the sandbox user.
            inner = launcher_command(sys.executable, uid, False, harness) if is_root else harness
            options = bwrap.arguments(bwrap.read_only_paths(python, dirs, own_package, hidden), str(work), str(home),
                                      net=p.net, tmp_bytes=config.file_mb * 2**20)
            command, args_fd = bwrap.wrap(bwrap.bwrap_path() or "bwrap", options, inner)
            fds.append(args_fd)
            env = _minimal_env(Path(bwrap.HOME))
        elif is_root and (drop or p.net):
            # The launcher drops to the sandbox user itself, after unshare (which needs root).
            command, env = launcher_command(sys.executable, uid, p.net, harness), _minimal_env(home)
            if drop:
                kwargs = {"extra_groups": []}
        else:
            command, env = harness, _minimal_env(home)
            kwargs = {"user": uid, "group": uid, "extra_groups": []} if drop else {}
        # The time limit counts from here: probing interpreters and preparing the folder are the grader's.
        start = time.monotonic()
        try:
            proc = subprocess.Popen(
                command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, cwd=work,
                env=env, pass_fds=tuple(fds), start_new_session=True, close_fds=True, **kwargs)
        except BaseException:
            os.close(r_chan)
            raise
        finally:
            for fd in fds:
                os.close(fd)
            fds = []
        run = _pump(proc, r_chan, json.dumps(full_job).encode("utf-8"), token, config, start, own_uid,
                    uid if p.view and drop else None)
        if p.view:
            run.returncode = bwrap.returncode(run.returncode)
        who = (f"as the unprivileged user {uid}" if drop else
               "as the grader's own user" + ("" if is_root else " (the grader is not root)"))
        run.network = p.network
        run.view = ("own mount and PID namespaces (bubblewrap): sees only the interpreter, its packages and its "
                    "private copy; /tmp, /var/tmp, /dev/shm private and empty" if p.view else
                    "no mount or PID namespace of its own (sees the machine's files and processes as its user "
                    "may): " + p.view_why)
        run.isolation = (f"separate process {who}; {run.view}; {p.network}; limits: {config.timeout:g} s wall "
                         f"time, {config.memory_mb} MiB address space")
        return run
    finally:
        for fd in fds:
            os.close(fd)
        if proc is not None:
            _kill_all(proc, own_uid)
        _remove(root)
        if own_uid is not None and config.scrub:
            report = scrub_uid(own_uid)
            run.scrubbed = report.removed[:50]
            run.scrub_errors = report.errors[:20]


def _kill_all(proc: subprocess.Popen, uid: int | None) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    if uid is not None:
        _kill_uid(uid)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        pass


class _PipeWatch:
    """Whether the sandbox user's processes still hold the write ends of the grader's pipes.

    bwrap keeps its own copies of the descriptors it passes on (its monitor and its pid 1 run
    as root until the end), so a pipe the submission closes (``os.closerange``) never reads
    as end-of-file while the child lives. This looks instead at the descriptors of the live
    processes of the sandbox user (``/proc/PID/fd``, readable by the root grader): a pipe that
    one of them held and none holds any more is closed, as far as the grader is concerned.
    """

    def __init__(self, uid: int, fds: tuple[int, ...]):
        self.uid = uid
        self.inodes = {fd: os.fstat(fd).st_ino for fd in fds}
        self.seen: set[int] = set()
        self.next = 0.0

    def released(self) -> set[int]:
        """The pipes (read ends) whose write end a process of the user held, and none holds now."""
        now = time.monotonic()
        if now < self.next:
            return set()
        self.next = now + 0.5
        pids = _running_uids().get(self.uid, [])
        if not pids:  # not started yet, or gone: the exit status tells
            return set()
        held = set()
        for pid in pids:
            try:
                names = os.listdir(f"/proc/{pid}/fd")
            except OSError:
                continue
            for name in names:
                try:
                    link = os.readlink(f"/proc/{pid}/fd/{name}")
                except OSError:
                    continue
                if link.startswith("pipe:["):
                    held.add(int(link[6:-1]))
        self.seen |= {fd for fd, ino in self.inodes.items() if ino in held}
        return {fd for fd in self.seen if self.inodes[fd] not in held}


def _pump(proc, r_chan: int, stdin_data: bytes, token: str, config: SandboxConfig, start: float,
          uid: int | None, watch_uid: int | None = None) -> SandboxRun:
    """Feed stdin, read output and channel until the child is gone or the deadline passes.

    ``watch_uid``: the sandbox user, when bwrap holds copies of the pipes (see :class:`_PipeWatch`).
    """
    run = SandboxRun()
    head, tail = bytearray(), bytearray()
    tail_keep = max(config.output_bytes // 4, 1024)
    chan = bytearray()
    sel = selectors.DefaultSelector()
    stdin_fd, stdout_fd = proc.stdin.fileno(), proc.stdout.fileno()
    for f in (stdin_fd, stdout_fd, r_chan):
        os.set_blocking(f, False)
    sel.register(stdin_fd, selectors.EVENT_WRITE, "in")
    sel.register(stdout_fd, selectors.EVENT_READ, "out")
    sel.register(r_chan, selectors.EVENT_READ, "chan")
    pending = memoryview(stdin_data)
    deadline = start + config.timeout
    exited_at = None
    chan_closed_alive = False
    watch = _PipeWatch(watch_uid, (stdout_fd, r_chan)) if watch_uid is not None else None

    def take(what: str, chunk: bytes) -> None:
        nonlocal head, tail, chan
        if what == "out":
            run.output_bytes += len(chunk)
            room = config.output_bytes - len(head)
            if room > 0:
                head += chunk[:room]
                chunk = chunk[room:]
            if chunk:
                tail += chunk
                del tail[:-tail_keep]
        elif len(chan) + len(chunk) <= config.answer_bytes:
            chan += chunk
        else:
            run.overflow = True

    while sel.get_map():
        now = time.monotonic()
        if now >= deadline:
            run.timed_out = True
            break
        if exited_at is not None and now - exited_at > 2.0:
            break
        for key, _ in sel.select(min(deadline - now, 0.25)):
            fd = key.fd
            if key.data == "in":
                try:
                    pending = pending[os.write(fd, pending[:65536]):]
                except BlockingIOError:
                    continue
                except BrokenPipeError:  # the child is gone; its exit is handled below
                    pending = pending[:0]
                if not pending:
                    sel.unregister(fd)
                    proc.stdin.close()
                continue
            try:
                chunk = os.read(fd, 1 << 16)
            except BlockingIOError:
                continue
            if not chunk:
                sel.unregister(fd)
                if key.data == "chan" and proc.poll() is None:
                    chan_closed_alive = True  # closed under a running child (or one that is exiting)
                continue
            take(key.data, chunk)
        if watch is not None and proc.poll() is None:
            for fd in watch.released() & set(sel.get_map()):
                what = sel.get_key(fd).data
                sink = bytearray()
                _drain(fd, sink, config.answer_bytes + (1 << 16))
                if sink:
                    take(what, bytes(sink))
                sel.unregister(fd)
                if what == "chan":
                    chan_closed_alive = True
        if exited_at is None and proc.poll() is not None:
            exited_at = time.monotonic()
            _kill_all(proc, uid)  # nothing the submission started may keep the pipes (or anything) open
    if proc.poll() is None and not run.timed_out:
        # Every pipe was closed (os.closerange) but the child still runs: let it end by itself for a
        # moment, so that its exit status says what happened, before it is killed.
        try:
            proc.wait(timeout=max(0.0, min(2.0, deadline - time.monotonic())))
        except subprocess.TimeoutExpired:
            pass
    # Still running after that with its channel gone: the submission closed it and went on.
    run.channel_closed = chan_closed_alive and proc.poll() is None
    _kill_all(proc, uid)
    for fd in list(sel.get_map()):
        if fd == r_chan:
            _drain(fd, chan, config.answer_bytes)
        elif fd == stdout_fd:
            _drain(fd, bytearray(), 0)
        sel.unregister(fd)
    sel.close()
    for f in (proc.stdin, proc.stdout):
        try:
            f.close()
        except OSError:
            pass
    os.close(r_chan)
    run.returncode = proc.returncode
    run.elapsed = time.monotonic() - start
    dropped = run.output_bytes - len(head) - len(tail)
    text = head.decode("utf-8", errors="replace")
    if tail:
        marker = f"\n... [{dropped} bytes of output dropped] ...\n" if dropped > 0 else ""
        text += marker + tail.decode("utf-8", errors="replace")
    run.output = text
    run.events, run.ignored_lines = _parse_channel(bytes(chan), token)
    return run


def _drain(fd: int, sink: bytearray, cap: int) -> None:
    while True:
        try:
            chunk = os.read(fd, 1 << 16)
        except (BlockingIOError, OSError):
            return
        if not chunk:
            return
        if len(sink) + len(chunk) <= cap:
            sink += chunk


def _parse_channel(data: bytes, token: str) -> tuple[list[dict], int]:
    events, ignored = [], 0
    for line in data.split(b"\n"):
        if not line.strip():
            continue
        try:
            msg = json.loads(line)
        except (ValueError, RecursionError):
            ignored += 1
            continue
        if isinstance(msg, dict) and msg.get("token") == token and isinstance(msg.get("event"), str):
            events.append(msg)
        else:
            ignored += 1
    return events, ignored


def _remove(root: Path) -> None:
    top = os.path.realpath(root)

    def inside(path: str) -> bool:
        return os.path.commonpath([top, os.path.realpath(path)]) == top

    def retry(func, path, exc_info):
        # Make a folder the submission locked writable again, but never touch anything
        # outside the run folder: the parent of the run folder is the system's /tmp.
        try:
            parent = os.path.dirname(path)
            if inside(parent):
                os.chmod(parent, 0o700)
            if inside(path):
                os.chmod(path, 0o700)
            func(path)
        except OSError:
            pass

    if sys.version_info >= (3, 12):
        shutil.rmtree(root, onexc=lambda func, path, exc: retry(func, path, None))
    else:
        shutil.rmtree(root, onerror=retry)
