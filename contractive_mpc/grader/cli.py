"""Command line of the grader: ``python -I -m contractive_mpc.grader COMMAND ...``.

Always start it with ``python -I`` (isolated: the working folder is not on ``sys.path``, so a
module planted there cannot run with the grader's rights); started without ``-I`` or ``-P``
it re-executes itself with ``-P`` first (see :mod:`contractive_mpc.grader.__main__`).

Grading (students' work)
    ``grade SUBMISSION [--assignment NAME] [--out results.json]``
        Grade one notebook, ``.py`` file, folder holding one, or ``.zip``; write
        Gradescope's ``results.json``. The assignment is read from the notebook's metadata
        when not given; given and different, the submission scores 0 with a message. Exit
        status 0 when the submission was graded (whatever its score, also when it crashed or
        timed out); 1 when it was not (missing, refused, another assignment's) or the grader
        failed, the results file being written anyway; 2 for a usage error.
    ``grade-all DIR [--out OUT] [--workers N | --scheduler ADDRESS]``
        Grade a folder (or ``.zip``) of submissions in parallel
        (:mod:`contractive_mpc.grader.engine.batch`); write ``OUT/gradebook.csv`` and
        ``OUT/results/<student>/<assignment>.json``. Exit status 1 when an entry could not be
        graded or the grader failed on one.

Instructors (need the answer key: ``--key DIR``, ``$CONTRACTIVE_MPC_GRADER_KEY`` or the checkout's ``grader_key/``)
    ``validate`` -- every reference full marks, every template 0, nothing stale (exit 1 otherwise).
    ``build-homework [--check] [--solutions DIR]`` -- rebuild the notebooks, public data, points table.
    ``points [NAME]`` -- the points of every check, and where each is written.
    ``new-exercise NAME --title TITLE`` -- scaffold a working exercise to edit.
    ``remove-exercise NAME`` -- undo it: the exercise leaves the course and every file.
    ``release OUT`` -- the students' wheel, sdist and homework zip, checked to hold no key material.
    ``gradescope NAME [--out autograder.zip]`` -- the Gradescope autograder bundle of one exercise.

:func:`add_parsers` registers ``grade`` and ``grade-all`` on any argparse sub-parser set
(the package's main command line uses it); each handler returns an int exit status. A
:class:`~contractive_mpc.grader.errors.GraderError` (a bad argument, a missing key, an unsafe
output folder) is printed as ``error: ...`` with exit status 2, never as a traceback.
"""

from __future__ import annotations

import argparse
import functools
import sys
from pathlib import Path

from .errors import GraderError, GraderUsageError
from .homework.handouts import NAMES
from .isolation.cmdline import ARGV_FD_OPTION, paths_visible, read_argv, reexec_without_paths

_VISIBILITY = ("after_due_date", "hidden", "after_published", "visible")
_BEFORE_DUE = ("public", "nothing", "everything")
_BEFORE_DUE_HELP = ("what students see before the hidden checks become visible: 'public' (default) the public checks "
                    "and their points only, the hidden subtotal and the total withheld; 'nothing' the whole result "
                    "after the due date only; 'everything' every check and the total at once (practice sets)")


def _before_due_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--before-due", choices=_BEFORE_DUE, default="public", help=_BEFORE_DUE_HELP)


def _typed_errors(handler):
    """Print a GraderError as one line and return 2 (usage), instead of a traceback."""

    @functools.wraps(handler)
    def run(args) -> int:
        try:
            return handler(args)
        except GraderError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2

    return run


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive whole number, got {text!r}")
    return value


def _key_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--key", type=Path, default=None, metavar="DIR",
                   help="the answer key folder (default: $CONTRACTIVE_MPC_GRADER_KEY, else the checkout's grader_key/)")


def _sandbox_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--timeout", type=_positive_float, default=60.0, metavar="SECONDS",
                   help="wall-time limit of one submission (default: 60)")
    p.add_argument("--memory-mb", type=_positive_int, default=2048, metavar="MIB",
                   help="address-space limit of one submission (default: 2048)")
    p.add_argument("--hidden-visibility", choices=_VISIBILITY, default="after_due_date",
                   help="Gradescope visibility of the hidden checks (default: after_due_date)")
    p.add_argument("--allow-network", action="store_true",
                   help="do not give each submission a network namespace of its own")
    _key_option(p)


