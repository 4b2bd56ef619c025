"""The entry points of a comparison: :func:`compare`, :func:`robustness_sweep`, :func:`equal_accuracy_ratio`.

Each checks every argument before the first case (the grid, the engine, the results folder,
the controllers), then runs the grid (:mod:`contractive_mpc.compare.store`); the sweep flies
the wind amplitudes in increasing order until every algorithm has failed, on a ladder of at
most :data:`MAX_SWEEP_AMPLITUDES` amplitudes. This is the top layer of
:mod:`contractive_mpc.compare`: nothing in the package imports it but ``__init__`` and ``cli``.
"""

from __future__ import annotations

import itertools
import math
import sys
from collections.abc import Callable, Iterable

import numpy as np

from ..errors import ComparisonInterrupted, InvalidInputError
from ..validation import flag, integer, number, positive_float
from .cases import LANDING_BOUND, _checked_grid, _grid, _scenario_lengths
from .controllers import _check_controllers
from .engines import SCHEDULER_TIMEOUT, _Engine, _refuse_instances_in_workers
from .results import Comparison, _pct
from .store import _run_grid, _store

__all__ = ["EQUAL_ACCURACY_TOLERANCE", "MAX_SWEEP_AMPLITUDES", "MIN_AMPLITUDE_STEP", "compare",
           "equal_accuracy_ratio", "robustness_sweep"]

#: Relative RMS difference within which two controllers count as equally accurate.
EQUAL_ACCURACY_TOLERANCE = 0.02
#: Most amplitudes one sweep flies per horizon and maneuver (the ladder is checked before the first case).
MAX_SWEEP_AMPLITUDES = 200
#: Smallest spacing of the amplitudes a sweep adds (N); amplitudes are rounded to 1e-9 N.
MIN_AMPLITUDE_STEP = 1e-6


def compare(algorithms: Iterable = ("iterated", "plain", "ipopt"), horizons: Iterable[int] = (3,),
            scenarios: Iterable[str] = ("climb_forward_land",), seeds: Iterable[int] = (0,),
            wind_amplitudes: Iterable[float] = (1.0,), *, n_steps: int | None = None, n_jobs: int = 1,
            scheduler=None, progress: bool = False, solver: str = "auto",
            landing_bound: float = LANDING_BOUND, out=None, resume: bool = False, keep_runs: bool = True,
            callback: Callable[[dict], None] | None = None,
            scheduler_timeout: float = SCHEDULER_TIMEOUT) -> Comparison:
    """Run a grid of algorithms x horizons x scenarios x wind amplitudes x seeds.

    Parameters
    ----------
    algorithms : iterable or mapping
        Names from :data:`ALGORITHM_NAMES`, factories ``factory(model, scenario, horizon)``,
        controller instances, or a mapping ``{label: any of these}`` (module docstring).
    horizons : iterable of int
        Prediction horizons N (of the names and factories; an instance flies at its own).
    scenarios : iterable of str
        Keys of :data:`contractive_mpc.scenarios.SCENARIOS`.
    seeds : iterable of int
        Wind seeds; each algorithm flies every one of them.
    wind_amplitudes : iterable of float
        Wind bounds (N).
    n_steps : int, optional
        Steps per run (the whole scenario by default).
    n_jobs : int, optional
        joblib worker processes (``-1``: all cores; ``1``: this process).
    scheduler : str or distributed.Client, optional
        Run on this Dask cluster instead (see :func:`run_cases`).
    progress : bool, optional
        Show a progress bar (on a terminal).
    solver : str, optional
        cvxpy solver of the convex-programming controllers.
    landing_bound : float, optional
        Horizontal touchdown error of the success criterion (m).
    out : str or os.PathLike or ResultStore, optional
        Results folder: every finished case is written there as it completes, and the
        tables at the end (module docstring, "Results on disk").
    resume : bool, optional
        Continue the comparison in ``out``: run only the cases its log lacks.
    keep_runs : bool, optional
        Keep the :class:`~contractive_mpc.simulation.SimulationResult` of every case in
        :attr:`Comparison.runs` (read back from ``out/runs`` for resumed cases).
    callback : callable, optional
        ``callback(row)``, called in this process after each finished case was recorded.
    scheduler_timeout : float, optional
        Seconds to wait for the scheduler to answer.

    Returns
    -------
    Comparison
        The rows and, with ``keep_runs``, the runs.

    Raises
    ------
    InvalidInputError
        Before the first case, for any bad argument (module docstring, "Before the first case").
    SchedulerUnreachableError
        When the scheduler does not answer within ``scheduler_timeout`` seconds.
    ComparisonInterrupted
        On Ctrl-C, after the workers stopped and the finished cases were written.

    Examples
    --------
    >>> c = compare(["iterated", "plain"], seeds=[0, 1], n_steps=40)  # doctest: +SKIP
    >>> print(c.format_table())  # doctest: +SKIP
    >>> fig = c.plot()  # doctest: +SKIP
    >>> c.run("iterated", seed=0).summary()  # doctest: +SKIP
    """
    grid = _checked_grid(algorithms, horizons, scenarios, seeds, wind_amplitudes, n_steps, solver, landing_bound,
                         False)
    cases = _grid(*grid)
    progress, keep_runs = flag("progress", progress), flag("keep_runs", keep_runs)
    if callback is not None and not callable(callback):
        raise InvalidInputError(f"callback: expected a callable(row), got {type(callback).__name__}")
    engine = _Engine(n_jobs, scheduler, scheduler_timeout)
    try:
        _refuse_instances_in_workers(cases, engine)
        store = _store(out, resume)
        _check_controllers(cases, in_process=engine.in_process)
        return _run_grid(cases, engine, store, keep_runs=keep_runs, progress=progress, desc="compare",
                         callback=callback)
    finally:
        engine.close()


