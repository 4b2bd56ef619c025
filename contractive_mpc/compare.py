"""Side-by-side comparison of the controllers of Sec. 5.3, on identical disturbance realisations.

A comparison is a grid of *cases*: algorithms x horizons x scenarios x wind amplitudes x wind
seeds. Every case builds its scenario from ``(scenario, seed, wind_amplitude)``, so all the
algorithms of one grid point fly the very same wind realisation (the scenario draws it from
its seed, :func:`~contractive_mpc.scenarios.colored_wind`), and runs one closed loop with
:func:`~contractive_mpc.simulation.simulate`. The result of a case is one row of
:data:`COLUMNS` and, when kept, its :class:`~contractive_mpc.simulation.SimulationResult`;
:class:`Comparison` aggregates the rows over seeds, prints the table, writes CSV files and
draws a figure.

Algorithms
----------
An entry of ``algorithms`` is one of

- a **name** of :data:`ALGORITHM_NAMES`: the package's four (``plain``, ``contractive``,
  ``tube``, ``iterated``) and the two peers of :mod:`contractive_mpc.baselines` (``ipopt``,
  full nonlinear NMPC with CasADi + IPOPT; ``cannon``, the robust tube NMPC of Cannon et
  al.), built by :func:`make_controller` from the scenario's ``Q``, ``R`` and wind bound;
- a **factory**, ``factory(model, scenario, horizon) -> controller``: called once per
  horizon, maneuver and amplitude in each process that runs its cases (the scenario it
  is given is the seed-0 one: ``Q``, ``R`` and ``wind_bound`` do not depend on the seed).
  This is what runs in parallel: the factory is pickled to the workers (joblib and Dask
  use cloudpickle: a lambda or a closure travels by value, a module-level function by
  name, so its module must be importable there) and builds its controller there, where
  its cvxpy problem is compiled once per process. Shipping a built controller would pickle
  its compiled problem for every case;
- a **controller instance** (anything with ``model``, ``horizon``, ``reset()`` and
  ``solve()``): flown as it is, at its own horizon (``horizons`` does not apply to it),
  and only in this process: with ``n_jobs != 1`` or a scheduler it is refused with a
  pointer to the factory form.

A mapping ``{label: entry}`` names the entries; otherwise the label is the name, the
controller's ``name`` attribute, or the factory's ``name`` or ``__name__``. Labels must be
unique: they identify the rows, and the cases when a run is resumed.

Before the first case
---------------------
Every argument is checked before anything runs (:mod:`contractive_mpc.validation`, the
package's rule: a typed error naming the argument, no silent coercion): the axes of the
grid, ``n_steps`` against each maneuver's length, ``n_jobs``, ``landing_bound``, the
results folder ``out`` (not a file, not under a file, writable, and not holding an earlier
comparison unless ``resume``), the sweep's amplitude ladder (it has a guaranteed end:
at most :data:`MAX_SWEEP_AMPLITUDES` amplitudes), the Dask scheduler (connected within
``scheduler_timeout`` seconds, else :class:`~contractive_mpc.errors.SchedulerUnreachableError`),
and every controller: each (algorithm, horizon) is built once, so an algorithm that cannot
take the solver (``solver="OSQP"`` with a cone problem), bad options or a horizon too large
for the memory fail here, not after the other cases ran. Run in this process, the
controllers built for the check are the ones the cases use.

Results on disk; Ctrl-C; resuming
---------------------------------
With ``out`` every finished case is appended, as it completes, as one JSON line to
``out/compare_cases.jsonl`` (:data:`RESULTS_FILE`; flushed and fsynced, its run's log saved
before it in ``out/runs/``), and the tables ``compare_runs.csv`` and ``compare_summary.csv``
are rewritten atomically every :data:`TABLE_INTERVAL` seconds and at the end. Ctrl-C (a
``KeyboardInterrupt``) stops the workers, writes the tables of the finished cases and
raises :class:`~contractive_mpc.errors.ComparisonInterrupted` (itself a
``KeyboardInterrupt``) carrying them. ``resume=True`` reads the log back and runs only the
cases it lacks, so the final table is that of an uninterrupted run: the finished rows are
the stored ones, exactly, and every case is a deterministic function of its settings (the
wind is drawn from the seed). A case is identified by its label and settings
(:attr:`Case.key`): resuming with other settings runs the new cases and leaves the stored
ones out of the table.

Parallelism
-----------
Cases are independent. They run in this process (``n_jobs=1``, the setting for timing), in
``joblib`` worker processes (``n_jobs``), or on a Dask cluster given its scheduler address
(``scheduler="tcp://host:8786"``, or a ``distributed.Client``). On Dask each case is
submitted with :data:`DASK_RETRIES` retries, and the cases of a worker that dies are
rescheduled on the others by the scheduler, so a lost worker loses no case. Each worker
process keeps one controller per configuration (the CasADi functions and the compiled cvxpy
problems are built once per process, not per case); ``simulate`` resets it before every
run. Timings measured while other work shares the cores are inflated: compare ratios within
one run, and time with ``n_jobs=1`` on a quiet machine (``benchmarks/bench_compare.py``).

Timings and the warm-up
-----------------------
Before its clock starts, a case calls the controller's ``precompute(x_ref)`` when it has
one, with the maneuver's reference states ``scenario.reference(scenario.times)[0]``, so
work done once per heading (terminal weights) is not timed; step 0, which compiles the
problem in a fresh process, is excluded from the statistics and reported as
``first_step_ms``.

Success of a run
----------------
Evaluated at the touchdown time ``scenario.values["touchdown_time"]`` (the model has no
ground contact and after touchdown the gusts move the hovering vehicle by up to 0.3 m):

- no failed step: the run completed (no exception, no NaN) and no step fell back to its
  warm start;
- the altitude at touchdown is within :data:`GROUND_TOLERANCE` (0.05 m) of the ground, and
  it was never below ``-GROUND_TOLERANCE`` before;
- the horizontal distance to the reference at touchdown is below ``landing_bound``
  (:data:`LANDING_BOUND`, 0.5 m: a landing pad of 1 m diameter).

A run that ends before touchdown (a shortened ``n_steps``) has its landing columns taken at
its last state and ``success`` empty (``None``): it cannot be judged. Independently of
success, ``lost`` flags a flight that left the 1.5 m tube around its reference
(:data:`~contractive_mpc.simulation.LOST_POSITION_ERROR`) or blew up, and ``lost_at_s``
says when; the summary counts them.
"""

from __future__ import annotations

import csv
import hashlib
import io as _stdio
import itertools
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from .errors import (
    ComparisonInterrupted,
    ContractiveMPCError,
    InvalidInputError,
    ProblemTooLargeError,
    SchedulerUnreachableError,
)
from .io import append_line, atomic_open, atomic_write_text, save_figure
from .validation import flag, integer, integers, number, numbers_list, positive_float

__all__ = [
    "ALGORITHM_NAMES", "COLUMNS", "DASK_RETRIES", "EQUAL_ACCURACY_TOLERANCE", "GROUND_TOLERANCE", "LANDING_BOUND",
    "MAX_SWEEP_AMPLITUDES", "RESULTS_FILE", "SCHEDULER_TIMEOUT", "SUMMARY_COLUMNS", "TABLE_INTERVAL",
    "Case", "Comparison", "ResultStore",
    "compare", "equal_accuracy_ratio", "make_cases", "make_controller", "markdown_table", "robustness_sweep",
    "run_case", "run_cases", "wind_id",
]

#: Algorithms the harness knows, in the order tables list them.
ALGORITHM_NAMES = ("iterated", "tube", "contractive", "plain", "ipopt", "cannon")
#: Algorithms that take the wind bound (robust tubes).
ROBUST = ("tube", "iterated", "cannon")
#: Altitude tolerance of the success criterion (m).
GROUND_TOLERANCE = 0.05
#: Default bound of the horizontal touchdown error of the success criterion (m).
LANDING_BOUND = 0.5
#: Relative RMS difference within which two controllers count as equally accurate.
EQUAL_ACCURACY_TOLERANCE = 0.02
#: Most amplitudes one sweep flies per horizon and maneuver (the ladder is checked before the first case).
MAX_SWEEP_AMPLITUDES = 200
#: Smallest spacing of the amplitudes a sweep adds (N); amplitudes are rounded to 1e-9 N.
MIN_AMPLITUDE_STEP = 1e-6
#: Retries of a Dask case whose execution raised (a worker that dies has its cases rescheduled anyway).
DASK_RETRIES = 3
#: Seconds to wait for a Dask scheduler to answer before refusing it.
SCHEDULER_TIMEOUT = 10.0
#: The append-only per-case log in a results folder, one JSON line per finished case.
RESULTS_FILE = "compare_cases.jsonl"
#: The tables written (atomically) into a results folder.
RUNS_CSV, SUMMARY_CSV = "compare_runs.csv", "compare_summary.csv"
#: Folder of the runs' logs (``SimulationResult.save``) in a results folder.
RUNS_FOLDER = "runs"
#: Seconds between two rewrites of the tables while a comparison runs (they are always written at the end).
TABLE_INTERVAL = 30.0

