"""``gradescope``: the autograder bundle (``autograder.zip``) of one exercise.

Gradescope's autograder format: a zip whose ``setup.sh`` runs once, as root, when the image
is built (in ``/autograder/source``, where the zip is unpacked), and whose
``run_autograder`` runs for every submission, with the student's files in
``/autograder/submission/`` and the results expected in ``/autograder/results/results.json``.

The bundle holds

* ``setup.sh``: installs Python 3.11 when the image lacks it (the ``deadsnakes`` archive on
  Ubuntu), a virtual environment in ``/autograder/venv`` with the pinned requirements, then
  the package's wheel without dependencies; then checks that the grader loads its key;
* ``run_autograder``: ``python -I -m contractive_mpc.grader grade /autograder/submission
  --assignment NAME --key /autograder/source/grader_key --out .../results.json`` from ``/``
  (isolated: nothing is imported from the working folder). It exits 0 whenever a results
  file was written (Gradescope then shows its message, also for a refused submission).
  ``CMPC_AUTOGRADER_ROOT`` (default ``/autograder``) and ``CMPC_AUTOGRADER_PYTHON`` (default
  the venv's interpreter) let a test run it in a folder laid out the same way;
* ``requirements.txt``: the package's runtime dependencies and everything they need, each
  pinned to the version of ``environment.txt`` (:func:`pinned_requirements`);
* ``contractive_mpc-<version>-py3-none-any.whl``: the package (handouts, public checks,
  grader), built from the checkout unless a wheel is given;
* ``grader_key/<NAME>/``: this exercise's answer key only, and ``grader_key/README.md``.

Upload it under *Configure Autograder* (base image Ubuntu 22.04; the instructor guide has
the steps). The sandbox's protections hold on Gradescope as described in
:mod:`contractive_mpc.grader.isolation.sandbox` (root, another uid), except the network namespace when
the container lacks ``CAP_SYS_ADMIN`` (the results' ``extra_data["network"]`` says which).
"""

from __future__ import annotations

import io
import os
import re
import stat
import tempfile
import zipfile
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

from packaging.markers import default_environment
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

from ..engine.assignment import check_name, load_assignment
from ..engine.grading import DEFAULT_BEFORE_DUE, check_visibility
from ..errors import GraderUsageError
from ..isolation.safe_io import write_atomic
from .key import AnswerKey
from .release import build_wheel, clean_copy, repo_root

#: Declared dependencies the grader never imports (notebook front ends): left out of the bundle.
LESSON_ONLY = ("jupyter", "ipywidgets", "jupytext")

SETUP_SH = """#!/usr/bin/env bash
# Gradescope runs this once, as root, in /autograder/source, when it builds the autograder image.
# Written for Gradescope's Ubuntu 22.04 base image, whose Python is 3.10: python{python} comes
# from the deadsnakes PPA there (an image that has it already skips that step).
set -euo pipefail
ROOT="${{CMPC_AUTOGRADER_ROOT:-/autograder}}"
cd "$ROOT/source"
export DEBIAN_FRONTEND=noninteractive
PY=python{python}
if ! command -v "$PY" >/dev/null 2>&1; then
    apt-get update
    apt-get install -y --no-install-recommends software-properties-common
    add-apt-repository -y ppa:deadsnakes/ppa
    apt-get update
    apt-get install -y --no-install-recommends "python{python}" "python{python}-venv"
fi
"$PY" -m venv "$ROOT/venv"
"$ROOT/venv/bin/python" -m pip install --disable-pip-version-check -q --upgrade pip
"$ROOT/venv/bin/python" -m pip install --disable-pip-version-check -q -r requirements.txt
"$ROOT/venv/bin/python" -m pip install --disable-pip-version-check -q --no-deps ./{wheel}
# The sandbox user must reach the interpreter and its packages, and nothing of the key.
chmod -R go+rX "$ROOT/venv"
chmod 0700 "$ROOT/source/grader_key"
# bubblewrap gives each submission its own mount and PID namespaces where the container allows
# them (docs/instructor.md); Gradescope's usually does not, and the grader then says so.
{{ apt-get update -qq && apt-get install -y -qq --no-install-recommends bubblewrap; }} >/dev/null 2>&1 \\
    || echo "setup.sh: bubblewrap could not be installed; the sandbox runs without a view of its own"
chmod +x "$ROOT/source/run_autograder"
"$ROOT/venv/bin/python" -I -m contractive_mpc.grader points {name} --key "$ROOT/source/grader_key"
"""

