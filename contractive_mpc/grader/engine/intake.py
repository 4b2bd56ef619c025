"""What the grader accepts as a submission, and how it reads one without being tricked.

A submission is a notebook (``.ipynb``) or a Python file (``.py``), given as

* the file itself;
* a folder (Gradescope's ``/autograder/submission``, or a student's folder in ``grade-all``):
  the ``.ipynb`` and ``.py`` files in it, at most :data:`MAX_DEPTH` folders deep;
* a ``.zip`` archive (a student's upload, Gradescope's "Export Submissions"): unpacked by
  the grader into a private folder it created (:func:`unpack_zip`).

Refused, each with a message that says why: symbolic links (a link to ``source.py`` or to
``/etc/shadow`` must not be read with the grader's rights), anything that is not a regular
file (a fifo would block the grader, a device would be read as root), files larger than
:data:`MAX_SUBMISSION_BYTES`; in archives also members that are links, devices or fifos,
absolute paths, ``..`` components, and archives over :data:`MAX_ARCHIVE_BYTES` unpacked or
:data:`MAX_ARCHIVE_MEMBERS` members.

A file is opened once with ``O_NOFOLLOW | O_NONBLOCK``, checked with ``fstat`` on that
descriptor, and read from it: no gap between the check and the use. The bytes read are what
the sandbox gets (a private copy) and what the hidden instances are drawn from.

Which exercise a file answers (:func:`assignment_of`): the ``contractive_mpc.assignment``
field of a notebook's metadata (the handouts carry it), a ``# assignment: NAME`` line near
the top of a ``.py`` file, or an exercise name in the file name. Any failure while looking
(invalid JSON, JSON nested thousands of levels deep) only means "unknown".
"""

from __future__ import annotations

import errno
import json
import os
import re
import stat
import zipfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from ..errors import SubmissionRefusedError

#: Largest submission file, bytes.
MAX_SUBMISSION_BYTES = 50 * 2**20
#: Largest total size of an unpacked archive, bytes.
MAX_ARCHIVE_BYTES = 500 * 2**20
#: Most members of an archive.
MAX_ARCHIVE_MEMBERS = 20_000
#: How deep a submission folder is searched for files.
MAX_DEPTH = 3
#: File suffixes that are gradable.
SUFFIXES = (".ipynb", ".py")
_IGNORED = ("__MACOSX", ".ipynb_checkpoints", "__pycache__")
_KIND = {stat.S_IFIFO: "a fifo", stat.S_IFCHR: "a character device", stat.S_IFBLK: "a block device",
         stat.S_IFSOCK: "a socket", stat.S_IFDIR: "a folder", stat.S_IFLNK: "a symbolic link"}


@dataclass(frozen=True)
class Submission:
    """One submission file as read by the grader.

    Attributes
    ----------
    name : str
        The file name (no folder).
    data : bytes
        Its content: the only thing that reaches the sandbox.
    origin : str
        Where it came from, for messages.
    """

    name: str
    data: bytes
    origin: str

    @property
    def suffix(self) -> str:
        """``.ipynb`` or ``.py``."""
        return PurePosixPath(self.name).suffix


def _kind(mode: int) -> str:
    return _KIND.get(stat.S_IFMT(mode), "not a regular file")