def robustness_sweep(algorithms: Iterable = ("iterated", "plain", "ipopt", "cannon"),
                     wind_amplitudes: Iterable[float] = (1.0, 2.0, 3.0, 4.0), seeds: Iterable[int] = range(50), *,
                     horizon: int | Iterable[int] = 3, scenario: str | Iterable[str] = "climb_forward_land",
                     n_steps: int | None = None, until_failure: bool = True, amplitude_step: float | None = None,
                     max_amplitude: float = 20.0, n_jobs: int = 1, scheduler=None, progress: bool = False,
                     solver: str = "auto", landing_bound: float = LANDING_BOUND, stop_on_failure: bool = True,
                     out=None, resume: bool = False, keep_runs: bool = False,
                     callback: Callable[[dict], None] | None = None,
                     scheduler_timeout: float = SCHEDULER_TIMEOUT) -> Comparison:
    """Success rate per wind amplitude, raising the amplitude until each algorithm fails.

    The amplitudes are flown in increasing order, for each horizon and maneuver in turn. An
    algorithm whose success rate has dropped to 0 is not flown at higher amplitudes. With
    ``until_failure``, amplitudes beyond the given ones are added (``amplitude_step`` apart,
    by default the last given spacing) while some algorithm still succeeds, up to
    ``max_amplitude``. The ladder is checked before the first case: at most
    :data:`MAX_SWEEP_AMPLITUDES` amplitudes, so the sweep ends.

    Parameters
    ----------
    algorithms : iterable or mapping
        As for :func:`compare`.
    wind_amplitudes : iterable of float
        Amplitudes (N) to fly first, each at most ``max_amplitude``.
    seeds : iterable of int
        Wind seeds per algorithm and amplitude (50 by default).
    horizon : int or iterable of int, optional
        Prediction horizon(s); each is swept on its own.
    scenario : str or iterable of str, optional
        The maneuver(s) (Sec. 5.1 by default); each is swept on its own.
    n_steps : int, optional
        Steps per run. With ``until_failure`` it must reach the touchdown (a run that ends
        before cannot be judged, and the sweep would never see a failure).
    until_failure : bool, optional
        Extend the amplitudes until every algorithm has failed.
    amplitude_step : float, optional
        Spacing of the added amplitudes (N), at least :data:`MIN_AMPLITUDE_STEP`.
    max_amplitude : float, optional
        Largest amplitude flown (N).
    n_jobs, scheduler, solver, landing_bound, out, resume, callback, scheduler_timeout
        As for :func:`compare`.
    progress : bool, optional
        A progress bar per amplitude (on a terminal) and, on standard error, one line with
        the success rates after each amplitude.
    stop_on_failure : bool, optional
        End each run at its first failed step (:class:`Case`); the success rates do not
        change, the error and time statistics of failed runs then cover their steps up to
        the failure only.
    keep_runs : bool, optional
        Keep every run's log in memory (off by default: a sweep has many).

    Returns
    -------
    Comparison
        All runs; :meth:`Comparison.format_success_table` gives the sweep.

    Raises
    ------
    InvalidInputError, SchedulerUnreachableError, ComparisonInterrupted
        As for :func:`compare`; also for an amplitude above ``max_amplitude``, a ladder of more
        than :data:`MAX_SWEEP_AMPLITUDES` amplitudes, or runs too short to be judged.
    """
    horizons = [horizon] if isinstance(horizon, (int, np.integer)) and not isinstance(horizon, bool) else horizon
    scenarios = [scenario] if isinstance(scenario, str) else scenario
    entries, horizons, scenarios, seeds, amplitudes, settings = _checked_grid(
        algorithms, horizons, scenarios, seeds, wind_amplitudes, n_steps, solver, landing_bound, stop_on_failure)
    until_failure = flag("until_failure", until_failure)
    progress, keep_runs = flag("progress", progress), flag("keep_runs", keep_runs)
    if callback is not None and not callable(callback):
        raise InvalidInputError(f"callback: expected a callable(row), got {type(callback).__name__}")
    max_amplitude = positive_float("max_amplitude", max_amplitude)
    amplitudes = sorted(amplitudes)
    if amplitudes[-1] > max_amplitude:
        raise InvalidInputError(f"wind_amplitudes: {amplitudes[-1]:g} N is above max_amplitude = {max_amplitude:g} N")
    if amplitude_step is None:
        step = amplitudes[-1] - amplitudes[-2] if len(amplitudes) > 1 else 1.0
    else:
        step = number("amplitude_step", amplitude_step, minimum=MIN_AMPLITUDE_STEP,
                      expected=f"a finite number >= {MIN_AMPLITUDE_STEP:g} (N)")
    extra = int(math.floor((max_amplitude - amplitudes[-1]) / step + 1e-9)) if until_failure else 0
    if len(amplitudes) + extra > MAX_SWEEP_AMPLITUDES:
        raise InvalidInputError(f"amplitude_step: {step:g} N from {amplitudes[-1]:g} N to max_amplitude = "
                                f"{max_amplitude:g} N makes {len(amplitudes) + extra} amplitudes; at most "
                                f"{MAX_SWEEP_AMPLITUDES} (raise amplitude_step or lower max_amplitude)")
    if until_failure and settings["n_steps"] is not None:
        for name, (_, k_td) in _scenario_lengths(scenarios).items():
            if settings["n_steps"] < k_td:
                raise InvalidInputError(f"n_steps: {settings['n_steps']} steps end before the touchdown of {name} "
                                        f"(step {k_td}): no run could be judged and the sweep would fly every "
                                        "amplitude up to max_amplitude; run the whole maneuver or until_failure=False")
    engine = _Engine(n_jobs, scheduler, scheduler_timeout)
    try:
        all_cases = _grid(entries, horizons, scenarios, seeds, amplitudes[:1], settings)
        _refuse_instances_in_workers(all_cases, engine)
        store = _store(out, resume)
        _check_controllers(all_cases, in_process=engine.in_process)
        rows, runs = [], []
        try:
            for N, sc in itertools.product(horizons, scenarios):
                part = _sweep_one(entries, N, sc, seeds, amplitudes, step, extra, settings, max_amplitude, engine,
                                  store, keep_runs=keep_runs, progress=progress, callback=callback)
                rows += part.rows
                runs += part.runs
        except ComparisonInterrupted as exc:
            _prepend(exc, rows, runs)
            raise
        return Comparison(rows, runs)
    finally:
        engine.close()