RUN_AUTOGRADER = """#!/usr/bin/env bash
# Gradescope runs this for every submission, as root: the student's files are in
# $ROOT/submission, the results go to $ROOT/results/results.json.
set -uo pipefail
ROOT="${{CMPC_AUTOGRADER_ROOT:-/autograder}}"
PYTHON="${{CMPC_AUTOGRADER_PYTHON:-$ROOT/venv/bin/python}}"
mkdir -p "$ROOT/results"
chmod go-w "$ROOT/results"          # the grader writes only into folders nobody else can write
cd /                                # and, with -I, never imports from the working folder
"$PYTHON" -I -m contractive_mpc.grader grade "$ROOT/submission" --assignment {name} \\
    --key "$ROOT/source/grader_key" --out "$ROOT/results/results.json" \\
    --timeout {timeout:g} --memory-mb {memory_mb} --hidden-visibility {visibility} --before-due {before_due}
status=$?
# A results file was written (graded, or refused with a message): Gradescope shows it.
if [ -s "$ROOT/results/results.json" ]; then exit 0; fi
exit "$status"
"""

README = """# Autograder bundle: {name}

Built by `python -I -m contractive_mpc.grader gradescope {name}`. Upload this zip on Gradescope
(Configure Autograder, base image Ubuntu 22.04). It holds the answer key of `{name}` (reference
solution, hidden checks, hidden seed): keep it where students cannot get it.
"""


@dataclass(frozen=True)
class Bundle:
    """A built bundle: its path, size in bytes and member names."""

    path: Path
    size: int
    members: tuple[str, ...]


def environment_pins(repo: Path) -> dict[str, str]:
    """``environment.txt``'s exact versions by canonical name."""
    pins = {}
    for line in (repo / "environment.txt").read_text(encoding="utf-8").splitlines():
        line = line.split("#", 1)[0].strip()
        if "==" in line:
            name, version = line.split("==", 1)
            pins[canonicalize_name(name)] = version.strip()
    return pins


def pinned_requirements(pins: dict[str, str], roots: list[str] | None = None) -> list[str]:
    """The runtime closure of the package's dependencies, pinned: ``name==version`` lines.

    Parameters
    ----------
    pins : dict
        Versions by canonical name (``environment.txt``).
    roots : list of str, optional
        Requirements to start from; the package's declared dependencies less
        :data:`LESSON_ONLY` by default.

    Returns
    -------
    list of str
        Sorted; the dependencies of each are read from the installed distributions' metadata
        (markers evaluated for this interpreter, extras not followed).

    Raises
    ------
    GraderUsageError
        If a dependency in the closure has no pin.
    """
    if roots is None:
        declared = metadata.distribution("contractive-mpc").requires or []
        roots = [r for r in declared if "extra ==" not in r and canonicalize_name(Requirement(r).name) not in
                 {canonicalize_name(n) for n in LESSON_ONLY}]
    env = default_environment()
    seen: dict[str, str] = {}
    todo = [Requirement(r) for r in roots]
    while todo:
        req = todo.pop()
        if req.marker is not None and not req.marker.evaluate(dict(env, extra="")):
            continue
        name = canonicalize_name(req.name)
        if name in seen:
            continue
        if name not in pins:
            raise GraderUsageError(f"requirements: {req.name} is needed by the package but has no pin in "
                                   "environment.txt")
        seen[name] = pins[name]
        try:
            todo += [Requirement(r) for r in (metadata.distribution(req.name).requires or [])]
        except metadata.PackageNotFoundError:
            continue
    return sorted(f"{n}=={v}" for n, v in seen.items())


def _add(zf: zipfile.ZipFile, name: str, data: bytes | str, mode: int = 0o644) -> None:
    info = zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0))
    info.external_attr = (stat.S_IFREG | mode) << 16
    info.compress_type = zipfile.ZIP_DEFLATED
    zf.writestr(info, data.encode("utf-8") if isinstance(data, str) else data)