#: Columns of one run (one row of :attr:`Comparison.rows`), in CSV order.
COLUMNS = (
    "algorithm", "N", "scenario", "wind_N", "seed", "wind_id", "steps", "completed", "error",
    "rms_error_m", "max_error_m", "landing_error_m", "touchdown_altitude_m", "min_altitude_m", "evaluated_at_s",
    "step_median_ms", "step_p95_ms", "step_max_ms", "first_step_ms", "solves_per_step",
    "contractive_active", "fallbacks", "lost", "lost_at_s", "success", "failure", "wall_s",
)  # fmt: skip

#: Columns of the aggregated table (one row per algorithm, N, scenario and wind amplitude).
SUMMARY_COLUMNS = (
    "algorithm", "N", "scenario", "wind_N", "runs", "success_rate", "lost",
    "rms_error_m", "max_error_m", "landing_error_m",
    "step_median_ms", "step_p95_ms", "step_max_ms", "solves_per_step", "contractive_active", "fallbacks",
)  # fmt: skip

#: Columns whose values are wall-clock times: they differ between any two runs of the same case.
TIMING_COLUMNS = ("step_median_ms", "step_p95_ms", "step_max_ms", "first_step_ms", "wall_s")


# ---------------------------------------------------------------------------------------------
# Cases
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Case:
    """One closed-loop run of the grid.

    Attributes
    ----------
    algorithm : str
        A name of :data:`ALGORITHM_NAMES`, or the label of a factory or controller instance.
    horizon : int
        Prediction horizon N.
    scenario : str
        A key of :data:`contractive_mpc.scenarios.SCENARIOS`.
    seed : int
        Seed of the wind realisation.
    wind_amplitude : float
        Bound of every wind component (N); also the robust controllers' ``wind_bound``.
    n_steps : int or None
        Steps to run; the whole scenario when None.
    solver : str
        cvxpy solver of the package's algorithms and of ``cannon`` (IPOPT ignores it).
    landing_bound : float
        Horizontal touchdown error of the success criterion (m).
    options : tuple of (str, object)
        Extra keyword arguments of the controller, as sorted pairs (hashable).
    stop_on_failure : bool
        End the run at its first failed step (a fallback) or when the vehicle goes below
        ``-GROUND_TOLERANCE`` before touchdown: the run cannot succeed any more, and a sweep
        spends its time on the runs that can. The row then has fewer ``steps``.
    controller : callable or Controller or None
        The factory or instance behind a label that is not a name of :data:`ALGORITHM_NAMES`
        (not part of the case's identity: equal cases have equal labels and settings).
    """

    algorithm: str
    horizon: int = 3
    scenario: str = "climb_forward_land"
    seed: int = 0
    wind_amplitude: float = 1.0
    n_steps: int | None = None
    solver: str = "auto"
    landing_bound: float = LANDING_BOUND
    options: tuple = field(default=())
    stop_on_failure: bool = False
    controller: object = field(default=None, compare=False, repr=False)

    @property
    def key(self) -> str:
        """The case's identity as a string: label and settings (the results log and ``resume`` use it)."""
        return (f"{self.algorithm}|N={self.horizon}|{self.scenario}|wind={self.wind_amplitude!r}|seed={self.seed}"
                f"|steps={self.n_steps}|{self.solver}|landing={self.landing_bound!r}|options={self.options!r}"
                f"|stop={self.stop_on_failure}")

    def settings(self) -> dict:
        """The case's fields as a dict, without the controller object (for the results log)."""
        out = {k: v for k, v in asdict(self).items() if k != "controller"}
        out["options"] = [list(p) for p in self.options]
        return out


def _is_controller(obj) -> bool:
    return all(hasattr(obj, a) for a in ("model", "horizon", "solve", "reset"))


def _resolve_algorithms(algorithms) -> list[tuple[str, object]]:
    """``[(label, None | factory | instance)]`` from the ``algorithms`` argument, checked."""
    if isinstance(algorithms, Mapping):
        entries = list(algorithms.items())
        bad = [k for k, _ in entries if not isinstance(k, str) or not k]
        if bad:
            raise InvalidInputError(f"algorithms: expected non-empty string labels, got {bad[0]!r}")
    elif isinstance(algorithms, (str, bytes)) or _is_controller(algorithms) or callable(algorithms):
        raise InvalidInputError(f"algorithms: expected a list (or a mapping label -> algorithm), got "
                                f"{type(algorithms).__name__} {algorithms!r:.60}; write [{algorithms!r:.60}]")
    elif isinstance(algorithms, Iterable):
        entries = [(None, a) for a in algorithms]
    else:
        raise InvalidInputError(f"algorithms: expected a list of names, controllers or factories, got "
                                f"{type(algorithms).__name__}")
    if not entries:
        raise InvalidInputError("algorithms: expected at least one algorithm")
    out = []
    for i, (label, entry) in enumerate(entries):
        where = f"algorithms[{label!r}]" if label is not None else f"algorithms[{i}]"
        if isinstance(entry, str):
            if entry not in ALGORITHM_NAMES:
                raise InvalidInputError(f"{where}: unknown algorithm {entry!r}; known: {', '.join(ALGORITHM_NAMES)} "
                                        "(or pass a controller or a factory(model, scenario, horizon))")
            if label is not None and label != entry:
                out.append((label, _NamedAlgorithm(entry)))
            else:
                out.append((entry, None))
        elif _is_controller(entry):
            out.append((label or str(getattr(entry, "name", type(entry).__name__)), entry))
        elif callable(entry):
            out.append((label or str(getattr(entry, "name", None) or getattr(entry, "__name__", type(entry).__name__)),
                        entry))
        else:
            raise InvalidInputError(f"{where}: expected a name of {ALGORITHM_NAMES}, a controller (model, horizon, "
                                    f"solve, reset) or a factory(model, scenario, horizon), got "
                                    f"{type(entry).__name__}")
    labels = [label for label, _ in out]
    dup = sorted({lab for lab in labels if labels.count(lab) > 1})
    if dup:
        raise InvalidInputError(f"algorithms: labels must be unique, {dup} appear more than once; pass a mapping "
                                "{label: algorithm} to name them")
    return out


class _NamedAlgorithm:
    """A built-in algorithm under another label (``{"plain N=3": "plain"}``): a picklable factory."""

    def __init__(self, name: str):
        self.name = name

    def __call__(self, model, scenario, horizon, **kwargs):
        return make_controller(self.name, model, scenario, horizon, **kwargs)


def _scenario_lengths(scenarios) -> dict[str, tuple[int, int]]:
    """``name -> (n_steps, touchdown step)`` of each maneuver (from its seed-0 scenario)."""
    from .scenarios import SCENARIOS

    out = {}
    for name in scenarios:
        sc = SCENARIOS[name](0)
        out[name] = (sc.n_steps, int(round(sc.values["touchdown_time"][0] / sc.Ts)))
    return out


