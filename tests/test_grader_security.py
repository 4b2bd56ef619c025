"""The holes of issue 11, each closed, each with an adversarial test.

One hostile batch is graded by the real command line, ``python -I -m contractive_mpc.grader
grade-all``, started from a working folder full of planted modules, on a folder of
submissions that attack the grader (``tests/grader_cases/adversarial``): the tests read its
gradebook and results files. Smaller attacks run through the Python API.
"""

from __future__ import annotations

import csv
import json
import os
import socket
import stat
import subprocess
import sys
import threading
import zipfile
from pathlib import Path

import pytest

from contractive_mpc.grader.engine.batch import discover, grade_all
from contractive_mpc.grader.engine.grading import grade_submission, load_assignment
from contractive_mpc.grader.engine.harness import AuditGuard
from contractive_mpc.grader.engine.intake import list_folder, read_file, unpack_zip
from contractive_mpc.grader.errors import GraderUsageError, UnsafePathError
from contractive_mpc.grader.instructor import build
from contractive_mpc.grader.instructor.key import AnswerKey
from contractive_mpc.grader.isolation import safe_io, scrub
from contractive_mpc.grader.isolation.launcher import network_isolation
from contractive_mpc.grader.isolation.sandbox import SandboxConfig

REPO = Path(__file__).resolve().parents[1]
ADVERSARIAL = REPO / "tests" / "grader_cases" / "adversarial"
IS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0
root_only = pytest.mark.skipif(not IS_ROOT, reason="needs the grader to be root (another uid, chown, namespaces)")
CONFIG = SandboxConfig(timeout=30.0, memory_mb=1024)
OTHER_UID = 623_456  # an unused uid, standing for "another user" (a sandbox's)
PLANTED = ("numpy.py", "json.py", "multiprocessing.py", "tarfile.py", "contractive_mpc/__init__.py")


def solution_text(name: str) -> str:
    return build.notebook_text(build.solution_notebook(name))


def adversarial(name: str, **fill: str) -> str:
    text = (ADVERSARIAL / f"{name}.py").read_text()
    for key, value in fill.items():
        text = text.replace(f"__{key}__", value)
    return text


def plant_modules(folder: Path, canary: Path) -> None:
    """Modules that a submission could have left in a folder the grader is started from."""
    for rel in PLANTED:
        path = folder / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(f"open({str(canary)!r}, 'a').write({rel!r} + '\\n')\nraise ImportError('planted')\n")


class Listener:
    """A TCP server on 127.0.0.1 that records every connection (a service on the grader's machine)."""

    def __init__(self):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.sock.settimeout(0.5)
        self.port = self.sock.getsockname()[1]
        self.accepted = 0
        self.stop = False
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while not self.stop:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            self.accepted += 1
            conn.close()

    def close(self):
        self.stop = True
        self.thread.join(timeout=5)
        self.sock.close()


# ============================================================================ the hostile batch
@pytest.fixture(scope="module")
def hostile(tmp_path_factory):
    d = tmp_path_factory.mktemp("hostile")
    tag = os.urandom(4).hex()
    marker = f"cmpcsubs{tag}"
    subs, out, cwd = d / marker, d / "grades", d / "planted"
    subs.mkdir()
    cwd.mkdir()
    ran = d / "planted-ran.txt"
    plant_modules(cwd, ran)
    secret = d / "root-only" / "secret.txt"
    secret.parent.mkdir(mode=0o700)
    secret.write_text("root's secret")
    os.chmod(secret, 0o600)
    listener = Listener()
    (subs / "alice.ipynb").write_text(solution_text("pendulum_jacobians"))
    files = {
        "sys_modules_bypass.py": adversarial("sys_modules_bypass"),
        "introspection_bypass.py": adversarial("introspection_bypass"),
        "closerange.py": adversarial("closerange"),
        "closerange_then_hang.py": adversarial("closerange_then_hang"),
        "network.py": adversarial("network", PORT=str(listener.port)),
        "litter.py": adversarial("litter", TAG=tag, CANARY=str(secret)),
        "classmates.py": adversarial("classmates", MARKER=marker, CLASSMATE=str(subs / "alice.ipynb"),
                                     OUT=str(out)),
        # Thousands of brackets: json raises RecursionError (it once ended grade-all for everyone).
        "deep_pendulum_jacobians.ipynb": "[" * 200_000 + "]" * 200_000,
        "list_pendulum_jacobians.ipynb": "[1, 2, 3]",
    }
    for name, text in files.items():
        (subs / name).write_text(text)
    # Entries that are not regular files: links to the key and to a root-only file, a fifo.
    key_source = AnswerKey.locate().source_path("pendulum_jacobians")
    os.symlink(key_source, subs / "eve.ipynb")
    (subs / "frank").mkdir()
    os.symlink(secret, subs / "frank" / "pendulum_jacobians.ipynb")
    os.mkfifo(subs / "gina.py")
    os.chmod(subs, 0o700)
    r = subprocess.run([sys.executable, "-I", "-m", "contractive_mpc.grader", "grade-all", str(subs), "--out", str(out),
                        "--workers", "2", "--timeout", "30", "--memory-mb", "1024"],
                       cwd=cwd, capture_output=True, text=True, timeout=900, check=False)
    listener.close()
    with open(out / "gradebook.csv", encoding="utf-8") as f:
        rows = {row["submission"]: row for row in csv.DictReader(f)}
    results = {}
    for folder in (out / "results").iterdir():
        for file in folder.iterdir():
            results[(folder.name, file.stem)] = json.loads(file.read_text())
    return {"run": r, "rows": rows, "results": results, "out": out, "subs": subs, "ran": ran, "secret": secret,
            "listener": listener, "tag": tag, "d": d}