def _wheel_in(folder: Path, repo: Path) -> Path:
    """The package's wheel in ``folder``: the only one, or the one of the checkout's version."""
    import tomllib

    wheels = sorted(folder.glob("contractive_mpc-*.whl"))
    if len(wheels) == 1:
        return wheels[0]
    version = tomllib.loads((repo / "pyproject.toml").read_text(encoding="utf-8"))["project"]["version"]
    mine = [w for w in wheels if w.name.startswith(f"contractive_mpc-{version}-")]
    if len(mine) == 1:
        return mine[0]
    found = ", ".join(w.name for w in wheels) or "none"
    raise GraderUsageError(f"--wheel: expected one wheel of contractive_mpc {version} in {folder}, found {found}; "
                           "give the file itself")


def build_bundle(name: str, out: str | os.PathLike = "autograder.zip", *,
                 key: str | os.PathLike | AnswerKey | None = None, wheel: str | os.PathLike | None = None,
                 timeout: float = 120.0, memory_mb: int = 2048, hidden_visibility: str = "after_due_date",
                 python: str = "3.11", before_due: str = DEFAULT_BEFORE_DUE) -> Bundle:
    """Build the Gradescope bundle of one exercise.

    Parameters
    ----------
    name : str
        The exercise.
    out : path-like, optional
        The zip to write.
    key : path-like or AnswerKey, optional
        The answer key (located when omitted); only this exercise's folder is bundled.
    wheel : path-like, optional
        A wheel of the package, or a folder holding it (``dist/``: the wheel of the checkout's
        version when there are several); built from the checkout when omitted.
    timeout, memory_mb : float, int, optional
        The sandbox's limits on Gradescope.
    hidden_visibility : str, optional
        Visibility of the hidden checks.
    before_due : {"public", "nothing", "everything"}, optional
        What students see before the hidden checks become visible
        (:data:`contractive_mpc.grader.engine.grading.BEFORE_DUE`).
    python : str, optional
        The Python version ``setup.sh`` installs.

    Returns
    -------
    Bundle

    Raises
    ------
    GraderUsageError
        For an unknown exercise, a missing wheel, or a dependency without a pin.
    """
    check_name(name)
    check_visibility(hidden_visibility, before_due)
    key = AnswerKey.locate(key)
    load_assignment(name, key)  # the key's exercise loads before anything is built
    if not re.fullmatch(r"\d+\.\d+", python):
        raise GraderUsageError(f"python: expected a version like 3.11, got {python!r}")
    repo = repo_root()
    requirements = pinned_requirements(environment_pins(repo))
    out = Path(out)
    with tempfile.TemporaryDirectory(prefix="cmpc-bundle-") as tmp:
        if wheel is None:
            wheel = build_wheel(clean_copy(repo, Path(tmp) / "src"), Path(tmp) / "wheel")
        wheel = Path(wheel)
        if wheel.is_dir():
            wheel = _wheel_in(wheel, repo)
        if not wheel.is_file() or wheel.suffix != ".whl":
            raise GraderUsageError(f"--wheel: expected a .whl file of the package, got {wheel}")
        folder = key.folder(name)
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as zf:
            _add(zf, "setup.sh", SETUP_SH.format(python=python, wheel=wheel.name, name=name), 0o755)
            _add(zf, "run_autograder", RUN_AUTOGRADER.format(name=name, timeout=timeout, memory_mb=memory_mb,
                                                             visibility=hidden_visibility, before_due=before_due),
                 0o755)
            _add(zf, "requirements.txt", "\n".join(requirements) + "\n")
            _add(zf, "README.md", README.format(name=name))
            _add(zf, wheel.name, wheel.read_bytes())
            for file in ("source.py", "hidden.py"):
                _add(zf, f"grader_key/{name}/{file}", (folder / file).read_bytes(), 0o600)
            if (key.root / "README.md").is_file():
                _add(zf, "grader_key/README.md", (key.root / "README.md").read_bytes())
    # It holds the key: written like every output of the grader (no link followed, 0600, atomic).
    write_atomic(out, buf.getvalue(), 0o600)
    with zipfile.ZipFile(out) as zf:
        members = tuple(zf.namelist())
    return Bundle(out, out.stat().st_size, members)
