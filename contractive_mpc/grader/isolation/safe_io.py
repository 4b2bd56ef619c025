"""Writing the grader's outputs so that a submission cannot redirect them.

A submission runs as another user while the grader (often root) writes results files and a
gradebook. If an output folder could be created, owned or written by that user, a symbolic
link planted in it would make the grader write over any file. So every output goes through
:class:`OutputDir`:

* the folder is opened component by component with ``O_NOFOLLOW`` from ``/``; a symbolic
  link on the way is followed only when it belongs to the grader's user or root (the rule
  of the kernel's ``protected_symlinks``); a folder that others may write and that is not
  sticky is refused anywhere on the way;
* missing folders are created by the grader with mode ``0700`` and checked to be its own
  after creation (a folder someone else created first in a race is refused);
* the last folder must belong to the grader's user, to root, or to the owner of its parent
  (an instructor's folder in the instructor's home), and must not be writable by group or
  others unless it is a sticky folder owned by root (``/tmp``, for one results file);
* a file is written to a fresh temporary name opened with ``O_CREAT | O_EXCL | O_NOFOLLOW``
  relative to the folder's descriptor, given its mode (``0600`` by default: results carry the
  hidden checks' messages), flushed to disk, and renamed over the target. A symbolic link at
  the target is replaced, never followed; readers see the old file or the complete new one.

Everything is relative to open folder descriptors, so a folder renamed or replaced after the
checks cannot redirect a write.
"""

from __future__ import annotations

import errno
import os
import secrets
import stat
from pathlib import Path

from ..errors import UnsafePathError

_DIR_FLAGS = os.O_RDONLY | os.O_DIRECTORY | getattr(os, "O_CLOEXEC", 0)
_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
#: Mode of the folders the grader creates.
DIR_MODE = 0o700
#: Mode of the files the grader writes unless told otherwise.
FILE_MODE = 0o600


def _euid() -> int:
    return os.geteuid() if hasattr(os, "geteuid") else -1


def _trusted_owner(uid: int) -> bool:
    return uid in (0, _euid())


def _check_traversed(st: os.stat_result, where: str) -> None:
    """A folder on the way: nobody else may rename or replace what is inside."""
    if st.st_mode & 0o002 and not st.st_mode & stat.S_ISVTX:
        raise UnsafePathError(f"{where}: writable by every user and not sticky, so another user could replace "
                              "what the grader writes below it; choose another output folder")


class OutputDir:
    """An open output folder: every write is relative to its descriptor.

    Use :func:`open_output_dir` to get one; close it (or use it as a context manager).

    Attributes
    ----------
    path : pathlib.Path
        The folder as it was named (for messages and returned paths).
    """

    def __init__(self, path: Path, fd: int):
        self.path = path
        self._fd = fd

    def __enter__(self) -> OutputDir:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Close the folder's descriptor."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def fileno(self) -> int:
        """The folder's descriptor."""
        return self._fd

    def subdir(self, name: str, mode: int = DIR_MODE) -> OutputDir:
        """Open (creating it with ``mode`` when missing) a folder directly inside this one.

        Parameters
        ----------
        name : str
            One path component (no ``/``, not ``.`` or ``..``).
        mode : int, optional
            Mode of the folder; an existing folder of the grader's with a looser mode is tightened.

        Returns
        -------
        OutputDir

        Raises
        ------
        UnsafePathError
            If ``name`` is a symbolic link, not a folder, or not the grader's own folder.
        """
        _check_name(name)
        created = _mkdir_at(self._fd, name, mode)
        fd = _open_dir_at(self._fd, name, self.path / name)
        try:
            st = os.fstat(fd)
            if st.st_uid != _euid() and not (st.st_uid == 0 and not created):
                raise UnsafePathError(f"{self.path / name}: belongs to uid {st.st_uid}, not to the grader "
                                      f"(uid {_euid()}); it was not created by the grader")
            if stat.S_IMODE(st.st_mode) != mode and (created or st.st_mode & 0o077 & ~mode):
                os.fchmod(fd, mode)
        except BaseException:
            os.close(fd)
            raise
        return OutputDir(self.path / name, fd)

    def write(self, name: str, data: bytes | str, mode: int = FILE_MODE) -> Path:
        """Write one file atomically: temporary name (``O_EXCL | O_NOFOLLOW``), then rename over ``name``.

        Parameters
        ----------
        name : str
            File name (one path component).
        data : bytes or str
            Content (str is encoded as UTF-8).
        mode : int, optional
            File mode.

        Returns
        -------
        pathlib.Path
            ``path / name``.
        """
        _check_name(name)
        if isinstance(data, str):
            data = data.encode("utf-8")
        tmp = f".{name}.{secrets.token_hex(6)}.tmp"
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW | getattr(os, "O_CLOEXEC", 0), mode,
                     dir_fd=self._fd)
        try:
            try:
                view = memoryview(data)
                while view:
                    view = view[os.write(fd, view):]
                os.fchmod(fd, mode)  # the umask may have taken bits away
                os.fsync(fd)
            finally:
                os.close(fd)
            os.rename(tmp, name, src_dir_fd=self._fd, dst_dir_fd=self._fd)
        except BaseException:
            try:
                os.unlink(tmp, dir_fd=self._fd)
            except OSError:
                pass
            raise
        return self.path / name