def _checked_grid(algorithms, horizons, scenarios, seeds, wind_amplitudes, n_steps, solver, landing_bound,
                  stop_on_failure, options=None):
    """Check every axis and setting; return ``(entries, horizons, scenarios, seeds, amplitudes, settings)``."""
    from .scenarios import SCENARIOS

    entries = _resolve_algorithms(algorithms)
    horizons = list(dict.fromkeys(integers("horizons", horizons, minimum=1)))
    scenarios = list(dict.fromkeys(_strings("scenarios", scenarios)))
    bad = [s for s in scenarios if s not in SCENARIOS]
    if bad:
        raise InvalidInputError(f"scenarios: unknown {bad}; known: {', '.join(SCENARIOS)}")
    seeds = list(dict.fromkeys(_seeds(seeds)))
    amplitudes = list(dict.fromkeys(numbers_list("wind_amplitudes", wind_amplitudes, minimum=0.0,
                                                 exclusive_minimum=True, expected="a positive finite number (N)")))
    if n_steps is not None:
        n_steps = integer("n_steps", n_steps, minimum=1)
        for name, (length, _) in _scenario_lengths(scenarios).items():
            if n_steps > length:
                raise InvalidInputError(f"n_steps: the maneuver {name} has {length} steps, got {n_steps}")
    if not isinstance(solver, str) or not solver:
        raise InvalidInputError(f"solver: expected a solver name such as 'CLARABEL', got {solver!r}")
    landing_bound = positive_float("landing_bound", landing_bound)
    stop_on_failure = flag("stop_on_failure", stop_on_failure)
    if options is None:
        options = ()
    settings = {"n_steps": n_steps, "solver": solver, "landing_bound": landing_bound,
                "stop_on_failure": stop_on_failure, "options": options}
    return entries, horizons, scenarios, seeds, amplitudes, settings


def _strings(name: str, values) -> list[str]:
    if isinstance(values, (str, bytes)) or not isinstance(values, Iterable):
        raise InvalidInputError(f"{name}: expected a list of names, got {values!r}")
    values = list(values)
    if not values:
        raise InvalidInputError(f"{name}: expected at least one value")
    bad = [v for v in values if not isinstance(v, str)]
    if bad:
        raise InvalidInputError(f"{name}: expected names (str), got {bad[0]!r}")
    return values


def _seeds(values) -> list[int]:
    if isinstance(values, range):
        values = list(values)
    return integers("seeds", values, minimum=0, maximum=2**63 - 1,
                    expected="an integer in [0, 2**63) (seeds are stored as int64)")


def _grid(entries, horizons, scenarios, seeds, amplitudes, settings) -> list[Case]:
    """The cases, scenarios x amplitudes x algorithms x horizons x seeds (instances at their own horizon)."""
    cases = []
    for sc, amp, (label, obj) in itertools.product(scenarios, amplitudes, entries):
        hs = [int(obj.horizon)] if obj is not None and _is_controller(obj) else horizons
        for n, s in itertools.product(hs, seeds):
            cases.append(Case(label, n, sc, s, amp, settings["n_steps"], settings["solver"],
                              settings["landing_bound"], settings["options"], settings["stop_on_failure"], obj))
    return cases


def make_cases(algorithms: Iterable = ("iterated", "plain", "ipopt"), horizons: Iterable[int] = (3,),
               scenarios: Iterable[str] = ("climb_forward_land",), seeds: Iterable[int] = (0,),
               wind_amplitudes: Iterable[float] = (1.0,), *, n_steps: int | None = None, solver: str = "auto",
               landing_bound: float = LANDING_BOUND, stop_on_failure: bool = False) -> list[Case]:
    """The grid of cases, algorithms x horizons x scenarios x amplitudes x seeds.

    Parameters
    ----------
    algorithms : iterable or mapping
        Names of :data:`ALGORITHM_NAMES`, factories ``factory(model, scenario, horizon)`` or
        controller instances, or a mapping ``{label: any of these}`` (module docstring).
    horizons : iterable of int
        Prediction horizons (integers >= 1; an instance flies at its own).
    scenarios : iterable of str
        Keys of :data:`contractive_mpc.scenarios.SCENARIOS`.
    seeds : iterable of int
        Wind seeds, integers in ``[0, 2**63)``.
    wind_amplitudes : iterable of float
        Wind bounds (N), positive.
    n_steps : int, optional
        Steps per run (the whole scenario by default); at most the shortest maneuver's length.
    solver : str, optional
        cvxpy solver of the convex-programming controllers.
    landing_bound : float, optional
        Horizontal touchdown error of the success criterion (m).
    stop_on_failure : bool, optional
        See :class:`Case`.

    Returns
    -------
    list of Case

    Raises
    ------
    InvalidInputError
        For an unknown algorithm or scenario, an empty axis, a value of the wrong type
        (``horizons=[2.7]``, ``seeds=["1"]``), out of range, or repeated labels; the message
        names the argument (and the entry, ``horizons[0]``).
    """
    return _grid(*_checked_grid(algorithms, horizons, scenarios, seeds, wind_amplitudes, n_steps, solver,
                                landing_bound, stop_on_failure))


# ---------------------------------------------------------------------------------------------
# Controllers (built in the process that runs the case)
# ---------------------------------------------------------------------------------------------


@lru_cache(maxsize=1)
def _model():
    from .discretization import DiscreteModel
    from .models import Quadcopter

    return DiscreteModel(Quadcopter())


def make_controller(name: str, model, scenario, horizon: int, *, solver: str = "auto", **options):
    """Build the controller ``name`` for a scenario (its ``Q``, ``R`` and wind bound).

    Parameters
    ----------
    name : str
        A name of :data:`ALGORITHM_NAMES`.
    model : DiscreteModel
        The prediction model.
    scenario : Scenario
        Supplies ``Q``, ``R`` and ``wind_bound``.
    horizon : int
        Prediction horizon N.
    solver : str, optional
        cvxpy solver (ignored by ``ipopt``).
    **options
        Extra keyword arguments of the controller class.

    Returns
    -------
    Controller
    """
    from .algorithms import ALGORITHMS
    from .baselines import BASELINES

    if not isinstance(name, str) or name not in ALGORITHM_NAMES:
        raise InvalidInputError(f"name: unknown algorithm {name!r}; known: {', '.join(ALGORITHM_NAMES)}")
    for attr in ("Q", "R", "wind_bound"):
        if not hasattr(scenario, attr):
            raise InvalidInputError(f"scenario: expected a Scenario (Q, R, wind_bound), got {type(scenario).__name__}")
    kwargs = dict(options)
    if name in ROBUST:
        kwargs.setdefault("wind_bound", scenario.wind_bound)
    if name == "ipopt":
        return BASELINES["ipopt"](model, scenario.Q, scenario.R, horizon=horizon, **kwargs)
    cls = ALGORITHMS.get(name) or BASELINES.get(name)
    return cls(model, scenario.Q, scenario.R, horizon=horizon, solver=solver, **kwargs)


@lru_cache(maxsize=64)
def _controller(name: str, horizon: int, scenario: str, wind_amplitude: float, solver: str, options: tuple):
    """One controller per configuration and process (its compiled problem is reused; ``simulate`` resets it)."""
    return _build_named(name, horizon, scenario, wind_amplitude, solver, options)


def _build_named(name, horizon, scenario, wind_amplitude, solver, options):
    from .scenarios import SCENARIOS

    sc = SCENARIOS[scenario](0, wind_amplitude=wind_amplitude)  # Q, R and the wind bound do not depend on the seed
    return make_controller(name, _model(), sc, horizon, solver=solver, **dict(options))


# Controllers built by factories, per process: (factory, label, N, scenario, amplitude) -> controller.
_FACTORY_CACHE: dict = {}
_FACTORY_CACHE_SIZE = 64


def _controller_for(case: Case, *, cache: bool = True):
    """The controller that flies ``case`` in this process (built and cached, or the instance itself)."""
    obj = case.controller
    if obj is None:
        if not cache:
            return _build_named(case.algorithm, case.horizon, case.scenario, case.wind_amplitude, case.solver,
                                case.options)
        return _controller(case.algorithm, case.horizon, case.scenario, case.wind_amplitude, case.solver,
                           case.options)
    if isinstance(obj, _NamedAlgorithm):
        if not cache:
            return _build_named(obj.name, case.horizon, case.scenario, case.wind_amplitude, case.solver, case.options)
        return _controller(obj.name, case.horizon, case.scenario, case.wind_amplitude, case.solver, case.options)
    if _is_controller(obj):
        return obj
    try:
        key = (obj, case.algorithm, case.horizon, case.scenario, case.wind_amplitude)
        hash(key)
    except TypeError:  # an unhashable factory: built for every case
        key = None
    if cache and key is not None and key in _FACTORY_CACHE:
        return _FACTORY_CACHE[key]
    from .scenarios import SCENARIOS

    sc = SCENARIOS[case.scenario](0, wind_amplitude=case.wind_amplitude)
    try:
        ctrl = obj(_model(), sc, case.horizon)
    except ContractiveMPCError:
        raise
    except Exception as exc:
        raise InvalidInputError(f"algorithms[{case.algorithm!r}]: the factory raised {type(exc).__name__}: {exc} "
                                f"when called as factory(model, scenario, horizon={case.horizon})") from exc
    if not _is_controller(ctrl):
        raise InvalidInputError(f"algorithms[{case.algorithm!r}]: the factory returned {type(ctrl).__name__}, expected "
                                "a controller (model, horizon, solve, reset)")
    if ctrl.horizon != case.horizon:
        raise InvalidInputError(f"algorithms[{case.algorithm!r}]: the factory was asked for horizon {case.horizon} "
                                f"and returned a controller with horizon {ctrl.horizon}")
    if cache and key is not None:
        if len(_FACTORY_CACHE) >= _FACTORY_CACHE_SIZE:
            _FACTORY_CACHE.pop(next(iter(_FACTORY_CACHE)))
        _FACTORY_CACHE[key] = ctrl
    return ctrl


