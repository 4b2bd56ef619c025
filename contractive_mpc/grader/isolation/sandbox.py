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
* **Captured output**: stdout and stderr go to one pipe; the first ``output_bytes`` and the
  last part are kept, the rest is counted and dropped, so megabytes of printing cost
  nothing but time.
* **Results only over a dedicated channel**: a second pipe, whose lines must carry a random
  per-run token. Printed text is never parsed as results. The channel carries plain JSON
  data (no pickles), capped at ``answer_bytes``.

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
world-writable folders is deleted (:mod:`~contractive_mpc.grader.isolation.scrub`). If the grader's
interpreter is not reachable by an unprivileged user (e.g. a pyenv build under ``/root``), an
interpreter of the same ``major.minor`` that is (e.g. ``/usr/bin/python3.11``) is used with
the grader's site-packages; it is found by a probe run as the sandbox user, which must
import the grader's own ``contractive_mpc`` (not another copy).

When the grader does not run as root
------------------------------------
The child runs as the grader's own user. Still in force: the separate process, the limits,
the private copy, the token channel, the import hook, the audit hook (which refuses to open
the key), and the fact that scores are computed in the grader's process. Not in force: file
permissions (``ctypes`` can read the key past the audit hook), the network namespace, the
cleanup of leftovers; the submission can write wherever the grader's user can, and a
process it detaches with ``setsid`` escapes the process-group kill. Grade untrusted work as
root, or in a container that gives the same separation.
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

from ..errors import GraderUsageError
from . import SANDBOX_ENV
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
        ``unshare`` permitted); the results say whether it did.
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


@lru_cache(maxsize=4)
def sandbox_python(drop: bool, dirs: tuple[str, ...]) -> str | None:
    """An interpreter the sandbox user can run with the grader's packages, or None.

    Parameters
    ----------
    drop : bool
        Whether the child runs as an unprivileged user (then it is probed as one).
    dirs : tuple of str
        The grader's site-packages folders.

    Returns
    -------
    str or None
        ``sys.executable`` when usable, else another interpreter of the same version; usable
        means that, run as a sandbox user with ``dirs``, it imports numpy and the grader's own
        ``contractive_mpc`` (:func:`package_dir`).
    """
    if not drop:
        return sys.executable
    version = "{}.{}".format(*sys.version_info[:2])
    candidates = [sys.executable, os.path.realpath(sys.executable), shutil.which(f"python{version}"),
                  f"/usr/bin/python{version}", f"/usr/local/bin/python{version}"]
    uid = _fresh_uid()
    with tempfile.TemporaryDirectory(prefix="cmpc-probe-") as home:
        os.chmod(home, 0o711)
        for exe in dict.fromkeys(c for c in candidates if c and os.path.isfile(c)):
            try:
                r = subprocess.run([exe, "-I", "-S", "-B", "-c", _PROBE, *dirs], cwd="/", env=_minimal_env(Path(home)),
                                   user=uid, group=uid, extra_groups=[], capture_output=True, text=True, timeout=60)
            except (OSError, subprocess.SubprocessError):
                continue
            # The same Python and the grader's own package (an unreachable checkout would let the
            # child import another copy, say the one of an editable install, and grade with it).
            if r.returncode == 0 and r.stdout.split() == [version, package_dir()]:
                return exe
    return None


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
                   program: str | os.PathLike) -> SandboxRun:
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

    Returns
    -------
    SandboxRun
    """
    config = SandboxConfig() if config is None else config
    is_root = hasattr(os, "geteuid") and os.geteuid() == 0
    drop = is_root if config.drop_privileges is None else bool(config.drop_privileges and is_root)
    dirs = tuple(site_dirs())
    python = config.python or sandbox_python(drop, dirs)
    notes = []
    if python is None:  # no interpreter the unprivileged user can run: keep the other protections
        notes.append("no interpreter with the grader's packages is usable by an unprivileged user (are the "
                     "folders of the interpreter, its site-packages and the package o+x?), so it ran as the "
                     "grader's user")
        drop, python = False, sys.executable
    uid = (config.uid if config.uid is not None else _fresh_uid()) if drop else None
    # Every process of a fresh uid is ours to kill, and its files ours to delete; a configured
    # uid (say 65534) may be shared with others.
    own_uid = uid if drop and config.uid is None else None
    net_ok, net_why = network_isolation() if config.block_network and is_root else (False, "")
    if not config.block_network:
        network = "network not blocked (block_network=False)"
    elif net_ok:
        network = "network blocked (a network namespace of its own, loopback down)"
    else:
        network = "network not blocked: " + (net_why or "the grader is not root")
    token = secrets.token_hex(16)
    base = _sandbox_base() if drop else tempfile.gettempdir()
    root = Path(tempfile.mkdtemp(prefix="cmpc-grade-", dir=base))
    proc = None
    run = SandboxRun()
    try:
        os.chmod(root, 0o711)
        work, home = root / "work", root / "home"
        work.mkdir(mode=0o700)
        home.mkdir(mode=0o700)
        name = _safe_name(submission.name)
        _write_private(work / name, submission.data)
        if drop:
            for p in (work, home, work / name):
                os.chown(p, uid, uid, follow_symlinks=False)
        full_job = dict(job, token=token, submission=name, site_dirs=list(dirs), package_dir=package_dir(),
                        limits=dict(config.limits(), processes=config.processes if drop else 0))
        r_chan, w_chan = os.pipe()
        harness = [python, "-I", "-S", "-B", "-u", "-c", Path(program).read_text(encoding="utf-8"), str(w_chan)]
        if is_root and (drop or net_ok):
            # The launcher drops to the sandbox user itself, after unshare (which needs root).
            command, kwargs = launcher_command(sys.executable, uid if drop else None, net_ok, harness), {}
            if drop:
                kwargs = {"extra_groups": []}
        else:
            command = harness
            kwargs = {"user": uid, "group": uid, "extra_groups": []} if drop else {}
        # The time limit counts from here: probing interpreters and preparing the folder are the grader's.
        start = time.monotonic()
        try:
            proc = subprocess.Popen(
                command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, cwd=work,
                env=_minimal_env(home), pass_fds=(w_chan,), start_new_session=True, close_fds=True, **kwargs)
        except BaseException:
            os.close(r_chan)
            raise
        finally:
            os.close(w_chan)
        run = _pump(proc, r_chan, json.dumps(full_job).encode("utf-8"), token, config, start, own_uid)
        who = (f"as the unprivileged user {uid}" if drop else
               "as the grader's own user" + ("" if is_root else " (the grader is not root)"))
        run.network = network
        run.isolation = (f"separate process {who}; {network}; limits: {config.timeout:g} s wall time, "
                         f"{config.memory_mb} MiB address space" + "".join(f"; {n}" for n in notes))
        return run
    finally:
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


def _pump(proc, r_chan: int, stdin_data: bytes, token: str, config: SandboxConfig, start: float,
          uid: int | None) -> SandboxRun:
    """Feed stdin, read output and channel until the child is gone or the deadline passes."""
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
            if key.data == "out":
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
