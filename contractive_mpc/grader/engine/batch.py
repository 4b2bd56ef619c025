"""Grade a folder (or a ``.zip``) of submissions in parallel and write a gradebook.

Layout of ``DIR``: each entry is one student, either a single file (``alice.ipynb``) or a
folder of files (``alice/pendulum_jacobians.ipynb``, ``alice/tube_worst_case.py``). A
``.zip`` archive (Gradescope's "Export Submissions", or a folder zipped) is unpacked by
the grader into a private folder first (:func:`contractive_mpc.grader.engine.intake.unpack_zip`);
when the archive holds a single folder, that folder is ``DIR``. The assignment of a file is
``--assignment`` when given, else the ``contractive_mpc.assignment`` field of a notebook's
metadata (the built notebooks carry it), else a line ``# assignment: NAME`` near the top of
a ``.py`` file, else an exercise name contained in the file name.

Before any submission runs:

* entries that are symbolic links or not regular files are refused (reported in the
  gradebook's ``notes``), and so is any entry whose reading fails, whatever the reason (a
  notebook nested thousands of levels deep included): the batch goes on;
* as root, with the sandbox dropping privileges, the grader refuses to start when other
  users can read the submissions (:func:`exposed_submissions`): every submission runs as
  another user, who could otherwise read its classmates' files;
* the output folder is opened safely (:mod:`contractive_mpc.grader.isolation.safe_io`): created with
  mode ``0700`` when missing, refused when it exists and someone else owns it or may write it.

Output in ``OUT``: ``results/<student>/<assignment>.json`` (Gradescope's format, one per
submission, folders ``0700``, files ``0600``) and ``gradebook.csv`` with the columns
``submission, score, max_score``, one column per exercise, ``notes`` and ``review`` (flags
for the instructor, :mod:`contractive_mpc.grader.instructor.review`); for a Gradescope export,
``name`` and ``email`` after ``submission``, from its ``submission_metadata.yml``
(:mod:`~contractive_mpc.grader.engine.roster`).

Parallelism: local cores by default (a process pool; each worker starts one sandbox at a
time), or an existing Dask cluster given by its scheduler address (``dask.distributed``
must be installed where the grader and the workers run; the workers need the package and
the answer key at the same path, and should run as root for the sandbox to drop
privileges). Either way the results come back to this process, which writes every file.
"""

from __future__ import annotations

import csv
import io
import multiprocessing
import os
import re
import shutil
import stat
import sys
import tempfile
import threading
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import GraderUsageError, SubmissionRefusedError, UnsafePathError
from ..instructor.key import AnswerKey
from ..isolation.safe_io import open_output_dir
from ..isolation.sandbox import SandboxConfig, plan
from .assignment import check_name, exercise_names
from .grading import DEFAULT_HIDDEN_VISIBILITY, grade_submission
from .intake import SUFFIXES, assignment_of, list_folder, read_file, unpack_zip
from .results import failure_results, write_results
from .roster import read_roster


@dataclass(frozen=True)
class Job:
    """One submission to grade: who, which file, which exercise."""

    student: str
    path: str
    assignment: str


@dataclass
class BatchResult:
    """What :func:`grade_all` did.

    Attributes
    ----------
    gradebook : pathlib.Path
        The CSV file.
    results : dict
        ``results[(student, assignment)]``: the results object of each job.
    files : dict
        ``files[(student, assignment)]``: where it was written.
    problems : list of (str, str)
        Entries that could not be graded (student, why).
    roster : dict
        ``roster[student]``: the submitters of a Gradescope export's folder
        (:func:`~contractive_mpc.grader.engine.roster.read_roster`); empty otherwise.
    """

    gradebook: Path
    results: dict = field(default_factory=dict)
    files: dict = field(default_factory=dict)
    problems: list = field(default_factory=list)
    roster: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """No discovery problem and no grader error."""
        return not self.problems and not any(r.get("extra_data", {}).get("grader_error") for r in self.results.values())


def _entry_files(entry: Path) -> tuple[str, list[Path], list[tuple[str, str]]]:
    """Student name, gradable files and refused entries of one entry of the submissions folder."""
    st = os.lstat(entry)
    if stat.S_ISLNK(st.st_mode):
        return entry.stem if entry.suffix in SUFFIXES else entry.name, [], [
            (entry.name, "a symbolic link (refused: submit the file itself)")]
    if stat.S_ISDIR(st.st_mode):
        listing = list_folder(entry)
        refused = [(f"{entry.name}/{p}", why) for p, why in listing.refused]
        if not listing.files and not refused:
            refused.append((entry.name, "no .ipynb or .py file"))
        return entry.name, listing.files, refused
    if entry.suffix in SUFFIXES:
        if not stat.S_ISREG(st.st_mode):
            return entry.stem, [], [(entry.name, "not a regular file")]
        return entry.stem, [entry], []
    return "", [], []


