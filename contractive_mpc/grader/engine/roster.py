"""Who submitted what, from a Gradescope export's ``submission_metadata.yml``.

Gradescope's "Export Submissions" zip holds one folder per submission (``submission_1001/``)
and ``submission_metadata.yml``, which maps each folder to its submitters::

    submission_1001:
      :submitters:
      - :name: Alice Example
        :sid: '123'
        :email: alice@example.edu
      :created_at: 2026-01-01 10:00:00.000000000 -08:00
      :score: 10.0

:func:`read_roster` reads that file (the subset above, with a small parser of its own: the
file comes with the students' files, so nothing in it is executed or deserialised into
objects) so that the gradebook lists students by name and email, not by submission id.
"""

from __future__ import annotations

import os
import re
import stat
from dataclasses import dataclass
from pathlib import Path

#: The file Gradescope's export puts next to the submission folders.
METADATA_FILE = "submission_metadata.yml"
#: Largest metadata file read (a 200-student course's is a few tens of KiB).
MAX_METADATA_BYTES = 8 * 2**20

_TOP = re.compile(r"^([^\s#:][^:]*):\s*$")
_FIELD = re.compile(r"^(\s*)(-\s+)?:(name|email|sid):\s*(.*?)\s*$")


@dataclass(frozen=True)
class Submitter:
    """One submitter of a submission: ``name``, ``email``, ``sid`` (any may be empty)."""

    name: str = ""
    email: str = ""
    sid: str = ""


def _scalar(text: str) -> str:
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"":
        text = text[1:-1]
        text = text.replace("''", "'") if text and "'" in text else text
    return text.strip()


def parse_roster(text: str) -> dict[str, tuple[Submitter, ...]]:
    """``{folder: submitters}`` from the text of ``submission_metadata.yml``.

    Parameters
    ----------
    text : str
        The file's text.

    Returns
    -------
    dict
        Submitters in the order listed; folders without a submitter are left out.
    """
    roster: dict[str, list[dict]] = {}
    current = None
    for line in text.splitlines():
        top = _TOP.match(line)
        if top:
            current = roster.setdefault(top.group(1).strip().strip("'\""), [])
            continue
        m = _FIELD.match(line)
        if m is None or current is None:
            continue
        if m.group(2) or not current:  # "- :name:" starts the next submitter
            current.append({})
        current[-1][m.group(3)] = _scalar(m.group(4))
    return {k: tuple(Submitter(**v) for v in people) for k, people in roster.items() if people}


def read_roster(folder: str | os.PathLike) -> dict[str, tuple[Submitter, ...]]:
    """The roster of an export folder; empty when it has no (readable, regular) metadata file.

    Parameters
    ----------
    folder : path-like
        The folder that holds the submission folders.

    Returns
    -------
    dict
        As :func:`parse_roster`.
    """
    path = Path(folder) / METADATA_FILE
    try:
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode) or st.st_size > MAX_METADATA_BYTES:
            return {}
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
        with os.fdopen(fd, "rb") as f:
            data = f.read(MAX_METADATA_BYTES)
    except OSError:
        return {}
    return parse_roster(data.decode("utf-8", errors="replace"))