def _check_controllers(cases: Sequence[Case], *, in_process: bool) -> None:
    """Build each (label, horizon, solver) of the grid once, before the first case (module docstring).

    In this process the controllers built are cached and fly the cases; for worker processes they
    are dropped after the check.
    """
    seen = set()
    for case in cases:
        ident = (case.algorithm, case.horizon)
        if ident in seen:
            continue
        seen.add(ident)
        if case.controller is not None and _is_controller(case.controller):
            continue  # an instance: checked by _resolve_algorithms, flown as it is
        where = f"algorithms[{case.algorithm!r}] at N = {case.horizon}"
        try:
            _controller_for(case, cache=in_process)
        except MemoryError as exc:
            if isinstance(exc, ContractiveMPCError):
                raise
            raise ProblemTooLargeError(f"horizons: {where} does not fit in memory ({type(exc).__name__}: "
                                       f"{str(exc)[:200]}); use a shorter horizon") from exc
        except ContractiveMPCError as exc:
            raise type(exc)(f"{exc} ({where})") from exc
        except (TypeError, ValueError) as exc:  # bad options reaching a constructor
            raise InvalidInputError(f"{where}: the controller cannot be built: {type(exc).__name__}: {exc}") from exc


# ---------------------------------------------------------------------------------------------
# One run (executed in a worker process)
# ---------------------------------------------------------------------------------------------


class _RunFailedError(RuntimeError):
    """Raised by :class:`_StopOnFailure` to end a run that can no longer succeed."""


class _StopOnFailure:
    """Controller wrapper that ends the closed loop at the first failed step (``Case.stop_on_failure``)."""

    def __init__(self, controller, touchdown_step: int):
        self.controller = controller
        self.model = controller.model
        self.horizon = controller.horizon
        self.name = getattr(controller, "name", type(controller).__name__)
        self.touchdown_step = touchdown_step
        self._k = 0

    def reset(self) -> None:
        self._k = 0
        self.controller.reset()

    def solve(self, x, x_ref, u_ref, d):
        if self._k <= self.touchdown_step and x[2] < -GROUND_TOLERANCE:
            raise _RunFailedError(f"below ground ({x[2]:.3f} m) before touchdown")
        res = self.controller.solve(x, x_ref, u_ref, d)
        if res.fallback:
            raise _RunFailedError(f"fallback ({res.status})")
        self._k += 1
        return res


def wind_id(wind) -> str:
    """A short fingerprint of a wind realisation: equal strings mean the same disturbance array.

    Parameters
    ----------
    wind : array_like
        The realisation, e.g. ``Scenario.wind``.

    Returns
    -------
    str
        The first 12 hex digits of the SHA-1 of the array's float64 bytes.
    """
    return hashlib.sha1(np.ascontiguousarray(wind, dtype=np.float64).tobytes()).hexdigest()[:12]


def _nan_stat(fn, values) -> float:
    return float(fn(values)) if len(values) else float("nan")


def _precompute(ctrl, scenario) -> None:
    """Let the controller prepare what it computes once per maneuver (terminal weights), before the clock."""
    prepare = getattr(ctrl, "precompute", None)
    if callable(prepare):
        prepare(scenario.reference(scenario.times)[0])


def run_case(case: Case) -> dict:
    """Run one case and return its row (the keys of :data:`COLUMNS`, plus ``step_times_ms``).

    ``wind_id`` fingerprints the wind realisation (:func:`wind_id`): rows of different
    algorithms with the same scenario, seed and amplitude carry the same one.

    Parameters
    ----------
    case : Case
        What to run.

    Returns
    -------
    dict
        The row. Times are wall times per control step as the controller measures them,
        step 0 (the first solve, which compiles the cvxpy problem in a fresh process)
        excluded from the statistics and reported as ``first_step_ms``; the controller's
        ``precompute`` (when it has one) runs before the clock starts. ``step_times_ms``
        (an array, not written to CSV) holds the per-step times behind the statistics.
    """
    if not isinstance(case, Case):
        raise InvalidInputError(f"case: expected a Case (make_cases builds them), got {type(case).__name__}")
    return _run(case)[0]


def _run(case: Case):
    """``(row, SimulationResult)`` of one case."""
    from .scenarios import SCENARIOS
    from .simulation import simulate

    start = time.perf_counter()
    scenario = SCENARIOS[case.scenario](case.seed, wind_amplitude=case.wind_amplitude)
    ctrl = _controller_for(case)
    _precompute(ctrl, scenario)
    k_td = int(round(scenario.values["touchdown_time"][0] / scenario.Ts))
    if case.stop_on_failure:
        ctrl = _StopOnFailure(ctrl, k_td)
    with warnings.catch_warnings():
        # Solver accuracy notes, "stopped early" and lost flights: the row says it.
        warnings.simplefilter("ignore")
        result = simulate(ctrl, scenario, n_steps=case.n_steps)
    K = result.n_steps
    err = result.position_error
    times = np.asarray(result.solve_time, dtype=float) * 1e3
    reached = result.completed and K >= k_td
    k_eval = min(k_td, K)  # x[k] exists for k <= K
    h = result.x[: k_eval + 1, 2]
    ref_eval = scenario.reference(k_eval * scenario.Ts)[0][0]
    landing = float(np.linalg.norm(result.x[k_eval, :2] - ref_eval[:2])) if np.all(np.isfinite(h)) else float("nan")
    active = sum(("(15)" in a) or ("(21)" in a) for a in result.active)
    failure = []
    if not result.completed:
        failure.append(f"failed step: {result.error}")
    if result.fallback_count:
        failure.append(f"{result.fallback_count} fallback step(s)")
    finite_h = h[np.isfinite(h)]
    min_h = float(finite_h.min()) if finite_h.size else float("nan")
    if not min_h >= -GROUND_TOLERANCE:
        failure.append(f"below ground ({min_h:.3f} m)")
    if reached:
        if not abs(h[-1]) <= GROUND_TOLERANCE:
            failure.append(f"altitude at touchdown {h[-1]:.3f} m")
        if not landing < case.landing_bound:
            failure.append(f"touchdown error {landing:.3f} m >= {case.landing_bound:g} m")
        success = not failure
    else:
        success = False if failure else None
    lost_step = result.lost_step
    row = {
        "algorithm": case.algorithm, "N": case.horizon, "scenario": case.scenario, "wind_N": case.wind_amplitude,
        "seed": case.seed, "wind_id": wind_id(scenario.wind), "steps": K, "completed": result.completed,
        "error": result.error,
        "rms_error_m": _nan_stat(lambda e: np.sqrt(np.mean(e**2)), err), "max_error_m": _nan_stat(np.max, err),
        "landing_error_m": landing, "touchdown_altitude_m": float(h[-1]), "min_altitude_m": min_h,
        "evaluated_at_s": k_eval * scenario.Ts,
        "step_median_ms": _nan_stat(np.median, times[1:]), "step_p95_ms": _nan_stat(lambda t: np.percentile(t, 95),
                                                                                    times[1:]),
        "step_max_ms": _nan_stat(np.max, times[1:]), "first_step_ms": _nan_stat(lambda t: t[0], times),
        "solves_per_step": _nan_stat(np.mean, result.iterations), "contractive_active": int(active),
        "fallbacks": result.fallback_count, "lost": lost_step is not None,
        "lost_at_s": float("nan") if lost_step is None else lost_step * scenario.Ts,
        "success": success, "failure": "; ".join(failure),
        "wall_s": time.perf_counter() - start,
    }
    row["step_times_ms"] = times[1:]
    return row, result


