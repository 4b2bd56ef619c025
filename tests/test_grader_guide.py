"""Every command of the instructor guide (docs/instructor.md) runs, in order, and does what it says.

The guide's ``bash`` blocks are run as written, section by section, in a copy of the
repository, with ``python`` on the ``PATH`` being an environment in which
``contractive_mpc`` is the copy's (a virtual environment without pip whose ``.pth`` puts the
copy first and this environment's packages after it): adding an exercise changes the copy,
never this checkout. Between the ``points`` command and the rebuild of section 2, the test
does what the guide tells the instructor to do: it edits the points of one check.
"""

from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
GUIDE = REPO / "docs" / "instructor.md"
NEW = "demo_weighted_sum"


def sections() -> list[tuple[str, list[str]]]:
    """``(heading, [bash block, ...])`` for each ``## `` section of the guide, in order."""
    out = []
    for part in GUIDE.read_text().split("\n## ")[1:]:
        heading = part.splitlines()[0].strip()
        out.append((heading, re.findall(r"```bash\n(.*?)```", part, re.S)))
    return out


@pytest.fixture(scope="module")
def guide(tmp_path_factory):
    from contractive_mpc.grader.instructor.release import clean_copy

    d = tmp_path_factory.mktemp("guide")
    repo = clean_copy(REPO, d / "repo")
    venv = d / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    site = Path(subprocess.run([str(venv / "bin" / "python"), "-c", "import sysconfig; print(sysconfig.get_paths()"
                                "['purelib'])"], capture_output=True, text=True, check=True).stdout.strip())
    (site / "cmpc_guide.pth").write_text(f"{repo}\n{sysconfig.get_paths()['purelib']}\n")
    env = dict(os.environ, PATH=f"{venv / 'bin'}:{os.environ['PATH']}")
    env.pop("CONTRACTIVE_MPC_GRADER_KEY", None)
    probe = subprocess.run(["python", "-I", "-c", "import contractive_mpc; print(contractive_mpc.__file__)"], cwd=repo,
                           env=env, capture_output=True, text=True, check=True)
    assert probe.stdout.strip() == str(repo / "contractive_mpc" / "__init__.py")  # the copy, not this checkout
    runs = {}
    for heading, blocks in sections():
        for i, block in enumerate(blocks):
            if heading.startswith("2.") and i == 1:
                _edit_points(repo)
            r = subprocess.run(["bash", "-euo", "pipefail", "-c", block], cwd=repo, env=env, capture_output=True,
                               text=True, timeout=900, check=False)
            runs[(heading.split(".")[0], i)] = r
            assert r.returncode == 0, f"{heading}, block {i}:\n{block}\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}"
            if heading.startswith("1.") and i == 0:  # what section 7 removes again
                handouts = repo / "contractive_mpc" / "grader" / "homework" / "handouts"
                after_1 = {"course": (handouts / "_course.py").read_text(),
                           "handout": (handouts / f"{NEW}.py").is_file(),
                           "key": sorted(p.name for p in (repo / "grader_key" / NEW).iterdir()),
                           "notebook": (repo / "lessons" / "homework" / f"{NEW}.ipynb").read_text()}
            if heading.startswith("2.") and i == 1:
                after_1["readme_after_2"] = (repo / "lessons" / "homework" / "README.md").read_text()
    return {"repo": repo, "runs": runs, "env": env, "after_1": after_1}


def _edit_points(repo: Path) -> None:
    """What the guide says to do in section 2: change the points of a check where ``points`` said."""
    hidden = repo / "grader_key" / NEW / "hidden.py"
    text = hidden.read_text()
    assert '"weighted_sum",' in text and ", 2.0, " in text
    hidden.write_text(text.replace(", 2.0, ", ", 4.5, ", 1))


def test_the_guide_has_a_command_for_every_step():
    headings = [h for h, blocks in sections() if blocks]
    for step in ("Add an exercise", "Change points", "Validate", "Release the handouts", "Grade a folder",
                 "Gradescope bundle", "Remove an exercise"):
        assert any(step in h for h in headings), step
    assert all(line.startswith(("python -I -m contractive_mpc.grader", "chmod"))
               for _, blocks in sections() for b in blocks for line in b.splitlines() if line.strip())


def test_add_an_exercise_makes_a_gradable_exercise(guide):
    after_1 = guide["after_1"]  # section 7 removes the exercise again
    assert after_1["handout"] and f'"{NEW}",' in after_1["course"]
    assert {"source.py", "hidden.py", "wrong.py"} <= set(after_1["key"])  # and a wrong answer of its demo
    notebook = json.loads(after_1["notebook"])
    code = "".join("".join(c["source"]) for c in notebook["cells"])
    assert 'raise NotImplementedError("write weighted_sum:' in code and "np.dot(w, x)" not in code
    out = guide["runs"][("1", 0)].stdout
    assert "validate: 0 problem(s)" in out and f"{NEW}: ok: reference 3/3, template 0 (trusted)" in out
    assert "1 public check (1 point), 1 hidden check (2 points)" in out  # numbers and nouns agree


