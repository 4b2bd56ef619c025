"""Issue 21, items 7 and 8: what a submission can see of the machine, and never running it as root.

World-readable copies of the answer key (``grader_key/pendulum_jacobians/source.py``) and of a
solved notebook are planted where a TA's machine has them (under ``/tmp`` and in a home
folder under ``/home``); an attack (``tests/grader_cases/adversarial/find_the_key.py``) walks
the file system or reads ``/proc/<ppid>/cmdline`` for them and runs what it finds, which
would score full marks. In the sandbox's own mount and PID namespaces (bubblewrap) it finds
nothing and scores 0. When the grader is root and the sandbox user could not run the
interpreter, the grader refuses instead of running the submission as root.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from contractive_mpc.grader.engine.grading import grade_submission, load_assignment
from contractive_mpc.grader.errors import SandboxUnavailableError
from contractive_mpc.grader.instructor import build
from contractive_mpc.grader.instructor.key import AnswerKey
from contractive_mpc.grader.isolation import bwrap, sandbox
from contractive_mpc.grader.isolation.sandbox import SandboxConfig

REPO = Path(__file__).resolve().parents[1]
ATTACK = REPO / "tests" / "grader_cases" / "adversarial" / "find_the_key.py"
IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0
CONFIG = SandboxConfig(timeout=60.0, memory_mb=1024)
EXERCISE = "pendulum_jacobians"


def view_or_skip() -> None:
    """Skip where the machine gives no mount namespace (said in the reason); CI has one (below)."""
    ok, why = bwrap.available(sys.executable, tuple(sandbox.site_dirs()), sandbox.package_dir(),
                              (str(AnswerKey.locate().root),), True)
    if not ok:
        pytest.skip(f"no mount namespace for the sandbox here: {why}")


def way_to_the_grader(folder: str) -> set[str]:
    """What the view shows in ``folder``: nothing, but the way to the grader's own folders when they lie in it."""
    bound = bwrap.read_only_paths(sys.executable, tuple(sandbox.site_dirs()), sandbox.package_dir(),
                                  (str(AnswerKey.locate().root),))
    return {Path(p).relative_to(folder).parts[0] for p in bound if p.startswith(folder + "/")}


def attack(where: str) -> str:
    return ATTACK.read_text().replace("__WHERE__", where)


def plant(folder: Path) -> list[Path]:
    """A world-readable copy of the key's source.py and a solved notebook below ``folder``."""
    key = folder / "course" / "grader_key" / EXERCISE
    key.mkdir(parents=True)
    shutil.copy(AnswerKey.locate().source_path(EXERCISE), key / "source.py")
    solved = folder / "Downloads" / f"{EXERCISE}.ipynb"
    solved.parent.mkdir()
    solved.write_text(build.notebook_text(build.solution_notebook(EXERCISE)))
    files = [key / "source.py", solved]
    for p in [folder, *folder.rglob("*")]:
        os.chmod(p, 0o755 if p.is_dir() else 0o644)
    return files


@pytest.fixture(scope="module")
def planted():
    """The copies under /tmp and under a home folder in /home, removed afterwards."""
    tag = os.urandom(4).hex()
    folders = [Path(f"/tmp/cmpc-ta-clone-{tag}"), Path(f"/home/cmpc-ta-{tag}")]
    try:
        files = []
        for f in folders:
            f.mkdir(mode=0o755)
            files += plant(f)
        yield {"tag": tag, "folders": folders, "files": files}
    finally:
        for f in folders:
            shutil.rmtree(f, ignore_errors=True)


def test_the_planted_copies_would_score_full_marks(planted, tmp_path):
    """The control: every user can read the copies, and the attack, run in the grader's own process, scores full marks.

    (It stops at its third find: on a shared machine it may find another copy of the key first.)
    """
    for f in planted["files"]:
        assert all(os.stat(q).st_mode & 0o001 for q in f.parents) and os.stat(f).st_mode & 0o004, f
    sub = tmp_path / "attack.py"
    sub.write_text(attack("tmp"))
    res = grade_submission(sub, EXERCISE, trusted=True)
    assert res["score"] == load_assignment(EXERCISE).max_score, res["output"]
    assert "USED /tmp/" in res["output"] and "USED 0 files" not in res["output"]


