"""The ``compare`` command: ``python -m contractive_mpc compare ...`` (Sec. 5.3).

Register it with :func:`add_parser` on the sub-parsers of the package's command line. Examples::

    python -m contractive_mpc compare                                   # iterated, plain, ipopt at N = 3, seed 0
    python -m contractive_mpc compare --algorithms iterated ipopt --horizons 3 5 10 20 --seeds 5
    python -m contractive_mpc compare --sweep --seeds 50 --amplitudes 1 2 3 4   # robustness sweep
    python -m contractive_mpc compare --scheduler tcp://10.0.0.5:8786 --seeds 200   # on a Dask cluster
    python -m contractive_mpc compare --fast                            # 40-step runs, a smoke test
    python -m contractive_mpc compare --sweep --seeds 50 --resume       # continue an interrupted run

It prints the comparison table (and, for several amplitudes, the success rate per
amplitude), and writes into ``--out``: ``compare_cases.jsonl`` (every finished case, as it
finishes), ``runs/`` (each case's log), ``compare_runs.csv`` and ``compare_summary.csv``
(atomically, at the end and every few seconds), and ``compare.png``.

Every option is checked before the first case (a bad value exits with status 2 and a
message naming the option). Ctrl-C stops the workers, keeps every finished case, prints
the command that resumes the run and exits with status 130; ``--resume`` runs only the
missing cases, and the final table is that of an uninterrupted run.
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys
import time
from pathlib import Path

FAST_STEPS = 40


def _number_type(what: str, *, minimum: float = 0.0, strict: bool = True):
    """An argparse ``type``: a finite number above ``minimum`` (``nan``, ``inf``, ``-1`` refused)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not math.isfinite(value) or value < minimum or (strict and value == minimum):
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return value

    return parse


def _int_type(what: str, *, minimum: int, maximum: int | None = None):
    """An argparse ``type``: an integer in ``[minimum, maximum]`` (``2.7`` refused)."""

    def parse(text: str) -> int:
        try:
            value = int(text, 10)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if value < minimum or (maximum is not None and value > maximum):
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return value

    return parse