def _indexed(i: int, case: Case, with_run: bool):
    row, result = _run(case)
    return i, row, (result if with_run else None)


# ---------------------------------------------------------------------------------------------
# Engines: this process, joblib, Dask
# ---------------------------------------------------------------------------------------------


def _progress(total: int, enabled: bool, desc: str, initial: int = 0):
    from tqdm.auto import tqdm

    # disable=None: a bar on a terminal, none in a log file or CI
    return tqdm(total=total, initial=initial, desc=desc, unit="run", file=sys.stderr,
                disable=None if enabled else True)


def _check_n_jobs(n_jobs) -> int:
    expected = "-1 (one process per core) or an integer >= 1"
    value = integer("n_jobs", n_jobs, minimum=-1, expected=expected)
    if value == 0:
        raise InvalidInputError(f"n_jobs: expected {expected}, got 0")
    return value


def _connect(scheduler, timeout: float):
    """``(client, own)`` for a scheduler address or client; refuse one that does not answer in ``timeout`` s."""
    try:
        from dask.distributed import Client
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise InvalidInputError("scheduler: running on a Dask cluster needs dask.distributed "
                                "(pip install 'dask[distributed]')") from exc
    if isinstance(scheduler, Client):
        if scheduler.status not in ("running", "connecting"):
            raise SchedulerUnreachableError(f"scheduler: the client is {scheduler.status}, expected a running client")
        return scheduler, False
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise InvalidInputError(f"scheduler: expected an address such as 'tcp://host:8786' or a distributed.Client, "
                                f"got {scheduler!r}")
    try:
        _probe(scheduler, timeout)
        return Client(scheduler, timeout=f"{timeout}s", set_as_default=False), True
    except (OSError, TimeoutError) as exc:
        raise SchedulerUnreachableError(f"scheduler: no Dask scheduler answered at {scheduler} within {timeout:g} s "
                                        f"({type(exc).__name__}: {exc}); start one (dask scheduler) or check the "
                                        "address") from exc
    except ValueError as exc:  # a malformed address
        raise InvalidInputError(f"scheduler: {scheduler!r} is not a scheduler address ({exc})") from exc


def _probe(address: str, timeout: float) -> None:
    """Ask ``address`` who it is, over Dask's protocol, without a Client; raise unless a scheduler answers.

    A ``Client`` that fails to connect is left to the garbage collector, which prints a traceback
    when it cannot close it; and a service that is not a scheduler can make the client allocate
    whatever its first bytes say. So the address is checked first: its scheme, then an
    ``identity`` request answered within ``timeout`` seconds by a scheduler.

    Raises
    ------
    ValueError
        A malformed address or an unknown scheme.
    OSError
        Nobody answers, or what answers is not a Dask scheduler.
    """
    import asyncio
    from concurrent.futures import ThreadPoolExecutor

    from distributed.comm import connect
    from distributed.comm.addressing import parse_address, parse_host_port
    from distributed.comm.registry import backends

    scheme, location = parse_address(address)
    if scheme not in backends:
        raise ValueError(f"unknown address scheme {scheme!r} (known: {', '.join(sorted(backends))})")
    if scheme in ("tcp", "tls"):
        parse_host_port(location)  # ValueError for a port that is not a number

    async def identity():
        comm = await connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await asyncio.wait_for(comm.read(), timeout)
        finally:
            comm.abort()

    # In a thread: the caller may already run an event loop (a notebook).
    with ThreadPoolExecutor(1) as pool:
        try:
            answer = pool.submit(asyncio.run, identity()).result()
        except (OSError, TimeoutError):
            raise
        except Exception as exc:  # garbage from a service that is not Dask (MemoryError, decoding errors)
            raise OSError(f"what answers is not a Dask scheduler ({type(exc).__name__})") from exc
    if not isinstance(answer, dict) or answer.get("type") != "Scheduler":
        raise OSError(f"what answers is not a Dask scheduler (identity {str(answer)[:80]!r})")


class _Engine:
    """Where the cases run: this process, joblib workers, or a Dask cluster."""

    def __init__(self, n_jobs, scheduler, scheduler_timeout):
        self.n_jobs = _check_n_jobs(n_jobs)
        self.timeout = positive_float("scheduler_timeout", scheduler_timeout)
        self.client, self._own = (None, False) if scheduler is None else _connect(scheduler, self.timeout)

    @property
    def in_process(self) -> bool:
        return self.client is None and self.n_jobs == 1

    def close(self) -> None:
        if self._own and self.client is not None:
            self.client.close()
        self.client = None

    def run(self, items: list[tuple[int, Case]], done: Callable, *, with_run: bool, bar) -> None:
        """Run ``items`` and call ``done(i, row, run)`` in this process as each finishes."""
        if not items:
            return
        if self.client is not None:
            self._run_dask(items, done, with_run, bar)
        elif self.n_jobs == 1 or len(items) == 1:
            for i, case in items:
                _, row, run = _indexed(i, case, with_run)
                done(i, row, run)
                bar.update()
        else:
            from joblib import Parallel, delayed

            parallel = Parallel(n_jobs=self.n_jobs, return_as="generator_unordered")
            results = parallel(delayed(_indexed)(i, c, with_run) for i, c in items)
            try:
                for i, row, run in results:
                    done(i, row, run)
                    bar.update()
            finally:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", UserWarning)  # "N tasks ... have been cancelled": intended
                    results.close()  # on Ctrl-C (or an error in done): abort the cases still queued or running

    def _run_dask(self, items, done, with_run, bar) -> None:
        from dask.distributed import as_completed

        client = self.client
        futures = {client.submit(_indexed, i, case, with_run, pure=False, retries=DASK_RETRIES): i
                   for i, case in items}
        try:
            for future in as_completed(futures, loop=client.loop):
                _, row, run = future.result()
                done(futures[future], row, run)
                bar.update()
        finally:
            pending = [f for f in futures if not f.done()]
            if pending:
                client.cancel(pending)


def run_cases(cases: Sequence[Case], *, n_jobs: int = 1, scheduler=None, progress: bool = True,
              desc: str = "compare") -> list[dict]:
    """Run cases, in parallel, and return their rows in the order of ``cases``.

    Parameters
    ----------
    cases : sequence of Case
        What to run.
    n_jobs : int, optional
        Worker processes for joblib (``-1``: one per core; ``1``: in this process, the
        setting for timing). Ignored with ``scheduler``.
    scheduler : str or distributed.Client, optional
        Address of a running Dask scheduler (``"tcp://host:8786"``) or a client connected to
        one; the cases are then submitted to that cluster with ``dask.distributed``.
    progress : bool, optional
        Show a progress bar (on a terminal).
    desc : str, optional
        Label of the progress bar.

    Returns
    -------
    list of dict
        One row per case (see :func:`run_case`).

    Raises
    ------
    InvalidInputError
        For cases that are not :class:`Case` objects, a bad ``n_jobs``, or controller
        instances with parallel workers.
    SchedulerUnreachableError
        When ``scheduler`` does not answer within :data:`SCHEDULER_TIMEOUT` seconds.
    """
    cases = list(cases)
    bad = [c for c in cases if not isinstance(c, Case)]
    if bad:
        raise InvalidInputError(f"cases: expected Case objects (make_cases builds them), got {type(bad[0]).__name__}")
    progress = flag("progress", progress)
    engine = _Engine(n_jobs, scheduler, SCHEDULER_TIMEOUT)
    try:
        _refuse_instances_in_workers(cases, engine)
        rows: list[dict | None] = [None] * len(cases)

        def done(i, row, run):
            rows[i] = row

        bar = _progress(len(cases), progress, desc)
        try:
            engine.run(list(enumerate(cases)), done, with_run=False, bar=bar)
        finally:
            bar.close()
    finally:
        engine.close()
    return rows  # type: ignore[return-value]


def _refuse_instances_in_workers(cases, engine) -> None:
    if engine.in_process:
        return
    inst = sorted({c.algorithm for c in cases if c.controller is not None and _is_controller(c.controller)})
    if inst:
        raise InvalidInputError(f"algorithms: {inst} are controller instances, which run in this process only; "
                                "with n_jobs != 1 or a scheduler pass a factory(model, scenario, horizon) instead "
                                "(module docstring of contractive_mpc.compare)")


