"""Keep the submissions' paths out of the grader's command line.

Every user can read every process's command line (``/proc/<pid>/cmdline``), and a
submission knows its parent's pid: ``grade-all /home/me/subs --out /home/me/grades`` would
tell it where its classmates' notebooks and the gradebook are. So when those paths appear in
this process's command line, :func:`reexec_without_paths` replaces the process (``execv``,
same pid, same environment and working folder) by ``python -I -m contractive_mpc.grader
--argv-fd N``, and the arguments travel in an anonymous in-memory file (``memfd``), which
other users cannot open. Worker processes inherit the new, path-free command line.

What this cannot hide: the command lines of the processes that started the grader (a
``sudo`` in front of it keeps the original arguments; start a root shell with ``sudo -i``,
or put the arguments in a file and pass ``@FILE``, which argparse reads).
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterable

#: The option of the re-executed grader that names the descriptor holding the arguments.
ARGV_FD_OPTION = "--argv-fd"


def own_cmdline() -> list[bytes]:
    """This process's command line as the kernel shows it to others (empty when unknown)."""
    try:
        with open("/proc/self/cmdline", "rb") as f:
            return [a for a in f.read().split(b"\0") if a]
    except OSError:
        return []


def paths_visible(paths: Iterable[str | os.PathLike]) -> bool:
    """Whether any of ``paths`` appears (as given) in this process's command line."""
    args = own_cmdline()
    wanted = [os.fsencode(os.fspath(p)) for p in paths if os.fspath(p)]
    return any(w in a for a in args for w in wanted)


def reexec_without_paths(argv: list[str]) -> None:
    """Replace this process by the grader with ``argv`` passed through an in-memory file (never returns).

    Parameters
    ----------
    argv : list of str
        The grader's arguments (what follows ``python -m contractive_mpc.grader``).
    """
    data = json.dumps(list(argv)).encode("utf-8")
    if hasattr(os, "memfd_create"):
        fd = os.memfd_create("contractive-mpc-argv", 0)
        os.write(fd, data)
        os.lseek(fd, 0, os.SEEK_SET)
    else:  # pragma: no cover - every Linux since 3.17 has memfd
        r, w = os.pipe()
        if len(data) > 60_000:
            raise OSError("the arguments are too long to pass over a pipe")
        os.write(w, data)
        os.close(w)
        fd = r
    os.set_inheritable(fd, True)
    sys.stdout.flush()
    sys.stderr.flush()
    flag = "-I" if sys.flags.isolated else "-P"
    os.execv(sys.executable, [sys.executable, flag, "-m", "contractive_mpc.grader", ARGV_FD_OPTION, str(fd)])


def read_argv(fd: int) -> list[str]:
    """The arguments written by :func:`reexec_without_paths` (the descriptor is closed)."""
    with os.fdopen(fd, "rb") as f:
        argv = json.loads(f.read().decode("utf-8"))
    if not isinstance(argv, list) or not all(isinstance(a, str) for a in argv):
        raise ValueError(f"{ARGV_FD_OPTION}: expected a JSON list of strings")
    return argv