def _sweep_one(entries, N, scenario, seeds, given, step, extra, settings, max_amplitude, engine, store, *,
               keep_runs, progress, callback) -> Comparison:
    """One horizon and maneuver of :func:`robustness_sweep`."""
    alive = list(entries)
    amplitudes = list(given)
    rows, runs = [], []
    i = added = 0
    while alive and i < len(amplitudes):
        amp = amplitudes[i]
        cases = _grid(alive, [N], [scenario], seeds, [amp], settings)
        try:
            part = _run_grid(cases, engine, store, keep_runs=keep_runs, progress=progress, desc=f"sweep {amp:g} N",
                             callback=callback)
        except ComparisonInterrupted as exc:
            _prepend(exc, rows, runs)
            raise
        rows += part.rows
        runs += part.runs
        line = []
        for entry in list(alive):
            judged = [r["success"] for r in part.rows if r["algorithm"] == entry[0] and r["success"] is not None]
            line.append(f"{entry[0]} {_pct(float(np.mean(judged)) if judged else float('nan'))}")
            if judged and not any(judged):
                alive.remove(entry)
        if progress:
            print(f"sweep N = {N}, {scenario}, {amp:g} N: " + ", ".join(line), file=sys.stderr, flush=True)
        i += 1
        if i == len(amplitudes) and alive and added < extra:
            added += 1
            nxt = round(given[-1] + added * step, 9)  # from the last given amplitude: no accumulated rounding
            if nxt <= max_amplitude + 1e-9:
                amplitudes.append(nxt)
    return Comparison(rows, runs)