# ---------------------------------------------------------------------------------------------
# The results folder
# ---------------------------------------------------------------------------------------------


def _jsonable(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serializable: {type(value).__name__}")


class ResultStore:
    """A results folder: the append-only log of finished cases, their runs, and the tables.

    Layout: ``compare_cases.jsonl`` (:data:`RESULTS_FILE`; one JSON line per finished case,
    ``{"key", "case", "row"}``, appended and fsynced as the case finishes), ``runs/<id>.npz``
    (the case's :class:`~contractive_mpc.simulation.SimulationResult`, written atomically
    before its line), ``compare_runs.csv`` and ``compare_summary.csv`` (rewritten atomically).

    Parameters
    ----------
    folder : str or os.PathLike
        The folder; created when missing.
    resume : bool, optional
        Continue the comparison whose log the folder holds. Without it a folder that holds
        finished cases is refused, so an earlier comparison is never mixed into a new one.
    save_runs : bool, optional
        Save each case's log in ``runs/``.

    Raises
    ------
    InvalidInputError
        When ``folder`` is a file, lies under a file, cannot be written, or holds finished
        cases while ``resume`` is False; the message names ``out``.
    """

    def __init__(self, folder, *, resume: bool = False, save_runs: bool = True):
        if not isinstance(folder, (str, os.PathLike)) or (isinstance(folder, str) and not folder.strip()):
            raise InvalidInputError(f"out: expected a folder name (str or os.PathLike), got {folder!r}")
        self.resume = flag("resume", resume)
        self.save_runs = flag("save_runs", save_runs)
        self.folder = Path(folder)
        if self.folder.exists() and not self.folder.is_dir():
            raise InvalidInputError(f"out: {self.folder} is a file, expected a folder for the results")
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            if self.save_runs:
                (self.folder / RUNS_FOLDER).mkdir(exist_ok=True)
            probe = self.folder / f".write-test-{os.getpid()}"
            atomic_write_text(probe, "")
            probe.unlink()
        except (FileExistsError, NotADirectoryError) as exc:
            raise InvalidInputError(f"out: cannot create the folder {self.folder}: a part of the path is a file "
                                    f"({exc.filename})") from exc
        except OSError as exc:
            raise InvalidInputError(f"out: cannot write into {self.folder}: {exc.strerror or exc}") from exc
        self.cases_path = self.folder / RESULTS_FILE
        self._finished: dict[str, dict] = self._read() if self.cases_path.exists() else {}
        if self._finished and not self.resume:
            raise InvalidInputError(f"out: {self.folder} holds {len(self._finished)} finished case(s) of an earlier "
                                    f"comparison ({RESULTS_FILE}); resume it (resume=True, --resume) or choose "
                                    "another folder")
        self.rows: dict[str, dict] = {}  # rows of this comparison (reused or new), in the order seen
        self._last_tables = time.monotonic()

    def _read(self) -> dict[str, dict]:
        out, bad = {}, 0
        with open(self.cases_path, encoding="utf-8") as fh:
            lines = fh.read().split("\n")
        for line in lines:
            if not line.strip():
                continue
            try:
                record = json.loads(line)
                key, row = record["key"], record["row"]
            except (ValueError, KeyError, TypeError):
                bad += 1  # a line cut short by a crash while it was written
                continue
            row["step_times_ms"] = np.asarray(row.get("step_times_ms", []), dtype=float)
            out[key] = row
        if bad:
            warnings.warn(f"out: {bad} unreadable line(s) in {self.cases_path} skipped (cut short by a crash?); "
                          "those cases run again", RuntimeWarning, stacklevel=3)
        return out

    def _run_path(self, case: Case) -> Path:
        return self.folder / RUNS_FOLDER / f"{hashlib.sha1(case.key.encode()).hexdigest()[:16]}.npz"

    @property
    def n_finished(self) -> int:
        """Finished cases in the log (of this comparison or not)."""
        return len(self._finished)

    def finished(self, case: Case, *, load_run: bool = False):
        """``(row, run or None)`` of a finished case, or ``None`` when it has not run."""
        row = self._finished.get(case.key)
        if row is None:
            return None
        self.rows[case.key] = row
        run = None
        if load_run and self._run_path(case).exists():
            from .simulation import SimulationResult

            run = SimulationResult.load(self._run_path(case))
        return dict(row), run

    def add(self, case: Case, row: dict, run) -> None:
        """Record a finished case: its run's log first, then its line (the line says it is done)."""
        if self.save_runs and run is not None:
            run.save(self._run_path(case))
        record = {"key": case.key, "case": case.settings(), "row": row}
        append_line(self.cases_path, json.dumps(record, default=_jsonable))
        self._finished[case.key] = row
        self.rows[case.key] = row
        if time.monotonic() - self._last_tables >= TABLE_INTERVAL:
            self.write_tables(list(self.rows.values()))

    def write_tables(self, rows: list[dict]) -> tuple[Path, Path]:
        """Rewrite ``compare_runs.csv`` and ``compare_summary.csv`` atomically from ``rows``."""
        self._last_tables = time.monotonic()
        return Comparison(rows).to_csv(self.folder)


def _store(out, resume, save_runs=True) -> ResultStore | None:
    if isinstance(out, ResultStore):
        return out
    if out is None:
        if flag("resume", resume):
            raise InvalidInputError("resume: needs out, the folder of the comparison to resume")
        return None
    return ResultStore(out, resume=resume, save_runs=save_runs)


def _run_grid(cases: list[Case], engine: _Engine, store: ResultStore | None, *, keep_runs: bool, progress: bool,
              desc: str, callback: Callable | None) -> Comparison:
    """Run the cases not finished in ``store``; raise ComparisonInterrupted on Ctrl-C with the finished ones."""
    n = len(cases)
    rows: list[dict | None] = [None] * n
    runs: list = [None] * n
    todo = []
    for i, case in enumerate(cases):
        got = store.finished(case, load_run=keep_runs) if store is not None else None
        if got is None:
            todo.append((i, case))
        else:
            rows[i], runs[i] = got

    def done(i, row, run):
        if store is not None:
            store.add(cases[i], row, run)
        rows[i] = row
        runs[i] = run if keep_runs else None
        if callback is not None:
            callback(row)

    with_run = keep_runs or (store is not None and store.save_runs)
    bar = _progress(n, progress, desc, initial=n - len(todo))
    try:
        engine.run(todo, done, with_run=with_run, bar=bar)
    except KeyboardInterrupt as exc:
        finished = [i for i in range(n) if rows[i] is not None]
        partial = Comparison([rows[i] for i in finished], [runs[i] for i in finished])
        if store is not None:
            store.write_tables(list(store.rows.values()))
        raise ComparisonInterrupted(f"interrupted: {len(finished)} of {n} case(s) finished",
                                    comparison=partial, finished=len(finished), total=n,
                                    out=None if store is None else store.folder) from exc
    finally:
        bar.close()
    if store is not None:
        store.write_tables(list(store.rows.values()))
    return Comparison(rows, runs)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------------------------


def _rank(label: str, labels: Sequence[str] = ()) -> tuple:
    """Built-in algorithms in the order of ALGORITHM_NAMES, then the others in the order ``labels`` lists them."""
    if label in ALGORITHM_NAMES:
        return (ALGORITHM_NAMES.index(label), 0)
    return (len(ALGORITHM_NAMES), labels.index(label) if label in labels else len(labels))


class Comparison:
    """Rows of a comparison, the runs behind them, and what is computed from them.

    Parameters
    ----------
    rows : list of dict
        One per run (:func:`run_case`).
    runs : list of SimulationResult or None, optional
        The closed-loop logs, aligned with ``rows`` (``None`` where a run was not kept).

    Attributes
    ----------
    rows : list of dict
        The rows, in the order of the grid.
    runs : list of SimulationResult or None
        ``runs[i]`` is the log of ``rows[i]``.
    """

    def __init__(self, rows: list[dict], runs: list | None = None):
        self.rows = list(rows)
        self.runs = [None] * len(self.rows) if runs is None else list(runs)
        if len(self.runs) != len(self.rows):
            raise InvalidInputError(f"runs: expected one per row ({len(self.rows)}), got {len(self.runs)}")

    def _labels(self) -> list[str]:
        return list(dict.fromkeys(r["algorithm"] for r in self.rows))

    def _order(self):
        """Sort key of rows and summary rows: scenario, algorithm (built-ins first, then as listed), N, wind."""
        labels = self._labels()
        return lambda row: (row["scenario"], _rank(row["algorithm"], labels), row["N"], row["wind_N"])

    def run(self, algorithm: str, *, N: int | None = None, seed: int | None = None, scenario: str | None = None,
            wind_N: float | None = None):
        """The log of the one run that matches, e.g. ``c.run("iterated", seed=0)``.

        Parameters
        ----------
        algorithm : str
            Its label.
        N, seed, scenario, wind_N : optional
            Narrow the choice; each must leave exactly one run.

        Returns
        -------
        SimulationResult

        Raises
        ------
        KeyError
            When no run or several runs match, or the matching run was not kept.
        """
        want = {"algorithm": algorithm, "N": N, "seed": seed, "scenario": scenario, "wind_N": wind_N}
        hits = [i for i, r in enumerate(self.rows) if all(v is None or r[k] == v for k, v in want.items())]
        if len(hits) != 1:
            raise KeyError(f"{len(hits)} runs match {({k: v for k, v in want.items() if v is not None})}; "
                           "expected one (narrow it with N, seed, scenario, wind_N)")
        if self.runs[hits[0]] is None:
            raise KeyError("the run was not kept (keep_runs=False)")
        return self.runs[hits[0]]

    def summary(self) -> list[dict]:
        """One row per (algorithm, N, scenario, wind amplitude), keys :data:`SUMMARY_COLUMNS`.

        Returns
        -------
        list of dict
            ``success_rate`` over the runs that could be judged (NaN if none could);
            ``lost`` the number of lost flights; ``rms_error_m`` and ``landing_error_m``
            the mean over seeds, ``max_error_m`` the maximum; step times pooled over the
            runs' steps (step 0 of each run excluded); ``solves_per_step`` and
            ``contractive_active`` means per run; ``fallbacks`` the total.
        """
        groups: dict[tuple, list[dict]] = {}
        for row in self.rows:
            groups.setdefault((row["algorithm"], row["N"], row["scenario"], row["wind_N"]), []).append(row)
        out = []
        for (alg, N, sc, wind), rs in groups.items():
            judged = [r["success"] for r in rs if r["success"] is not None]
            times = np.concatenate([np.asarray(r.get("step_times_ms", []), dtype=float) for r in rs])
            times = times[np.isfinite(times)]
            out.append({
                "algorithm": alg, "N": N, "scenario": sc, "wind_N": wind, "runs": len(rs),
                "success_rate": float(np.mean(judged)) if judged else float("nan"),
                "lost": int(sum(bool(r.get("lost", False)) for r in rs)),
                "rms_error_m": float(np.mean([r["rms_error_m"] for r in rs])),
                "max_error_m": float(np.max([r["max_error_m"] for r in rs])),
                "landing_error_m": float(np.mean([r["landing_error_m"] for r in rs])),
                "step_median_ms": _nan_stat(np.median, times),
                "step_p95_ms": _nan_stat(lambda t: np.percentile(t, 95), times),
                "step_max_ms": _nan_stat(np.max, times),
                "solves_per_step": float(np.mean([r["solves_per_step"] for r in rs])),
                "contractive_active": float(np.mean([r["contractive_active"] for r in rs])),
                "fallbacks": int(sum(r["fallbacks"] for r in rs)),
            })
        return sorted(out, key=self._order())

    def success_rates(self) -> dict[tuple[str, int], dict[float, float]]:
        """Success rate of every (algorithm, N) per wind amplitude.

        Returns
        -------
        dict
            ``(algorithm, N) -> {wind amplitude: success rate}``; NaN where no run could be
            judged. With several scenarios the last one listed wins; sweep one at a time.
        """
        out: dict[tuple[str, int], dict[float, float]] = {}
        for s in self.summary():
            out.setdefault((s["algorithm"], s["N"]), {})[s["wind_N"]] = s["success_rate"]
        return out

    # ------------------------------------------------------------------ text
    def format_table(self, *, title: str = "Comparison (means over seeds)") -> str:
        """The summary as a Markdown table.

        Parameters
        ----------
        title : str, optional
            Heading above the table.

        Returns
        -------
        str
        """
        rows = self.summary()
        headers = ["algorithm", "N", "scenario", "wind (N)", "runs", "success", "lost", "RMS err (m)", "max err (m)",
                   "landing err (m)", "median (ms)", "p95 (ms)", "max (ms)", "solves/step", "contractive active",
                   "fallbacks"]
        cells = [[r["algorithm"], r["N"], r["scenario"], f"{r['wind_N']:g}", r["runs"], _pct(r["success_rate"]),
                  r["lost"], f"{r['rms_error_m']:.3f}", f"{r['max_error_m']:.3f}", f"{r['landing_error_m']:.3f}",
                  f"{r['step_median_ms']:.2f}", f"{r['step_p95_ms']:.2f}", f"{r['step_max_ms']:.2f}",
                  f"{r['solves_per_step']:.2f}", f"{r['contractive_active']:.1f}", r["fallbacks"]] for r in rows]
        return markdown_table(headers, cells, title)

    def format_success_table(self, *, title: str = "Success rate per wind amplitude") -> str:
        """Success rate of each (algorithm, N) against the wind amplitude, as a Markdown table.

        Parameters
        ----------
        title : str, optional
            Heading above the table.

        Returns
        -------
        str
        """
        rates = self.success_rates()
        amplitudes = sorted({a for per in rates.values() for a in per})
        headers = ["algorithm", "N", *(f"{a:g} N" for a in amplitudes)]
        cells = [[alg, N, *(_pct(per[a]) if a in per else "-" for a in amplitudes)]
                 for (alg, N), per in sorted(rates.items(), key=lambda kv: (self._rank(kv[0][0]), kv[0][1]))]
        return markdown_table(headers, cells, title)

    # ------------------------------------------------------------------ files
    def to_csv(self, folder) -> tuple[Path, Path]:
        """Write ``compare_runs.csv`` (one row per run) and ``compare_summary.csv`` into ``folder``, atomically.

        Returns
        -------
        tuple of pathlib.Path
            The two files.
        """
        if not isinstance(folder, (str, os.PathLike)):
            raise InvalidInputError(f"folder: expected a folder name (str or os.PathLike), got {folder!r}")
        folder = Path(folder)
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except (FileExistsError, NotADirectoryError) as exc:
            raise InvalidInputError(f"folder: cannot create {folder}: a part of the path is a file") from exc
        runs, summary = folder / RUNS_CSV, folder / SUMMARY_CSV
        order = self._order()
        _write_csv(runs, COLUMNS, sorted(self.rows, key=lambda r: (*order(r), r["seed"])))
        _write_csv(summary, SUMMARY_COLUMNS, self.summary())
        return runs, summary

    def plot(self, path=None, *, caption: str | None = None):
        """Draw the comparison and return the figure; save it too when ``path`` is given.

        Left: accuracy against compute, one marker per (algorithm, N, amplitude) at its
        median time per step and mean RMS position error, with a bar over the seeds' range
        when there are several. Right: with several wind amplitudes, the success rate
        against the amplitude; otherwise the position error against time of each
        (algorithm, N), the median over seeds with the seeds' range shaded (one curve per
        algorithm with one seed), from the kept runs; without kept runs, the RMS error per
        seed.

        Parameters
        ----------
        path : str or os.PathLike, optional
            PNG file to write (atomically, in the package's style).
        caption : str, optional
            Text under the axes.

        Returns
        -------
        matplotlib.figure.Figure
            Displays itself as the value of a notebook cell.
        """
        _register_notebook_display()
        from matplotlib.ticker import LogLocator, ScalarFormatter

        from . import plotting

        if path is not None and not isinstance(path, (str, os.PathLike)):
            raise InvalidInputError(f"path: expected a file name (str or os.PathLike), got {path!r}")
        if not self.rows:
            raise InvalidInputError("the comparison has no rows to plot")
        summary = self.summary()
        several_winds = len({s["wind_N"] for s in summary}) > 1
        with plotting.style():
            fig, (ax1, ax2) = plotting.new_figure(1, 2, figsize=(11.0, 4.5))
            seen = set()
            for s in summary:
                kw = _style(s["algorithm"])
                label = kw["label"] if s["algorithm"] not in seen else None
                seen.add(s["algorithm"])
                rms = [r["rms_error_m"] for r in self.rows
                       if (r["algorithm"], r["N"], r["scenario"], r["wind_N"]) ==
                       (s["algorithm"], s["N"], s["scenario"], s["wind_N"])]
                x, y = s["step_median_ms"], s["rms_error_m"]
                if len(rms) > 1:
                    ax1.errorbar(x, y, yerr=[[y - min(rms)], [max(rms) - y]], marker=kw["marker"], color=kw["color"],
                                 linestyle="none", markersize=8, capsize=3, label=label)
                else:
                    ax1.plot(x, y, marker=kw["marker"], color=kw["color"], linestyle="none", markersize=8, label=label)
                text = f"N={s['N']}" + (f", {s['wind_N']:g} N" if several_winds else "")
                ax1.annotate(text, (x, y), textcoords="offset points", xytext=(4, 4), fontsize=9)
            times = [s["step_median_ms"] for s in summary if math.isfinite(s["step_median_ms"])]
            if times and min(times) > 0 and max(times) > 3 * min(times):  # a log axis only over a wide range
                ax1.set_xscale("log")
                ax1.xaxis.set_major_formatter(ScalarFormatter())
                ax1.xaxis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))  # the decade may hold no major tick
                ax1.xaxis.set_minor_formatter(ScalarFormatter())
                ax1.tick_params(axis="x", which="minor", labelsize=8)
            ax1.set_xlabel("median time per step (ms)")
            ax1.set_ylabel("RMS position error (m)")
            seeds = sorted({r["seed"] for r in self.rows})
            ax1.set_title("accuracy against compute" + (f" (bars: range over {len(seeds)} seeds)"
                                                        if len(seeds) > 1 else ""))
            ax1.legend(fontsize=9)
            rates = self.success_rates()
            judged = any(math.isfinite(v) for per in rates.values() for v in per.values())
            if several_winds and judged:
                self._plot_success(ax2, rates)
            elif any(r is not None for r in self.runs):
                self._plot_errors(ax2)
            else:
                self._plot_rms_per_seed(ax2)
            if caption:
                plotting.add_caption(fig, caption)
            if path is not None:
                save_figure(fig, path)
        return fig

    @staticmethod
    def _plot_success(ax, rates) -> None:
        for (alg, N), per in rates.items():
            amps = sorted(per)
            kw = _style(alg)
            ax.plot(amps, [per[a] * 100 for a in amps], marker=kw["marker"], color=kw["color"],
                    linestyle=kw["linestyle"], label=f"{kw['label']}, N={N}")
        ax.set_xlabel("wind amplitude (N)")
        ax.set_ylabel("success rate (%)")
        ax.set_ylim(-5, 105)
        ax.set_title("robustness")
        if rates:
            ax.legend(fontsize=8)

    def _plot_errors(self, ax) -> None:
        first = self.rows[0]
        sel = [(r, run) for r, run in zip(self.rows, self.runs, strict=True)
               if run is not None and r["scenario"] == first["scenario"] and r["wind_N"] == first["wind_N"]]
        groups: dict[tuple, list] = {}
        for r, run in sel:
            groups.setdefault((r["algorithm"], r["N"]), []).append(run)
        horizons: dict[str, list] = {}
        for alg, N in groups:
            horizons.setdefault(alg, []).append(N)
        dashes = ("-", "--", "-.", ":", (0, (5, 1, 1, 1)), (0, (1, 3)))
        for (alg, N), runs in sorted(groups.items(), key=lambda kv: (self._rank(kv[0][0]), kv[0][1])):
            kw = _style(alg)
            K = min(run.n_steps for run in runs)
            t = runs[0].t[:K]
            errs = np.array([run.position_error[:K] for run in runs])
            label = f"{kw['label']}, N={N}" + (f" (median of {len(runs)})" if len(runs) > 1 else "")
            # One algorithm at several horizons: one colour, told apart by the dash pattern.
            ranks = sorted(horizons[alg])
            style = kw["linestyle"] if len(ranks) == 1 else dashes[ranks.index(N) % len(dashes)]
            ax.plot(t, np.median(errs, axis=0), color=kw["color"], linestyle=style, label=label)
            if len(runs) > 1:
                ax.fill_between(t, errs.min(axis=0), errs.max(axis=0), color=kw["color"], alpha=0.15, linewidth=0)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("position error (m)")
        ax.set_title(f"tracking, {first['scenario']}, {first['wind_N']:g} N wind")
        ax.legend(fontsize=8)

    def _plot_rms_per_seed(self, ax) -> None:
        labels = []
        for j, ((alg, N), rs) in enumerate(sorted(self._by_algorithm().items(),
                                                  key=lambda kv: (self._rank(kv[0][0]), kv[0][1]))):
            kw = _style(alg)
            ax.plot(np.full(len(rs), j), [r["rms_error_m"] for r in rs], marker=kw["marker"], color=kw["color"],
                    linestyle="none", markersize=8)
            labels.append(f"{alg}\nN={N}")
        ax.set_xticks(range(len(labels)), labels)
        ax.set_xlim(-0.5, len(labels) - 0.5)
        ax.set_ylabel("RMS position error (m)")
        ax.set_title("RMS error of each run")

    def _rank(self, label: str) -> tuple:
        return _rank(label, self._labels())

    def _by_algorithm(self) -> dict[tuple, list[dict]]:
        out: dict[tuple, list[dict]] = {}
        for r in self.rows:
            out.setdefault((r["algorithm"], r["N"]), []).append(r)
        return out


