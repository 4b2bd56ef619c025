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
The ``success`` column of the table is the share of the judged runs that landed. A run
succeeds when, judged at the touchdown time ``scenario.values["touchdown_time"]`` (35 s for
Sec. 5.1; the model has no ground contact and after touchdown the gusts move the hovering
vehicle by up to 0.3 m):

- no failed step: the run completed (no exception, no NaN) and no step fell back to its
  warm start;
- it was never lost: its position error stayed below
  :data:`~contractive_mpc.simulation.LOST_POSITION_ERROR` (1.5 m) and it did not blow up;
- the altitude at touchdown is within :data:`GROUND_TOLERANCE` (0.3 m, one second of the
  0.3 m/s descent) of the ground, and it was never below ``-GROUND_TOLERANCE`` before;
- the horizontal distance to the reference at touchdown is below ``landing_bound``
  (:data:`LANDING_BOUND`, 0.5 m: a landing pad of 1 m diameter).

The paper's own flight (Fig. 2: iterated robust NMPC, N = 3, seed 0, 1 N) succeeds; the
measurement behind the tolerance is in ``docs/design.md`` ("What counts as a success"). The
``failure`` column says which condition failed. A run that ends before touchdown (a shortened
``n_steps``) has its landing columns taken at its last state and ``success`` empty (``None``,
"n/a" in the table) unless it already failed: it cannot be judged. ``lost`` flags a lost
flight and ``lost_at_s`` says when; the summary counts them.

Modules
-------
One concept each, every module importing only those above it in this list:

- :mod:`~contractive_mpc.compare.controllers`: :func:`make_controller` and the per-process
  cache of the controllers that fly the cases;
- :mod:`~contractive_mpc.compare.cases`: :class:`Case`, :func:`make_cases`, the checks of the grid;
- :mod:`~contractive_mpc.compare.run`: one run (:func:`run_case`), its row and the success criterion;
- :mod:`~contractive_mpc.compare.engines`: this process, joblib or Dask (:func:`run_cases`);
- :mod:`~contractive_mpc.compare.results`: :class:`Comparison`, tables, CSV files and the figure;
- :mod:`~contractive_mpc.compare.store`: the results folder (:class:`ResultStore`), Ctrl-C and resume;
- :mod:`~contractive_mpc.compare.api`: :func:`compare`, :func:`robustness_sweep`, :func:`equal_accuracy_ratio`;
- :mod:`~contractive_mpc.compare.cli`: the ``compare`` command, ``python -m contractive_mpc compare``.

Every public name is importable from :mod:`contractive_mpc.compare` itself.
"""

from .api import (
    EQUAL_ACCURACY_TOLERANCE,
    MAX_SWEEP_AMPLITUDES,
    MIN_AMPLITUDE_STEP,
    compare,
    equal_accuracy_ratio,
    robustness_sweep,
)
from .cases import GROUND_TOLERANCE, LANDING_BOUND, Case, make_cases
from .controllers import ALGORITHM_NAMES, ROBUST, make_controller
from .engines import DASK_RETRIES, SCHEDULER_TIMEOUT, run_cases
from .results import RUNS_CSV, SUMMARY_COLUMNS, SUMMARY_CSV, Comparison, markdown_table
from .run import COLUMNS, TIMING_COLUMNS, run_case, wind_id
from .store import RESULTS_FILE, RUNS_FOLDER, TABLE_INTERVAL, ResultStore

__all__ = [
    "ALGORITHM_NAMES", "COLUMNS", "DASK_RETRIES", "EQUAL_ACCURACY_TOLERANCE", "GROUND_TOLERANCE", "LANDING_BOUND",
    "MAX_SWEEP_AMPLITUDES", "MIN_AMPLITUDE_STEP", "RESULTS_FILE", "ROBUST", "RUNS_CSV", "RUNS_FOLDER",
    "SCHEDULER_TIMEOUT", "SUMMARY_COLUMNS", "SUMMARY_CSV", "TABLE_INTERVAL", "TIMING_COLUMNS",
    "Case", "Comparison", "ResultStore",
    "compare", "equal_accuracy_ratio", "make_cases", "make_controller", "markdown_table", "robustness_sweep",
    "run_case", "run_cases", "wind_id",
]