def read_file(path: str | os.PathLike, *, shown: str | None = None) -> Submission:
    """Read one submission file: no symbolic link, a regular file, not too large.

    Parameters
    ----------
    path : path-like
        The file.
    shown : str, optional
        How to name it in messages (the file name by default).

    Returns
    -------
    Submission

    Raises
    ------
    SubmissionRefusedError
        With a message for the student: missing, a link, not a regular file, too large, wrong
        suffix, unreadable.
    """
    path = Path(path)
    shown = shown or path.name
    if path.suffix not in SUFFIXES:
        raise SubmissionRefusedError(f"{shown}: the submission must be a .ipynb notebook or a .py file")
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(path, flags | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise SubmissionRefusedError(f"{shown}: no such file") from None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise SubmissionRefusedError(f"{shown}: a symbolic link; submit the file itself") from None
        raise SubmissionRefusedError(f"{shown}: cannot be read ({exc.strerror})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise SubmissionRefusedError(f"{shown}: {_kind(st.st_mode)}, not a regular file")
        if st.st_size > MAX_SUBMISSION_BYTES:
            raise SubmissionRefusedError(f"{shown}: larger than {MAX_SUBMISSION_BYTES // 2**20} MiB")
        chunks, total = [], 0
        while True:
            chunk = os.read(fd, 1 << 20)
            if not chunk:
                break
            total += len(chunk)
            if total > MAX_SUBMISSION_BYTES:
                raise SubmissionRefusedError(f"{shown}: larger than {MAX_SUBMISSION_BYTES // 2**20} MiB")
            chunks.append(chunk)
    except OSError as exc:
        raise SubmissionRefusedError(f"{shown}: cannot be read ({exc.strerror})") from None
    finally:
        os.close(fd)
    return Submission(path.name, b"".join(chunks), shown)


# ----------------------------------------------------------------------------- which exercise
def notebook_assignment(data: bytes) -> str | None:
    """The ``contractive_mpc.assignment`` of a notebook's metadata, or None (also for invalid JSON)."""
    try:
        meta = json.loads(data.decode("utf-8", errors="replace")).get("metadata", {})
        name = meta.get("contractive_mpc", {}).get("assignment")
    except Exception:  # invalid JSON, RecursionError of deep nesting, a list at the top: unknown
        return None
    return name if isinstance(name, str) else None


def script_assignment(data: bytes) -> str | None:
    """The ``# assignment: NAME`` line near the top of a ``.py`` file, or None."""
    m = re.search(rb"^#\s*assignment:\s*([A-Za-z0-9_]+)", data[:4096], re.M)
    return m.group(1).decode() if m else None


def declared_assignment(sub: Submission) -> str | None:
    """What the file itself says it answers (metadata or ``# assignment:`` line), or None."""
    return notebook_assignment(sub.data) if sub.suffix == ".ipynb" else script_assignment(sub.data)


def assignment_of(sub: Submission, names: tuple[str, ...]) -> str | None:
    """Which of ``names`` a submission answers: declared in the file, else in its file name, else None."""
    declared = declared_assignment(sub)
    if declared in names:
        return declared
    found = [n for n in names if n in PurePosixPath(sub.name).stem]
    return max(found, key=len) if found else None


# ----------------------------------------------------------------------------- folders
@dataclass
class FolderListing:
    """The gradable files of a folder and the entries refused on the way."""

    files: list[Path] = field(default_factory=list)
    refused: list[tuple[str, str]] = field(default_factory=list)


def list_folder(folder: str | os.PathLike, *, depth: int = MAX_DEPTH) -> FolderListing:
    """The ``.ipynb``/``.py`` files of a submission folder, without following symbolic links.

    Parameters
    ----------
    folder : path-like
        The folder (itself not a link).
    depth : int, optional
        How many folder levels are searched.

    Returns
    -------
    FolderListing
        Files in sorted order; refused entries as ``(relative path, why)``. Hidden files,
        ``__MACOSX`` and checkpoints are skipped silently.
    """
    root = Path(folder)
    out = FolderListing()

    def walk(here: Path, level: int) -> None:
        try:
            entries = sorted(os.scandir(here), key=lambda e: e.name)
        except OSError as exc:
            out.refused.append((str(here.relative_to(root)) or ".", f"cannot be listed ({exc.strerror})"))
            return
        for entry in entries:
            if entry.name.startswith(".") or entry.name in _IGNORED:
                continue
            rel = str((here / entry.name).relative_to(root))
            st = entry.stat(follow_symlinks=False)
            if stat.S_ISLNK(st.st_mode):
                if entry.name.endswith(SUFFIXES) or _is_dir_link(here / entry.name):
                    out.refused.append((rel, "a symbolic link (refused: submit the file itself)"))
                continue
            if stat.S_ISDIR(st.st_mode):
                if level < depth:
                    walk(here / entry.name, level + 1)
                continue
            if not entry.name.endswith(SUFFIXES):
                continue
            if not stat.S_ISREG(st.st_mode):
                out.refused.append((rel, f"{_kind(st.st_mode)}, not a regular file"))
                continue
            out.files.append(here / entry.name)

    walk(root, 1)
    return out


def _is_dir_link(path: Path) -> bool:
    try:
        return path.is_dir()
    except OSError:
        return False


def pick_file(folder: str | os.PathLike, assignment: str | None, names: tuple[str, ...]) -> tuple[Submission, list]:
    """The one submission file of a folder for ``assignment`` (Gradescope's submission folder).

    Parameters
    ----------
    folder : path-like
        The folder.
    assignment : str or None
        The exercise being graded; when None the folder must hold exactly one gradable file.
    names : tuple of str
        The known exercises.

    Returns
    -------
    submission : Submission
    refused : list of (str, str)
        Entries refused on the way (links, fifos, ...), for the message.

    Raises
    ------
    SubmissionRefusedError
        If no file, or several files and none stands out.
    """
    listing = list_folder(folder)
    subs = []
    for path in listing.files:
        try:
            subs.append(read_file(path, shown=str(path.relative_to(folder))))
        except SubmissionRefusedError as exc:
            listing.refused.append((str(path.relative_to(folder)), str(exc).split(": ", 1)[-1]))
    why = "".join(f"\n  {p}: {w}" for p, w in listing.refused)
    if not subs:
        raise SubmissionRefusedError("no .ipynb notebook or .py file in the submission"
                                     + (f"; refused:{why}" if why else ""))
    if len(subs) == 1:
        return subs[0], listing.refused
    for pick in (lambda s: declared_assignment(s) == assignment,
                 lambda s: assignment is not None and assignment_of(s, names) == assignment):
        chosen = [s for s in subs if pick(s)]
        if len(chosen) == 1:
            return chosen[0], listing.refused
    raise SubmissionRefusedError(f"{len(subs)} files in the submission ({', '.join(s.origin for s in subs)}) and the "
                            f"grader cannot tell which one answers {assignment or 'the assignment'}: submit one")


# ----------------------------------------------------------------------------- archives
def unpack_zip(archive: str | os.PathLike, dest: str | os.PathLike) -> list[tuple[str, str]]:
    """Unpack a ``.zip`` archive of submissions into ``dest``, refusing anything that is not a plain file.

    Parameters
    ----------
    archive : path-like
        The archive (itself read without following a link).
    dest : path-like
        An empty folder the grader created; files are created in it with ``O_EXCL | O_NOFOLLOW``.

    Returns
    -------
    list of (str, str)
        Members refused, ``(name, why)``: links, devices, fifos, absolute or ``..`` paths.

    Raises
    ------
    SubmissionRefusedError
        If the archive is not a zip file, or exceeds :data:`MAX_ARCHIVE_MEMBERS` or :data:`MAX_ARCHIVE_BYTES`.
    """
    archive, dest = Path(archive), Path(dest)
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
    try:
        fd = os.open(archive, flags)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise SubmissionRefusedError(f"{archive.name}: a symbolic link; give the archive itself") from None
        raise SubmissionRefusedError(f"{archive.name}: cannot be read ({exc.strerror})") from None
    refused: list[tuple[str, str]] = []
    with os.fdopen(fd, "rb") as f:
        if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
            raise SubmissionRefusedError(f"{archive.name}: not a regular file")
        try:
            zf = zipfile.ZipFile(f)
        except (zipfile.BadZipFile, OSError, ValueError) as exc:
            raise SubmissionRefusedError(f"{archive.name}: not a zip archive ({exc})") from None
        with zf:
            members = zf.infolist()
            if len(members) > MAX_ARCHIVE_MEMBERS:
                raise SubmissionRefusedError(f"{archive.name}: more than {MAX_ARCHIVE_MEMBERS} members")
            budget = [MAX_ARCHIVE_BYTES]
            for info in members:
                why = _member_problem(info)
                if why:
                    refused.append((info.filename, why))
                    continue
                parts = [p for p in PurePosixPath(info.filename.replace("\\", "/")).parts if p]
                if info.is_dir():
                    _makedirs(dest, parts)
                    continue
                parent = _makedirs(dest, parts[:-1])
                try:
                    _extract(zf, info, parent / parts[-1], budget, archive.name)
                except FileExistsError:
                    refused.append((info.filename, "a second member with the same name"))
    return refused


def _member_problem(info: zipfile.ZipInfo) -> str | None:
    name = info.filename.replace("\\", "/")
    mode = info.external_attr >> 16
    if stat.S_ISLNK(mode):
        return "a symbolic link (refused)"
    if mode and stat.S_IFMT(mode) and not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
        return f"{_kind(mode)} (refused)"
    if name.startswith("/") or re.match(r"^[A-Za-z]:", name):
        return "an absolute path (refused)"
    if ".." in PurePosixPath(name).parts:
        return "a path with '..' (refused)"
    if "\0" in name:
        return "a name with a NUL character (refused)"
    return None


def _makedirs(dest: Path, parts: list[str]) -> Path:
    here = dest
    for part in parts:
        here = here / part
        try:
            os.mkdir(here, 0o700)
        except FileExistsError:
            if not stat.S_ISDIR(os.lstat(here).st_mode):
                raise SubmissionRefusedError(f"archive: {here.relative_to(dest)} is both a file and a folder") from None
    return here


def _extract(zf: zipfile.ZipFile, info: zipfile.ZipInfo, target: Path, budget: list[int], shown: str) -> None:
    fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o600)
    with os.fdopen(fd, "wb") as out, zf.open(info) as src:
        while True:
            # The sizes in the archive's header are not trusted: count what is really unpacked.
            chunk = src.read(1 << 20)
            if not chunk:
                break
            budget[0] -= len(chunk)
            if budget[0] < 0:
                raise SubmissionRefusedError(f"{shown}: more than {MAX_ARCHIVE_BYTES // 2**20} MiB unpacked")
            out.write(chunk)


# ----------------------------------------------------------------------------- code cells
def code_cells(sub: Submission) -> list[tuple[str, str]]:
    """The code cells of a submission, parsed in the grader's process (the sandbox gets them as data).

    Parameters
    ----------
    sub : Submission
        A notebook or a ``.py`` file.

    Returns
    -------
    list of (str, str)
        ``(cell name, code)``: ``<code cell K (cell N)>`` for a notebook's cells, the file name for a ``.py``.

    Raises
    ------
    SubmissionRefusedError
        If a notebook is not valid JSON, is nested too deeply to read, or has no list of cells.
    """
    from .harness import read_cells

    text = sub.data.decode("utf-8", errors="replace")
    try:
        cells = read_cells(sub.name, text)
    except RecursionError:
        raise SubmissionRefusedError(f"{sub.origin}: the notebook is nested too deeply to be read (JSON brackets "
                                "thousands of levels deep); save it again from Jupyter") from None
    except ValueError as exc:
        raise SubmissionRefusedError(f"{sub.origin}: not a valid notebook (invalid JSON: {exc}); save it again from "
                                "Jupyter, or submit a .py file") from None
    if sub.suffix == ".ipynb":
        try:
            nb = json.loads(text)
        except (ValueError, RecursionError):  # read_cells succeeded, so this does not happen
            nb = None
        if not isinstance(nb, dict) or not isinstance(nb.get("cells"), list):
            raise SubmissionRefusedError(f"{sub.origin}: not a Jupyter notebook (no list of cells)")
    return cells
