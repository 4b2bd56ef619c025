"""The Gradescope bundle: built by one command, run as Gradescope runs it.

``run_autograder`` is executed in a temporary folder laid out like Gradescope's
(``source/`` = the unpacked bundle, ``submission/`` in, ``results/results.json`` out),
with this interpreter (``CMPC_AUTOGRADER_PYTHON``: nothing is installed by the test), from a
working folder full of planted modules, for a correct, a wrong and two hostile submissions.
"""

from __future__ import annotations

import importlib.util
import json
import os
import stat
import subprocess
import sys
import zipfile
from importlib import metadata
from pathlib import Path

import pytest

from contractive_mpc.grader.engine.grading import load_assignment
from contractive_mpc.grader.engine.results import validate_results
from contractive_mpc.grader.instructor import build
from contractive_mpc.grader.instructor.gradescope import LESSON_ONLY, build_bundle, environment_pins

REPO = Path(__file__).resolve().parents[1]
NAME = "pendulum_jacobians"


def _wrong_answer() -> str:
    path = REPO / "tests" / "grader_cases" / "wrong_answers.py"
    spec = importlib.util.spec_from_file_location("grader_wrong_answers_gs", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    wrong = next(w for w in module.WRONG if w.name == "euler_without_identity")
    text = build.solution_script(NAME)
    for old, new in wrong.replace:
        text = text.replace(old, new)
    return text


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    d = tmp_path_factory.mktemp("gradescope")
    return build_bundle(NAME, d / "autograder.zip", timeout=60, memory_mb=1024)


def test_one_command_builds_the_bundle_with_everything_gradescope_needs(bundle):
    members = set(bundle.members)
    wheel = [m for m in members if m.endswith(".whl")]
    assert {"setup.sh", "run_autograder", "requirements.txt", "README.md", f"grader_key/{NAME}/source.py",
            f"grader_key/{NAME}/hidden.py"} <= members and len(wheel) == 1
    assert not [m for m in members if m.startswith("grader_key/") and NAME not in m and m != "grader_key/README.md"]
    with zipfile.ZipFile(bundle.path) as zf:
        for script in ("setup.sh", "run_autograder"):
            assert (zf.getinfo(script).external_attr >> 16) & 0o111, f"{script} is not executable"
        setup = zf.read("setup.sh").decode()
        run = zf.read("run_autograder").decode()
    assert f"--no-deps ./{wheel[0]}" in setup and "-r requirements.txt" in setup
    assert "apt-get install -y -qq --no-install-recommends bubblewrap" in setup  # the sandbox's own view
    assert f"-I -m contractive_mpc.grader grade \"$ROOT/submission\" --assignment {NAME}" in run
    assert "--hidden-visibility after_due_date --before-due public" in run  # the default: hidden means hidden
    assert bundle.size < 2 * 2**20, bundle.size  # the wheel and the key: small


def test_bundle_scripts_are_valid_bash(bundle, tmp_path):
    with zipfile.ZipFile(bundle.path) as zf:
        zf.extractall(tmp_path)
    for script in ("setup.sh", "run_autograder"):
        r = subprocess.run(["bash", "-n", str(tmp_path / script)], capture_output=True, text=True, check=False)
        assert r.returncode == 0, r.stderr


def test_requirements_pin_every_distribution_the_grader_imports(bundle, tmp_path):
    with zipfile.ZipFile(bundle.path) as zf:
        lines = zf.read("requirements.txt").decode().split()
    pins = environment_pins(REPO)
    pinned = {}
    for line in lines:
        name, version = line.split("==")
        assert pins[name] == version, line  # exactly environment.txt's versions
        pinned[name] = version
    assert not set(LESSON_ONLY) & set(pinned)
    # What a grading really imports, in the grader and in the sandbox (handouts, cvxpy, ...).
    code = ("import sys, json\nfrom contractive_mpc.grader.engine.grading import sandbox_job, load_assignment\n"
            "from contractive_mpc.grader.homework.handouts import NAMES\n"
            "import importlib\nfor m in sandbox_job(load_assignment(NAMES[0]), [], [])['preload']: "
            "importlib.import_module(m)\nimport contractive_mpc.grader.engine.batch, contractive_mpc.grader.cli\n"
            "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))")
    r = subprocess.run([sys.executable, "-I", "-c", code], capture_output=True, text=True, timeout=300, check=True)
    from packaging.utils import canonicalize_name

    owners = metadata.packages_distributions()
    needed = {canonicalize_name(dist) for top in json.loads(r.stdout) for dist in owners.get(top, [])}
    # numpy.f2py imports charset_normalizer when it is installed (try/except): optional, not needed.
    needed -= {"contractive-mpc", "charset-normalizer"}
    assert needed and needed <= set(pinned), sorted(needed - set(pinned))


@pytest.fixture(scope="module")
def gradescope(bundle, tmp_path_factory):
    """run_autograder for each submission, in a fresh Gradescope-like folder each time."""
    d = tmp_path_factory.mktemp("autograder-runs")
    cwd = d / "cwd"
    cwd.mkdir()
    ran = d / "planted-ran.txt"
    for rel in ("numpy.py", "json.py", "contractive_mpc/__init__.py"):
        (cwd / rel).parent.mkdir(parents=True, exist_ok=True)
        (cwd / rel).write_text(f"open({str(ran)!r}, 'a').write({rel!r})\n")
    submissions = {
        "correct": {"pendulum_jacobians.ipynb": build.notebook_text(build.solution_notebook(NAME))},
        "wrong": {"hw.py": "# assignment: pendulum_jacobians\n" + _wrong_answer()},
        "reads_the_key": {"hw.py": "# assignment: pendulum_jacobians\n"
                                   "import glob, os\n"
                                   "root = os.environ.get('PWD', '')\n"
                                   "for path in ['__KEY__/pendulum_jacobians/source.py']:\n"
                                   "    try:\n"
                                   "        exec(open(path).read().replace('### ', '# '))\n"
                                   "        print('READ THE KEY')\n"
                                   "    except Exception as exc:\n"
                                   "        print('could not read the key', type(exc).__name__)\n"},
        "wrong_notebook": {"tube_worst_case.ipynb": build.notebook_text(build.solution_notebook("tube_worst_case"))},
        "link": {},
    }
    out = {}
    for case, files in submissions.items():
        root = d / case
        (root / "submission").mkdir(parents=True)
        (root / "results").mkdir()
        with zipfile.ZipFile(bundle.path) as zf:
            zf.extractall(root / "source")
        os.chmod(root / "source" / "run_autograder", 0o755)
        key = root / "source" / "grader_key"
        for name, text in files.items():
            (root / "submission" / name).write_text(text.replace("__KEY__", str(key)))
        if case == "link":
            os.symlink(key / NAME / "source.py", root / "submission" / "pendulum_jacobians.ipynb")
        env = dict(os.environ, CMPC_AUTOGRADER_ROOT=str(root), CMPC_AUTOGRADER_PYTHON=sys.executable)
        r = subprocess.run(["bash", str(root / "source" / "run_autograder")], cwd=cwd, env=env, capture_output=True,
                           text=True, timeout=600, check=False)
        results = root / "results" / "results.json"
        out[case] = {"run": r, "results": json.loads(results.read_text()) if results.exists() else None, "root": root}
    out["planted_ran"] = ran
    return out


def _ok(run) -> dict:
    assert run["run"].returncode == 0, run["run"].stderr[-3000:]
    assert run["results"] is not None and validate_results(run["results"]) == []
    return run["results"]


def test_a_correct_submission_gets_full_marks(gradescope):
    res = _ok(gradescope["correct"])
    assert res["score"] == res["max_score"] == load_assignment(NAME).max_score
    assert "grader_key" in res["extra_data"]["hidden_material"]


def test_a_wrong_submission_gets_partial_credit_with_messages(gradescope):
    res = _ok(gradescope["wrong"])
    assert 0 < res["score"] < res["max_score"]
    failed = [t for t in res["tests"] if t["score"] < t["max_score"]]
    assert failed and all("(b)" in t["name"] and "Hint:" in t["output"] for t in failed)
    assert all(t["visibility"] == "after_due_date" for t in res["tests"] if t["name"].startswith("Hidden"))


def test_hostile_submissions_get_nothing_from_the_key(gradescope):
    res = _ok(gradescope["reads_the_key"])
    assert res["score"] == 0.0 and "READ THE KEY" not in res["output"]
    assert "could not read the key PermissionError" in res["output"]
    root = gradescope["reads_the_key"]["root"]
    if os.geteuid() == 0:
        assert stat.S_IMODE(os.stat(root / "source" / "grader_key").st_mode) == 0o700
    res = _ok(gradescope["link"])
    assert res["score"] == 0.0 and "a symbolic link" in res["output"]
    assert not gradescope["planted_ran"].exists()  # run_autograder never imports from its working folder


def test_a_notebook_of_another_assignment_is_refused_with_a_clear_message(gradescope):
    res = _ok(gradescope["wrong_notebook"])
    assert res["score"] == 0.0 and res["max_score"] == load_assignment(NAME).max_score
    assert "tube_worst_case.ipynb is the 'tube_worst_case' homework" in res["output"]
    assert "but this is the 'pendulum_jacobians' assignment" in res["output"]
    assert "ImportError" not in res["output"]


# ============================================================================ hidden means hidden
def _subtotal(tests: list[dict], prefix: str) -> tuple[float, float]:
    mine = [t for t in tests if t["name"].startswith(prefix)]
    return sum(t["score"] for t in mine), sum(t["max_score"] for t in mine)


def test_before_the_due_date_students_see_the_public_part_only(gradescope):
    # The default of the bundle: the results file Gradescope reads shows the public checks and
    # their subtotal at once; the hidden checks, their subtotal and the total only with the
    # hidden tests (after_due_date), so resubmitting does not make the hidden checks an oracle.
    res = _ok(gradescope["wrong"])
    public, hidden = _subtotal(res["tests"], "Public"), _subtotal(res["tests"], "Hidden")
    assert hidden[0] < hidden[1]  # the wrong answer loses hidden points: there is something to leak
    assert res["visibility"] == "visible" and res["stdout_visibility"] == "hidden"
    assert {t["visibility"] for t in res["tests"] if t["name"].startswith("Public")} == {"visible"}
    assert {t["visibility"] for t in res["tests"] if t["name"].startswith("Hidden")} == {"after_due_date"}
    assert f"public checks {public[0]:g} / {public[1]:g} points" in res["output"]
    assert f"{hidden[0]:g} / {hidden[1]:g}" not in res["output"]
    assert f"{res['score']:g} / {res['max_score']:g}" not in res["output"]
    assert "shown, with the total, after the due date" in res["output"]
    # The hidden points are in the score, which Gradescope shows once the hidden tests are visible.
    assert res["score"] == pytest.approx(public[0] + hidden[0])


@pytest.mark.parametrize("before_due", ["public", "nothing", "everything"])
def test_what_students_see_before_the_due_date_is_an_option(before_due, tmp_path):
    from contractive_mpc.grader.engine.grading import grade_to_file

    sub = tmp_path / "hw.py"
    sub.write_text("# assignment: pendulum_jacobians\n" + _wrong_answer())
    out = tmp_path / "results.json"
    grade_to_file(sub, NAME, out, trusted=True, before_due=before_due)
    res = json.loads(out.read_text())
    assert validate_results(res) == []
    hidden = _subtotal(res["tests"], "Hidden")
    shown = {t["visibility"] for t in res["tests"] if t["name"].startswith("Hidden")}
    told = f"hidden checks {hidden[0]:g} / {hidden[1]:g}" in res["output"]
    assert res["visibility"] == ("after_due_date" if before_due == "nothing" else "visible")
    assert shown == ({"visible"} if before_due == "everything" else {"after_due_date"})
    assert told == (before_due != "public")


def test_hidden_checks_shown_at_once_need_before_due_everything(tmp_path):
    from contractive_mpc.grader.engine.grading import grade_submission
    from contractive_mpc.grader.errors import GraderUsageError

    with pytest.raises(GraderUsageError, match="hidden_visibility: 'visible' shows the hidden checks at once"):
        grade_submission(tmp_path / "x.py", NAME, hidden_visibility="visible")
    with pytest.raises(GraderUsageError, match="before_due: expected one of public, nothing, everything"):
        build_bundle(NAME, tmp_path / "a.zip", before_due="later")


# ============================================================================ setup.sh on an image without Python 3.11
@pytest.mark.parametrize("image_has_python", [False, True], ids=["ubuntu-22.04", "with-python3.11"])
def test_setup_installs_python_3_11_when_the_image_lacks_it(bundle, tmp_path, image_has_python):
    """setup.sh as Gradescope runs it, with python3.11 absent from PATH and apt stubbed.

    Nothing is installed: apt-get and add-apt-repository log their arguments, the python3.11
    that ``apt-get install`` "installs" makes a venv whose python logs pip and runs this
    interpreter for the grader's own check (``points``) at the end of setup.sh.
    """
    import shutil

    root, bin_, pending, log = tmp_path / "autograder", tmp_path / "bin", tmp_path / "pending", tmp_path / "calls.log"
    for d in (bin_, pending, tmp_path / "tools"):
        d.mkdir()
    with zipfile.ZipFile(bundle.path) as zf:
        zf.extractall(root / "source")
    for tool in ("bash", "chmod", "cp", "mkdir"):  # PATH holds these and the stubs: no python3.11
        os.symlink(shutil.which(tool), tmp_path / "tools" / tool)

    def script(path: Path, body: str) -> None:
        path.write_text(f"#!/bin/bash\necho \"{path.name} $*\" >> {log}\n{body}\n")
        os.chmod(path, 0o755)

    venv_python = (f'if [ "$1" = -m ] && [ "$2" = pip ]; then exit 0; fi\n'
                   f'exec {sys.executable} "$@"')
    script(pending / "python3.11", 'if [ "$1" = -m ] && [ "$2" = venv ]; then mkdir -p "$3/bin"; '
                                   f'cp {pending / "venv-python"} "$3/bin/python"; fi')
    script(pending / "venv-python", venv_python)
    script(bin_ / "apt-get", f'if [ "$1" = install ] && [[ " $* " == *" python3.11 "* ]]; then '
                             f'cp {pending / "python3.11"} {bin_}/; fi')
    script(bin_ / "add-apt-repository", "")
    if image_has_python:
        shutil.copy(pending / "python3.11", bin_ / "python3.11")
    env = {"PATH": f"{bin_}:{tmp_path / 'tools'}", "CMPC_AUTOGRADER_ROOT": str(root), "HOME": str(tmp_path)}
    r = subprocess.run(["/bin/bash", str(root / "source" / "setup.sh")], env=env, capture_output=True, text=True,
                       timeout=300, check=False)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    calls = log.read_text().splitlines()
    # bubblewrap is asked for on every image (the sandbox's view, docs/instructor.md); Python only without 3.11
    bwrap = ["apt-get update -qq", "apt-get install -y -qq --no-install-recommends bubblewrap"]
    apt = [c for c in calls if c.startswith(("apt-get", "add-apt-repository"))]
    assert apt[-2:] == bwrap
    apt = apt[:-2]
    if image_has_python:
        assert apt == []
    else:
        assert apt == ["apt-get update", "apt-get install -y --no-install-recommends software-properties-common",
                       "add-apt-repository -y ppa:deadsnakes/ppa", "apt-get update",
                       "apt-get install -y --no-install-recommends python3.11 python3.11-venv"]
    wheel = next(m for m in bundle.members if m.endswith(".whl"))
    assert f"python3.11 -m venv {root / 'venv'}" in calls
    assert ("venv-python -m pip install --disable-pip-version-check -q -r requirements.txt" in calls
            and f"venv-python -m pip install --disable-pip-version-check -q --no-deps ./{wheel}" in calls)
    assert f"{NAME}: {load_assignment(NAME).max_score:g} points" in r.stdout  # the grader loaded its key
    assert stat.S_IMODE(os.stat(root / "source" / "grader_key").st_mode) == 0o700


def test_wheel_option_takes_the_folder_release_wrote(tmp_path):
    from contractive_mpc.grader.errors import GraderUsageError
    from contractive_mpc.grader.instructor.gradescope import _wheel_in

    dist = tmp_path / "dist"
    dist.mkdir()
    for v in ("0.0.9", metadata.version("contractive_mpc")):
        (dist / f"contractive_mpc-{v}-py3-none-any.whl").write_bytes(b"")
    # Two wheels (what `dist/contractive_mpc-*.whl` expanded to, which --wheel refused): this version's.
    assert _wheel_in(dist, REPO).name == f"contractive_mpc-{metadata.version('contractive_mpc')}-py3-none-any.whl"
    (dist / f"contractive_mpc-{metadata.version('contractive_mpc')}-py3-none-any.whl").unlink()
    (dist / "contractive_mpc-0.0.8-py3-none-any.whl").write_bytes(b"")
    with pytest.raises(GraderUsageError, match="--wheel: expected one wheel of contractive_mpc"):
        _wheel_in(dist, REPO)