def test_change_points_shows_where_and_the_tables_follow(guide):
    listing = guide["runs"][("2", 0)].stdout
    assert re.search(rf"{NEW}: 3 points \(1 public, 2 hidden\)", listing), listing
    where = rf"\[.*grader_key/{NEW}/hidden.py:\d+\]"
    assert re.search(rf"2  hidden  \(a\) weighted_sum on random sizes and weights  {where}", listing), listing
    readme = guide["after_1"]["readme_after_2"]  # section 7 removes the exercise again
    assert re.search(rf"\| `{NEW}.ipynb` \| A weighted sum \(example\) \| 1 \| 4.5 \| \*\*5.5\*\* \|", readme), readme
    assert "validate: 0 problem(s)" in guide["runs"][("2", 1)].stdout


def test_validate_passes_on_the_edited_course(guide):
    out = guide["runs"][("3", 0)].stdout
    assert "validate: 0 problem(s)" in out and f"{NEW}: ok: reference 5.5/5.5, template 0 (trusted)" in out


def test_release_builds_clean_distributions(guide):
    dist = guide["repo"] / "dist"
    names = sorted(p.name for p in dist.iterdir())
    assert any(n.endswith(".whl") for n in names) and any(n.endswith(".tar.gz") for n in names)
    assert "homework.zip" in names and "LEAK" not in guide["runs"][("4", 0)].stderr
    assert "scan: no answer-key material (solution lines, hidden checks, seeds, key files) in the 3 files" \
        in guide["runs"][("4", 0)].stdout  # a clean scan says so
    with zipfile.ZipFile(dist / "homework.zip") as zf:
        assert f"homework/{NEW}.ipynb" in zf.namelist() and "homework/README.md" in zf.namelist()


def test_grade_a_folder_writes_the_gradebook_and_the_results(guide):
    from contractive_mpc.grader.homework.handouts import NAMES

    repo = guide["repo"]
    with open(repo / "grades" / "gradebook.csv", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert [r["submission"] for r in rows] == ["alice"]
    assert rows[0]["score"] == rows[0]["max_score"] and set(NAMES) | {NEW} <= set(rows[0])
    assert float(rows[0][NEW]) == 5.5  # the points edited in section 2
    single = json.loads((repo / "grades" / "alice-tube.json").read_text())
    assert single["score"] == single["max_score"] > 0


def test_the_gradescope_bundle_is_built(guide):
    bundle = guide["repo"] / "autograder.zip"
    with zipfile.ZipFile(bundle) as zf:
        names = zf.namelist()
    assert "run_autograder" in names and "grader_key/pendulum_jacobians/hidden.py" in names
    assert f"grader_key/{NEW}/hidden.py" not in names  # one exercise's key per bundle


def _grader(guide, *args) -> subprocess.CompletedProcess:
    return subprocess.run(["python", "-I", "-m", "contractive_mpc.grader", *args], cwd=guide["repo"], env=guide["env"],
                          capture_output=True, text=True, timeout=900, check=False)


def test_remove_exercise_undoes_new_exercise_everywhere(guide):
    repo = guide["repo"]
    handouts = repo / "contractive_mpc" / "grader" / "homework" / "handouts"
    assert not (handouts / f"{NEW}.py").exists() and not (repo / "grader_key" / NEW).exists()
    assert not (repo / "lessons" / "homework" / f"{NEW}.ipynb").exists()
    for course_file in (handouts / "_course.py", handouts / "public_expected.py", repo / "lessons" / "homework" /
                        "README.md"):
        assert NEW not in course_file.read_text(), course_file
    out = guide["runs"][("7", 0)].stdout
    assert f"removed {handouts / f'{NEW}.py'}" in out and "validate: 0 problem(s)" in out and f"{NEW}:" not in \
        out.split("is no longer in the course")[1]


def test_validate_reports_a_hidden_check_that_no_kept_wrong_answer_fails(guide):
    other = "demo_unguarded"
    r = _grader(guide, "new-exercise", other, "--title", "An exercise without wrong answers")
    assert r.returncode == 0, r.stderr
    try:
        (guide["repo"] / "grader_key" / other / "wrong.py").unlink()
        assert _grader(guide, "build-homework").returncode == 0
        r = _grader(guide, "validate")
        assert r.returncode == 1
        assert (f"{other}: the hidden check '(a) weighted_sum on random sizes and weights' is failed by no kept "
                "wrong answer") in r.stdout + r.stderr
    finally:
        assert _grader(guide, "remove-exercise", other).returncode == 0


def test_what_the_guide_writes_in_the_checkout_is_ignored_by_git():
    ignored = set((REPO / ".gitignore").read_text().split())
    assert {"submissions/", "grades/", "autograder.zip"} <= ignored  # the last one holds an exercise's key


def test_the_guide_says_how_to_make_the_venv_and_which_gradescope_image_it_assumes():
    text = GUIDE.read_text()
    assert "bash scripts/test.sh" in text and "source .venv/bin/activate" in text
    assert "base image *Ubuntu 22.04* (the image `setup.sh` is written for: its Python is 3.10" in text
    assert "--wheel dist/contractive_mpc-*.whl" not in text and "--wheel dist/" in text