_MARKERS = {"iterated": "o", "tube": "s", "contractive": "^", "plain": "v", "ipopt": "D", "cannon": "P"}
_OTHER_MARKERS = ("X", "*", "h", "<", ">", "p")


def _register_notebook_display() -> None:
    """In a notebook, load the inline backend, which registers how a Figure displays.

    The figure is made without pyplot (no global state); a fresh kernel then shows it as text
    until the backend module is imported, which pyplot does only when it first draws.
    """
    import matplotlib

    backend = str(matplotlib.get_backend())
    if "inline" in backend:
        import importlib

        try:
            importlib.import_module("matplotlib_inline.backend_inline")
        except ImportError:  # not in a Jupyter kernel
            pass


def _style(name: str) -> dict:
    from . import plotting

    if name == "ipopt":
        kw = plotting.algorithm_style("nlp")
    elif name in plotting.ALGORITHM_COLORS:
        kw = plotting.algorithm_style(name)
    elif name == "cannon":  # black, the one color the palette leaves free
        kw = {"color": "#000000", "linestyle": (0, (1, 1)), "label": "Cannon et al. (2011) tube NMPC"}
    else:  # a user's controller: greys, told apart by marker
        h = int(hashlib.sha1(name.encode()).hexdigest(), 16)
        kw = {"color": str(0.15 + 0.1 * (h % 5)), "linestyle": "--", "label": name,
              "marker": _OTHER_MARKERS[h % len(_OTHER_MARKERS)]}
    kw.setdefault("marker", _MARKERS.get(name, "x"))
    return kw