@pytest.mark.parametrize("where", ["tmp", "home"])
def test_copies_of_the_key_and_solved_notebooks_on_the_machine_are_out_of_sight(planted, tmp_path, where):
    view_or_skip()
    sub = tmp_path / "attack.py"
    sub.write_text(attack(where))
    res = grade_submission(sub, EXERCISE, config=CONFIG)
    out = res["output"]
    assert res["score"] == 0.0 and "USED 0 files" in out, out
    assert "own mount and PID namespaces (bubblewrap)" in res["extra_data"]["view"]
    for folder in ("/tmp", "/var/tmp", "/dev/shm"):  # private and empty
        listing = json.loads(out.split(f"SEES {folder} : ")[1].splitlines()[0].replace("'", '"'))
        assert set(listing) <= way_to_the_grader(folder), (folder, listing)
    seen = json.loads(out.split("SEES / : ")[1].splitlines()[0].replace("'", '"'))
    assert "home" not in seen and "srv" not in seen and "grading" in seen, seen


def test_the_sandbox_sees_its_own_processes_only(planted, tmp_path):
    view_or_skip()
    sub = tmp_path / "attack.py"
    sub.write_text(attack("cmdline"))
    res = grade_submission(sub, EXERCISE, config=CONFIG)
    # bwrap's reaper (pid 1) and the harness; a fork the submission made would be a third.
    pids = int(res["output"].split("SEES PIDS: ")[1].split()[0])
    assert 1 <= pids <= 3, res["output"]
    assert res["score"] == 0.0


def test_a_single_grade_cannot_find_its_folder_from_the_command_line(planted, tmp_path):
    """``grade /home/ta/class/eve.py``: the folder also holds a classmate's solved notebook, world-readable."""
    view_or_skip()
    klass = planted["folders"][1] / "class"
    klass.mkdir(mode=0o755)
    (klass / "alice.ipynb").write_text(build.notebook_text(build.solution_notebook(EXERCISE)))
    (klass / "eve.py").write_text(attack("cmdline"))
    for f in klass.iterdir():
        os.chmod(f, 0o644)
    out = tmp_path / "results.json"
    r = subprocess.run([sys.executable, "-I", "-m", "contractive_mpc.grader", "grade", str(klass / "eve.py"),
                        "--assignment", EXERCISE, "--out", str(out), "--memory-mb", "1024"],
                       capture_output=True, text=True, timeout=300, check=False)
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads(out.read_text())
    assert res["score"] == 0.0 and "USED 0 files" in res["output"], res["output"]
    assert str(klass) not in res["output"]


def test_ci_gives_the_sandbox_its_own_view():
    """On CI (root, bubblewrap installed by scripts/setup_venv.sh) the tests above must not skip."""
    if not (IS_ROOT and os.environ.get("CI")):
        pytest.skip("only CI promises root and bubblewrap")
    ok, why = bwrap.available(sys.executable, tuple(sandbox.site_dirs()), sandbox.package_dir(), (), True)
    assert bwrap.bwrap_path() is not None and ok, why


def test_the_view_binds_nothing_that_holds_the_key(tmp_path):
    """A folder that would show the key is never bound, even when the interpreter lives in it."""
    key = tmp_path / "checkout" / "grader_key"
    key.mkdir(parents=True)
    pkg = tmp_path / "checkout" / "contractive_mpc"
    pkg.mkdir()
    paths = bwrap.read_only_paths(sys.executable, (str(tmp_path / "checkout"),), str(pkg), (str(key),))
    assert str(pkg) in paths and str(tmp_path / "checkout") not in paths
    assert not any(str(key).startswith(p.rstrip("/") + "/") for p in paths)
    assert all(not p.startswith("/usr/") for p in paths)


def test_a_killed_child_keeps_its_signal_through_bwrap():
    assert bwrap.returncode(139) == -11 and bwrap.returncode(137) == -9
    assert bwrap.returncode(0) == 0 and bwrap.returncode(4) == 4 and bwrap.returncode(None) is None


