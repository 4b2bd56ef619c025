"""The answer key: reference solutions, hidden checks and secret seeds, kept out of the package.

Students install the package to use the handouts, so nothing secret may live in it. The key
is a plain folder (not a Python package, not in the wheel or the sdist) that the grader
loads by path::

    grader_key/
        README.md
        <exercise>/source.py   the one source of the exercise: prompts, stubs, and the
                               solutions between the markers of :data:`BEGIN` / :data:`END`
        <exercise>/hidden.py   ``SEED`` (grader-side seed), ``INSTANCES`` (hidden kinds and
                               counts) and ``CHECKS`` (the hidden checks)

Where the grader looks for it, first match wins: the ``--key DIR`` option (``key=`` in
Python), the environment variable :data:`KEY_ENV`, then ``grader_key/`` next to the
``contractive_mpc`` folder (a source checkout of the instructor's repository). Inside a
Gradescope bundle it is ``/autograder/source/grader_key`` and holds one exercise only.

Protection while grading: as root the grader makes the key folder mode ``0700`` before a
submission runs, and the submission runs as another user (:meth:`AnswerKey.protect`); the
sandbox's audit hook also refuses to open anything under it
(:mod:`contractive_mpc.grader.engine.harness`).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import re
import stat
import sys
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from types import ModuleType

from ..errors import AnswerKeyError

#: Environment variable naming the key folder.
KEY_ENV = "CONTRACTIVE_MPC_GRADER_KEY"
#: Folder name of the key next to the package in a source checkout.
KEY_DIRNAME = "grader_key"
#: The solution markers of a source (see :mod:`contractive_mpc.grader.instructor.source_format`). Each is written
#: here in two pieces so that no file of the package holds a marker line: the release scan
#: (:mod:`contractive_mpc.grader.instructor.release`) treats a line that is a marker as a leaked solution.
BEGIN = "### BEGIN" + " SOLUTION"
END = "### END" + " SOLUTION"
_SEED = re.compile(r"^SEED\s*=\s*(.+?)\s*(#.*)?$", re.M)


def checkout_key_path() -> Path:
    """Where the key is in a source checkout: ``grader_key/`` next to the ``contractive_mpc`` folder."""
    return Path(__file__).resolve().parents[3] / KEY_DIRNAME


@dataclass(frozen=True)
class AnswerKey:
    """An answer-key folder.

    Attributes
    ----------
    root : pathlib.Path
        The folder (absolute).
    """

    root: Path

    @classmethod
    def locate(cls, path: str | os.PathLike | AnswerKey | None = None) -> AnswerKey:
        """The key at ``path``, or found by :data:`KEY_ENV` or next to the package.

        Parameters
        ----------
        path : path-like or AnswerKey, optional
            The key folder; searched for when omitted.

        Returns
        -------
        AnswerKey

        Raises
        ------
        AnswerKeyError
            If no folder is given and none is found, or the given one does not exist.
        """
        if isinstance(path, AnswerKey):
            return path
        if path is None and os.environ.get(KEY_ENV):
            path, origin = os.environ[KEY_ENV], f"${KEY_ENV}"
        elif path is None:
            default = checkout_key_path()
            if not default.is_dir():
                raise AnswerKeyError(
                    "no answer key found: pass --key DIR (Python: key=DIR), the grader_key folder of the "
                    f"instructor's repository, or set ${KEY_ENV}; looked for {default}. Students' installs "
                    "have no key: the reference solutions and hidden checks are not in the package.")
            path, origin = default, "the checkout"
        else:
            origin = "--key"
        root = Path(path).expanduser().absolute()
        if not root.is_dir():
            raise AnswerKeyError(f"answer key ({origin}): expected a folder with <exercise>/source.py and "
                                 f"<exercise>/hidden.py, got {root} (not a folder)")
        return cls(root)

    # ------------------------------------------------------------------------- contents
    def names(self) -> tuple[str, ...]:
        """The exercises the key has (folders with a ``source.py``), sorted."""
        try:
            return tuple(sorted(p.name for p in self.root.iterdir() if (p / "source.py").is_file()))
        except OSError:
            return ()

    def folder(self, name: str) -> Path:
        """The folder of one exercise.

        Raises
        ------
        AnswerKeyError
            If the key has no such exercise.
        """
        path = self.root / name
        if not (path / "source.py").is_file() or not (path / "hidden.py").is_file():
            have = ", ".join(self.names()) or "none"
            raise AnswerKeyError(f"answer key {self.root}: expected {name}/source.py and {name}/hidden.py "
                                 f"(exercises in this key: {have})")
        return path

    def source_path(self, name: str) -> Path:
        """``<root>/<name>/source.py``."""
        return self.folder(name) / "source.py"

    def source_text(self, name: str) -> str:
        """The source of one exercise (with its solutions)."""
        return self.source_path(name).read_text(encoding="utf-8")

    def hidden(self, name: str) -> ModuleType:
        """The hidden-check module of one exercise (``SEED``, ``INSTANCES``, ``CHECKS``), loaded by path."""
        return _load_hidden(str(self.root), name)

    # ------------------------------------------------------------------------- protection
    def protect(self) -> str:
        """Make the key unreadable to other users (root only); say what holds, in words.

        Returns
        -------
        str
            Stored in ``extra_data["hidden_material"]``.
        """
        if not (hasattr(os, "geteuid") and os.geteuid() == 0):
            return f"readable by the submission's user (the grader is not root); key at {self.root}"
        mode = stat.S_IMODE(os.stat(self.root).st_mode)
        if mode & 0o077:
            os.chmod(self.root, mode & 0o700)
        return f"not readable by the sandbox user ({self.root} is mode 0700)"

    # ------------------------------------------------------------------------- leak detection
    def leak_markers(self, public_text: str = "") -> dict[str, bytes]:
        """Byte strings whose presence in a file shows that it carries part of this key.

        Parameters
        ----------
        public_text : str, optional
            Text that is public anyway (the package's own sources): solution lines that also
            occur there are not markers.

        Returns
        -------
        dict of str to bytes
            ``label -> needle``: every hidden seed (as written and in decimal), every solution
            line longer than 24 characters that is not public, and the SHA-256 of each key
            file (``sha256:<hex>``, matched against whole files by the scanner). The solution
            markers themselves are matched as whole lines by the scanner.
        """
        public_lines = {line.strip() for line in public_text.splitlines()}
        out = {}
        for name in self.names():
            folder = self.root / name
            hidden = (folder / "hidden.py").read_text(encoding="utf-8")
            m = _SEED.search(hidden)
            if m:
                out[f"{name}: hidden seed as written"] = m.group(1).encode()
                try:
                    out[f"{name}: hidden seed in decimal"] = str(int(m.group(1).replace("_", ""), 0)).encode()
                except ValueError:
                    pass
            inside = False
            for n, line in enumerate((folder / "source.py").read_text(encoding="utf-8").splitlines(), 1):
                if line.strip() == BEGIN:
                    inside = True
                elif line.strip() == END:
                    inside = False
                elif inside and len(line.strip()) > 24 and line.strip() not in public_lines:
                    out[f"{name}: solution line {n}"] = line.strip().encode()
            for file in ("source.py", "hidden.py"):
                digest = hashlib.sha256((folder / file).read_bytes()).hexdigest()
                out[f"{name}: {file} (whole file)"] = f"sha256:{digest}".encode()
        return out


@cache
def _load_hidden(root: str, name: str) -> ModuleType:
    path = AnswerKey(Path(root)).folder(name) / "hidden.py"
    # A module name per key folder, so that two keys (a copy being edited, the bundle) never share one.
    tag = hashlib.sha256(root.encode()).hexdigest()[:10]
    module_name = f"_contractive_mpc_key_{tag}.{name}.hidden"
    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(module_name, None)
        raise
    for attr in ("SEED", "INSTANCES", "CHECKS"):
        if not hasattr(module, attr):
            raise AnswerKeyError(f"{path}: expected a module-level {attr} (see grader_key/README.md)")
    return module
