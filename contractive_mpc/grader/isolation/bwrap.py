"""The sandbox's own view of the machine: mount, PID and network namespaces made by bubblewrap.

This module is course-agnostic: it knows paths, not exercises. When ``bwrap`` (Debian's
``bubblewrap``) is installed and the machine lets it create namespaces, the sandboxed child
starts as ``bwrap --args FD -- COMMAND`` and sees only this:

* ``/usr`` (with the ``/bin``, ``/lib``, ``/lib64``, ``/sbin`` links of a merged ``/usr``) and
  the few files of ``/etc`` that the dynamic loader reads, read-only;
* the interpreter's installation, the virtual environment (or the site-packages folders) and
  the grader's own ``contractive_mpc`` folder, each read-only at its own path; the folders on
  the way are new, empty and ``0755``, so a venv inside a ``0700`` home folder is reachable
  without anything else of that home folder being visible;
* :data:`WORK` (the private copy of the submission) and :data:`HOME` (``HOME``, ``TMPDIR``),
  the run's two folders, writable;
* ``/tmp``, ``/var/tmp`` and ``/dev/shm``: private, empty, size-capped memory file systems
  (when the grader's own venv or package lies below one of them, as in a test's checkout, the
  way to it is there too, read-only);
* ``/dev``: a minimal one (null, zero, random, ...); ``/proc``: its own PID namespace's.

Nothing else: no ``/home``, ``/root``, ``/work``, ``/srv``, ``/run``, ``/sys``, no other
checkout, no other student's file, and never the answer key: a folder that holds one of the
``hidden`` paths is not bound even when the interpreter needs it (then the probe fails and the
sandbox says why).

Processes: in the PID namespace the child sees only its own processes. Its pid 1 is bwrap's
reaper, whose command line is ``bwrap --args N -- <the launcher and the harness>``: the
options (every bound path) are read from a memfd, so no path of the grader's but its
interpreter's is in a command line the child can read, and the grader's own process is not in
the namespace at all. When the reaper exits, the kernel kills every process left in the
namespace. bwrap's own two processes keep copies of the descriptors they pass on, so a pipe the
child closes never reads as end-of-file in the grader (as root, the sandbox watches the
sandbox user's descriptors instead; not as root, such a child runs until its time limit).
The network namespace (when asked for) has only its own loopback.

Privileges: as root, bwrap keeps of its capabilities only ``CAP_SETUID`` and ``CAP_SETGID``,
for the launcher (:mod:`~contractive_mpc.grader.isolation.launcher`) that drops to the sandbox user
before it executes the harness. Not as root, bwrap makes a user namespace of its own (where
the kernel allows unprivileged ones) and the child stays the grader's user, inside the same
view.

Where the machine refuses namespaces (a Docker container without ``CAP_SYS_ADMIN``, whose
seccomp profile also refuses user namespaces: Gradescope's), :func:`available` says so and
the sandbox runs without this view, as it says in each result's ``extra_data["view"]``.

bwrap reports a child killed by signal ``N`` as exit status ``128 + N``; :func:`returncode`
turns it back into ``-N`` (so a submission's own ``os._exit(139)`` reads as a SIGSEGV, the
one thing this loses).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from functools import lru_cache

#: Where the run's working folder (the submission's private copy) appears inside the view.
WORK = "/grading/work"
#: Where the run's home folder (``HOME``, ``TMPDIR``) appears inside the view.
HOME = "/grading/home"
#: Files of ``/etc`` the dynamic loader and libc read (bound when they exist).
ETC_FILES = ("/etc/ld.so.cache", "/etc/ld.so.conf", "/etc/ld.so.conf.d", "/etc/alternatives", "/etc/localtime")
#: Folders of a merged ``/usr`` that are links on most systems (bound as folders where they are not).
USR_LINKS = ("/bin", "/sbin", "/lib", "/lib32", "/lib64", "/libx32")
#: Private memory file systems of the view.
PRIVATE_TMP = ("/tmp", "/var/tmp", "/dev/shm")
#: Where bwrap is looked for (besides ``PATH``, which a root shell may not have set).
CANDIDATES = ("/usr/bin/bwrap", "/usr/local/bin/bwrap", "/bin/bwrap")


def bwrap_path() -> str | None:
    """The ``bwrap`` program, or None when it is not installed."""
    found = shutil.which("bwrap")
    if found:
        return os.path.realpath(found)
    return next((c for c in CANDIDATES if os.path.isfile(c) and os.access(c, os.X_OK)), None)


def _is_root() -> bool:
    return hasattr(os, "geteuid") and os.geteuid() == 0


def _inside(path: str, folder: str) -> bool:
    return path == folder or path.startswith(folder.rstrip("/") + "/")


def read_only_paths(python: str, site_dirs: tuple[str, ...], package_dir: str,
                    hidden: tuple[str, ...] = ()) -> list[str]:
    """The host folders the child needs, each to be bound read-only at its own path.

    Parameters
    ----------
    python : str
        The child's interpreter.
    site_dirs : tuple of str
        The grader's site-packages folders.
    package_dir : str
        The grader's own ``contractive_mpc`` folder (never its parent: in a checkout the
        parent holds the answer key).
    hidden : tuple of str
        Paths the child must never see (the answer key): a folder holding one is left out.

    Returns
    -------
    list of str
        Absolute paths, outermost first, none inside another, none under ``/usr``.
    """
    wanted = [sys.prefix, sys.exec_prefix, sys.base_prefix, sys.base_exec_prefix, *site_dirs, package_dir,
              os.path.dirname(os.path.abspath(python)), os.path.dirname(os.path.realpath(python))]
    paths = set()
    for p in wanted:
        if p:
            paths.update({os.path.abspath(p), os.path.realpath(p)})
    secret = [os.path.realpath(h) for h in hidden]
    kept = []
    for p in sorted(paths, key=lambda q: (q.count("/"), q)):
        if p == "/" or not os.path.isdir(p) or _inside(p, "/usr") or any(_inside(p, k) for k in kept):
            continue
        if any(_inside(s, p) or _inside(s, os.path.realpath(p)) for s in secret):
            continue  # binding it would show the key
        kept.append(p)
    return kept


def arguments(read_only: list[str], work: str, home: str, *, net: bool, tmp_bytes: int) -> list[str]:
    """bwrap's options for the view described in the module docstring (before ``--`` and the command).

    Parameters
    ----------
    read_only : list of str
        From :func:`read_only_paths`.
    work, home : str
        The run's two host folders, bound writable at :data:`WORK` and :data:`HOME`.
    net : bool
        Give the child a network namespace of its own.
    tmp_bytes : int
        Size of each private memory file system.

    Returns
    -------
    list of str
    """
    args = ["--unshare-pid", "--unshare-ipc", "--unshare-uts", "--unshare-cgroup-try", "--die-with-parent",
            "--new-session", "--hostname", "sandbox"]
    if net:
        args.append("--unshare-net")
    if _is_root():
        args += ["--cap-drop", "ALL", "--cap-add", "CAP_SETUID", "--cap-add", "CAP_SETGID"]
    args += ["--ro-bind", "/usr", "/usr"]
    for link in USR_LINKS:
        if os.path.islink(link):
            args += ["--symlink", os.readlink(link), link]
        elif os.path.isdir(link):
            args += ["--ro-bind", link, link]
    for f in ETC_FILES:
        args += ["--ro-bind-try", f, f]
    args += ["--proc", "/proc", "--dev", "/dev", "--perms", "0755", "--dir", "/var"]
    for t in PRIVATE_TMP:
        args += ["--size", str(int(tmp_bytes)), "--perms", "1777", "--tmpfs", t]
    made = {"/", "/usr", "/proc", "/dev", "/tmp", "/var", "/var/tmp", "/dev/shm"}
    for dest in [*read_only, WORK, HOME]:
        parents = []
        q = os.path.dirname(dest)
        while q not in made and q != "/":
            parents.append(q)
            q = os.path.dirname(q)
        for q in reversed(parents):  # traversable by the sandbox user, and empty
            args += ["--perms", "0755", "--dir", q]
            made.add(q)
        made.add(dest)
    for p in read_only:
        args += ["--ro-bind", p, p]
    args += ["--bind", work, WORK, "--bind", home, HOME, "--chdir", WORK]
    return args


def wrap(bwrap: str, options: list[str], command: list[str]) -> tuple[list[str], int]:
    """The command line that starts ``command`` in the view, and the memfd it reads its arguments from.

    Parameters
    ----------
    bwrap : str
        The bwrap program.
    options : list of str
        From :func:`arguments`.
    command : list of str
        What runs inside.

    Returns
    -------
    argv : list of str
        ``[bwrap, "--args", str(fd), "--", *command]``.
    fd : int
        The memfd (inheritable): pass it to the child and close it afterwards.
    """
    payload = b"".join(os.fsencode(a) + b"\0" for a in options)
    fd = os.memfd_create("cmpc-bwrap-args", 0)
    try:
        view = memoryview(payload)
        while view:
            view = view[os.write(fd, view):]
        os.lseek(fd, 0, os.SEEK_SET)
    except BaseException:
        os.close(fd)
        raise
    return [bwrap, "--args", str(fd), "--", *command], fd


def returncode(code: int | None) -> int | None:
    """bwrap's exit status as the child's: ``128 + N`` (killed by signal ``N``) becomes ``-N``."""
    if code is not None and 128 < code < 128 + 65:
        return -(code - 128)
    return code


@lru_cache(maxsize=8)
def available(python: str, site_dirs: tuple[str, ...], package_dir: str, hidden: tuple[str, ...],
              net: bool) -> tuple[bool, str]:
    """Whether the view can be made here (probed once per set of arguments), and why not.

    The probe starts ``python -I -S -c pass`` in the same view (with a network namespace when
    ``net``); as root it is run through the launcher as the nobody-like uid 65534, so the
    probe also shows that the sandbox user can reach the interpreter.

    Returns
    -------
    ok : bool
    why : str
        Empty when ``ok``; else the reason in words (``bwrap`` missing, or its message).
    """
    if not sys.platform.startswith("linux"):
        return False, f"no Linux namespaces on {sys.platform}"
    bwrap = bwrap_path()
    if bwrap is None:
        return False, "bubblewrap is not installed (Debian/Ubuntu: apt-get install bubblewrap)"
    import tempfile

    from .launcher import launcher_command

    with tempfile.TemporaryDirectory(prefix="cmpc-view-probe-") as d:
        work, home = os.path.join(d, "work"), os.path.join(d, "home")
        os.mkdir(work)
        os.mkdir(home)
        inner = [python, "-I", "-S", "-c", "pass"]
        if _is_root():
            os.chmod(d, 0o711)
            inner = launcher_command(python, 65534, False, inner)
        options = arguments(read_only_paths(python, site_dirs, package_dir, hidden), work, home, net=net,
                            tmp_bytes=1 << 20)
        argv, fd = wrap(bwrap, options, inner)
        try:
            r = subprocess.run(argv, pass_fds=(fd,), stdin=subprocess.DEVNULL, capture_output=True, text=True,
                               timeout=60, check=False, env={"PATH": "/usr/bin:/bin", "LANG": "C.UTF-8"})
        except (OSError, subprocess.SubprocessError) as exc:
            return False, f"bwrap could not run ({exc})"
        finally:
            os.close(fd)
    if r.returncode == 0:
        return True, ""
    lines = [line for line in r.stderr.strip().splitlines() if line.strip()]
    return False, (lines[-1] if lines else f"bwrap exit status {r.returncode}")