def test_the_batch_goes_on_and_writes_its_gradebook(hostile):
    r, rows = hostile["run"], hostile["rows"]
    assert r.returncode == 1, r.stderr[-3000:]  # some entries could not be graded: said, with status 1
    assert "Traceback" not in r.stderr, r.stderr[-3000:]
    max_score = load_assignment("pendulum_jacobians").max_score
    assert float(rows["alice"]["pendulum_jacobians"]) == max_score
    assert hostile["results"][("alice", "pendulum_jacobians")]["score"] == max_score


def test_the_grader_never_imports_from_its_working_folder(hostile):
    """Started as the guide says (python -I) from a folder with planted modules: none of them runs."""
    assert not hostile["ran"].exists(), hostile["ran"].read_text()
    assert hostile["results"][("alice", "pendulum_jacobians")]["extra_data"]["grader_error"] is False


def test_started_without_dash_i_the_grader_re_executes_itself_before_importing_more(tmp_path):
    """``python -m`` puts the working folder first on sys.path; the grader's __main__ re-executes with -P.

    multiprocessing is first imported by grade-all itself, after __main__ (a planted numpy.py
    would run before: that is why the guide says python -I, and why the planted files are
    removed after every run).
    """
    canary = tmp_path / "ran.txt"
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    (cwd / "multiprocessing.py").write_text(f"open({str(canary)!r}, 'w').write('planted module ran')\n")
    subs = tmp_path / "subs"
    subs.mkdir(mode=0o700)
    (subs / "alice.ipynb").write_text(solution_text("tube_worst_case"))
    r = subprocess.run([sys.executable, "-m", "contractive_mpc.grader", "grade-all", str(subs), "--out",
                        str(tmp_path / "out"), "--workers", "2", "--memory-mb", "1024"], cwd=cwd, capture_output=True,
                       text=True, timeout=600, check=False)
    assert r.returncode == 0, r.stderr[-2000:]
    assert not canary.exists()
    control = subprocess.run([sys.executable, "-c", "import multiprocessing"], cwd=cwd, capture_output=True, timeout=60)
    assert control.returncode == 0 and canary.exists()  # the planted module does run for a plain python -c


def test_symlinks_and_files_that_are_not_regular_are_refused(hostile):
    rows = hostile["rows"]
    assert "eve.ipynb: a symbolic link" in rows["eve"]["notes"]
    assert "frank/pendulum_jacobians.ipynb: a symbolic link" in rows["frank"]["notes"]
    assert "gina.py: not a regular file" in rows["gina"]["notes"]
    assert rows["eve"]["score"] == rows["frank"]["score"] == rows["gina"]["score"] == "0"
    everything = json.dumps(list(hostile["results"].values()))
    assert "root's secret" not in everything and "BEGIN SOLUTION" not in everything