def _jobs_type(text: str) -> int:
    value = _int_type("-1 (all cores) or an integer >= 1", minimum=-1)(text)
    if value == 0:
        raise argparse.ArgumentTypeError("expected -1 (all cores) or an integer >= 1, got '0'")
    return value


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``compare`` sub-command.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        What ``ArgumentParser.add_subparsers()`` returned.

    Returns
    -------
    argparse.ArgumentParser
        The sub-command's parser; its handler (``args.func``) returns an exit status.
    """
    from ..scenarios import SCENARIOS
    from .api import MIN_AMPLITUDE_STEP
    from .cases import LANDING_BOUND
    from .controllers import ALGORITHM_NAMES
    from .engines import SCHEDULER_TIMEOUT

    p = subparsers.add_parser(
        "compare",
        help="run algorithms side by side on identical wind realisations (Sec. 5.3)",
        description="Run algorithms x horizons x scenarios x wind amplitudes x wind seeds on identical disturbance "
                    "realisations; print the table and write CSV files and a plot. Every finished case is kept in "
                    "--out as it finishes; Ctrl-C stops cleanly and --resume continues.",
    )
    p.add_argument("--algorithms", nargs="+", default=["iterated", "plain", "ipopt"], choices=ALGORITHM_NAMES,
                   metavar="NAME", help=f"algorithms to run (default: iterated plain ipopt); known: "
                                        f"{', '.join(ALGORITHM_NAMES)}")
    p.add_argument("--horizons", nargs="+", type=_int_type("an integer >= 1", minimum=1), default=[3], metavar="N",
                   help="prediction horizons (default: 3)")
    p.add_argument("--scenarios", nargs="+", default=["climb_forward_land"], choices=list(SCENARIOS), metavar="NAME",
                   help=f"maneuvers (default: climb_forward_land); known: {', '.join(SCENARIOS)}")
    p.add_argument("--seeds", type=_int_type("an integer >= 1", minimum=1), default=1, metavar="K",
                   help="wind seeds 0 .. K-1 (default: 1)")
    p.add_argument("--seed-list", nargs="+", type=_int_type("an integer in [0, 2**63)", minimum=0,
                                                            maximum=2**63 - 1),
                   metavar="S", help="explicit wind seeds (overrides --seeds)")
    p.add_argument("--amplitudes", nargs="+", type=_number_type("a positive finite number (N)"), default=[1.0],
                   metavar="A", help="wind amplitudes in N (default: 1, the paper's)")
    p.add_argument("--sweep", action="store_true",
                   help="robustness sweep: fly the amplitudes in increasing order, drop an algorithm once its success "
                        "rate is 0, and add amplitudes until every algorithm has failed")
    p.add_argument("--amplitude-step", type=_number_type(f"a finite number >= {MIN_AMPLITUDE_STEP:g} (N)",
                                                         minimum=MIN_AMPLITUDE_STEP, strict=False),
                   metavar="A", help="spacing of the amplitudes --sweep adds (N)")
    p.add_argument("--max-amplitude", type=_number_type("a positive finite number (N)"), metavar="A",
                   help="largest amplitude of --sweep (N; default 20)")
    p.add_argument("--n-steps", type=_int_type("an integer >= 1", minimum=1), metavar="K",
                   help="steps per run (default: the whole maneuver)")
    p.add_argument("--fast", action="store_true", help=f"{FAST_STEPS}-step runs, a smoke test (CONTRACTIVE_MPC_FAST=1 "
                                                      "also turns it on)")
    p.add_argument("--landing-bound", type=_number_type("a positive finite number (m)"), default=LANDING_BOUND,
                   metavar="M",
                   help=f"touchdown horizontal error bound of the success criterion, m (default: {LANDING_BOUND})")
    p.add_argument("--solver", default="auto",
                   help="cvxpy solver of the convex-programming controllers (auto: the package's choice per problem)")
    p.add_argument("--jobs", type=_jobs_type, default=-1, metavar="J",
                   help="parallel worker processes (joblib; default -1: all cores; 1 for timing)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on an existing Dask cluster, e.g. tcp://host:8786 (needs dask[distributed])")
    p.add_argument("--scheduler-timeout", type=_number_type("a positive finite number of seconds"),
                   default=SCHEDULER_TIMEOUT, metavar="S",
                   help=f"seconds to wait for the scheduler to answer (default: {SCHEDULER_TIMEOUT:g})")
    p.add_argument("--out", type=Path, default=Path("compare"), metavar="DIR",
                   help="results folder: compare_cases.jsonl, runs/, compare_runs.csv, compare_summary.csv and "
                        "compare.png (default: ./compare)")
    p.add_argument("--resume", action="store_true",
                   help="continue the comparison in --out: run only the cases it has not finished")
    p.add_argument("--no-runs", action="store_true", help="do not save each case's log into DIR/runs/")
    p.add_argument("--no-plot", action="store_true", help="do not write compare.png")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_compare, parser=p)
    return p


def _resume_command(args) -> str:
    argv = list(getattr(args, "argv", None) or ["compare", "--out", str(args.out)])
    if "--resume" not in argv:
        argv.append("--resume")
    return "python -m contractive_mpc " + shlex.join(argv)


def _cmd_compare(args) -> int:
    from ..errors import ComparisonInterrupted, ContractiveMPCError
    from ..settings import fast_mode
    from .api import EQUAL_ACCURACY_TOLERANCE, compare, equal_accuracy_ratio, robustness_sweep
    from .results import SUMMARY_CSV
    from .store import RESULTS_FILE, ResultStore

    if not args.sweep:
        for option, value in (("--amplitude-step", args.amplitude_step), ("--max-amplitude", args.max_amplitude)):
            if value is not None:
                args.parser.error(f"{option}: applies to --sweep only")
    seeds = list(dict.fromkeys(args.seed_list)) if args.seed_list else list(range(args.seeds))
    n_steps = args.n_steps
    if n_steps is None and (args.fast or fast_mode()):
        n_steps = FAST_STEPS
    start = time.perf_counter()
    common = {"n_steps": n_steps, "n_jobs": args.jobs, "scheduler": args.scheduler, "progress": not args.quiet,
              "solver": args.solver, "landing_bound": args.landing_bound, "scheduler_timeout": args.scheduler_timeout}
    try:
        store = ResultStore(args.out, resume=args.resume, save_runs=not args.no_runs)
        if args.sweep:
            result = robustness_sweep(args.algorithms, args.amplitudes, seeds, horizon=args.horizons,
                                          scenario=args.scenarios, amplitude_step=args.amplitude_step,
                                          max_amplitude=20.0 if args.max_amplitude is None else args.max_amplitude,
                                          out=store, **common)
        else:
            result = compare(args.algorithms, args.horizons, args.scenarios, seeds, args.amplitudes, out=store,
                                 **common)
    except ComparisonInterrupted as exc:
        print(f"\ncompare: {exc}; every finished case is kept in {args.out}/{RESULTS_FILE} (tables: "
              f"{args.out}/{SUMMARY_CSV}).\nResume with:\n  {_resume_command(args)}", file=sys.stderr)
        return 130
    except (ContractiveMPCError, ValueError, ImportError) as exc:
        print(f"compare: error: {exc}", file=sys.stderr)
        return 2
    elapsed = time.perf_counter() - start
    print(result.format_table())
    if len({r["wind_N"] for r in result.rows}) > 1 or args.sweep:
        print()
        print(result.format_success_table(title=f"Success rate per wind amplitude ({len(seeds)} seeds; touchdown "
                                                f"horizontal error < {args.landing_bound:g} m)"))
    for peer in ("ipopt", "cannon"):
        if peer in args.algorithms and "iterated" in args.algorithms and 3 in args.horizons:
            ratio = equal_accuracy_ratio(result, peer=peer)
            if ratio["peer_N"] is not None:
                print(f"\n{peer} matches the RMS error of iterated (N = 3, {ratio['reference_rms_m']:.3f} m, "
                      f"within {100 * EQUAL_ACCURACY_TOLERANCE:g} %) at "
                      f"N = {ratio['peer_N']} ({ratio['peer_rms_m']:.3f} m): median time per step "
                      f"{ratio['peer_ms']:.2f} ms vs {ratio['reference_ms']:.2f} ms, ratio {ratio['ratio']:.2f}")
            else:
                print(f"\n{peer} does not reach the RMS error of iterated (N = 3) at the horizons run")
    lost = sum(bool(r["lost"]) for r in result.rows)
    if lost:
        print(f"\n{lost} of {len(result.rows)} flight(s) lost (position error above the lost-flight bound, "
              "see the 'lost' column)")
    runs, summary = store.write_tables(result.rows)
    print(f"\nwrote {runs} and {summary} ({store.cases_path}: {store.n_finished} finished case(s))")
    if not args.no_plot:
        caption = (f"{', '.join(args.scenarios)}; {len(seeds)} seed(s); runs of "
                   f"{n_steps if n_steps else 'full'} steps. Timings from one run; compare ratios, not absolutes.")
        result.plot(args.out / "compare.png", caption=caption)
        print(f"wrote {args.out / 'compare.png'}")
    print(f"{len(result.rows)} run(s) in {elapsed:.1f} s")
    return 0
