"""The instructor's side: the answer key, validate, points, the assignment of a notebook, typed errors."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from contractive_mpc.grader.engine.batch import BatchResult, Job, gradebook_text
from contractive_mpc.grader.engine.grading import grade_submission, load_assignment
from contractive_mpc.grader.engine.points import check_points, points_listing
from contractive_mpc.grader.errors import AnswerKeyError, GraderUsageError
from contractive_mpc.grader.homework.handouts import NAMES
from contractive_mpc.grader.instructor import build, source_format
from contractive_mpc.grader.instructor.key import KEY_ENV, AnswerKey
from contractive_mpc.grader.instructor.scaffold import course_text, new_exercise
from contractive_mpc.grader.instructor.validate import validate

REPO = Path(__file__).resolve().parents[1]
HOMEWORK = REPO / "lessons" / "homework"


def _grader(*args, env=None, cwd=REPO) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-I", "-m", "contractive_mpc.grader", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600, check=False)


# ============================================================================ the key
def test_the_key_is_found_next_to_the_package_and_has_every_exercise():
    key = AnswerKey.locate()
    assert key.root == REPO / "grader_key" and key.names() == tuple(sorted(NAMES))
    assert not (REPO / "contractive_mpc" / "grader" / "assignments").exists()


def test_a_missing_key_is_a_typed_error_naming_the_option(tmp_path, monkeypatch):
    with pytest.raises(AnswerKeyError, match=r"answer key \(--key\): expected a folder"):
        AnswerKey.locate(tmp_path / "nowhere")
    monkeypatch.setenv(KEY_ENV, str(tmp_path / "nowhere"))
    with pytest.raises(AnswerKeyError, match=rf"\${KEY_ENV}"):
        AnswerKey.locate()
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(AnswerKeyError, match="expected tube_worst_case/source.py and tube_worst_case/hidden.py"):
        load_assignment("tube_worst_case", empty)
    r = _grader("validate", "--key", str(tmp_path / "nowhere"))
    assert r.returncode == 2 and r.stderr.startswith("error: answer key (--key)") and "Traceback" not in r.stderr


def test_unknown_assignments_and_options_are_refused_before_any_work(tmp_path):
    with pytest.raises(GraderUsageError, match="assignment: expected one of pendulum_jacobians"):
        load_assignment("no_such_exercise")
    with pytest.raises(GraderUsageError, match="hidden_visibility: expected one of"):
        grade_submission(tmp_path / "x.ipynb", "tube_worst_case", hidden_visibility="secret")
    r = _grader("grade", "x.ipynb", "--timeout", "-3")
    assert r.returncode == 2 and "--timeout: expected a positive number of seconds" in r.stderr
    r = _grader("grade-all", str(tmp_path / "missing"), "--out", str(tmp_path / "g"))
    assert r.returncode == 2 and "DIR: expected a folder or a .zip of submissions" in r.stderr


# ============================================================================ validate
def test_validate_passes_on_this_repository():
    report = validate()
    assert report.ok, report.problems
    assert len(report.lines) == len(NAMES) + 1 and report.lines[-1] == "handouts: up to date"


def _key_copy(tmp_path: Path) -> Path:
    key = tmp_path / "key"
    shutil.copytree(REPO / "grader_key", key)
    return key


def test_validate_reports_a_broken_reference_and_a_template_that_gives_points(tmp_path):
    key = _key_copy(tmp_path)
    source = key / "tube_worst_case" / "source.py"
    text = source.read_text()
    anchor = "    N = len(u)\n"
    assert text.count(anchor) == 1
    # A reference that fails on the longer horizons, which only hidden instances have.
    source.write_text(text.replace(anchor, anchor + "    if N > 4:\n        raise ValueError('not for N > 4')\n"))
    homework = tmp_path / "homework"
    shutil.copytree(HOMEWORK, homework)
    # A template with the solution left in: it scores, and it is stale.
    (homework / "warm_start_cost.ipynb").write_text(build.notebook_text(build.solution_notebook("warm_start_cost")))
    report = validate(key=key, homework=homework)
    problems = "\n".join(report.problems)
    assert "tube_worst_case: the reference scores 0" in problems
    assert "the reference failed on instance" in problems and "not for N > 4" in problems
    assert "warm_start_cost: the template warm_start_cost.ipynb scores" in problems
    assert f"stale: {homework / 'warm_start_cost.ipynb'}" in problems
    assert f"stale: {homework / 'tube_worst_case.ipynb'}" not in problems  # the stub is the same
    r = _grader("validate", "--key", str(key), "--homework", str(homework))
    assert r.returncode == 1 and "PROBLEM: tube_worst_case: the reference scores" in r.stderr


def test_validate_reports_public_data_that_a_changed_reference_made_stale(tmp_path):
    key = _key_copy(tmp_path)
    source = key / "tube_worst_case" / "source.py"
    text = source.read_text()
    assert text.count("corners[np.argmax(") == 1
    source.write_text(text.replace("corners[np.argmax(", "corners[np.argmin("))  # another answer on (b)
    problems = validate(key=key).problems
    assert [p for p in problems if "public_expected.py differs from a fresh build" in p]


def test_validate_reports_a_malformed_check_and_a_key_exercise_outside_the_course(tmp_path):
    key = _key_copy(tmp_path)
    hidden = key / "algorithm2_loop" / "hidden.py"
    text = hidden.read_text()
    hidden.write_text(text + "\nCHECKS = CHECKS[:1] + (CHECKS[1].__class__(CHECKS[1].name, 0.0, 'nope', "
                             "CHECKS[1].compare, hidden=True),)\n")
    shutil.copytree(key / "tube_worst_case", key / "stray_exercise")
    problems = "\n".join(validate(key=key).problems)
    assert "algorithm2_loop: hidden check" in problems and "points must be a positive number, got 0.0" in problems
    assert "reads 'nope', not one of" in problems
    assert "has exercises that are not in the course: stray_exercise" in problems


# ============================================================================ points
def test_points_come_from_the_checks_and_the_tables_read_them():
    for name in NAMES:
        a = load_assignment(name)
        rows = check_points(name)
        assert sum(r.points for r in rows) == a.max_score == a.public_points + a.hidden_points
        for r in rows:  # each location names the line where the check is written
            path, line = r.where.rsplit(":", 1)
            assert r.name[:40] in Path(path).read_text().splitlines()[int(line) - 1]
    from contractive_mpc.grader.homework.handouts.public_expected import POINTS

    assert POINTS == build.points()
    assert build.points_table() in (HOMEWORK / "README.md").read_text()
    assert "10 points" not in (HOMEWORK / "README.md").read_text()
    listing = points_listing(names=["pendulum_jacobians"])
    a = load_assignment("pendulum_jacobians")
    assert listing.splitlines()[0] == (f"pendulum_jacobians: {a.max_score:g} points ({a.public_points:g} public, "
                                       f"{a.hidden_points:g} hidden)")


def test_the_readme_table_markers_are_required():
    with pytest.raises(source_format.BuildError, match="expected one line"):
        build.readme_with_table("# no table here\n", "| x |")


# ============================================================================ new-exercise
def test_new_exercise_refuses_bad_and_existing_names(tmp_path):
    for bad in ("Bad-Name", "ab", "class", "1x"):
        with pytest.raises(GraderUsageError, match="NAME: expected an identifier"):
            new_exercise(bad, "t", key=tmp_path)
    with pytest.raises(GraderUsageError, match="exists already"):
        new_exercise("tube_worst_case", "t", key=tmp_path)
    with pytest.raises(GraderUsageError, match="--title: expected one non-empty line"):
        new_exercise("fresh_name", " ", key=tmp_path)


def test_the_course_file_is_the_generated_one():
    course = REPO / "contractive_mpc" / "grader" / "homework" / "handouts" / "_course.py"
    assert course.read_text() == course_text(NAMES)


# ============================================================================ which assignment a notebook is
@pytest.fixture(scope="module")
def notebooks(tmp_path_factory):
    d = tmp_path_factory.mktemp("notebooks")
    (d / "mine.ipynb").write_text(build.notebook_text(build.solution_notebook("tube_worst_case")))
    return d


def test_grade_infers_the_assignment_from_the_notebook(notebooks):
    res = grade_submission(notebooks / "mine.ipynb", trusted=True)  # no --assignment, no exercise in the name
    assert res["extra_data"]["assignment"] == "tube_worst_case" and res["score"] == res["max_score"]


def test_grade_refuses_a_notebook_of_another_assignment(notebooks, tmp_path):
    out = tmp_path / "r.json"
    r = _grader("grade", str(notebooks / "mine.ipynb"), "--assignment", "warm_start_cost", "--out", str(out))
    assert r.returncode == 1
    res = json.loads(out.read_text())
    assert res["score"] == 0.0 and res["max_score"] == load_assignment("warm_start_cost").max_score
    assert ("mine.ipynb is the 'tube_worst_case' homework (its notebook metadata says so), but this is the "
            "'warm_start_cost' assignment. Submit warm_start_cost.ipynb") in res["output"]
    assert "ImportError" not in res["output"]


def test_a_file_that_names_no_assignment_is_refused_with_the_list(tmp_path):
    sub = tmp_path / "notes.py"
    sub.write_text("x = 1\n")
    res = grade_submission(sub)
    assert res["score"] == 0.0 and "cannot tell which assignment notes.py answers" in res["output"]
    assert all(n in res["output"] for n in NAMES)


def test_gradebook_cells_cannot_become_spreadsheet_formulas():
    jobs = [Job("=HYPERLINK(\"x\")", "a.py", "tube_worst_case")]
    batch = BatchResult(Path("g.csv"), results={("=HYPERLINK(\"x\")", "tube_worst_case"): {
        "score": 1.0, "max_score": 2.0, "extra_data": {"review": ["-x"]}}})
    row = gradebook_text(batch, jobs).splitlines()[1]
    assert row.startswith("\"'=HYPERLINK") and "'tube_worst_case: -x" not in row


# ============================================================================ a Gradescope export, by student
METADATA = """\
submission_1001:
  :submitters:
  - :name: Alice Example
    :sid: '1'
    :email: alice@example.edu
  :created_at: 2026-01-01 10:00:00.000000000 -08:00
  :score: 0.0