def _check_name(name: str) -> None:
    if not name or "/" in name or "\0" in name or name in (".", ".."):
        raise UnsafePathError(f"output name: expected one path component, got {name!r}")


def _mkdir_at(dir_fd: int, name: str, mode: int) -> bool:
    try:
        os.mkdir(name, mode, dir_fd=dir_fd)
        return True
    except FileExistsError:
        return False


def _open_dir_at(dir_fd: int, name: str, shown: Path) -> int:
    try:
        return os.open(name, _DIR_FLAGS | _NOFOLLOW, dir_fd=dir_fd)
    except OSError as exc:
        if exc.errno in (errno.ELOOP, errno.ENOTDIR):
            kind = "a symbolic link" if stat.S_ISLNK(os.lstat(name, dir_fd=dir_fd).st_mode) else "not a folder"
            raise UnsafePathError(f"{shown}: {kind}; the grader writes only into real folders") from None
        raise


def open_output_dir(path: str | os.PathLike, *, private: bool = False, create: bool = True) -> OutputDir:
    """Open an output folder safely (see the module docstring), creating what is missing.

    Parameters
    ----------
    path : path-like
        The folder.
    private : bool, optional
        Also refuse a sticky world-writable last folder (for a folder of many students' results).
    create : bool, optional
        Create missing folders (mode ``0700``).

    Returns
    -------
    OutputDir

    Raises
    ------
    UnsafePathError
        If a folder on the way is unsafe, or the last one is not the grader's to write into.
    FileNotFoundError
        If a folder is missing and ``create`` is False.
    """
    target = Path(os.path.abspath(os.fspath(path)))
    parts = list(target.parts[1:])
    fd = os.open("/", _DIR_FLAGS)
    here, parent_uid, hops = Path("/"), 0, 0
    created_last = False
    try:
        while parts:
            name = parts.pop(0)
            if name in ("", "."):
                continue
            if name == "..":
                new = os.open("..", _DIR_FLAGS, dir_fd=fd)
                os.close(fd)
                fd, here = new, here.parent
                continue
            created_last = False
            try:
                st = os.lstat(name, dir_fd=fd)
            except FileNotFoundError:
                if not create:
                    raise
                created_last = _mkdir_at(fd, name, DIR_MODE)
                st = os.lstat(name, dir_fd=fd)
            if stat.S_ISLNK(st.st_mode):
                if not _trusted_owner(st.st_uid):
                    raise UnsafePathError(f"{here / name}: a symbolic link owned by uid {st.st_uid}; the grader "
                                          "follows only its own links and root's")
                hops += 1
                if hops > 40:
                    raise UnsafePathError(f"{target}: too many symbolic links")
                link = os.readlink(name, dir_fd=fd)
                if link.startswith("/"):
                    os.close(fd)
                    fd, here = os.open("/", _DIR_FLAGS), Path("/")
                parts = [p for p in Path(link).parts if p != "/"] + parts
                continue
            new = _open_dir_at(fd, name, here / name)
            os.close(fd)
            fd, here = new, here / name
            dst = os.fstat(fd)
            if created_last and dst.st_uid != _euid():
                raise UnsafePathError(f"{here}: another user created it first (uid {dst.st_uid})")
            if created_last:
                os.fchmod(fd, DIR_MODE)
            if parts:
                _check_traversed(dst, str(here))
                parent_uid = dst.st_uid
        last = os.fstat(fd)
        if not (_trusted_owner(last.st_uid) or last.st_uid == parent_uid):
            raise UnsafePathError(f"{target}: belongs to uid {last.st_uid}, not to the grader (uid {_euid()}), "
                                  "root or the owner of its parent folder")
        sticky_root = last.st_mode & stat.S_ISVTX and last.st_uid == 0
        if last.st_mode & 0o022 and (private or not sticky_root):
            raise UnsafePathError(f"{target}: writable by other users (mode {stat.S_IMODE(last.st_mode):04o}); "
                                  "the grader writes results only into folders that nobody else can write")
    except BaseException:
        os.close(fd)
        raise
    return OutputDir(target, fd)


def write_atomic(path: str | os.PathLike, data: bytes | str, mode: int = FILE_MODE) -> Path:
    """Write one file safely and atomically (its folder opened with :func:`open_output_dir`).

    Parameters
    ----------
    path : path-like
        Target file; missing folders are created (mode ``0700``).
    data : bytes or str
        Content.
    mode : int, optional
        File mode (``0600`` by default).

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    path = Path(path)
    with open_output_dir(path.parent) as out:
        out.write(path.name, data, mode)
    return path
