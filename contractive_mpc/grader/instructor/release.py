"""``release``: what students get, built and checked to hold nothing of the answer key.

Students install the package (the wheel, or the sdist) and open the homework notebooks.
:func:`release` builds the three from the instructor's checkout into one folder:

* ``contractive_mpc-<version>-py3-none-any.whl`` and ``contractive_mpc-<version>.tar.gz``,
  built by the project's own build backend (setuptools) from a clean copy of the checkout
  (so the checkout gets no ``build/`` folder). ``pip wheel`` builds without fetching
  anything when the ``wheel`` package is installed, and otherwise in an isolated build
  environment, whose setuptools it installs from the package index (the registry);
* ``homework.zip``: the student notebooks of ``lessons/homework`` and its README.

Each is then scanned (:func:`scan_archive`) for the answer key's material
(:meth:`~contractive_mpc.grader.instructor.key.AnswerKey.leak_markers`): a line that is a solution
marker, any hidden seed, any key file whole, any run of three lines of a solution block,
and any single solution line that is not already public (a line of the package's own
sources or of the lessons). A hit is reported and the command exits with status 1; the
release is not to be published then.

What keeps the key out: it lives in ``grader_key/``, outside the ``contractive_mpc``
package (``[tool.setuptools.packages.find]`` includes ``contractive_mpc*`` only) and pruned
from the sdist by ``MANIFEST.in``.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import GraderUsageError
from ..isolation.safe_io import open_output_dir
from .key import BEGIN, END, AnswerKey

_IGNORE = shutil.ignore_patterns(".git", ".venv", "build", "dist", "*.egg-info", "__pycache__", ".pytest_cache",
                                 ".ruff_cache", ".ipynb_checkpoints", "*.pyc")


@dataclass
class ReleaseReport:
    """What :func:`release` built and found.

    Attributes
    ----------
    files : list of pathlib.Path
        The wheel, the sdist and the homework zip.
    leaks : list of str
        ``"<file>: <member>: <what>"`` for every piece of the key found; empty when clean.
    """

    files: list[Path] = field(default_factory=list)
    leaks: list[str] = field(default_factory=list)


def repo_root() -> Path:
    """The instructor's checkout: the folder above ``contractive_mpc`` with a ``pyproject.toml``.

    Raises
    ------
    GraderUsageError
        When the package is installed from a wheel (there is nothing to build from).
    """
    root = Path(__file__).resolve().parents[3]
    if not (root / "pyproject.toml").is_file():
        raise GraderUsageError(f"this command builds from the instructor's checkout (a folder with pyproject.toml and "
                               f"contractive_mpc/); the package here is installed from a wheel at {root}")
    return root


def clean_copy(repo: Path, dest: Path) -> Path:
    """Copy the checkout without version control, virtual environments and build leftovers."""
    shutil.copytree(repo, dest, ignore=_IGNORE, symlinks=True)
    return dest


def _run(cmd: list[str], cwd: Path, what: str) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    r = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=900, check=False)
    if r.returncode != 0:
        raise RuntimeError(f"{what} failed (exit status {r.returncode}):\n{(r.stdout + r.stderr)[-3000:]}")


def build_wheel(src: Path, out: Path) -> Path:
    """Build the package's wheel from the checkout copy ``src`` into ``out`` with ``pip wheel``."""
    out.mkdir(parents=True, exist_ok=True)
    offline = importlib.util.find_spec("wheel") is not None
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--disable-pip-version-check", "-q", "-w", str(out)]
    cmd += ["--no-build-isolation", "--no-index"] if offline else []
    _run([*cmd, str(src)], src, "building the wheel")
    wheels = sorted(out.glob("contractive_mpc-*.whl"))
    if not wheels:
        raise RuntimeError(f"building the wheel made no contractive_mpc-*.whl in {out}")
    return wheels[-1]


def build_sdist(src: Path, out: Path) -> Path:
    """Build the package's sdist from the checkout copy ``src`` into ``out`` (setuptools' own backend)."""
    out.mkdir(parents=True, exist_ok=True)
    code = "import sys; from setuptools import build_meta; print(build_meta.build_sdist(sys.argv[1]))"
    _run([sys.executable, "-c", code, str(out)], src, "building the sdist")
    sdists = sorted(out.glob("contractive*mpc-*.tar.gz"))
    if not sdists:
        raise RuntimeError(f"building the sdist made no .tar.gz in {out}")
    return sdists[-1]


def homework_zip(homework: Path, out: Path) -> Path:
    """``out/homework.zip``: the student notebooks and the README of ``homework``."""
    out.mkdir(parents=True, exist_ok=True)
    target = out / "homework.zip"
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(homework.iterdir()):
            if path.is_file() and not path.is_symlink() and path.suffix in (".ipynb", ".md"):
                zf.write(path, f"homework/{path.name}")
    return target