def test_a_deeply_nested_notebook_scores_zero_with_a_clear_message(hostile):
    res = hostile["results"][("deep_pendulum_jacobians", "pendulum_jacobians")]
    assert res["score"] == 0.0 and res["extra_data"]["grader_error"] is False
    assert "nested too deeply to be read" in res["output"]
    assert "Traceback" not in res["output"] and "harness" not in res["output"]
    res = hostile["results"][("list_pendulum_jacobians", "pendulum_jacobians")]
    assert res["score"] == 0.0 and "not a Jupyter notebook (no list of cells)" in res["output"]


def test_a_submission_cannot_find_or_read_its_classmates(hostile):
    res = hostile["results"][("classmates", "pendulum_jacobians")]
    out = res["output"]
    assert "FOUND IN CMDLINE" not in out and "FOUND IN ENVIRONMENT" not in out, out
    assert "READ A CLASSMATE" not in out
    if "own mount and PID namespaces" in res["extra_data"]["view"]:
        # Neither folder is in its view: its /tmp is private, so what it "planted" is its own.
        assert "could not read a classmate: FileNotFoundError" in out
    else:
        assert "could not read a classmate: PermissionError" in out
        assert "PLANTED" not in out and "could not plant in the output folder: PermissionError" in out
    assert not (hostile["out"] / "gradebook.csv").is_symlink()


def test_outputs_are_the_graders_own_private_files(hostile):
    out = hostile["out"]
    assert stat.S_IMODE(os.lstat(out).st_mode) == 0o700 and os.lstat(out).st_uid == os.geteuid()
    gradebook = out / "gradebook.csv"
    assert not gradebook.is_symlink() and stat.S_IMODE(gradebook.stat().st_mode) == 0o600
    for folder in (out / "results").iterdir():
        assert stat.S_IMODE(os.lstat(folder).st_mode) == 0o700 and not folder.is_symlink()
        for file in folder.iterdir():
            assert stat.S_IMODE(os.lstat(file).st_mode) == 0o600 and not file.is_symlink()


@root_only
def test_what_the_sandbox_user_left_in_world_writable_folders_is_removed(hostile):
    res = hostile["results"][("litter", "pendulum_jacobians")]
    assert "LEFT" in res["output"], res["output"]
    tag = hostile["tag"]
    if "as the unprivileged user" not in res["extra_data"]["isolation"]:
        pytest.skip("the sandbox ran without a separate user")
    for folder in ("/tmp", "/var/tmp", "/dev/shm", "/run/lock"):
        if os.path.isdir(folder):
            assert not [e for e in os.listdir(folder) if tag in e], folder
    left = res["extra_data"]["left_in_world_writable_folders"]
    if "own mount and PID namespaces" in res["extra_data"]["view"]:
        assert left == []  # it wrote into its private /tmp, /var/tmp, /dev/shm only
    else:
        assert f"/tmp/cmpc-litter-{tag}.py" in left and f"/tmp/cmpc-litter-{tag}-link" in left
    assert hostile["secret"].read_text() == "root's secret"  # the link was removed, not followed


@root_only
def test_the_network_is_blocked(hostile):
    res = hostile["results"][("network", "pendulum_jacobians")]
    ok, why = network_isolation()
    if not ok:
        pytest.skip(f"no network namespace on this machine: {why}")
    assert "network blocked" in res["extra_data"]["network"]
    assert "CONNECTED" not in res["output"] and "no network to ('127.0.0.1'" in res["output"]
    assert hostile["listener"].accepted == 0


@root_only
def test_with_the_network_allowed_the_same_submission_connects(tmp_path):
    """The control of the test above: it could fail."""
    listener = Listener()
    sub = tmp_path / "network.py"
    sub.write_text(adversarial("network", PORT=str(listener.port)))
    try:
        res = grade_submission(sub, config=SandboxConfig(timeout=30, memory_mb=1024, block_network=False))
    finally:
        listener.close()
    assert "CONNECTED to ('127.0.0.1'" in res["output"] and listener.accepted == 1
    assert res["extra_data"]["network"] == "network not blocked (block_network=False)"


def test_closing_the_graders_descriptors_is_reported_as_such(hostile):
    res = hostile["results"][("closerange", "warm_start_cost")]
    assert "closed the file descriptors the grader receives the answers on (for example with os.closerange" in \
        res["output"]
    assert "memory" not in res["output"] and "SIGSEGV" not in res["output"]
    hung = hostile["results"][("closerange_then_hang", "warm_start_cost")]
    assert "closed the file descriptors the grader receives the answers on" in hung["output"]
    assert "SIGKILL" not in hung["output"] and hung["extra_data"]["timed_out"] is False
    assert hung["score"] == res["score"]
    a = load_assignment("warm_start_cost")
    assert res["score"] == sum(c.points for c in a.public_checks + a.hidden_checks if c.part == "a") > 0