def discover(directory: str | os.PathLike, assignment: str | None = None) -> tuple[list[Job], list[tuple[str, str]]]:
    """The jobs in a folder of submissions, and the entries that cannot be graded.

    Parameters
    ----------
    directory : path-like
        One file or one folder per student.
    assignment : str, optional
        The exercise of every file; inferred per file when omitted.

    Returns
    -------
    jobs : list of Job
    problems : list of (str, str)
        ``(student, why)``; any failure while looking at one entry ends up here.
    """
    names = exercise_names()
    jobs, problems, seen = [], [], set()
    for entry in sorted(Path(directory).iterdir()):
        if entry.name.startswith((".", "_")):
            continue
        try:
            student, files, refused = _entry_files(entry)
        except OSError as exc:
            problems.append((entry.name, f"cannot be read ({exc.strerror})"))
            continue
        problems += [(student, f"{path}: {why}") for path, why in refused]
        for f in files:
            try:
                name = assignment or assignment_of(read_file(f), names)
            except SubmissionRefusedError as exc:
                problems.append((student, str(exc)))
                continue
            except Exception as exc:  # whatever a file does to the reader, the batch goes on
                problems.append((student, f"{f.name}: could not be read ({type(exc).__name__})"))
                continue
            if name is None:
                problems.append((student, f"cannot tell which assignment {f.name} answers (use --assignment)"))
            elif (student, name) in seen:
                problems.append((student, f"a second submission for {name} ({f.name}) was ignored"))
            else:
                seen.add((student, name))
                jobs.append(Job(student, str(f), name))
    return jobs, problems


def exposed_submissions(paths: Iterable[str | os.PathLike], limit: int = 3) -> list[str]:
    """Submission files that another (unprivileged) user could read, as ``"path (mode)"``.

    A file is exposed when every folder from ``/`` down to it lets others through (``o+x``)
    and the file lets others read it (``o+r``).
    """
    out = []
    for path in paths:
        p = Path(os.path.abspath(path))
        try:
            st = os.stat(p)
            if not st.st_mode & 0o004:
                continue
            if all(os.stat(q).st_mode & 0o001 for q in p.parents):
                out.append(f"{p} (mode {stat.S_IMODE(st.st_mode):04o})")
        except OSError:
            continue
        if len(out) >= limit:
            break
    return out


def grade_job(job: Job, config: SandboxConfig | None = None, hidden_visibility: str = DEFAULT_HIDDEN_VISIBILITY,
              key: str | None = None) -> dict:
    """Grade one job (runs in a worker process or on a Dask worker); never raises."""
    try:
        return grade_submission(job.path, job.assignment, key=key, config=config, hidden_visibility=hidden_visibility)
    except Exception as exc:  # grade_submission does not raise for a submission; this is the last line of defence
        return _error_results(job, exc)


def _safe(part: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]", "_", part).lstrip(".") or "_"


def _will_drop(config: SandboxConfig | None) -> bool:
    is_root = hasattr(os, "geteuid") and os.geteuid() == 0
    return is_root and (config is None or config.drop_privileges is not False)