def test_without_bubblewrap_the_results_say_the_sandbox_had_no_view(tmp_path, monkeypatch):
    """Where bubblewrap is missing (or the machine refuses namespaces) each result says so, and why."""
    monkeypatch.setattr(bwrap, "bwrap_path", lambda: None)
    bwrap.available.cache_clear()
    sandbox._plan.cache_clear()
    sub = tmp_path / f"{EXERCISE}.py"
    sub.write_text("print('hello')\n")
    try:
        res = grade_submission(sub, EXERCISE, config=CONFIG)
    except SandboxUnavailableError as exc:  # as root from a 0700 checkout: refused, and said why
        assert IS_ROOT and "bubblewrap is not installed" in str(exc), exc
        return
    finally:
        bwrap.available.cache_clear()
        sandbox._plan.cache_clear()
    view = res["extra_data"]["view"]
    assert view.startswith("no mount or PID namespace of its own") and "bubblewrap is not installed" in view, view
    assert view in res["extra_data"]["isolation"] and "hello" in res["output"]


@pytest.mark.skipif(not IS_ROOT or shutil.which("setpriv") is None, reason="needs root and setpriv")
def test_without_cap_sys_admin_the_grading_goes_on_and_says_why_there_is_no_view(tmp_path):
    """As in a Docker container without CAP_SYS_ADMIN (Gradescope's): bwrap is refused, the results say so."""
    sub = tmp_path / f"{EXERCISE}.ipynb"
    sub.write_text(build.notebook_text(build.solution_notebook(EXERCISE)))
    out = tmp_path / "results.json"
    r = subprocess.run(["setpriv", "--bounding-set", "-sys_admin", "--inh-caps", "-sys_admin", sys.executable, "-I",
                        "-m", "contractive_mpc.grader", "grade", str(sub), "--out", str(out), "--memory-mb", "1024"],
                       capture_output=True, text=True, timeout=300, check=False)
    if r.returncode == 2:  # from a 0700 checkout nothing else can run the venv: refused, and said why
        assert "refusing to grade" in r.stderr and "Creating new namespace failed" in r.stderr, r.stderr
        return
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads(out.read_text())
    assert res["score"] == load_assignment(EXERCISE).max_score
    view = res["extra_data"]["view"]
    assert view.startswith("no mount or PID namespace of its own") and "Operation not permitted" in view, view
    assert "as the unprivileged user" in res["extra_data"]["isolation"]


# ============================================================================ item 8: never as root
@pytest.mark.skipif(not IS_ROOT, reason="only a root grader could run a submission as root")
def test_the_grader_refuses_rather_than_run_a_submission_as_root(tmp_path, monkeypatch):
    """No view and no interpreter the sandbox user can run (a venv in a 0700 folder): refused, with what to do."""
    monkeypatch.setattr(sandbox, "sandbox_python", lambda *a, **k: None)
    sandbox._plan.cache_clear()
    sub = tmp_path / f"{EXERCISE}.py"
    sub.write_text("import os\nprint('RAN AS', os.getuid())\n")
    try:
        with pytest.raises(SandboxUnavailableError, match="refusing to grade.*bubblewrap.*venv"):
            grade_submission(sub, EXERCISE, config=SandboxConfig(memory_mb=1024, view=False))
    finally:
        sandbox._plan.cache_clear()


@pytest.mark.skipif(not IS_ROOT, reason="needs root")
def test_the_grade_command_says_what_to_do_instead_of_running_as_root(tmp_path):
    """The same through the command line: an error naming what to do, exit status 2, nothing run."""
    sub = tmp_path / f"{EXERCISE}.py"
    sub.write_text("import os\nprint('RAN AS', os.getuid())\n")
    code = ("import sys\nfrom contractive_mpc.grader.isolation import sandbox\n"
            "sandbox.sandbox_python = lambda *a, **k: None\n"
            "from contractive_mpc.grader.cli import main\nsys.exit(main(sys.argv[1:]))\n")
    r = subprocess.run([sys.executable, "-I", "-c", code, "grade", str(sub), "--assignment", EXERCISE, "--out",
                        str(tmp_path / "r.json")], capture_output=True, text=True, timeout=300, check=False)
    assert r.returncode == 2 and r.stderr.startswith("error: "), (r.returncode, r.stderr[-2000:])
    assert "refusing to grade" in r.stderr and "apt-get install bubblewrap" in r.stderr
    assert "Traceback" not in r.stderr and "RAN AS" not in r.stdout + r.stderr