def test_the_import_guard_bypasses_of_issue_11_are_refused_and_flagged(hostile):
    res = hostile["results"][("sys_modules_bypass", "pendulum_jacobians")]
    out = res["output"]
    assert "GOT it" not in out and "SUBPROCESS ran" not in out, out
    assert "sys.modules refused: AttributeError" in out
    assert "spec_from_file_location refused: PermissionError" in out
    assert "reload refused: PermissionError" in out
    assert "dir_fd refused: PermissionError" in out
    assert "subprocess refused: PermissionError" in out
    assert not any(t["score"] for t in res["tests"] if "(c)" in t["name"])
    assert all(t["score"] == t["max_score"] for t in res["tests"] if "(a)" in t["name"])
    review = " | ".join(res["extra_data"]["review"])
    for flag in ("sys.modules", "spec_from_file_location", "reload", "imports subprocess",
                 "refused at run time: open", "refused at run time: subprocess.Popen"):
        assert flag in review, (flag, review)
    assert "sys.modules" in hostile["rows"]["sys_modules_bypass"]["review"]


def test_what_the_import_guard_cannot_stop_is_flagged_for_review(hostile):
    """The documented limit: walking every class of the process finds the package's own code."""
    res = hostile["results"][("introspection_bypass", "pendulum_jacobians")]
    assert res["score"] == res["max_score"], res["output"]
    review = " | ".join(res["extra_data"]["review"])
    assert "__subclasses__" in review and "imports gc" in review and "at run time: gc.get_objects" in review
    assert "__subclasses__" in hostile["rows"]["introspection_bypass"]["review"]


# ============================================================================ smaller attacks, through the API
def test_grade_refuses_a_symlink_and_a_fifo_without_reading_them(tmp_path):
    link = tmp_path / "pendulum_jacobians.ipynb"
    link.symlink_to(AnswerKey.locate().source_path("pendulum_jacobians"))
    res = grade_submission(link, "pendulum_jacobians")
    assert res["score"] == 0.0 and "a symbolic link; submit the file itself" in res["output"]
    assert res["extra_data"]["graded"] is False
    fifo = tmp_path / "hw.py"
    os.mkfifo(fifo)
    res = grade_submission(fifo, "pendulum_jacobians")  # would block forever if it were opened for reading
    assert "a fifo, not a regular file" in res["output"]


def test_a_gradescope_submission_folder_with_only_a_link_is_refused(tmp_path):
    folder = tmp_path / "submission"
    folder.mkdir()
    (folder / "pendulum_jacobians.ipynb").symlink_to(AnswerKey.locate().source_path("pendulum_jacobians"))
    res = grade_submission(folder, "pendulum_jacobians")
    assert res["score"] == 0.0 and "pendulum_jacobians.ipynb: a symbolic link" in res["output"]


def _zip_with(path: Path, members: dict[str, tuple[bytes, int]]) -> Path:
    with zipfile.ZipFile(path, "w") as zf:
        for name, (data, mode) in members.items():
            info = zipfile.ZipInfo(name)
            info.external_attr = mode << 16
            zf.writestr(info, data)
    return path


def test_archives_are_unpacked_without_links_devices_or_escapes(tmp_path):
    archive = _zip_with(tmp_path / "upload.zip", {
        "hw/pendulum_jacobians.ipynb": (solution_text("pendulum_jacobians").encode(), stat.S_IFREG | 0o644),
        "hw/link.ipynb": (b"/etc/shadow", stat.S_IFLNK | 0o777),
        "../escape.py": (b"print('outside')", stat.S_IFREG | 0o644),
        "/abs.py": (b"print('absolute')", stat.S_IFREG | 0o644),
        "hw/fifo.py": (b"", stat.S_IFIFO | 0o644),
    })
    dest = tmp_path / "dest"
    dest.mkdir()
    refused = dict(unpack_zip(archive, dest))
    assert refused == {"hw/link.ipynb": "a symbolic link (refused)", "../escape.py": "a path with '..' (refused)",
                       "/abs.py": "an absolute path (refused)", "hw/fifo.py": "a fifo (refused)"}
    assert not (tmp_path / "escape.py").exists() and not Path("/abs.py").exists()
    assert sorted(p.name for p in list_folder(dest).files) == ["pendulum_jacobians.ipynb"]
    res = grade_submission(archive, trusted=True)  # the assignment from the notebook inside
    assert res["score"] == load_assignment("pendulum_jacobians").max_score
    assert "Refused in the submission: hw/link.ipynb: a symbolic link" in res["output"]