def grade_all(directory: str | os.PathLike | None = None, out_dir: str | os.PathLike = "grades", *,
              jobs: Iterable[Job] | None = None, assignment: str | None = None, workers: int | None = None,
              scheduler: str | None = None, config: SandboxConfig | None = None,
              hidden_visibility: str = DEFAULT_HIDDEN_VISIBILITY, key: str | os.PathLike | AnswerKey | None = None,
              progress: Callable[[Job, dict], None] | None = None) -> BatchResult:
    """Grade many submissions in parallel; write one results file each and a gradebook.

    Parameters
    ----------
    directory : path-like, optional
        Folder (or ``.zip``) of submissions (see :func:`discover`); or give ``jobs``.
    out_dir : path-like, optional
        Where ``gradebook.csv`` and ``results/`` go.
    jobs : iterable of Job, optional
        Explicit jobs instead of a folder.
    assignment : str, optional
        The exercise of every file of ``directory``.
    workers : int, optional
        Local worker processes; the number of cores by default. 1 grades in this process.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``); local cores when omitted.
    config : SandboxConfig, optional
        Limits of each sandbox.
    hidden_visibility : str, optional
        Visibility of the hidden checks.
    key : path-like or AnswerKey, optional
        The answer key; located when omitted.
    progress : callable, optional
        Called as ``progress(job, results)`` when a job finishes.

    Returns
    -------
    BatchResult

    Raises
    ------
    GraderUsageError
        For a bad argument (no directory nor jobs, ``workers < 1``, unknown assignment).
    UnsafePathError
        If the output folder is unsafe, or other users can read the submissions (as root).
    contractive_mpc.grader.errors.AnswerKeyError
        If there is no answer key.
    contractive_mpc.grader.errors.SandboxUnavailableError
        If the submissions would have to run as root (the message says what to do).
    """
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise GraderUsageError(f"workers: expected a positive number of processes, got {workers!r}")
    if assignment is not None:
        check_name(assignment)
    key_root = str(AnswerKey.locate(key).root)
    staging = None
    problems: list[tuple[str, str]] = []
    roster: dict = {}
    try:
        if jobs is None:
            if directory is None:
                raise GraderUsageError("grade_all: give a directory (or a .zip) of submissions, or jobs")
            directory = Path(directory)
            if directory.suffix == ".zip" and not directory.is_dir():
                staging = tempfile.mkdtemp(prefix="cmpc-submissions-")  # 0700: only the grader reads it
                try:
                    refused = unpack_zip(directory, staging)
                except SubmissionRefusedError as exc:
                    raise GraderUsageError(f"DIR: {exc}") from None
                directory = _only_folder(Path(staging))
                top = "" if directory == Path(staging) else directory.name + "/"
                for name, why in refused:  # named as the entries of the folder that is graded
                    rel = name[len(top):] if top and name.startswith(top) else name
                    problems.append((rel.split("/")[0], f"{rel}: {why}"))
            elif not directory.is_dir():
                raise GraderUsageError(f"DIR: expected a folder or a .zip of submissions, got {directory}")
            found, more = discover(directory, assignment)
            jobs, problems = found, problems + more
            roster = read_roster(directory)
        jobs = list(jobs)
        if _will_drop(config):
            exposed = exposed_submissions(j.path for j in jobs)
            if exposed:
                raise UnsafePathError(
                    "other users can read the submissions (" + "; ".join(exposed) + "). Each submission runs as "
                    "another user and could read its classmates'. Make them private first, e.g. "
                    f"chmod -R go-rwx {Path(jobs[0].path).parent}, and start again.")
        if jobs:  # before any work: refused here rather than each submission run as root (or failed)
            plan(config, (key_root,))
        out = open_output_dir(out_dir, private=True)
        try:
            return _grade_jobs(jobs, problems, out, workers, scheduler, config, hidden_visibility, key_root, progress,
                               roster)
        finally:
            out.close()
    finally:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)


def _only_folder(root: Path) -> Path:
    entries = [e for e in root.iterdir() if not e.name.startswith((".", "_"))]
    if len(entries) == 1 and entries[0].is_dir() and not entries[0].is_symlink():
        return entries[0]
    return root


def _grade_jobs(jobs: list[Job], problems, out, workers, scheduler, config, hidden_visibility, key_root,
                progress, roster=None) -> BatchResult:
    batch = BatchResult(out.path / "gradebook.csv", problems=list(problems), roster=dict(roster or {}))
    results_dir = out.subdir("results")
    folders: dict[str, object] = {}
    used: dict[str, str] = {}
    try:
        def folder_of(student: str):
            if student not in folders:
                name = _safe(student)
                while name in used and used[name] != student:  # two students, one safe name
                    name += "_"
                used[name] = student
                folders[student] = results_dir.subdir(name)
            return folders[student]

        for job, results in _run(jobs, workers, scheduler, config, hidden_visibility, key_root):
            key = (job.student, job.assignment)
            batch.results[key] = results
            try:
                batch.files[key] = write_results(results, f"{job.assignment}.json", folder=folder_of(job.student))
            except (OSError, UnsafePathError) as exc:
                batch.problems.append((job.student, f"results of {job.assignment} not written: {exc}"))
            if progress is not None:
                progress(job, results)
        out.write("gradebook.csv", gradebook_text(batch, jobs))
    finally:
        for f in folders.values():
            f.close()
        results_dir.close()
    return batch


