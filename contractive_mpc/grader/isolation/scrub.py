"""Remove what a sandbox user left in the world-writable folders after its run.

A submission runs as a fresh unprivileged uid (grader as root). It cannot write the grader's
folders, but it can write wherever every user may: ``/tmp``, ``/var/tmp``, ``/dev/shm``,
``/run/lock``. A module planted there (say ``/tmp/numpy.py``) would run as root if the
grader were ever started from that folder without ``-I``; a file left there leaks into the
next run. So after every run, once every process of that uid is dead, :func:`scrub_uid`
deletes every entry *owned by that uid* under those folders:

* never following a symbolic link: folders are opened with ``O_NOFOLLOW`` relative to their
  parent's descriptor, entries are examined with ``lstat``, a link is unlinked (its target is
  untouched), a folder of the uid is removed with :func:`shutil.rmtree` relative to the
  parent's descriptor (which does not follow links either);
* only entries owned by the uid: other users' files, root's included, are never touched;
* descending only into folders the uid could enter (``o+x``) and staying on one file system,
  with a bound on the number of entries looked at.

Not covered (documented in the instructor guide): world-writable folders elsewhere (found
with ``find / -xdev -perm -0002 -type d``; add them to :data:`WORLD_WRITABLE`), System V
shared memory and message queues.
"""

from __future__ import annotations

import os
import shutil
import stat
from dataclasses import dataclass, field

#: The folders searched after each run (those that exist; duplicates by real path removed).
WORLD_WRITABLE = ("/tmp", "/var/tmp", "/dev/shm", "/run/lock", "/var/lock", "/dev/mqueue")
#: Most entries looked at per run, over all folders (bounds the time on a crowded /tmp).
MAX_ENTRIES = 200_000
_DIR = os.O_RDONLY | os.O_DIRECTORY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)


@dataclass
class ScrubReport:
    """What :func:`scrub_uid` removed.

    Attributes
    ----------
    removed : list of str
        Paths removed (a folder counts once).
    errors : list of str
        Entries that could not be removed, with the reason.
    truncated : bool
        Whether :data:`MAX_ENTRIES` was reached before the end.
    """

    removed: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    truncated: bool = False


def scrub_uid(uid: int, folders: tuple[str, ...] | None = None, *, max_entries: int = MAX_ENTRIES) -> ScrubReport:
    """Delete every entry owned by ``uid`` under ``folders``, without following symbolic links.

    Parameters
    ----------
    uid : int
        The sandbox user (never 0 or the grader's own uid).
    folders : tuple of str, optional
        Where to look; :data:`WORLD_WRITABLE` by default.
    max_entries : int, optional
        Bound on the entries examined.

    Returns
    -------
    ScrubReport

    Raises
    ------
    ValueError
        If ``uid`` is root's or the grader's own.
    """
    if uid in (0, os.geteuid()):
        raise ValueError(f"scrub_uid: uid must be a sandbox user's, got {uid} (root or the grader itself)")
    report = ScrubReport()
    budget = [max_entries]
    seen = set()
    for folder in WORLD_WRITABLE if folders is None else folders:
        try:
            real = os.path.realpath(folder)
            fd = os.open(real, _DIR)
        except OSError:
            continue
        try:
            st = os.fstat(fd)
            if (st.st_dev, st.st_ino) in seen:
                continue
            seen.add((st.st_dev, st.st_ino))
            _scrub_dir(fd, real, uid, st.st_dev, report, budget, depth=0)
        finally:
            os.close(fd)
    return report


def _scrub_dir(fd: int, path: str, uid: int, dev: int, report: ScrubReport, budget: list[int], depth: int) -> None:
    try:
        names = os.listdir(fd)
    except OSError as exc:
        report.errors.append(f"{path}: {exc.strerror}")
        return
    for name in names:
        budget[0] -= 1
        if budget[0] < 0:
            report.truncated = True
            return
        where = os.path.join(path, name)
        try:
            st = os.lstat(name, dir_fd=fd)
        except OSError:
            continue
        if st.st_uid == uid:
            try:
                if stat.S_ISDIR(st.st_mode):
                    shutil.rmtree(name, dir_fd=fd)
                else:
                    os.unlink(name, dir_fd=fd)
                report.removed.append(where)
            except OSError as exc:
                report.errors.append(f"{where}: {exc.strerror}")
            continue
        # Only a folder the sandbox user could enter can hold its files; stay on this file system.
        if stat.S_ISDIR(st.st_mode) and st.st_mode & 0o001 and st.st_dev == dev and depth < 32:
            try:
                sub = os.open(name, _DIR, dir_fd=fd)
            except OSError:
                continue
            try:
                _scrub_dir(sub, where, uid, dev, report, budget, depth + 1)
            finally:
                os.close(sub)