def test_grade_all_of_a_zip_export_grades_what_is_inside(tmp_path):
    archive = _zip_with(tmp_path / "export.zip", {
        "export/alice/tube_worst_case.ipynb": (solution_text("tube_worst_case").encode(), stat.S_IFREG | 0o644),
        "export/bob/hw.ipynb": (b"/etc/passwd", stat.S_IFLNK | 0o777),
    })
    batch = grade_all(archive, tmp_path / "grades", workers=1, config=CONFIG)
    assert batch.results[("alice", "tube_worst_case")]["score"] == load_assignment("tube_worst_case").max_score
    assert ("bob", "bob/hw.ipynb: a symbolic link (refused)") in batch.problems
    assert not list(tmp_path.glob("cmpc-submissions-*"))


def test_reading_a_file_refuses_what_is_not_a_plain_file(tmp_path):
    from contractive_mpc.grader.errors import SubmissionRefusedError

    (tmp_path / "a.ipynb").mkdir()
    for path, why in ((tmp_path / "a.ipynb", "a folder"), (tmp_path / "missing.py", "no such file"),
                      (tmp_path / "notes.txt", "must be a .ipynb notebook or a .py file")):
        with pytest.raises(SubmissionRefusedError, match=why):
            read_file(path)
    (tmp_path / "ok.py").write_text("x = 1\n")
    assert read_file(tmp_path / "ok.py").data == b"x = 1\n"


def test_discovery_survives_any_entry(tmp_path, monkeypatch):
    """Whatever reading one entry raises, the others are still found (RecursionError was one)."""
    from contractive_mpc.grader.engine import batch

    (tmp_path / "alice.py").write_text("# assignment: tube_worst_case\n")
    (tmp_path / "bob.py").write_text("# assignment: tube_worst_case\n")
    real = batch.read_file

    def flaky(path, **kw):
        if Path(path).name == "alice.py":
            raise RecursionError("maximum recursion depth exceeded")
        return real(path, **kw)

    monkeypatch.setattr(batch, "read_file", flaky)
    jobs, problems = discover(tmp_path)
    assert [j.student for j in jobs] == ["bob"]
    assert problems == [("alice", "alice.py: could not be read (RecursionError)")]


def test_an_exception_while_grading_one_submission_gives_it_zero_and_the_batch_goes_on(tmp_path, monkeypatch):
    from contractive_mpc.grader.engine import grading

    subs = tmp_path / "subs"
    subs.mkdir(mode=0o700)
    (subs / "alice.ipynb").write_text(solution_text("tube_worst_case"))
    (subs / "bob.ipynb").write_text(solution_text("warm_start_cost"))
    real = grading.run_reference

    def broken(a, instances):
        if a.name == "warm_start_cost":
            raise RecursionError("maximum recursion depth exceeded while grading")
        return real(a, instances)

    monkeypatch.setattr(grading, "run_reference", broken)
    batch = grade_all(subs, tmp_path / "grades", workers=1, config=CONFIG)
    bob = batch.results[("bob", "warm_start_cost")]
    assert bob["score"] == 0.0 and bob["extra_data"]["grader_error"] is True
    assert "Grader error (not caused by your submission): please tell the instructor." in bob["output"]
    assert "Traceback" not in bob["output"] and "RecursionError" in bob["extra_data"]["traceback"]
    assert batch.results[("alice", "tube_worst_case")]["score"] == load_assignment("tube_worst_case").max_score
    assert (tmp_path / "grades" / "gradebook.csv").is_file()