def _config(args):
    from .isolation.sandbox import SandboxConfig

    return SandboxConfig(timeout=args.timeout, memory_mb=args.memory_mb, block_network=not args.allow_network)


def add_parsers(subparsers) -> None:
    """Register the ``grade`` and ``grade-all`` commands.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        What ``ArgumentParser.add_subparsers()`` returned. Each command sets ``func`` (its
        handler, ``func(args) -> int``) and ``parser`` in the parsed namespace.
    """
    p = subparsers.add_parser(
        "grade", help="grade one homework submission (notebook, .py, folder or .zip) into results.json",
        description="Grade one submission in a sandbox and write Gradescope's results.json.")
    p.add_argument("submission", type=Path, metavar="SUBMISSION",
                   help="a .ipynb notebook, a .py file, a folder holding one (Gradescope's submission/), or a .zip")
    p.add_argument("--assignment", choices=NAMES, metavar="NAME",
                   help=f"the exercise it answers (default: from the notebook's metadata): {', '.join(NAMES)}")
    p.add_argument("--out", type=Path, default=Path("results.json"), metavar="PATH",
                   help="results file (default: ./results.json)")
    _sandbox_options(p)
    _before_due_option(p)
    p.set_defaults(func=cmd_grade, parser=p)

    p = subparsers.add_parser(
        "grade-all", help="grade a folder of submissions in parallel into a gradebook",
        description="Grade every submission of a folder or .zip (one file or folder per student) in parallel; "
                    "write OUT/gradebook.csv and one results file per submission.")
    p.add_argument("directory", type=Path, metavar="DIR", help="folder (or .zip) of submissions")
    p.add_argument("--assignment", choices=NAMES, metavar="NAME",
                   help="the exercise of every file (default: from notebook metadata or file names)")
    p.add_argument("--out", type=Path, default=Path("grades"), metavar="OUT",
                   help="output folder (default: ./grades)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_positive_int, metavar="N",
                       help="local worker processes (default: all cores)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="address of a running Dask scheduler, e.g. tcp://10.0.0.5:8786 (needs dask.distributed)")
    _sandbox_options(p)
    p.set_defaults(func=cmd_grade_all, parser=p)


def add_instructor_parsers(subparsers) -> None:
    """Register the instructor's commands (``validate``, ``build-homework``, ``points``, ...)."""
    p = subparsers.add_parser(
        "build-homework", help="rebuild the student notebooks, public data and points table from the sources",
        description="Build lessons/homework/<name>.ipynb, the public expected answers and the README's points "
                    "table from the answer key.")
    p.add_argument("--out", type=Path, default=None, metavar="DIR", help="notebook folder (default: lessons/homework)")
    p.add_argument("--check", action="store_true", help="write nothing; exit 1 if a built file is stale")
    p.add_argument("--solutions", type=Path, default=None, metavar="DIR",
                   help="also write the solution notebooks into DIR (instructors; never into lessons/)")
    _key_option(p)
    p.set_defaults(func=cmd_build, parser=p)

    p = subparsers.add_parser(
        "validate", help="check the answer key: references full marks, templates 0, nothing stale",
        description="Grade every reference solution (must get full marks) and every committed template (must get "
                    "0), check the checks and report stale handouts. Exit status 1 on any problem.")
    p.add_argument("--homework", type=Path, default=None, metavar="DIR",
                   help="folder of the committed notebooks (default: lessons/homework)")
    p.add_argument("--sandbox", action="store_true",
                   help="also grade the references and templates in the sandbox (slower; the same as students)")
    _key_option(p)
    p.set_defaults(func=cmd_validate, parser=p)

    p = subparsers.add_parser("points", help="the points of every check and where each is written",
                              description="List the points of each exercise's checks, with the file and line "
                                          "where each is written (the one place to change them).")
    p.add_argument("name", nargs="?", choices=NAMES, metavar="NAME", help="one exercise (default: all)")
    _key_option(p)
    p.set_defaults(func=cmd_points, parser=p)

    p = subparsers.add_parser("new-exercise", help="scaffold a new exercise (handout, source, hidden checks)",
                              description="Write a working example exercise NAME: its handout in the package, its "
                                          "source and hidden checks in the answer key; add it to the course.")
    p.add_argument("name", metavar="NAME", help="identifier of the exercise (lowercase letters, digits, _)")
    p.add_argument("--title", required=True, help="one line shown in the points table")
    _key_option(p)
    p.set_defaults(func=cmd_new_exercise, parser=p)

    p = subparsers.add_parser("remove-exercise", help="remove an exercise from the course (undoes new-exercise)",
                              description="Delete exercise NAME's handout, its folder of the answer key and its "
                                          "notebook, take it out of the course, and rebuild the public data and "
                                          "the points table without it.")
    p.add_argument("name", choices=NAMES, metavar="NAME", help=f"the exercise: {', '.join(NAMES)}")
    _key_option(p)
    p.set_defaults(func=cmd_remove_exercise, parser=p)

    p = subparsers.add_parser("release", help="build the students' wheel, sdist and homework zip, checked",
                              description="Build the package's wheel and sdist and homework.zip into OUT and check "
                                          "that none holds a solution, a hidden check or a hidden seed.")
    p.add_argument("out", type=Path, metavar="OUT", help="output folder")
    _key_option(p)
    p.set_defaults(func=cmd_release, parser=p)

    p = subparsers.add_parser("gradescope", help="build the Gradescope autograder bundle of one exercise",
                              description="Build autograder.zip (setup.sh, run_autograder, pinned requirements, the "
                                          "package's wheel, this exercise's answer key) for Gradescope.")
    p.add_argument("name", choices=NAMES, metavar="NAME", help=f"the exercise: {', '.join(NAMES)}")
    p.add_argument("--out", type=Path, default=Path("autograder.zip"), metavar="ZIP",
                   help="bundle file (default: ./autograder.zip)")
    p.add_argument("--wheel", type=Path, default=None, metavar="WHEEL",
                   help="a wheel of the package built before, or its folder (dist/: the wheel of this version); "
                        "default: built now")
    p.add_argument("--timeout", type=_positive_float, default=120.0, metavar="SECONDS",
                   help="wall-time limit of a submission on Gradescope (default: 120)")
    p.add_argument("--memory-mb", type=_positive_int, default=2048, metavar="MIB",
                   help="address-space limit of a submission (default: 2048)")
    p.add_argument("--hidden-visibility", choices=_VISIBILITY, default="after_due_date",
                   help="Gradescope visibility of the hidden checks (default: after_due_date)")
    _before_due_option(p)
    _key_option(p)
    p.set_defaults(func=cmd_gradescope, parser=p)


@_typed_errors
def cmd_grade(args) -> int:
    """Handler of ``grade``."""
    from .engine.grading import grade_to_file

    results = grade_to_file(args.submission, args.assignment, args.out, key=args.key, config=_config(args),
                            hidden_visibility=args.hidden_visibility, before_due=args.before_due)
    extra = results.get("extra_data", {})
    name = extra.get("assignment") or args.assignment or "submission"
    if extra.get("graded", True) and not extra.get("grader_error"):
        print(f"{name}: {results['score']:g} / {results['max_score']:g} -> {args.out}")
    else:
        print(f"{name}: not graded (score 0) -> {args.out}")
        print(extra.get("refused") or results.get("output", "")[:2000], file=sys.stderr)
    for flag in extra.get("review", []):
        print(f"review: {flag}", file=sys.stderr)
    return 1 if extra.get("grader_error") or not extra.get("graded", True) else 0


@_typed_errors
def cmd_grade_all(args) -> int:
    """Handler of ``grade-all``."""
    from .engine.batch import grade_all, print_progress

    if not args.directory.exists():
        raise GraderUsageError(f"DIR: expected a folder or a .zip of submissions, got {args.directory} (missing)")
    if paths_visible([args.directory, args.out]) and not getattr(args, "_argv_hidden", False):
        reexec_without_paths(sys.argv[1:])  # never returns
    batch = grade_all(args.directory, args.out, assignment=args.assignment, workers=args.workers,
                      scheduler=args.scheduler, config=_config(args), hidden_visibility=args.hidden_visibility,
                      key=args.key, progress=print_progress)
    for student, why in batch.problems:
        print(f"not graded: {student}: {why}", file=sys.stderr)
    print(f"{len(batch.results)} submission(s) graded; gradebook: {batch.gradebook}")
    return 0 if batch.ok else 1


@_typed_errors
def cmd_build(args) -> int:
    """Handler of ``build-homework``."""
    from .instructor.build import build

    paths = build(args.out, check=args.check, solutions_dir=args.solutions, key=args.key)
    if args.check:
        for path in paths:
            print(f"stale: {path}")
        return 1 if paths else 0
    for path in paths:
        print(f"wrote {path}")
    return 0


@_typed_errors
def cmd_validate(args) -> int:
    """Handler of ``validate``."""
    from .instructor.validate import validate

    report = validate(key=args.key, homework=args.homework, sandbox=args.sandbox)
    for line in report.lines:
        print(line)
    for problem in report.problems:
        print(f"PROBLEM: {problem}", file=sys.stderr)
    print(f"validate: {len(report.problems)} problem(s)")
    return 1 if report.problems else 0


@_typed_errors
def cmd_points(args) -> int:
    """Handler of ``points``."""
    from .engine.points import points_listing

    print(points_listing(key=args.key, names=[args.name] if args.name else None))
    return 0


@_typed_errors
def cmd_remove_exercise(args) -> int:
    """Handler of ``remove-exercise``."""
    from .instructor.scaffold import remove_exercise

    for path in remove_exercise(args.name, key=args.key):
        print(f"{'removed' if not path.exists() else 'wrote'} {path}")
    print(f"{args.name} is no longer in the course; run validate")
    return 0


@_typed_errors
def cmd_new_exercise(args) -> int:
    """Handler of ``new-exercise``."""
    from .instructor.scaffold import new_exercise

    for path in new_exercise(args.name, args.title, key=args.key):
        print(f"wrote {path}")
    print("next: edit those files, then run build-homework and validate")
    return 0


@_typed_errors
def cmd_release(args) -> int:
    """Handler of ``release``."""
    from .instructor.release import release

    report = release(args.out, key=args.key)
    for path in report.files:
        print(f"wrote {path} ({path.stat().st_size // 1024} KiB)")
    for hit in report.leaks:
        print(f"LEAK: {hit}", file=sys.stderr)
    if not report.leaks:
        print(f"scan: no answer-key material (solution lines, hidden checks, seeds, key files) in the "
              f"{len(report.files)} files")
    return 1 if report.leaks else 0


@_typed_errors
def cmd_gradescope(args) -> int:
    """Handler of ``gradescope``."""
    from .instructor.gradescope import build_bundle

    bundle = build_bundle(args.name, args.out, key=args.key, wheel=args.wheel, timeout=args.timeout,
                          memory_mb=args.memory_mb, hidden_visibility=args.hidden_visibility,
                          before_due=args.before_due)
    print(f"wrote {bundle.path} ({bundle.size // 1024} KiB): {', '.join(bundle.members)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``python -m contractive_mpc.grader`` (``@FILE`` reads arguments from FILE)."""
    parser = argparse.ArgumentParser(prog="python -I -m contractive_mpc.grader", fromfile_prefix_chars="@",
                                     description="Autograder of the contractive_mpc homework.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add_parsers(sub)
    add_instructor_parsers(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the grader's command line and return its exit status."""
    hidden = False
    if argv is None:
        argv = sys.argv[1:]
        if len(argv) == 2 and argv[0] == ARGV_FD_OPTION:
            argv, hidden = read_argv(int(argv[1])), True
    args = build_parser().parse_args(argv)
    args._argv_hidden = hidden
    return int(args.func(args))