submission_1002:
  :submitters:
  - :name: "=Bob O'Brien"
    :sid: '2'
    :email: bob@example.edu
  - :name: Carol
    :sid: '3'
    :email: carol@example.edu
  :created_at: 2026-01-02 11:00:00.000000000 -08:00
"""


def test_a_gradescope_export_is_graded_by_student(tmp_path):
    import zipfile

    from contractive_mpc.grader.engine.batch import grade_all
    from contractive_mpc.grader.engine.roster import parse_roster

    roster = parse_roster(METADATA)
    assert [p.email for p in roster["submission_1002"]] == ["bob@example.edu", "carol@example.edu"]
    export = tmp_path / "export.zip"
    with zipfile.ZipFile(export, "w") as zf:
        zf.writestr("assignment_77_export/submission_metadata.yml", METADATA)
        zf.writestr("assignment_77_export/submission_1001/hw.ipynb",
                    build.notebook_text(build.solution_notebook("tube_worst_case")))
        zf.writestr("assignment_77_export/submission_1002/hw.ipynb", (HOMEWORK / "tube_worst_case.ipynb").read_text())
    batch = grade_all(export, tmp_path / "grades", workers=2, assignment="tube_worst_case")
    rows = (tmp_path / "grades" / "gradebook.csv").read_text().splitlines()
    full = load_assignment("tube_worst_case").max_score
    assert rows[0] == "submission,name,email,score,max_score,tube_worst_case,notes,review"
    assert rows[1] == f"submission_1001,Alice Example,alice@example.edu,{full:g},{full:g},{full:g},,"
    # A group: every member; a name that a spreadsheet would run as a formula is defused.
    assert rows[2].startswith(f"submission_1002,'=Bob O'Brien; Carol,bob@example.edu; carol@example.edu,0,{full:g},0,")
    assert batch.roster["submission_1001"][0].name == "Alice Example"


def test_the_committed_notebooks_and_public_data_are_fresh_for_validate(tmp_path):
    assert build.build(HOMEWORK, check=True) == []
    os.environ.pop(KEY_ENV, None)


def test_validate_in_the_sandbox_grades_references_and_templates_as_students_files(monkeypatch):
    from contractive_mpc.grader.homework import handouts
    from contractive_mpc.grader.isolation.sandbox import SandboxConfig

    monkeypatch.setattr(handouts, "NAMES", ("tube_worst_case",))  # one exercise: two sandbox runs
    monkeypatch.setattr(build, "build", lambda *args, **kwargs: [])
    report = validate(sandbox=True, config=SandboxConfig(timeout=60, memory_mb=1024))
    assert [p for p in report.problems if "not in the course" not in p] == []  # the other four: left out here
    total = load_assignment("tube_worst_case").max_score
    assert report.lines[0].startswith(f"tube_worst_case: ok: reference {total:g}/{total:g}, template 0 (trusted); "
                                      f"reference {total:g}/{total:g}, template 0 (sandbox);"), report.lines