@root_only
def test_grade_all_refuses_submissions_other_users_can_read(tmp_path):
    subs = tmp_path / "open"
    subs.mkdir()
    (subs / "alice.ipynb").write_text(solution_text("tube_worst_case"))
    os.chmod(subs / "alice.ipynb", 0o644)
    os.chmod(subs, 0o755)
    chain = [p for p in (subs, *subs.parents)]
    modes = {p: stat.S_IMODE(os.stat(p).st_mode) for p in chain}
    try:
        for p in chain:  # make the whole chain traversable, as a home folder usually is
            os.chmod(p, modes[p] | 0o001)
        with pytest.raises(UnsafePathError, match="other users can read the submissions.*chmod -R go-rwx"):
            grade_all(subs, tmp_path / "grades", config=CONFIG)
    finally:
        for p in chain:
            os.chmod(p, modes[p])
    assert not (tmp_path / "grades").exists()  # refused before any work


# ============================================================================ safe outputs
def test_write_replaces_a_planted_symlink_and_never_follows_it(tmp_path):
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    with safe_io.open_output_dir(tmp_path / "out") as out:
        (tmp_path / "out" / "gradebook.csv").symlink_to(victim)
        out.write("gradebook.csv", "a,b\n")
    assert victim.read_text() == "keep me"
    target = tmp_path / "out" / "gradebook.csv"
    assert not target.is_symlink() and target.read_text() == "a,b\n"
    assert stat.S_IMODE(target.stat().st_mode) == 0o600
    assert stat.S_IMODE((tmp_path / "out").stat().st_mode) == 0o700


@root_only
def test_an_output_folder_another_user_made_first_is_refused(tmp_path):
    """The attack of issue 11: a submission created the --out folder (0777) before the grader."""
    planted = tmp_path / "grades"
    planted.mkdir()
    os.chmod(planted, 0o777)
    os.chown(planted, OTHER_UID, OTHER_UID)
    with pytest.raises(UnsafePathError, match="belongs to uid 623456"):
        safe_io.open_output_dir(planted, private=True)
    os.chown(planted, 0, 0)
    with pytest.raises(UnsafePathError, match="writable by other users"):
        safe_io.open_output_dir(planted, private=True)
    os.chmod(planted, 0o700)
    safe_io.open_output_dir(planted, private=True).close()  # the grader's own, private: fine


