"""Command line: ``python -m contractive_mpc <command> ...``.

Commands
--------
``figures [--out DIR] [--fast] [--only NAME ...] [--list]``
    Rebuild the registered figures (:data:`contractive_mpc.figures.FIGURES`): for each one a
    PNG in ``DIR`` and the data behind it in ``DIR/data/``. A figure that fails is reported
    and the others are still built; the exit status is 1 when any failed.

``compare ...``
    Algorithms side by side on identical wind realisations (Sec. 5.3); see
    :mod:`contractive_mpc.compare.cli`.
``codegen [--horizons N ...] [--info]``
    Compile the quadcopter's rollout Jacobians ahead of time into the cache of
    :mod:`contractive_mpc.codegen`, or show the cache.
``grade SUBMISSION --assignment NAME --out results.json`` and ``grade-all DIR``
    The homework autograder; see :mod:`contractive_mpc.grader`.

Each command is registered by a ``_add_<name>(sub)`` function in :data:`_COMMANDS`; its
handler (``args.func``) returns the exit status.

Exit statuses: 0 success; 1 a figure failed; 2 bad arguments (argparse's usage errors, and
every :class:`~contractive_mpc.errors.ContractiveMPCError` or ``OSError`` a command raises,
printed as ``<command>: error: <message>`` without a traceback); 130 interrupted (Ctrl-C).
"""

from __future__ import annotations

import argparse
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path


def _add_figures(sub) -> None:
    from .figures import FIGURES

    p = sub.add_parser(
        "figures",
        help="rebuild the paper's figures (PNG + data)",
        description="Rebuild the paper's figures: DIR/<name>.png and the data behind it in DIR/data/.",
    )
    p.add_argument("--out", type=Path, default=Path("figures"), metavar="DIR",
                   help="output folder (default: ./figures; scripts/figures.sh runs from the repository root)")
    p.add_argument("--fast", action="store_true",
                   help="shorter closed-loop runs for a quick look (figures that are cheap ignore it)")
    p.add_argument("--only", nargs="+", metavar="NAME",
                   help=f"build only these figures; known: {', '.join(FIGURES)}")
    p.add_argument("--list", action="store_true", help="list the registered figures and exit")
    p.set_defaults(func=_cmd_figures, parser=p)


def _check_out_folder(parser, out: Path) -> None:
    """Refuse an output folder that is a file or lies under one, before any work."""
    for part in (out, *out.parents):
        if part.exists():
            if not part.is_dir():
                parser.error(f"--out: {part} is a file, expected a folder")
            break


def _cmd_figures(args) -> int:
    from tqdm.auto import tqdm

    from .figures import FIGURES, PAPER_FIGURE

    if args.list:
        for name in FIGURES:
            print(f"{name}\t{PAPER_FIGURE.get(name, '')}")
        return 0
    names = list(FIGURES) if not args.only else list(dict.fromkeys(args.only))
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        args.parser.error(f"unknown figure(s): {', '.join(unknown)}; known: {', '.join(FIGURES)}")
    _check_out_folder(args.parser, args.out)

    failed: dict[str, str] = {}
    start = time.perf_counter()
    # disable=None: a bar on a terminal, none in a log file or CI
    bar = tqdm(names, desc="figures", unit="fig", file=sys.stderr, disable=None)
    for name in bar:
        bar.set_postfix_str(name)
        t0 = time.perf_counter()
        try:
            paths = FIGURES[name](args.out, args.fast)
        except Exception as exc:  # one broken figure must not stop the others
            failed[name] = f"{type(exc).__name__}: {exc}"
            tqdm.write(f"{name}: FAILED after {time.perf_counter() - t0:.1f} s\n{traceback.format_exc()}",
                       file=sys.stderr)
            continue
        for path in paths:
            tqdm.write(f"{name}: wrote {path}", file=sys.stdout)
    bar.close()
    elapsed = time.perf_counter() - start
    if failed:
        print(f"{len(failed)} of {len(names)} figure(s) failed ({elapsed:.1f} s):", file=sys.stderr)
        for name, why in failed.items():
            print(f"  {name}: {why}", file=sys.stderr)
        return 1
    print(f"{len(names)} figure(s) built in {elapsed:.1f} s into {args.out}")
    return 0


def _add_compare(sub) -> None:
    from .compare.cli import add_parser

    add_parser(sub)


def _add_codegen(sub) -> None:
    p = sub.add_parser("codegen", help="compile the rollout Jacobians ahead of time, or show the cache",
                       description="Compile the quadcopter's rollout Jacobians ahead of time, or show the cache.")
    p.add_argument("--horizons", type=int, nargs="+", default=[3], metavar="N", help="horizons to compile (default: 3)")
    p.add_argument("--info", action="store_true", help="print the cache folder and its libraries, compile nothing")
    p.set_defaults(func=_cmd_codegen, parser=p)


def _cmd_codegen(args) -> int:
    from . import codegen

    directory = codegen.cache_dir()
    if args.info:
        print(f"cache folder: {directory} ({codegen.CACHE_ENV} chooses another)")
        print(f"compiler: {' '.join(codegen.compiler() or ['none found'])}; flags: {' '.join(codegen.CFLAGS)}")
        libraries = sorted(directory.glob("*.so")) if directory.is_dir() else []
        for lib in libraries:
            print(f"  {lib.name}  {lib.stat().st_size / 1e3:.0f} kB")
        print(f"{len(libraries)} librar{'y' if len(libraries) == 1 else 'ies'}")
        return 0
    if any(n < 1 for n in args.horizons):
        args.parser.error("--horizons: expected integers >= 1")
    from .discretization import DiscreteModel
    from .models import Quadcopter

    model = DiscreteModel(Quadcopter(), compiled=False)
    status = 0
    for n in args.horizons:
        start = time.perf_counter()
        try:
            fn = model.rollout_function(n)
            codegen.compile_function(fn, n)
        except (codegen.CompileError, codegen.UnsafeCacheError) as exc:
            print(f"N = {n}: not compiled: {exc}", file=sys.stderr)
            status = 1
            continue
        print(f"N = {n}: ready in {time.perf_counter() - start:.1f} s, "
              f"{codegen.library_path(fn, codegen.cache_key(fn, n), directory)}")
    return status


def _add_grade(sub) -> None:
    from .grader.cli import add_parsers

    add_parsers(sub)


#: Sub-command registrars, in the order `--help` lists them.
_COMMANDS: list[Callable] = [_add_figures, _add_compare, _add_codegen, _add_grade]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered command."""
    parser = argparse.ArgumentParser(
        prog="python -m contractive_mpc",
        description="contractive_mpc: nonlinear MPC by successive linearization with contractive constraints.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in _COMMANDS:
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line and return its exit status (module docstring: 0, 1, 2 or 130)."""
    import matplotlib

    from .errors import ContractiveMPCError

    matplotlib.use("Agg")  # a command line never needs a window
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    args.argv = argv  # for messages that repeat the command (compare: how to resume)
    try:
        return int(args.func(args))
    except ContractiveMPCError as exc:  # bad input found by the package: a message, not a traceback
        print(f"{args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a path that cannot be read or written (it names the file)
        print(f"{args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"\n{args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