def _prepend(exc: ComparisonInterrupted, rows: list, runs: list) -> None:
    """Add the cases finished before the interrupted grid to the interruption's comparison."""
    done = exc.comparison
    exc.comparison = Comparison(rows + done.rows, runs + done.runs)
    exc.finished += len(rows)
    exc.total += len(rows)
    exc.args = (f"interrupted: {exc.finished} case(s) finished",)


def equal_accuracy_ratio(comparison: Comparison, *, reference: str = "iterated", reference_horizon: int = 3,
                         peer: str = "ipopt", tolerance: float = EQUAL_ACCURACY_TOLERANCE, scenario: str | None = None,
                         wind_amplitude: float | None = None) -> dict:
    """Compute ratio of a peer against a reference at equal tracking accuracy.

    The peer's horizon is the smallest N of the comparison at which its mean RMS position
    error is at most the reference's times ``1 + tolerance``.

    Parameters
    ----------
    comparison : Comparison
        Must contain the reference at ``reference_horizon`` and the peer at several N.
    reference, peer : str
        Algorithm labels.
    reference_horizon : int, optional
        N of the reference.
    tolerance : float, optional
        Relative slack on the RMS error (:data:`EQUAL_ACCURACY_TOLERANCE`, 2 %: RMS errors of
        the same maneuver that differ by less move with the wind seed).
    scenario : str, optional
        Restrict to one scenario (the first one by default).
    wind_amplitude : float, optional
        Restrict to one amplitude (the first one by default).

    Returns
    -------
    dict
        ``reference_rms_m``, ``reference_ms``, ``peer_N`` (None when no horizon matches),
        ``peer_rms_m``, ``peer_ms``, ``ratio`` (peer time / reference time, median per step)
        and ``peer_by_N`` (N -> (RMS, median ms)).
    """
    if not isinstance(comparison, Comparison):
        raise InvalidInputError(f"comparison: expected a Comparison, got {type(comparison).__name__}")
    for name, value in (("reference", reference), ("peer", peer)):
        if not isinstance(value, str):
            raise InvalidInputError(f"{name}: expected an algorithm label (str), got {value!r}")
    reference_horizon = integer("reference_horizon", reference_horizon, minimum=1)
    tolerance = number("tolerance", tolerance, minimum=0.0, expected="a finite number >= 0")
    summary = comparison.summary()
    if not summary:
        raise InvalidInputError("comparison: has no rows")
    scenario = scenario or summary[0]["scenario"]
    wind = wind_amplitude if wind_amplitude is not None else summary[0]["wind_N"]
    sel = [s for s in summary if s["scenario"] == scenario and s["wind_N"] == wind]
    ref = [s for s in sel if s["algorithm"] == reference and s["N"] == reference_horizon]
    if not ref:
        raise InvalidInputError(f"the comparison has no {reference} run at N = {reference_horizon}")
    ref = ref[0]
    peers = sorted((s for s in sel if s["algorithm"] == peer), key=lambda s: s["N"])
    by_n = {s["N"]: (s["rms_error_m"], s["step_median_ms"]) for s in peers}
    match = next((s for s in peers if s["rms_error_m"] <= ref["rms_error_m"] * (1 + tolerance)), None)
    return {
        "reference": reference, "reference_N": reference_horizon, "reference_rms_m": ref["rms_error_m"],
        "reference_ms": ref["step_median_ms"], "peer": peer, "peer_N": None if match is None else match["N"],
        "peer_rms_m": float("nan") if match is None else match["rms_error_m"],
        "peer_ms": float("nan") if match is None else match["step_median_ms"],
        "ratio": float("nan") if match is None else match["step_median_ms"] / ref["step_median_ms"],
        "peer_by_N": by_n,
    }