def public_text(repo: Path) -> str:
    """The package's own sources and the lessons: text that is public by design."""
    parts = []
    for pattern in ("contractive_mpc/**/*.py", "lessons/**/*.ipynb", "lessons/**/*.py"):
        for path in sorted(repo.glob(pattern)):
            if "grader_key" in path.parts:
                continue
            text = path.read_text(encoding="utf-8", errors="replace")
            parts.append(_notebook_code(text) if path.suffix == ".ipynb" else text)
    return "\n".join(parts)


def _notebook_code(text: str) -> str:
    try:
        nb = json.loads(text)
        return "\n".join("".join(c.get("source", "")) for c in nb.get("cells", []) if isinstance(c, dict))
    except Exception:
        return text


def block_needles(key: AnswerKey) -> dict[str, str]:
    """Runs of three consecutive lines of each solution block (stripped, joined by newlines)."""
    out = {}
    for name in key.names():
        block: list[str] = []
        inside = False
        for n, line in enumerate(key.source_text(name).splitlines(), 1):
            if line.strip() == BEGIN:
                inside, block = True, []
            elif line.strip() == END:
                inside = False
                lines = [(k, s) for k, s in block if len(s) > 3]
                for i in range(len(lines) - 2):
                    label = f"{name}: solution block at source line {lines[i][0]}"
                    out[label] = "\n".join(s for _, s in lines[i:i + 3])
            elif inside:
                block.append((n, line.strip()))
    return out


def _texts(data: bytes, member: str) -> str:
    text = data.decode("utf-8", errors="replace")
    if member.endswith(".ipynb"):
        text = _notebook_code(text)
    return text


def scan_bytes(data: bytes, member: str, markers: dict[str, bytes], blocks: dict[str, str]) -> list[str]:
    """What of the key one file holds (see the module docstring)."""
    import hashlib

    hits = []
    digest = f"sha256:{hashlib.sha256(data).hexdigest()}".encode()
    text = _texts(data, member)
    stripped = [line.strip() for line in text.splitlines()]
    if BEGIN in stripped or END in stripped:
        hits.append("a solution marker line")
    flat = "\n".join(s for s in stripped if len(s) > 3)
    for label, needle in markers.items():
        if needle.startswith(b"sha256:"):
            if needle == digest:
                hits.append(label)
        elif needle in data or needle.decode("utf-8", "replace") in text:
            hits.append(label)
    hits += [label for label, needle in blocks.items() if needle in flat]
    return hits


def _members(path: Path):
    if path.suffix in (".whl", ".zip"):
        with zipfile.ZipFile(path) as zf:
            for info in zf.infolist():
                if not info.is_dir():
                    yield info.filename, zf.read(info)
    elif path.name.endswith((".tar.gz", ".tgz", ".tar")):
        with tarfile.open(path) as tf:
            for info in tf.getmembers():
                if info.isfile():
                    f = tf.extractfile(info)
                    yield info.name, f.read() if f is not None else b""
    else:
        yield path.name, path.read_bytes()


def scan_archive(path: str | os.PathLike, key: AnswerKey, public: str = "") -> list[str]:
    """Every piece of the answer key found in an archive (wheel, sdist, zip) or a file.

    Parameters
    ----------
    path : path-like
        The archive.
    key : AnswerKey
        The key whose material is looked for.
    public : str, optional
        Public text (:func:`public_text`): single solution lines found there are not markers.

    Returns
    -------
    list of str
        ``"<archive>: <member>: <what>"``.
    """
    path = Path(path)
    markers = key.leak_markers(public)
    blocks = block_needles(key)
    out = []
    for member, data in _members(path):
        if "grader_key/" in member or member.startswith("grader_key"):
            out.append(f"{path.name}: {member}: a file of the answer key folder")
        out += [f"{path.name}: {member}: {hit}" for hit in scan_bytes(data, member, markers, blocks)]
    return out


def release(out: str | os.PathLike, *, key: str | os.PathLike | AnswerKey | None = None,
            repo: str | os.PathLike | None = None) -> ReleaseReport:
    """Build the students' wheel, sdist and homework zip into ``out`` and scan them for the key.

    Parameters
    ----------
    out : path-like
        Output folder (created when missing).
    key : path-like or AnswerKey, optional
        The answer key to look for (located when omitted).
    repo : path-like, optional
        The checkout to build from; this package's by default.

    Returns
    -------
    ReleaseReport
    """
    key = AnswerKey.locate(key)
    repo = repo_root() if repo is None else Path(repo)
    report = ReleaseReport()
    with tempfile.TemporaryDirectory(prefix="cmpc-release-") as tmp, open_output_dir(out) as folder:
        src = clean_copy(repo, Path(tmp) / "src")
        built = [build_wheel(src, Path(tmp) / "wheel"), build_sdist(src, Path(tmp) / "sdist"),
                 homework_zip(repo / "lessons" / "homework", Path(tmp) / "homework")]
        # Public files (0644), written like every output of the grader: no link followed, atomic.
        report.files += [folder.write(path.name, path.read_bytes(), 0o644) for path in built]
    public = public_text(repo)
    for path in report.files:
        report.leaks += scan_archive(path, key, public)
    return report


def _move(path: Path, out: Path) -> Path:
    target = out / path.name
    shutil.move(os.fspath(path), target)
    return target

