"""Start the sandboxed child without network and as the sandbox user (when the grader is root).

The child is started as ``python -I -S -c <LAUNCHER> UID GID NET -- <harness command>``. The
launcher is a few lines that run as root between the grader and the harness:

1. with ``NET = 1``, ``unshare(CLONE_NEWNET)``: the child gets a network namespace of its own,
   whose only interface (loopback) is down, so it reaches neither the internet nor services
   on the grader's machine (``127.0.0.1``: a database, a Dask scheduler, another run);
2. ``setgroups([])``, ``setresgid``, ``setresuid`` to the sandbox user (no way back);
3. ``execv`` of the harness: nothing of the launcher stays in the process.

``unshare`` needs ``CAP_SYS_ADMIN``: root on a normal machine, but usually not root inside a
Docker container started without ``--cap-add SYS_ADMIN`` (Gradescope's containers among
them). :func:`network_isolation` probes it once per process; when it is refused, the child
runs with the machine's network and the results say so (``extra_data["isolation"]``).
Without root there is no launcher: the network is open (documented in the instructor guide).

The launcher uses ``ctypes`` only because Python 3.11 has no ``os.unshare`` (3.12 has).
"""

from __future__ import annotations

import subprocess
import sys
from functools import lru_cache

#: Exit status of the launcher when it could not isolate the child (nothing of the submission ran).
LAUNCH_FAILED = 125

LAUNCHER = r"""
import os, sys
uid, gid, net = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3] == "1"
if net:
    import ctypes
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.unshare(0x40000000) != 0:  # CLONE_NEWNET
        os.write(2, ("launcher: unshare(CLONE_NEWNET) failed: " + os.strerror(ctypes.get_errno()) + "\n").encode())
        os._exit(125)
if sys.argv[4] == "--probe":
    os._exit(0)
if uid >= 0:
    os.setgroups([])
    os.setresgid(gid, gid, gid)
    os.setresuid(uid, uid, uid)
    if os.getuid() != uid or os.geteuid() != uid or os.getgroups():
        os._exit(125)
os.execv(sys.argv[5], sys.argv[5:])
"""


def launcher_command(python: str, uid: int | None, net: bool, command: list[str]) -> list[str]:
    """The command line that starts ``command`` without network and/or as ``uid``.

    Parameters
    ----------
    python : str
        Interpreter that runs the launcher (the grader's).
    uid : int or None
        Sandbox user and group id; None keeps the grader's user.
    net : bool
        Give the child a network namespace of its own.
    command : list of str
        The harness command (``command[0]`` an absolute path).

    Returns
    -------
    list of str
    """
    ids = (-1, -1) if uid is None else (uid, uid)
    return [python, "-I", "-S", "-c", LAUNCHER, str(ids[0]), str(ids[1]), "1" if net else "0", "--", *command]


@lru_cache(maxsize=2)
def network_isolation(python: str = sys.executable) -> tuple[bool, str]:
    """Whether a child can get a network namespace of its own here (probed once), and why not.

    Parameters
    ----------
    python : str, optional
        The interpreter of the launcher.

    Returns
    -------
    ok : bool
    why : str
        Empty when ``ok``; else the reason in words.
    """
    import os

    if not (hasattr(os, "geteuid") and os.geteuid() == 0):
        return False, "the grader is not root"
    if not sys.platform.startswith("linux"):
        return False, f"no network namespaces on {sys.platform}"
    try:
        r = subprocess.run([python, "-I", "-S", "-c", LAUNCHER, "-1", "-1", "1", "--probe"], capture_output=True,
                           text=True, timeout=30, check=False)
    except (OSError, subprocess.SubprocessError) as exc:
        return False, f"the probe could not run ({exc})"
    if r.returncode == 0:
        return True, ""
    return False, (r.stderr.strip().splitlines() or [f"probe exit status {r.returncode}"])[-1].removeprefix(
        "launcher: ")
