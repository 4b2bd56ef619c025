"""Grade one submission: read it, draw instances, run the sandbox, compare with the reference, report.

Flow of :func:`grade_submission`:

1. the submission is read once (:mod:`~contractive_mpc.grader.engine.intake`: no symbolic link, a
   regular file; a folder or a ``.zip`` yields its one notebook), its exercise is inferred
   from the notebook's metadata and checked against the one asked for (a mismatch scores 0
   with a message that says which notebook it is), its code cells are parsed here;
2. the public instances (stored in the handouts, the ones students see) and the hidden
   ones, drawn from the exercise's grader-side seed (in the answer key) and the SHA-256 of
   the submission: the same file always gets the same instances, and no instance can be
   known before the file is written;
3. the reference answers, computed in this process by the reference solution (the code
   cells of the key's source with the solutions kept) through the same driver;
4. the submission's answers, computed in the sandbox and sent back as plain data;
5. every check compares the two in this process; the results follow Gradescope's format and
   are returned (and written by :func:`grade_to_file`) whatever happened in the sandbox.
   Anything that goes wrong while grading one submission gives it 0 with a message; it is
   never a traceback, and a batch goes on.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import os
import signal
import stat
import tempfile
import time
import traceback
from pathlib import Path

from ..errors import GraderUsageError, SandboxUnavailableError, SubmissionRefusedError, UnsafePathError
from ..homework.checks import VISIBILITIES, counted
from ..homework.public import collect_answers, make_cases, run_checks
from ..instructor.key import AnswerKey
from ..instructor.review import runtime_flags, scan_cells
from ..isolation.launcher import LAUNCH_FAILED
from ..isolation.safe_io import open_output_dir
from ..isolation.sandbox import SandboxConfig, SandboxRun, run_in_sandbox
from .assignment import Assignment, check_name, exercise_names, load_assignment, reference_namespace, run_reference
from .harness import CHANNEL_LOST, FATAL
from .intake import (
    MAX_SUBMISSION_BYTES,
    Submission,
    code_cells,
    declared_assignment,
    pick_file,
    read_file,
    unpack_zip,
)
from .results import failure_results, make_results, test_entry, write_results

__all__ = ["MAX_SUBMISSION_BYTES", "Assignment", "grade_submission", "grade_to_file", "hidden_instances",
           "load_assignment", "public_instances", "reference_namespace", "run_reference"]

#: The program the sandbox runs on a submission.
HARNESS = Path(__file__).resolve().parent / "harness.py"

#: Each code cell and each call of a student's function gets this fraction of the wall-time
#: limit (60 s by default: 12 s a cell, 6 s a call; at least 1 s): one that hangs is stopped
#: there and costs only its own checks, and the others still fit in the time left.
CELL_FRACTION, CALL_FRACTION = 0.2, 0.1

#: Visibility of the hidden checks in results.json unless told otherwise.
DEFAULT_HIDDEN_VISIBILITY = "after_due_date"

#: What students see of a result before the due date (``--before-due``):
#: ``"public"``: the public checks, their points and the output about them; the hidden checks,
#: their subtotal and so the total stay withheld until the hidden tests become visible
#: (``hidden_visibility``, which must then not be ``"visible"``);
#: ``"nothing"``: the whole result (score, output, tests) after the due date only;
#: ``"everything"``: every test and both subtotals at once (practice sets; the hidden checks
#: are then an oracle a student can query by resubmitting).
BEFORE_DUE = ("public", "nothing", "everything")
DEFAULT_BEFORE_DUE = "public"


def public_instances(assignment: Assignment) -> list[dict]:
    """The public instances: the stored ones (what :func:`~contractive_mpc.grader.homework.public.check` uses)."""
    try:
        from ..homework.handouts.public_expected import PUBLIC

        return [dict(i) for i in PUBLIC[assignment.name]["instances"]]
    except (ImportError, KeyError):  # before the first build
        h = assignment.handout
        return [h.make_instance(kind, seed, f"p{i}") for i, (kind, seed) in enumerate(h.PUBLIC_INSTANCES)]


def hidden_instances(assignment: Assignment, digest: bytes, seed: int | None = None) -> list[dict]:
    """The hidden instances for a submission with SHA-256 ``digest``.

    Parameters
    ----------
    assignment : Assignment
        The exercise.
    digest : bytes
        SHA-256 of the submission file.
    seed : int, optional
        Overrides the exercise's grader-side seed.

    Returns
    -------
    list of dict
    """
    base = assignment.hidden.SEED if seed is None else int(seed)
    out = []
    for kind, count in assignment.hidden.INSTANCES:
        for _ in range(count):
            k = len(out)
            h = hashlib.sha256(f"{assignment.name}:{base}:{k}:".encode() + digest).digest()
            out.append(assignment.handout.make_instance(kind, int.from_bytes(h[:8], "big"), f"h{k}"))
    return out


def _seconds(value) -> str:
    try:
        return f"{float(value):g} s"
    except (TypeError, ValueError):
        return "a few seconds"


def _ended(code: int | None, config: SandboxConfig, channel_closed: bool = False) -> str:
    """How the child ended, in words a student can act on."""
    if code is None:
        return "the process running your code ended"
    if code == CHANNEL_LOST or channel_closed:
        return ("your code closed the file descriptors the grader receives the answers on (for example with "
                "os.closerange or os.close), so the answers after that could not be received")
    if code == FATAL:
        return "the grading harness inside the sandbox stopped"
    if code >= 0:
        return f"the process running your code exited (exit status {code}, e.g. sys.exit or os._exit)"
    try:
        name = signal.Signals(-code).name
    except ValueError:
        name = f"signal {-code}"
    why = {
        "SIGXCPU": f"reached the CPU-time limit ({config.limits()['cpu_seconds']} s)",
        "SIGSEGV": "crashed with a segmentation fault (SIGSEGV: an invalid memory access, e.g. through ctypes or a "
                   "bug in a C extension)",
        "SIGBUS": "crashed with a bus error (SIGBUS: an invalid memory access)",
        "SIGABRT": f"was aborted (SIGABRT: os.abort(), or a C library that stopped the process, e.g. on a "
                   f"failed internal check or when memory ran out; the memory limit is {config.memory_mb} MiB)",
        "SIGKILL": "was killed (SIGKILL, e.g. by os.kill or by the system)",
        "SIGFPE": "crashed with a floating-point exception (SIGFPE)",
        "SIGILL": "crashed with an illegal instruction (SIGILL)",
    }.get(name, f"was killed by {name}")
    return f"the process running your code {why}"


def interpret(run: SandboxRun, instances: list[dict], config: SandboxConfig) -> tuple[dict, dict, list[str], dict]:
    """Turn the channel messages into answers, reasons for missing answers, and notes.

    Returns
    -------
    answers : dict
        ``answers[instance_id][call]``, the first answer received for each.
    missing : dict
        ``missing[(instance_id, call)]``: why no answer came back.
    notes : list of str
        Lines for the top-level output.
    instructor : dict
        For ``extra_data`` only: the harness's own traceback when it failed, and the
        harness's last message (``done``), whose records become review flags.
    """
    wanted = {(i["id"], c) for i in instances for c in i["calls"]}
    answers: dict[str, dict] = {}
    stopped: dict[tuple[str, str], str] = {}  # calls stopped by their own time limit, and why
    started, current, loaded, fatal, done_event, out_of_order = None, None, None, None, None, 0
    for ev in run.events:
        kind = ev.get("event")
        key = (ev.get("case"), ev.get("call"))
        if kind == "loaded" and loaded is None:
            loaded = ev
        elif kind == "start" and key in wanted:
            started = current = key
        elif kind == "answer":
            # An answer counts only right after the harness announced that call: lines the
            # submission writes on the channel itself, at any other moment, are ignored.
            if key != current or key[1] in answers.get(key[0], {}):
                out_of_order += 1
                continue
            current = None
            if ev.get("ok"):
                answer = {"ok": True, "value": ev.get("value")}
            else:
                answer = {"ok": False, "error": str(ev.get("error", "an error"))[:1500]}
            answers.setdefault(key[0], {})[key[1]] = answer
        elif kind == "timeout" and key in wanted and key not in stopped and key[1] not in answers.get(key[0], {}):
            seconds = _seconds(ev.get("seconds"))
            stopped[key] = (f"not called: two earlier calls of `{key[1]}` ran out of their time limit of {seconds}"
                            if ev.get("skipped") else
                            f"`{key[1]}` did not return within its time limit of {seconds} on this instance and "
                            f"was stopped{str(ev.get('where', ''))[:300]}; the other calls still ran")
            if not ev.get("skipped") and key == current:
                current = None
        elif kind == "done":
            done_event = ev
        elif kind == "fatal" and fatal is None:
            fatal = ev
    done = bool(run.events) and run.events[-1].get("event") == "done"  # the harness's last word, not a forged one
    missing: dict[tuple[str, str], str] = {}
    ended = _ended(run.returncode, config, run.channel_closed)
    for key in sorted(wanted - {(i, c) for i, calls in answers.items() for c in calls}):
        here = key == started
        if key in stopped:
            missing[key] = stopped[key]
        elif run.timed_out:
            missing[key] = (f"the time limit of {config.timeout:g} s was reached "
                            + ("while it was running" if here else "before it was called"))
        elif not done:
            missing[key] = f"{ended} " + ("while it was running" if here else "before it was called")
        else:
            missing[key] = "no answer was sent"
    notes = []
    if run.timed_out:
        notes.append(f"Your code did not finish within the time limit of {config.timeout:g} s: it was stopped, "
                     "and the calls that had not answered score zero.")
    elif not done and run.returncode != FATAL:
        notes.append(f"{ended[0].upper()}{ended[1:]} before the grading was over; the calls that had not answered "
                     "score zero.")
    instructor: dict = {"done": done_event if done else None}
    if fatal:
        stage = str(fatal.get("stage", ""))[:80]
        notes.append(f"The grading harness inside the sandbox stopped while {stage or 'running'}: "
                     f"{str(fatal.get('error', ''))[:600]}. This is reported to the instructor; the calls that had "
                     "not answered score zero.")
        instructor["harness_error"] = str(fatal.get("trace", ""))[-3000:]
    slow_calls = sorted({call for _, call in stopped})
    slow_cells = loaded.get("slow_cells") if loaded and isinstance(loaded.get("slow_cells"), list) else []
    if slow_calls or slow_cells:
        what = [f"{str(c)[:80]} (stopped; the cells after it still ran)" for c in slow_cells[:10]]
        what += [f"`{c}` on {counted(sum(1 for _, k in stopped if k == c), 'instance')} (those calls score zero, "
                 "the others keep their points)" for c in slow_calls]
        notes.append("Ran out of time: " + "; ".join(what) + ".")
    if loaded and loaded.get("errors"):
        notes.append("Errors while running your code cells (the other cells still ran):\n  "
                     + "\n  ".join(str(e)[:600] for e in loaded["errors"][:20]))
    refused = done_event.get("refused") if done and isinstance(done_event, dict) else None
    if isinstance(refused, list) and refused:
        notes.append("Imports refused by the grader: " + ", ".join(str(r)[:200] for r in refused[:20]))
    if run.overflow:
        notes.append("Your answers were larger than the grader accepts; the rest was dropped.")
    if out_of_order:
        notes.append(f"{out_of_order} answer message(s) on the results channel did not follow the call they claim "
                     "to answer and were ignored.")
    if run.ignored_lines:
        notes.append(f"{run.ignored_lines} line(s) on the results channel did not carry this run's token and were "
                     "ignored.")
    return answers, missing, notes, instructor


def check_visibility(hidden_visibility: str, before_due: str = DEFAULT_BEFORE_DUE) -> None:
    """Refuse an unknown visibility, and hidden checks shown at once unless ``before_due="everything"``.

    Raises
    ------
    GraderUsageError
        Naming the argument.
    """
    if hidden_visibility not in VISIBILITIES:
        raise GraderUsageError(f"hidden_visibility: expected one of {', '.join(VISIBILITIES)}, "
                               f"got {hidden_visibility!r}")
    if before_due not in BEFORE_DUE:
        raise GraderUsageError(f"before_due: expected one of {', '.join(BEFORE_DUE)}, got {before_due!r}")
    if before_due != "everything" and hidden_visibility == "visible":
        raise GraderUsageError(f"hidden_visibility: 'visible' shows the hidden checks at once, which "
                               f"before_due={before_due!r} withholds; use before_due='everything' for that")


def open_submission(path: str | os.PathLike, assignment: str | None) -> tuple[Submission, list]:
    """Read a submission given as a file, a folder or a ``.zip`` archive.

    Parameters
    ----------
    path : path-like
        The file, folder (one gradable file in it) or archive.
    assignment : str or None
        The exercise being graded (to choose among several files).

    Returns
    -------
    submission : Submission
    refused : list of (str, str)
        Entries refused on the way (links, fifos, archive members).

    Raises
    ------
    SubmissionRefusedError
    """
    path = Path(path)
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        raise SubmissionRefusedError(f"{path.name}: no such file") from None
    except OSError as exc:
        raise SubmissionRefusedError(f"{path.name}: cannot be read ({exc.strerror})") from None
    if stat.S_ISLNK(st.st_mode):
        raise SubmissionRefusedError(f"{path.name}: a symbolic link; submit the file itself")
    if stat.S_ISDIR(st.st_mode):
        return pick_file(path, assignment, exercise_names())
    if path.suffix == ".zip":
        with tempfile.TemporaryDirectory(prefix="cmpc-unpack-") as tmp:  # 0700, the grader's own
            refused = unpack_zip(path, tmp)
            sub, more = pick_file(tmp, assignment, exercise_names())
            return Submission(sub.name, sub.data, f"{path.name}:{sub.origin}"), refused + more
    return read_file(path), []


def _refused_results(message: str, a: Assignment | None, name: str | None, t0: float) -> dict:
    extra = {"assignment": name, "grader_error": False, "graded": False, "refused": message}
    return failure_results(message, execution_time=time.monotonic() - t0,
                           max_score=a.max_score if a is not None else 0.0, extra_data=extra)


def grade_submission(submission: str | os.PathLike, assignment: str | None = None, *,
                     key: str | os.PathLike | AnswerKey | None = None, config: SandboxConfig | None = None,
                     hidden_visibility: str = DEFAULT_HIDDEN_VISIBILITY, seed: int | None = None,
                     trusted: bool = False, before_due: str = DEFAULT_BEFORE_DUE) -> dict:
    """Grade one submission and return Gradescope's results object.

    Parameters
    ----------
    submission : path-like
        A notebook (``.ipynb``), a Python file (``.py``), a folder holding one, or a ``.zip``.
    assignment : str, optional
        The exercise it answers; inferred from the notebook's metadata (or ``# assignment:``)
        when omitted. When given and the notebook says otherwise, the submission scores 0
        with a message naming both.
    key : path-like or AnswerKey, optional
        The answer key (:class:`~contractive_mpc.grader.instructor.key.AnswerKey`); located when omitted.
    config : SandboxConfig, optional
        Limits and isolation of the sandbox.
    hidden_visibility : {"after_due_date", "hidden", "after_published", "visible"}
        Gradescope visibility of the hidden checks (``"visible"`` only with
        ``before_due="everything"``).
    seed : int, optional
        Overrides the grader-side seed of the hidden instances.
    trusted : bool, optional
        Run the code in this process instead of the sandbox: only for the instructor's own
        files (reference, templates, wrong answers), to validate the checks quickly.
        Never for student work.
    before_due : {"public", "nothing", "everything"}, optional
        What students see before the hidden checks become visible (:data:`BEFORE_DUE`).

    Returns
    -------
    dict
        Always a complete results object. ``extra_data``: ``graded`` (False when nothing
        was run: missing, refused, mismatched), ``grader_error`` (the grader itself failed;
        score 0 and the output says why), ``review`` (flags for the instructor).

    Raises
    ------
    GraderUsageError
        For an unknown ``assignment``, ``hidden_visibility`` or ``before_due`` (before any work).
    SandboxUnavailableError
        If the submission would have to run as root (the message says what to install or move).
    """
    t0 = time.monotonic()
    check_visibility(hidden_visibility, before_due)
    if assignment is not None:
        check_name(assignment)
    if config is not None and not isinstance(config, SandboxConfig):
        raise GraderUsageError(f"config: expected a SandboxConfig, got {type(config).__name__}")
    config = SandboxConfig() if config is None else config
    try:
        sub, refused_entries = open_submission(submission, assignment)
    except SubmissionRefusedError as exc:
        a = _try_load(assignment, key)
        return _refused_results(f"Not graded: {exc}.", a, assignment, t0)
    declared = declared_assignment(sub)
    names = exercise_names()
    if assignment is not None and declared is not None and declared != assignment:
        a = _try_load(assignment, key)
        which = f"the {declared!r} homework" if declared in names else f"marked as {declared!r}"
        return _refused_results(
            f"Not graded: {sub.origin} is {which} (its notebook metadata says so), but this is the "
            f"{assignment!r} assignment. Submit {assignment}.ipynb (or a .py file with its functions).", a,
            assignment, t0)
    if assignment is None:
        from .intake import assignment_of

        assignment = assignment_of(sub, names)
        if assignment is None:
            return _refused_results(
                f"Not graded: cannot tell which assignment {sub.origin} answers (no contractive_mpc.assignment "
                f"in its metadata, no '# assignment: NAME' line, no exercise name in the file name); the "
                f"exercises are {', '.join(names)}.", None, None, t0)
    try:
        a = load_assignment(assignment, key)
    except Exception as exc:
        return failure_results(f"Grader error: cannot load assignment {assignment!r}: {exc}",
                               extra_data={"assignment": assignment, "grader_error": True, "graded": False})
    try:
        return _grade(sub, refused_entries, a, config, hidden_visibility, seed, t0, trusted, before_due)
    except SandboxUnavailableError:  # the grader's set-up, not the submission: never graded as root
        raise
    except Exception:
        return failure_results("Grader error (not caused by your submission): please tell the instructor.",
                               execution_time=time.monotonic() - t0, max_score=a.max_score,
                               extra_data={"assignment": a.name, "grader_error": True, "graded": False,
                                           "traceback": traceback.format_exc()[-3000:]})


def _try_load(name: str | None, key) -> Assignment | None:
    if name is None:
        return None
    try:
        return load_assignment(name, key)
    except Exception:
        return None


def _run_trusted(sub: Submission, cells: list, a: Assignment, instances: list[dict]) -> tuple[dict, list[str], str]:
    """Execute instructor code in this process and collect its answers (no sandbox)."""
    from ..homework import public

    ns: dict = {"__name__": "trusted_submission"}
    buf, errors = io.StringIO(), []
    was, public._SANDBOX = public._SANDBOX, True  # the notebook's check() cells do nothing, as when graded
    try:
        with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
            for name, code in cells:
                try:
                    exec(compile(code, name, "exec"), ns)
                except Exception as exc:
                    errors.append(f"{name.strip('<>')}: {public.describe_exception(exc)}")
            answers = collect_answers(a.handout, ns, instances)
    finally:
        public._SANDBOX = was
    notes = []
    if errors:
        notes.append("Errors while running your code cells (the other cells still ran):\n  " + "\n  ".join(errors))
    return answers, notes, buf.getvalue()


def sandbox_job(a: Assignment, cells: list, instances: list[dict], config: SandboxConfig | None = None) -> dict:
    """The job the harness reads: what to load, what to refuse, the cells and the instances (plain data)."""
    import contractive_mpc

    from ..homework.handouts import NAMES

    timeout = (SandboxConfig() if config is None else config).timeout
    handouts = [f"contractive_mpc.grader.homework.handouts.{n}" for n in NAMES]
    return {
        "exercise": a.name, "handout": a.handout.__name__,
        "forbidden": [*a.handout.EXERCISE.forbidden, "contractive_mpc.grader"],
        # contractive_mpc.grader.public: the deprecated alias that notebooks handed out before the
        # move to homework/ import (it re-exports homework.public and nothing else).
        "allowed": [a.handout.__name__, "contractive_mpc.grader.homework.public", "contractive_mpc.grader.public"],
        # Everything the handed-out helpers may import is loaded before the submission runs,
        # so that the package's files can be closed to it (the audit hook refuses to open them).
        # contractive_mpc.codegen is imported lazily by discretization (its first rollout): before the hook.
        "preload": ["contractive_mpc", "contractive_mpc.codegen", "contractive_mpc.grader.homework.public",
                    "contractive_mpc.grader.public", "contractive_mpc.grader.homework.checks", *handouts],
        "blocked": [str(Path(contractive_mpc.__file__).resolve().parent), str(a.key.root.resolve())],
        "cells": [list(c) for c in cells], "instances": instances,
        "cell_seconds": round(max(CELL_FRACTION * timeout, 1.0), 3),
        "call_seconds": round(max(CALL_FRACTION * timeout, 1.0), 3),
    }


def _grade(sub: Submission, refused_entries: list, a: Assignment, config: SandboxConfig, hidden_visibility: str,
           seed, t0: float, trusted: bool, before_due: str = DEFAULT_BEFORE_DUE) -> dict:
    notes_before = [f"Refused in the submission: {p}: {why}" for p, why in refused_entries[:20]]
    try:
        cells = code_cells(sub)
    except SubmissionRefusedError as exc:
        cells, notes_before = None, [*notes_before, f"Not graded: {exc}."]
    digest = hashlib.sha256(sub.data).digest()
    public, hidden = public_instances(a), hidden_instances(a, digest, seed)
    instances = public + hidden
    expected = run_reference(a, instances)
    protection = a.key.protect()
    review: list[str] = scan_cells(cells) if cells else []
    instructor: dict = {}
    if cells is None:
        run, answers, notes = SandboxRun(), {}, notes_before
        missing = {(i["id"], c): "the submission could not be read" for i in instances for c in i["calls"]}
    elif trusted:
        answers, notes, output = _run_trusted(sub, cells, a, instances)
        notes = notes_before + notes
        run = SandboxRun(output=output[: config.output_bytes], output_bytes=len(output.encode()),
                         isolation="none: trusted instructor code run in the grader's process", returncode=0)
        missing = {}
    else:
        run = run_in_sandbox(sub, sandbox_job(a, cells, instances, config), config, program=HARNESS,
                             hidden=(str(a.key.root.resolve()),))
        answers, missing, notes, instructor = interpret(run, instances, config)
        notes = notes_before + notes
        review += runtime_flags(instructor.pop("done", None))
        if run.returncode == LAUNCH_FAILED and not run.events:
            raise RuntimeError(f"the sandbox could not be started: {run.output[-500:]}")
    cases = make_cases(instances, answers, expected, missing)
    pub_cases = [c for c in cases if c.id.startswith("p")]
    hid_cases = [c for c in cases if c.id.startswith("h")]
    tests, totals = [], {"public": [0.0, 0.0], "hidden": [0.0, 0.0]}
    for label, checks, group, visibility in (("public", a.public_checks, pub_cases, "visible"),
                                             ("hidden", a.hidden_checks, hid_cases,
                                              "visible" if before_due == "everything" else hidden_visibility)):
        for outcome in run_checks(checks, group):
            tests.append(test_entry(f"{label.capitalize()}: {outcome.check.name}", outcome.score,
                                    outcome.check.points, outcome.message, visibility))
            totals[label][0] += outcome.score
            totals[label][1] += outcome.check.points
    score = totals["public"][0] + totals["hidden"][0]
    if before_due == "public":
        # The top-level output is shown at once: it names the public part only, so that resubmitting
        # does not turn the hidden checks into an oracle (their tests carry hidden_visibility).
        when = {"after_due_date": "after the due date", "after_published": "when the grades are published",
                "hidden": "to the instructor only"}[hidden_visibility]
        head = (f"{a.name}: public checks {totals['public'][0]:g} / {totals['public'][1]:g} points. The hidden "
                f"checks ({counted(len(a.hidden_checks), 'check')}, {counted(totals['hidden'][1], 'point')}) "
                f"are graded now and shown, with the "
                f"total, {when}.")
    else:
        head = (f"{a.name}: {score:g} / {a.max_score:g} points (public checks {totals['public'][0]:g} / "
                f"{totals['public'][1]:g}, hidden checks {totals['hidden'][0]:g} / {totals['hidden'][1]:g}).")
    parts = [head, *notes]
    if run.output_bytes:
        parts.append(f"---- output of your code ({run.output_bytes} bytes"
                     + (", truncated" if run.output_bytes > len(run.output.encode()) else "") + ") ----\n"
                     + run.output)
    extra = {"assignment": a.name, "submission": sub.origin, "isolation": run.isolation,
             "hidden_material": protection, "view": run.view, "network": run.network, "timed_out": run.timed_out,
             "returncode": run.returncode, "output_bytes": run.output_bytes,
             "sandbox_seconds": round(run.elapsed, 3), "grader_error": False, "graded": cells is not None,
             "review": review, "left_in_world_writable_folders": run.scrubbed, **instructor}
    if run.scrub_errors:
        extra["scrub_errors"] = run.scrub_errors
    extra["before_due"] = before_due
    return make_results(tests, "\n\n".join(parts), execution_time=time.monotonic() - t0, extra_data=extra,
                        max_score=a.max_score, visibility="after_due_date" if before_due == "nothing" else "visible")


def grade_to_file(submission: str | os.PathLike, assignment: str | None, out: str | os.PathLike,
                  **kwargs) -> dict:
    """:func:`grade_submission`, then write the results to ``out`` (always).

    The output folder is opened safely *before* grading (:mod:`~contractive_mpc.grader.isolation.safe_io`),
    so an unsafe ``out`` is refused before any work.

    Returns
    -------
    dict
        The results written.

    Raises
    ------
    contractive_mpc.grader.errors.UnsafePathError
        If ``out``'s folder is not safe to write into.
    """
    out = Path(out)
    try:
        folder_context = open_output_dir(out.parent)
    except UnsafePathError as exc:  # name the option the instructor gave
        raise UnsafePathError(f"--out: {exc}") from exc
    with folder_context as folder:
        results = grade_submission(submission, assignment, **kwargs)
        write_results(results, out.name, folder=folder)
    return results
