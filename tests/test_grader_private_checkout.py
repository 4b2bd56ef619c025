"""Issue 21, item 8: the grader's security suite passes from a checkout inside a folder of mode 0700.

``mktemp -d``, ``/root`` and most home folders are ``0700``: a venv inside one cannot be run by
any other user, so the sandbox user has no interpreter. The grader must then show it the venv
(bubblewrap) or refuse; before issue 21 it ran the submission as root and
``test_a_submission_cannot_find_or_read_its_classmates`` failed. This test clones the committed
repository into such a folder, gives the clone this venv's packages (hard links: the files
stay where they are, the paths are inside the private folder), and runs the grader's security
tests there.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

# A clone, a venv and two grader suites: minutes, so out of the contributors' quick loop.
pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0
#: Set in the clone, so that the clone does not clone again.
INSIDE = "CMPC_TEST_PRIVATE_CHECKOUT"
SUITES = ("tests/test_grader_security.py", "tests/test_grader_view.py")


def _private_venv(clone: Path) -> Path:
    """This venv, hard-linked into ``clone/.venv``, with the editable install pointed at the clone."""
    venv = clone / ".venv"
    if subprocess.run(["cp", "-al", sys.prefix, str(venv)], capture_output=True, timeout=600).returncode != 0:
        shutil.rmtree(venv, ignore_errors=True)  # another file system: a real copy
        subprocess.run(["cp", "-a", sys.prefix, str(venv)], check=True, timeout=1200)
    site = venv / Path(sysconfig.get_paths()["purelib"]).relative_to(sys.prefix)
    for finder in site.glob("__editable___contractive_mpc*_finder.py"):
        text = finder.read_text()
        finder.unlink()  # a hard link: replaced, never written through
        finder.write_text(text.replace(repr(str(REPO / "contractive_mpc")), repr(str(clone / "contractive_mpc"))))
    return venv


@pytest.mark.skipif(os.environ.get(INSIDE) == "1", reason="already in the private clone")
@pytest.mark.skipif(not IS_ROOT, reason="the sandbox user exists only when the grader is root")
@pytest.mark.skipif(not (REPO / ".git").exists() or shutil.which("git") is None, reason="needs the git checkout")
def test_the_grader_security_suite_passes_from_a_checkout_in_a_0700_folder(tmp_path):
    private = tmp_path / "private"
    private.mkdir(mode=0o700)
    os.chmod(private, 0o700)
    clone = private / "course"
    subprocess.run(["git", "clone", "-q", "--no-hardlinks", str(REPO), str(clone)], check=True, timeout=300)
    finders = list(Path(sysconfig.get_paths()["purelib"]).glob("__editable___contractive_mpc*_finder.py"))
    if not finders:
        pytest.skip("this venv has no editable install of the package to point at the clone")
    venv = _private_venv(clone)
    python = venv / "bin" / "python"
    check = subprocess.run([str(python), "-I", "-c", "import contractive_mpc; print(contractive_mpc.__file__)"],
                           capture_output=True, text=True, timeout=120, check=True)
    assert check.stdout.strip() == str(clone / "contractive_mpc" / "__init__.py")
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST")}
    env[INSIDE] = "1"
    r = subprocess.run([str(python), "-m", "pytest", "-p", "no:cacheprovider", "-q", "-rs", *SUITES], cwd=clone,
                       env=env, capture_output=True, text=True, timeout=1800, check=False)
    tail = r.stdout[-6000:] + r.stderr[-2000:]
    assert r.returncode == 0, tail
    assert re.search(r"\d+ passed", r.stdout), tail
    # The tests that need a separate user ran (they skip "without a separate user" otherwise).
    assert "without a separate user" not in r.stdout, tail