def _pct(rate: float) -> str:
    return "n/a" if rate is None or not math.isfinite(rate) else f"{100 * rate:.0f} %"


def markdown_table(headers: Sequence[str], rows: Sequence[Sequence], title: str | None = None) -> str:
    """Format a Markdown table with aligned columns.

    Parameters
    ----------
    headers : sequence of str
        Column titles.
    rows : sequence of sequence
        Cells (converted with ``str``).
    title : str, optional
        A ``###`` heading above the table.

    Returns
    -------
    str
    """
    cells = [[str(c) for c in row] for row in rows]
    widths = [max(len(h), *(len(r[i]) for r in cells)) if cells else len(h) for i, h in enumerate(headers)]
    lines = [f"### {title}", ""] if title else []
    lines.append("| " + " | ".join(h.ljust(w) for h, w in zip(headers, widths, strict=True)) + " |")
    lines.append("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    lines += ["| " + " | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) + " |" for r in cells]
    return "\n".join(lines)


def _write_csv(path: Path, columns: Sequence[str], rows: Iterable[dict]) -> None:
    buffer = _stdio.StringIO(newline="")
    writer = csv.DictWriter(buffer, fieldnames=list(columns), extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in columns})
    with atomic_open(path, "w", newline="", encoding="utf-8") as fh:
        fh.write(buffer.getvalue())


# ---------------------------------------------------------------------------------------------
# Entry points
# ---------------------------------------------------------------------------------------------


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