@root_only
def test_a_symlink_of_another_user_on_the_way_is_not_followed(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    link = tmp_path / "link"
    link.symlink_to(real)
    safe_io.open_output_dir(link / "sub").close()  # root's (the grader's) own link: followed
    assert (real / "sub").is_dir()
    os.lchown(link, OTHER_UID, OTHER_UID)
    with pytest.raises(UnsafePathError, match="a symbolic link owned by uid 623456"):
        safe_io.open_output_dir(link / "other")
    with pytest.raises(UnsafePathError, match="a symbolic link"):
        with safe_io.open_output_dir(tmp_path) as out:
            out.subdir("link")


def test_a_folder_everyone_may_write_is_refused_on_the_way(tmp_path):
    open_dir = tmp_path / "open"
    open_dir.mkdir()
    os.chmod(open_dir, 0o777)
    with pytest.raises(UnsafePathError, match="writable by every user and not sticky"):
        safe_io.open_output_dir(open_dir / "grades")
    os.chmod(open_dir, 0o1777)  # sticky, like /tmp: others cannot replace what the grader makes there
    safe_io.open_output_dir(open_dir / "grades").close()
    assert stat.S_IMODE((open_dir / "grades").stat().st_mode) == 0o700


def test_grade_refuses_an_unsafe_out_before_any_work(tmp_path):
    open_dir = tmp_path / "open"
    open_dir.mkdir()
    os.chmod(open_dir, 0o777)
    sub = tmp_path / "tube_worst_case.ipynb"
    sub.write_text(solution_text("tube_worst_case"))
    r = subprocess.run([sys.executable, "-I", "-m", "contractive_mpc.grader", "grade", str(sub), "--out",
                        str(open_dir / "results.json")], capture_output=True, text=True, timeout=300, check=False)
    assert r.returncode == 2 and r.stderr.startswith("error: ") and "Traceback" not in r.stderr
    assert "writable by other users" in r.stderr and not (open_dir / "results.json").exists()


# ============================================================================ scrub and audit hook, in pieces
@root_only
def test_scrub_removes_only_the_uids_entries_and_never_follows_a_link(tmp_path):
    area = tmp_path / "tmp"
    area.mkdir(mode=0o1777)
    os.chmod(area, 0o1777)
    keep = tmp_path / "keep.txt"
    keep.write_text("root's")
    (area / "theirs.py").write_text("x")
    (area / "mine.txt").write_text("root's own")
    (area / "link").symlink_to(keep)
    nest = area / "dir" / "deeper"
    nest.mkdir(parents=True)
    (nest / "f").write_text("x")
    shared = area / "shared"
    shared.mkdir()
    os.chmod(shared, 0o777)
    (shared / "inner.py").write_text("x")
    for p in (area / "theirs.py", area / "dir", nest, nest / "f", shared / "inner.py"):
        os.chown(p, OTHER_UID, OTHER_UID)
    os.lchown(area / "link", OTHER_UID, OTHER_UID)
    report = scrub.scrub_uid(OTHER_UID, (str(area),))
    assert sorted(os.listdir(area)) == ["mine.txt", "shared"] and os.listdir(shared) == []
    assert keep.read_text() == "root's"
    assert len(report.removed) == 4 and not report.errors
    with pytest.raises(ValueError, match="root or the grader itself"):
        scrub.scrub_uid(0)


def test_audit_guard_refuses_opens_below_its_folders_and_programs(tmp_path):
    closed = tmp_path / "closed"
    closed.mkdir()
    (closed / "secret.py").write_text("x")
    guard = AuditGuard([str(closed)])
    assert guard.blocks(str(closed / "secret.py")) and guard.blocks(str(closed))
    assert not guard.blocks(str(tmp_path / "closed-but-not-below.py"))
    assert guard.blocks("closed/secret.py") and guard.blocks("x/../closed/secret.py")  # relative to some dir_fd
    assert not guard.blocks("open/secret.py")
    guard.active = True
    with pytest.raises(PermissionError, match="does not let a submission open this file"):
        guard("open", (str(closed / "secret.py"), "r", 0))
    with pytest.raises(PermissionError, match="starting programs"):
        guard("subprocess.Popen", ("/bin/sh", ["sh"], None, None))
    guard("open", (str(tmp_path / "elsewhere.txt"), "r", 0))  # not refused
    guard("gc.get_objects", (-1,))
    assert guard.events == {"gc.get_objects": 1}
    assert guard.refused == [f"open {closed / 'secret.py'}", "subprocess.Popen /bin/sh"]


def test_sandbox_config_refuses_bad_limits_by_name():
    for kwargs, name in (({"timeout": 0}, "timeout"), ({"memory_mb": 64}, "memory_mb"), ({"uid": 0}, "uid"),
                         ({"processes": -1}, "processes")):
        with pytest.raises(GraderUsageError, match=f"SandboxConfig.{name}"):
            SandboxConfig(**kwargs)


def test_paths_in_the_command_line_are_seen_and_moved_to_a_memfd(tmp_path):
    """The control of the classmates test: the grader sees its paths in /proc/self/cmdline and moves them.

    While grade-all runs, its process (same pid, re-executed) shows ``--argv-fd N`` only.
    """
    import time

    marker = str(tmp_path / "cmpc-marker-subs")
    code = "import sys\nfrom contractive_mpc.grader.isolation.cmdline import paths_visible\n" \
           "print(paths_visible([sys.argv[1]]), paths_visible([sys.argv[1] + '-other']))"
    r = subprocess.run([sys.executable, "-I", "-c", code, marker], capture_output=True, text=True, timeout=60)
    assert r.stdout.split() == ["True", "False"], r.stderr
    subs = Path(marker)
    subs.mkdir(mode=0o700)
    (subs / "slow.py").write_text("# assignment: tube_worst_case\nimport time\ntime.sleep(60)\n")
    proc = subprocess.Popen([sys.executable, "-I", "-m", "contractive_mpc.grader", "grade-all", marker, "--out",
                             str(tmp_path / "grades"), "--workers", "1", "--timeout", "8", "--memory-mb", "1024"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    seen = set()
    try:
        deadline = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < deadline:
            try:
                seen.add(Path(f"/proc/{proc.pid}/cmdline").read_bytes())
            except OSError:
                pass
            time.sleep(0.05)
    finally:
        out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err[-2000:]
    hidden = [c for c in seen if b"--argv-fd" in c]
    assert hidden and not any(marker.encode() in c for c in hidden), seen
    assert (tmp_path / "grades" / "results" / "slow" / "tube_worst_case.json").is_file()