def _run(jobs: list[Job], workers, scheduler, config, hidden_visibility, key_root):
    if not jobs:
        return
    if scheduler:
        yield from _run_dask(jobs, scheduler, config, hidden_visibility, key_root)
        return
    workers = min(workers or os.cpu_count() or 1, len(jobs))
    if workers <= 1:
        for job in jobs:
            yield job, grade_job(job, config, hidden_visibility, key_root)
        return
    # fork when it is safe (one thread): the workers inherit the loaded modules and caches;
    # spawn otherwise.
    method = "fork" if "fork" in multiprocessing.get_all_start_methods() and threading.active_count() == 1 \
        else "spawn"
    ctx = multiprocessing.get_context(method)
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = {pool.submit(grade_job, job, config, hidden_visibility, key_root): job for job in jobs}
        for fut in as_completed(futures):
            yield futures[fut], _result_of(fut, futures[fut])


def _result_of(fut, job: Job) -> dict:
    try:
        return fut.result()
    except Exception as exc:  # a worker that died, a result that could not be sent back
        return _error_results(job, exc)


def _error_results(job: Job, exc: BaseException) -> dict:
    return failure_results(f"Grader error while grading {job.student}/{job.assignment}: "
                           f"{type(exc).__name__}: {exc}", extra_data={"assignment": job.assignment,
                                                                       "grader_error": True, "graded": False})


def _run_dask(jobs: list[Job], scheduler: str, config, hidden_visibility, key_root):
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise GraderUsageError("--scheduler needs dask.distributed: pip install 'dask[distributed]'") from exc
    with Client(scheduler, timeout="30s") as client:
        futures = {}
        for i, job in enumerate(jobs):
            fut = client.submit(grade_job, job, config, hidden_visibility, key_root, pure=False,
                                key=f"grade-{i}-{_safe(job.student)}-{job.assignment}")
            futures[fut.key] = (fut, job)
        for fut in dask_completed([f for f, _ in futures.values()]):
            job = futures[fut.key][1]
            yield job, _result_of(fut, job)


def _cell(text: str) -> str:
    """A CSV cell that a spreadsheet will not run as a formula (names come from students' files)."""
    return "'" + text if text[:1] in ("=", "+", "-", "@", "\t", "\r") else text


def gradebook_text(batch: BatchResult, jobs: list[Job]) -> str:
    """The gradebook: one row per student, one column per exercise graded, notes and review flags.

    With a roster (a Gradescope export), the columns ``name`` and ``email`` follow
    ``submission``: the submitters of each folder (``"; "`` between the members of a group).
    """
    names = [n for n in exercise_names() if any(j.assignment == n for j in jobs)]
    names += sorted({j.assignment for j in jobs} - set(names))
    max_of = {}
    for (_, name), res in batch.results.items():
        if not res.get("extra_data", {}).get("grader_error"):
            max_of[name] = max(max_of.get(name, 0.0), float(res.get("max_score", 0.0)))
    students = sorted({j.student for j in jobs} | {s for s, _ in batch.problems})
    buf = io.StringIO()
    w = csv.writer(buf)
    who = ["name", "email"] if batch.roster else []
    w.writerow(["submission", *who, "score", "max_score", *names, "notes", "review"])
    for student in students:
        row, total, notes, review = [], 0.0, [], []
        for name in names:
            res = batch.results.get((student, name))
            if res is None:
                row.append("")
                continue
            row.append(f"{res['score']:g}")
            total += float(res["score"])
            extra = res.get("extra_data", {})
            if extra.get("grader_error"):
                notes.append(f"{name}: grader error")
            elif extra.get("refused"):
                notes.append(f"{name}: {extra['refused']}")
            elif extra.get("timed_out"):
                notes.append(f"{name}: time limit")
            review += [f"{name}: {flag}" for flag in extra.get("review", [])[:5]]
        notes += [why for s, why in batch.problems if s == student]
        people = batch.roster.get(student, ())
        whom = [_cell("; ".join(p.name for p in people)), _cell("; ".join(p.email for p in people))] if who else []
        w.writerow([_cell(student), *whom, f"{total:g}", f"{sum(max_of.get(n, 0.0) for n in names):g}", *row,
                    _cell("; ".join(notes)), _cell("; ".join(review))])
    return buf.getvalue()


def print_progress(job: Job, results: dict) -> None:
    """A progress line on stderr."""
    print(f"graded {job.student}/{job.assignment}: {results['score']:g} / {results['max_score']:g} "
          f"({results.get('execution_time', 0):.1f} s)", file=sys.stderr, flush=True)
