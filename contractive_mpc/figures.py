"""The paper's figures, rebuilt: a registry of figure builders used by ``python -m contractive_mpc figures``.

Every figure has two functions:

- a *data* function ``name() -> dict[str, numpy.ndarray]`` (registered in :data:`FIGURE_DATA`,
  called through :func:`fig_data`) that computes the numbers behind the figure and nothing
  else, so a test or a lesson can check them without plotting;
- a *builder* ``build(out_dir, fast) -> list[Path]`` (registered in :data:`FIGURES`) that calls
  the data function, draws the figure with the shared style of :mod:`contractive_mpc.plotting`,
  and writes ``out_dir/<name>.png`` and ``out_dir/data/<name>.npz``. It returns the files it
  wrote. ``fast`` asks for a shorter run (fewer steps, smaller horizons) where a figure needs a
  closed-loop simulation; a figure that is cheap anyway ignores it.

Figures are drawn on :class:`matplotlib.figure.Figure` objects with the Agg canvas, outside
``pyplot`` (see :mod:`contractive_mpc.plotting`), so building them needs no display and does
not change the backend of a notebook that imports this module.

Registered figures
------------------
``fig1_wind``
    Fig. 1 of the paper: the colored wind gusts of Sec. 5.1, ``climb_forward_land(seed=0)``.
``fig2_climb``
    Fig. 2 (Sec. 5.1), four PNGs: (a) position, (b) rotor speeds, (c) ``J(k)`` and ``J0(k)``,
    (d) position errors for N = 3, 5, 10, 20. Data: :func:`fig2_climb_data`.
``fig3_spiral``
    Fig. 3 (Sec. 5.2): the spiral descent in 3-D and seen from above, with the heading.
    Data: :func:`fig3_spiral_data`.
``fig4_spiral``
    Fig. 4 (Sec. 5.2), two PNGs: (a) rotor speeds, (b) ``J(k)`` and ``J0(k)``; the same run
    as Fig. 3. Data: :func:`fig4_spiral_data`.
``fig5_comparison``
    Fig. 5 (Sec. 5.3): position errors of the iterated robust NMPC at N = 3 against plain NMPC
    at N = 3 and at the smallest N that matches its RMS error. Data: :func:`fig5_comparison_data`.
``sec53_cost``
    Sec. 5.3's computational claim, which the paper states without a figure: RMS position error
    against mean CPU time per step of plain NMPC (N = 3-20), Algorithm 2 at N = 3 with 1-3 passes,
    the tube robust NMPC, IPOPT and Cannon et al., all in one lockstep run
    (:func:`contractive_mpc.timing.lockstep`), with the per-step counts beside it. Data:
    :func:`sec53_cost_data`; its CPU times, unlike every other number here, depend on the host.

Closed-loop runs
----------------
Figs. 2-5 run the paper's controller, the iterated robust NMPC (Algorithm 2) with N = 3 and
Ts = 0.1 s on the seed-0 wind, and the variants they compare it with, all with the controllers'
defaults: the warm start (16) read literally (its last move rotor speeds 0, :data:`WARM_START`)
and Algorithm 2's later passes bounded by the previous pass (:data:`BOUNDS`; docs/design.md,
decisions 7 and 10). Sec. 5.2 is flown without wind (decision 8). Every run is cached in
the process by ``(scenario, algorithm, horizon, seed, n_steps, options)`` (:func:`closed_loop`;
``options`` are controller arguments such as ``warm_start="hover"``), so Figs. 3 and 4 share one
simulation, Fig. 5 reuses the N = 3 run of Fig. 2, and the tests of the paper's claims reuse
them all. :func:`applied_sequences` gives the whole sequence ``u*_k`` of each step of a run,
which the reported tube (20) is computed for.
:func:`precompute` runs the missing runs of some figures at once, in parallel with joblib
when it is installed (one process per core), longest first; the data functions call it.
:func:`clear_cache` forgets every run.

Fast mode (``fast=True``, or :func:`contractive_mpc.settings.fast_mode`) cuts every run to
:data:`FAST_STEPS` steps (6 s of flight), and Fig. 2(d) to the horizons of
:data:`FIG2_HORIZONS_FAST`, for tests and lessons.
"""

from __future__ import annotations

import copy
import inspect
import os
import warnings
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
from matplotlib.ticker import FixedLocator, MultipleLocator, NullFormatter, ScalarFormatter

from . import plotting
from .algorithms import ALGORITHMS, IteratedRobustNMPC, PlainNMPC
from .compare import EQUAL_ACCURACY_TOLERANCE
from .discretization import DiscreteModel
from .io import atomic_savez, save_figure
from .models import Quadcopter
from .scenarios import climb_forward_land, spiral_descent, spiral_descent_gusts
from .settings import fast_mode
from .simulation import SimulationResult, simulate

__all__ = [
    "BOUNDS", "FAST_STEPS", "FIG2_HORIZONS", "FIG2_HORIZONS_FAST", "FIG5_PLAIN_HORIZONS", "FIGURES", "FIGURE_DATA",
    "FIGURE_RUNS", "HORIZON", "PAPER_FIGURE", "SEED", "applied_sequences", "clear_cache", "closed_loop",
    "fig1_wind", "fig1_wind_data",
    "fig2_climb", "fig2_climb_data", "fig3_spiral", "fig3_spiral_data", "fig4_spiral", "fig4_spiral_data",
    "fig5_comparison", "fig5_comparison_data", "fig_data", "heading_error", "precompute", "register",
    "SEC53_IPOPT_HORIZONS", "SEC53_PASSES", "SEC53_PLAIN_HORIZONS", "SEC53_TIMED_FROM", "sec53_cost",
    "sec53_cost_data", "sec53_cost_figure", "WARM_START",
]

Builder = Callable[[Path, bool], list[Path]]

#: Figure builders by name, in the order the CLI runs them: ``FIGURES[name](out_dir, fast)``.
FIGURES: dict[str, Builder] = {}
#: Data functions by name: ``FIGURE_DATA[name]()`` -> the arrays saved beside the PNG.
FIGURE_DATA: dict[str, Callable[..., dict[str, np.ndarray]]] = {}
#: Which figure of the paper each registered figure rebuilds.
PAPER_FIGURE: dict[str, str] = {}
#: Closed-loop runs a figure needs: ``FIGURE_RUNS[name](seed, fast)`` -> run keys (see
#: :func:`closed_loop`); used by :func:`precompute`. Figures without simulations are absent.
FIGURE_RUNS: dict[str, Callable[[int, bool], list[tuple]]] = {}


def register(name: str, *, paper: str, data: Callable[..., dict[str, np.ndarray]],
             runs: Callable[[int, bool], list[tuple]] | None = None):
    """Decorator registering a builder under ``name`` with its data function.

    ``runs(seed, fast)``, when given, lists the closed-loop runs the figure needs, so that
    :func:`precompute` can run those of several figures together.
    """

    def decorate(build: Builder) -> Builder:
        if name in FIGURES:
            raise ValueError(f"figure {name!r} is registered twice")
        FIGURES[name] = build
        FIGURE_DATA[name] = data
        PAPER_FIGURE[name] = paper
        if runs is not None:
            FIGURE_RUNS[name] = runs
        return build

    return decorate


def fig_data(name: str, **kwargs) -> dict[str, np.ndarray]:
    """The data behind figure ``name``, computed afresh without plotting.

    Raises
    ------
    KeyError
        For an unknown name; the message lists the registered ones.
    """
    if name not in FIGURE_DATA:
        raise KeyError(f"unknown figure {name!r}; registered: {', '.join(FIGURES)}")
    return FIGURE_DATA[name](**kwargs)


def _save_data(out_dir: Path, name: str, data: dict[str, np.ndarray]) -> Path:
    path = Path(out_dir) / "data" / f"{name}.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    # np.savez (not _compressed): the bytes then depend on the arrays only, so a rebuilt figure
    # with unchanged data leaves the file unchanged.
    atomic_savez(path, compressed=False, **data)
    return path


# ---------------------------------------------------------------------------------------------
# Fig. 1: colored wind gusts (Sec. 5.1)
# ---------------------------------------------------------------------------------------------

FIG1_SEED = 0


def fig1_wind_data(seed: int = FIG1_SEED, fast: bool | None = None) -> dict[str, np.ndarray]:
    """Wind realisation of ``climb_forward_land(seed)``: the numbers behind Fig. 1.

    ``fast`` is accepted like every data function's and ignored: no simulation is needed.

    Returns
    -------
    dict
        ``times`` (n_steps,) in s; ``wind`` (n_steps, 3) in N, columns (north, east, up);
        ``seed``; ``Ts`` (s); ``wind_bound`` (N); ``correlation_time`` (s); ``scenario`` (its
        name); ``caption`` (``Scenario.caption()``, every value the paper leaves open).
    """
    scenario = climb_forward_land(seed=seed)
    return {
        "times": np.array(scenario.times),
        "wind": np.array(scenario.wind),
        "seed": np.array(scenario.seed),
        "Ts": np.array(scenario.Ts),
        "wind_bound": np.array(scenario.wind_bound),
        "correlation_time": np.array(scenario.values["wind_correlation_time"][0]),
        "scenario": np.array(scenario.name),
        "caption": np.array(scenario.caption()),
    }


@register("fig1_wind", paper="Fig. 1", data=fig1_wind_data)
def fig1_wind(out_dir: Path, fast: bool = False) -> list[Path]:
    """Fig. 1: the three wind force components of Sec. 5.1 against time.

    ``fast`` is ignored: the wind costs nothing to draw.
    """
    out_dir = Path(out_dir)
    data = fig1_wind_data()
    t, wind, bound = data["times"], data["wind"], float(data["wind_bound"])
    with plotting.style():
        fig, ax = plotting.new_figure()
        for j, axis in enumerate(plotting.AXES):
            ax.plot(t, wind[:, j], **plotting.axis_style(axis, label=f"$d_{{{axis[0]}}}$ ({axis})"))
        ax.axhline(bound, color="0.4", linewidth=0.9, linestyle=":")
        ax.axhline(-bound, color="0.4", linewidth=0.9, linestyle=":")
        ax.set_xlim(t[0], t[-1] + float(data["Ts"]))
        # Headroom above +bound for the legend, so it never hides a gust.
        ax.set_ylim(-1.2 * bound, 1.5 * bound)
        ax.set_yticks(np.linspace(-bound, bound, 5))
        ax.set_xlabel("time $t$ [s]")
        ax.set_ylabel("wind force $d$ [N]")
        ax.set_title("Fig. 1: colored wind gusts (Sec. 5.1)")
        ax.legend(loc="upper center", ncols=3, frameon=False)
        plotting.add_caption(
            fig,
            f"climb_forward_land, seed {int(data['seed'])}, Ts = {float(data['Ts']):g} s: inertial-frame force at the "
            f"CG, first-order Gauss-Markov gusts (correlation time {float(data['correlation_time']):g} s, our "
            f"choice), each axis mapped onto [-{bound:g}, {bound:g}] N.",
        )
        png = save_figure(fig, out_dir / "fig1_wind.png")
    return [png, _save_data(out_dir, "fig1_wind", data)]


# ---------------------------------------------------------------------------------------------
# Closed-loop runs shared by Figs. 2-5
# ---------------------------------------------------------------------------------------------

#: Seed of the wind realisation of every closed-loop figure.
SEED = 0
#: The horizon of the paper's controller in Sec. 5.1 and 5.2.
HORIZON = 3
#: The paper's controller: the iterated robust NMPC, Algorithm 2.
ALGORITHM = "iterated"
#: The convex solver of every run (the package default).
SOLVER = "CLARABEL"
#: The QP solver of the QP-first screening in front of it (what ``"auto"`` picks at these horizons;
#: a named ``solver`` is screened only when ``qp_solver`` is named too).
QP_SOLVER = "DAQP"
#: The reading of the last move of the warm start (16) and the bounds of Algorithm 2's later passes
#: the figures fly: the controllers' defaults (docs/design.md, decisions 7 and 10).
WARM_START = inspect.signature(PlainNMPC).parameters["warm_start"].default
BOUNDS = inspect.signature(IteratedRobustNMPC).parameters["bounds"].default
#: Steps of every closed-loop run in fast mode: 6 s of flight at Ts = 0.1 s.
FAST_STEPS = 60
#: Horizons of Fig. 2(d), all with the iterated robust NMPC on the same wind.
FIG2_HORIZONS = (3, 5, 10, 20)
#: Horizons of Fig. 2(d) in fast mode: N = 20 alone costs about 5 s to compile (its first solve).
FIG2_HORIZONS_FAST = (3, 5, 10)
#: Horizons of plain NMPC tried in Fig. 5, in order, to match the iterated N = 3 accuracy.
FIG5_PLAIN_HORIZONS = (5, 10, 15, 20)
#: Period of the heading arrows of Fig. 3 (s).
HEADING_ARROW_PERIOD = 2.0
#: Seconds after the start of the spiral left out of the heading-error statistics: the yaw
#: reference starts to turn there and the vehicle needs about this long to follow.
HEADING_TRANSIENT = 2.0
#: Processes :func:`precompute` may use; None: one per core (never more than runs).
N_JOBS: int | None = None

_SCENARIOS = {"climb_forward_land": climb_forward_land, "spiral_descent": spiral_descent,
              "spiral_descent_gusts": spiral_descent_gusts}
_ROBUST = ("tube", "iterated")
_RUNS: dict[tuple, SimulationResult] = {}
_PLANS: dict[tuple, np.ndarray] = {}
_SCENARIO_CACHE: dict[tuple[str, int], object] = {}

RunKey = tuple  # (scenario name, algorithm, horizon, seed, n_steps, options: sorted (name, value) pairs)


def _fast(fast: bool | None) -> bool:
    return fast_mode() if fast is None else bool(fast)


def _scenario(name: str, seed: int):
    """The scenario ``name`` with ``seed`` (immutable, so one object serves every run)."""
    key = (name, int(seed))
    if key not in _SCENARIO_CACHE:
        _SCENARIO_CACHE[key] = _SCENARIOS[name](seed=int(seed))
    return _SCENARIO_CACHE[key]


def _run_key(scenario: str, algorithm: str, horizon: int, seed: int, fast: bool, **options) -> RunKey:
    if scenario not in _SCENARIOS:
        raise KeyError(f"unknown scenario {scenario!r}; known: {', '.join(_SCENARIOS)}")
    if algorithm not in ALGORITHMS:
        raise KeyError(f"unknown algorithm {algorithm!r}; known: {', '.join(ALGORITHMS)}")
    n = _scenario(scenario, seed).n_steps
    return (scenario, algorithm, int(horizon), int(seed), min(FAST_STEPS, n) if fast else n,
            tuple(sorted(options.items())))


class _PlanRecorder:
    """A controller for ``simulate`` that keeps the whole applied sequence ``u*_k`` of every step.

    The log of ``simulate`` keeps the first move only; the Monte Carlo of the outer tube
    (``tests/test_tube_containment.py``) needs the sequence the reported tube was computed for.
    """

    def __init__(self, controller):
        self.controller = controller
        self.model, self.horizon, self.name = controller.model, controller.horizon, controller.name
        self.plans: list[np.ndarray] = []

    def reset(self) -> None:
        self.plans = []
        self.controller.reset()

    def solve(self, x, x_ref, u_ref, d):
        res = self.controller.solve(x, x_ref, u_ref, d)
        self.plans.append(np.array(res.u))
        return res


def _simulate_key(key: RunKey) -> tuple[SimulationResult, np.ndarray]:
    """Run one closed loop (module level, so joblib workers can call it); the log and the sequences u*."""
    scenario_name, algorithm, horizon, seed, n_steps, options = key
    scenario = _scenario(scenario_name, seed)
    extra = {"wind_bound": scenario.wind_bound} if algorithm in _ROBUST else {}
    controller = _PlanRecorder(ALGORITHMS[algorithm](DiscreteModel(Quadcopter()), scenario.Q, scenario.R,
                                                     horizon=horizon, solver=SOLVER, qp_solver=QP_SOLVER,
                                                     **extra, **dict(options)))
    with warnings.catch_warnings():
        # cvxpy warns at every "optimal_inaccurate" solve; the log keeps every status anyway.
        warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
        warnings.simplefilter("ignore", RuntimeWarning)  # a stopped run raises below instead
        result = simulate(controller, scenario, n_steps=n_steps)
    if not result.completed:
        raise RuntimeError(f"closed loop {algorithm}, N = {horizon} on {scenario_name} stopped early: {result.error}")
    return result, np.array(controller.plans)


def _cost(key: RunKey) -> float:
    """Rough relative run time, to start the longest runs first."""
    _, algorithm, horizon, _, n_steps, _ = key
    return n_steps * (horizon + 4) * (3.0 if algorithm == "iterated" else 1.0)


def _run_all(keys: Iterable[RunKey], n_jobs: int | None = None) -> int:
    """Fill the cache with the missing runs among ``keys``; return how many were run."""
    todo = sorted({k for k in keys if k not in _RUNS}, key=_cost, reverse=True)
    if not todo:
        return 0
    n_jobs = N_JOBS if n_jobs is None else n_jobs
    n_jobs = min(len(todo), n_jobs or os.cpu_count() or 1)
    results = None
    if n_jobs > 1:
        try:
            from joblib import Parallel, delayed
        except ImportError:  # not a declared dependency: run them one after the other
            pass
        else:
            results = Parallel(n_jobs=n_jobs)(delayed(_simulate_key)(k) for k in todo)
    if results is None:
        results = [_simulate_key(k) for k in todo]
    for key, (result, plans) in zip(todo, results, strict=True):
        _RUNS[key], _PLANS[key] = result, plans
    return len(todo)


def _cached(key: RunKey) -> SimulationResult:
    if key not in _RUNS:
        _run_all([key], n_jobs=1)
    return _RUNS[key]


def closed_loop(scenario: str, algorithm: str = ALGORITHM, horizon: int = HORIZON, *, seed: int = SEED,
                fast: bool | None = None, **options) -> SimulationResult:
    """One closed-loop run of the figures, from the in-process cache (run on first use).

    Parameters
    ----------
    scenario : {"climb_forward_land", "spiral_descent", "spiral_descent_gusts"}
        The maneuver of Sec. 5.1 or 5.2, or the spiral in the gusts of Sec. 5.1
        (:mod:`contractive_mpc.scenarios`).
    algorithm : str, optional
        A key of :data:`contractive_mpc.ALGORITHMS`; the paper's ``"iterated"`` by default.
        The robust ones get the scenario's ``wind_bound``.
    horizon : int, optional
        Prediction horizon N, 3 by default.
    seed : int, optional
        Seed of the wind realisation, 0 by default.
    fast : bool, optional
        :data:`FAST_STEPS` steps instead of the whole maneuver; default
        :func:`contractive_mpc.settings.fast_mode`.
    **options
        Keyword arguments of the controller class beyond the defaults of the figures, e.g.
        ``warm_start="hover"`` or ``bounds="instant"`` (docs/design.md, decisions 7 and 10);
        each combination is its own cached run.

    Returns
    -------
    SimulationResult
        A copy: changing it does not change the cache or the figures.

    Raises
    ------
    RuntimeError
        When the run stops early (the message gives the failing step).
    """
    return copy.deepcopy(_cached(_run_key(scenario, algorithm, horizon, seed, _fast(fast), **options)))


def applied_sequences(scenario: str, algorithm: str = ALGORITHM, horizon: int = HORIZON, *, seed: int = SEED,
                      fast: bool | None = None, **options) -> np.ndarray:
    """The whole input sequence ``u*_k`` each step of :func:`closed_loop` chose (its log keeps ``u*_{k|k}``).

    The parameters are those of :func:`closed_loop`, and the run is the same cached one.

    Returns
    -------
    numpy.ndarray, shape (K, N, nu)
        Row ``k`` is the sequence the controller returned at step ``k``; with a tube
        algorithm the log's ``tube_lower[k]``, ``tube_upper[k]`` are the outer tube (20) under it.
    """
    key = _run_key(scenario, algorithm, horizon, seed, _fast(fast), **options)
    _cached(key)
    return _PLANS[key].copy()


def precompute(names: Iterable[str] | None = None, *, seed: int = SEED, fast: bool | None = None,
               n_jobs: int | None = None) -> int:
    """Run the closed loops of the figures ``names`` that are not cached yet, in parallel.

    Parameters
    ----------
    names : iterable of str, optional
        Registered figure names; all figures with runs (:data:`FIGURE_RUNS`) by default.
    seed, fast
        As for :func:`closed_loop`.
    n_jobs : int, optional
        Processes (joblib, when installed); default :data:`N_JOBS`, i.e. one per core.

    Returns
    -------
    int
        The number of runs computed (0 when all were cached).
    """
    names = list(FIGURE_RUNS) if names is None else list(names)
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        raise KeyError(f"unknown figure(s) {', '.join(unknown)}; registered: {', '.join(FIGURES)}")
    fast = _fast(fast)
    keys = [k for n in names if n in FIGURE_RUNS for k in FIGURE_RUNS[n](seed, fast)]
    return _run_all(keys, n_jobs)


def clear_cache() -> None:
    """Forget every cached closed-loop run (the next data call simulates afresh)."""
    _RUNS.clear()
    _PLANS.clear()


def heading_error(position, psi, centre) -> np.ndarray:
    """Angle between the body x-axis and the horizontal direction to ``centre`` (rad, in [0, pi]).

    Parameters
    ----------
    position : array_like, shape (K, 2) or (K, 3)
        Positions; the first two columns are ``(n, e)`` (m).
    psi : array_like, shape (K,)
        Yaw (rad); with level attitude the body x-axis points along ``[cos psi, sin psi]``
        (north, east).
    centre : array_like, shape (2,)
        The point the vehicle should look at, ``(n, e)`` (m), e.g. the spiral's axis.
    """
    position = np.asarray(position, dtype=float)
    psi = np.asarray(psi, dtype=float)
    to_centre = np.asarray(centre, dtype=float)[None, :2] - position[:, :2]
    heading = np.stack([np.cos(psi), np.sin(psi)], axis=1)
    cross = heading[:, 0] * to_centre[:, 1] - heading[:, 1] * to_centre[:, 0]
    dot = np.sum(heading * to_centre, axis=1)
    return np.abs(np.arctan2(cross, dot))


def _rms(err: np.ndarray, axis=-1) -> np.ndarray:
    return np.sqrt(np.mean(np.square(err), axis=axis))


def _common(result: SimulationResult, scenario, fast: bool) -> dict[str, np.ndarray]:
    """Arrays every closed-loop figure's data carries."""
    return {
        "seed": np.array(scenario.seed),
        "Ts": np.array(scenario.Ts),
        "n_steps": np.array(result.n_steps),
        "fast": np.array(fast),
        "scenario": np.array(scenario.name),
        "solver": np.array(SOLVER),
        "wind_estimate": np.array(result.wind_estimate),
        "touchdown_time": np.array(scenario.values["touchdown_time"][0]),
        "warm_start": np.array(WARM_START),
        "bounds": np.array(BOUNDS),
    }


def _inputs_and_costs(result: SimulationResult) -> dict[str, np.ndarray]:
    """The rotor speeds, costs and passes of a closed loop, as Fig. 2(b)-(c) and Fig. 4 plot them."""
    return {
        "u": np.array(result.u),
        "hover_speed": np.array(float(result.u_ref[0, 0])),
        "J": np.array(result.J),
        "J0": np.array(result.J0),
        "J_delta": np.array(result.J_delta),
        "J0_delta": np.array(result.J0_delta),
        "iterations": np.array(result.iterations),
        "fallback_count": np.array(result.fallback_count),
    }


def _mark_touchdown(ax, t_touchdown: float, t_end: float, *, label: bool = True, where: str = "top") -> None:
    """A dotted vertical line at touchdown (when it lies inside the plotted time), labelled at
    the ``where`` ("top" or "bottom") end, left of the line (the time after it is short)."""
    if t_touchdown <= t_end:
        ax.axvline(t_touchdown, color="0.45", linewidth=1.0, linestyle=":", zorder=0)
        if label:
            y, dy, va = (1.0, -3, "top") if where == "top" else (0.0, 3, "bottom")
            ax.annotate("touchdown", (t_touchdown, y), xycoords=("data", "axes fraction"), xytext=(-3, dy),
                        textcoords="offset points", ha="right", va=va, fontsize=10, color="0.35")


def _input_set() -> str:
    lo, hi = Quadcopter().input_range
    return f"[{lo:g}, {hi:g}] x hover speed per rotor"


def _setting(data) -> str:
    return (f"iterated robust NMPC, N = {int(data['horizon'])}, Ts = {float(data['Ts']):g} s, "
            f"seed {int(data['seed'])}, warm start '{data['warm_start']}'")


def _fast_note(data) -> str:
    return f" FAST MODE: first {int(data['n_steps'])} steps only." if bool(data["fast"]) else ""


# ---------------------------------------------------------------------------------------------
# Fig. 2: climb, move forward, land (Sec. 5.1)
# ---------------------------------------------------------------------------------------------


def _fig2_runs(seed: int, fast: bool) -> list[RunKey]:
    return [_run_key("climb_forward_land", ALGORITHM, N, seed, fast) for N in _fig2_horizons(fast)]


def _fig2_horizons(fast: bool) -> tuple[int, ...]:
    return FIG2_HORIZONS_FAST if fast else FIG2_HORIZONS


def fig2_climb_data(seed: int = SEED, fast: bool | None = None) -> dict[str, np.ndarray]:
    """The numbers behind Fig. 2: Sec. 5.1 flown by the iterated robust NMPC, N = 3 and more.

    Runs ``climb_forward_land(seed)`` with the iterated robust NMPC (Algorithm 2) for every
    horizon of :data:`FIG2_HORIZONS` (:data:`FIG2_HORIZONS_FAST` in fast mode) on the same
    wind realisation (cached, see
    :func:`closed_loop`).

    Parameters
    ----------
    seed : int, optional
        Wind seed, default 0.
    fast : bool, optional
        :data:`FAST_STEPS` steps only; default :func:`contractive_mpc.settings.fast_mode`.

    Returns
    -------
    dict
        Of the N = 3 run (Fig. 2(a)-(c)): ``times`` (K,) s; ``x`` (K + 1, 12) states (43);
        ``x_ref`` (K, 12); ``u`` (K, 4) rotor speeds (rad/s); ``hover_speed`` (rad/s); ``J``,
        ``J0``, ``J_delta``, ``J0_delta`` (K,) costs; ``iterations`` (K,); ``fallback_count``.
        Of every horizon (Fig. 2(d)), in the order of ``horizons`` (H,):
        ``position_errors`` (H, K) m; ``rms_position_errors``, ``max_position_errors`` (H,) m,
        whole run; ``rms_position_errors_in_flight`` (H,) m, up to touchdown;
        ``rms_difference_to_N3`` (H,) m, ``|RMS(N) - RMS(3)|``; ``fallback_counts`` (H,).
        Also ``horizon`` (3), ``algorithm``, ``seed``, ``Ts``, ``n_steps``, ``fast``,
        ``scenario``, ``solver``, ``wind_estimate``, ``touchdown_time`` (s), ``warm_start``, ``bounds`` and ``caption``
        (the settings, with ``Scenario.caption()``).
    """
    fast = _fast(fast)
    keys = _fig2_runs(seed, fast)
    _run_all(keys)
    runs = [_cached(k) for k in keys]
    horizons = _fig2_horizons(fast)
    main = runs[horizons.index(HORIZON)]
    scenario = _scenario("climb_forward_land", seed)
    t = np.array(main.t)
    errors = np.stack([r.position_error for r in runs])
    rms = _rms(errors)
    in_flight = t <= scenario.values["touchdown_time"][0] + 1e-9
    caption = (
        f"Fig. 2: iterated robust NMPC (Algorithm 2), N = {HORIZON} (Fig. 2(d) also N = "
        f"{', '.join(str(n) for n in horizons if n != HORIZON)} on the same wind), Ts = {scenario.Ts:g} s, "
        f"solver {SOLVER}, wind estimate '{main.wind_estimate}' (footnote 1), {main.n_steps} steps. "
        + scenario.caption()
    )
    return {
        "times": t,
        "x": np.array(main.x),
        "x_ref": np.array(main.x_ref),
        **_inputs_and_costs(main),
        "horizon": np.array(HORIZON),
        "algorithm": np.array(ALGORITHM),
        "horizons": np.array(horizons),
        "position_errors": errors,
        "rms_position_errors": rms,
        "max_position_errors": errors.max(axis=1),
        "rms_position_errors_in_flight": _rms(errors[:, in_flight]),
        "rms_difference_to_N3": np.abs(rms - rms[horizons.index(HORIZON)]),
        "fallback_counts": np.array([r.fallback_count for r in runs]),
        **_common(main, scenario, fast),
        "caption": np.array(caption),
    }


@register("fig2_climb", paper="Fig. 2", data=fig2_climb_data, runs=_fig2_runs)
def fig2_climb(out_dir: Path, fast: bool = False) -> list[Path]:
    """Fig. 2 as four PNGs: ``fig2a_position``, ``fig2b_rotor_speeds``, ``fig2c_costs``,
    ``fig2d_position_errors``; data in ``data/fig2_climb.npz``."""
    out_dir = Path(out_dir)
    data = fig2_climb_data(fast=bool(fast) or fast_mode())
    t, K = data["times"], int(data["n_steps"])
    x, x_ref = data["x"][:K], data["x_ref"]
    t_td, t_end = float(data["touchdown_time"]), float(t[-1])
    k_td = int(round(t_td / float(data["Ts"])))
    setting = _setting(data)
    note = _fast_note(data)
    paths = []
    with plotting.style():
        # (a) position: 3-D path and n, e, h against the reference
        fig = plotting.blank_figure()
        # Time panels left, 3-D path right: its altitude label then sits at the figure's edge.
        gs = fig.add_gridspec(3, 2, width_ratios=(1.15, 1.0))
        ax3 = fig.add_subplot(gs[:, 1], projection="3d")
        axes = [fig.add_subplot(gs[i, 0]) for i in range(3)]
        plotting.plot_path(ax3, x[:, :3], x_ref[:, :3], touchdown_index=k_td if k_td < K else None)
        plotting.equal_aspect_3d(ax3, x[:, :3], x_ref[:, :3], min_span=2.0, max_ticks=3)
        ax3.view_init(elev=22, azim=-58)
        ax3.tick_params(labelsize=10, pad=1)
        ax3.legend(loc="upper left", frameon=False, fontsize=10, bbox_to_anchor=(0.0, 1.02))
        plotting.plot_positions(axes, t, x[:, :3], x_ref[:, :3])
        for ax in axes:
            _mark_touchdown(ax, t_td, t_end, label=ax is axes[0], where="bottom")
            ax.yaxis.set_label_coords(-0.14, 0.5)
        for ax in axes[:2]:
            ax.sharex(axes[2])
            ax.tick_params(labelbottom=False)
        axes[0].legend(loc="upper left", frameon=False, fontsize=10)
        fig.suptitle("Fig. 2(a): position, climb - forward - land (Sec. 5.1)")
        plotting.add_caption(fig, f"{setting}; 1 N colored wind (Fig. 1). 3-D view as a map: east, north, "
                                  f"altitude h (footnote 5).{note}")
        paths.append(save_figure(fig, out_dir / "fig2a_position.png"))

        # (b) rotor speeds
        fig, ax = plotting.new_figure()
        plotting.plot_rotor_speeds(ax, t, data["u"], hover_speed=float(data["hover_speed"]))
        _mark_touchdown(ax, t_td, t_end, where="bottom")
        ax.legend(loc="upper right", ncols=5, frameon=False, fontsize=10)
        _headroom(ax, 0.22)
        ax.set_title("Fig. 2(b): rotor speeds (control inputs)")
        plotting.add_caption(fig, f"{setting}; input set U: {_input_set()}.{note}")
        paths.append(save_figure(fig, out_dir / "fig2b_rotor_speeds.png"))

        # (c) J and its bound J0
        ratio = float(np.median(data["J0"] / data["J"]))
        paths.append(_cost_figure(
            data, r"Fig. 2(c): $\mathcal{J}(k)$ with its bound $\mathcal{J}_0(k)$, N = 3",
            f"{setting}. J <= J0 at every step (lower panel <= 1); median J0 / J = {ratio:.0f}: the warm start "
            f"(16) ends in rotor speeds 0, so J0 is a relaxed bound far above J, as in the paper.{note}",
            out_dir / "fig2c_costs.png"))

        # (d) position errors for several horizons
        fig, ax = plotting.new_figure()
        for N, err, rms in zip(data["horizons"], data["position_errors"], data["rms_position_errors"], strict=True):
            style = plotting.horizon_style(int(N), label=f"N = {N} (RMS {rms:.2f} m)")
            plotting.plot_position_errors(ax, t, err, **style)
        _mark_touchdown(ax, t_td, t_end)
        ax.set_ylim(bottom=0.0)
        _headroom(ax, 0.25)
        ax.legend(loc="upper left", ncols=2, frameon=False, fontsize=10)
        ax.set_title("Fig. 2(d): position errors for different horizons")
        diff = float(np.max(data["rms_difference_to_N3"]))
        plotting.add_caption(fig, f"Iterated robust NMPC, same wind (seed {int(data['seed'])}); error = distance to "
                                  f"the reference position. Largest RMS difference to N = 3: {diff:.2f} m.{note}")
        paths.append(save_figure(fig, out_dir / "fig2d_position_errors.png"))
    return paths + [_save_data(out_dir, "fig2_climb", data)]


def _cost_figure(data, title: str, caption: str, path: Path) -> Path:
    """J and J0 on a log axis, and J / J0 below it (the contraction (15) reads J / J0 <= 1)."""
    t = data["times"]
    t_td, t_end = float(data["touchdown_time"]), float(t[-1])
    fig, (ax, ax_r) = plotting.new_figure(2, 1, sharex=True, gridspec_kw={"height_ratios": (3.0, 1.2)})
    plotting.plot_costs(ax, t, data["J"], data["J0"])
    ax.set_xlabel("")
    lo, _ = ax.get_ylim()
    top = float(max(np.max(data["J0"]), np.max(data["J"])))
    # The top fifth of the (log) axis kept free for the legend: J0 is nearly flat near the top under
    # the paper's warm start (the cost of a last move without thrust), so a fixed factor would not do.
    ax.set_ylim(lo, 10 ** ((np.log10(top) - 0.2 * np.log10(lo)) / 0.8))
    ax.legend(loc="upper center", ncols=2, frameon=False, fontsize=10)
    _mark_touchdown(ax, t_td, t_end, where="bottom")
    ratio = data["J"] / data["J0"]
    ax_r.plot(t, ratio, **plotting.algorithm_style("iterated", linewidth=1.2, label=None))
    ax_r.axhline(1.0, color="0.2", linestyle=(0, (4, 2)), linewidth=1.2)
    # Log axis: under the paper's warm start (16) J / J0 is about 1e-3 (docs/design.md, decision 7),
    # under the hover reading about 0.9; both must be readable against the line J / J0 = 1 of (15).
    ax_r.set_yscale("log")
    ax_r.set_ylim(min(float(np.min(ratio)), 0.5) / 3.0, 3.0)
    ax_r.set_ylabel(r"$\mathcal{J} / \mathcal{J}_0$")
    ax_r.set_xlabel(plotting.TIME_LABEL)
    _mark_touchdown(ax_r, t_td, t_end, label=False)
    ax.set_title(title)
    plotting.add_caption(fig, caption)
    return save_figure(fig, path)


def _headroom(ax, fraction: float) -> None:
    """Raise the top of the y axis by ``fraction`` of its span, room for a legend above the curves."""
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + fraction * (hi - lo))


# ---------------------------------------------------------------------------------------------
# Figs. 3 and 4: spiral descent looking at the centre (Sec. 5.2), one shared run
# ---------------------------------------------------------------------------------------------


def _spiral_runs(seed: int, fast: bool) -> list[RunKey]:
    return [_run_key("spiral_descent", ALGORITHM, HORIZON, seed, fast)]


def _spiral(seed: int, fast: bool):
    (key,) = _spiral_runs(seed, fast)
    return _cached(key), _scenario("spiral_descent", seed)


def _spiral_heading(result: SimulationResult, scenario) -> dict[str, np.ndarray]:
    """Heading error to the spiral centre and its statistics after the transient."""
    K = result.n_steps
    centre = np.array([scenario.values["spiral_centre_north"][0], scenario.values["spiral_centre_east"][0]])
    err = heading_error(result.x[:K, :2], result.x[:K, 8], centre)
    start = scenario.values["spiral_start_time"][0] + HEADING_TRANSIENT
    stop = scenario.values["touchdown_time"][0]
    window = (result.t >= start - 1e-9) & (result.t <= stop + 1e-9)
    stats = (np.array(np.degrees(err[window].max())), np.array(np.degrees(_rms(err[window])))) if window.any() \
        else (np.array(np.nan), np.array(np.nan))
    return {
        "centre": centre,
        "heading_error": err,
        "yaw_error": np.abs(result.x[:K, 8] - result.x_ref[:, 8]),
        "heading_window": np.array([start, stop]),
        "heading_error_max_deg": stats[0],
        "heading_error_rms_deg": stats[1],
    }


def _spiral_constancy(result: SimulationResult, scenario) -> dict[str, np.ndarray]:
    """What Sec. 5.2 says of Fig. 4: inputs and cost constant while spiralling, J -> 0 on the ground.

    The spiral window leaves :data:`HEADING_TRANSIENT` out at both ends: the turn of the yaw
    reference at the start, and at the end the stop of the descent, which the N = 3 horizon sees
    0.3 s ahead and whose transient the controller then flies.
    """
    t = result.t
    start = scenario.values["spiral_start_time"][0] + HEADING_TRANSIENT
    touchdown = scenario.values["touchdown_time"][0]
    stop = touchdown - HEADING_TRANSIENT
    spiral = (t >= start - 1e-9) & (t <= stop + 1e-9)
    after = t >= touchdown - 1e-9
    nan4 = np.full(result.u.shape[1], np.nan)
    return {
        "spiral_window": np.array([start, stop]),
        "rotor_std_spiral": np.std(result.u[spiral], axis=0) if spiral.any() else nan4,
        "rotor_range_spiral": np.ptp(result.u[spiral], axis=0) if spiral.any() else nan4,
        "J_percentiles_spiral": np.percentile(result.J[spiral], [5, 50, 95]) if spiral.any() else np.full(3, np.nan),
        "J_median_after_touchdown": np.array(np.median(result.J[after]) if after.any() else np.nan),
        "J_last": np.array(result.J[-1]),
    }


def _spiral_caption(result, scenario, figure: str) -> str:
    return (
        f"{figure}: iterated robust NMPC (Algorithm 2), N = {HORIZON}, Ts = {scenario.Ts:g} s, solver {SOLVER}, "
        f"wind estimate '{result.wind_estimate}' (footnote 1), {result.n_steps} steps; the same run as "
        f"{'Fig. 4' if figure == 'Fig. 3' else 'Fig. 3'}. Heading error: angle between the body x-axis and the "
        f"horizontal direction to the spiral centre, statistics from {HEADING_TRANSIENT:g} s after the start of the "
        f"spiral to touchdown. " + scenario.caption()
    )


def fig3_spiral_data(seed: int = SEED, fast: bool | None = None) -> dict[str, np.ndarray]:
    """The numbers behind Fig. 3: the spiral descent of Sec. 5.2 and the heading.

    One run of ``spiral_descent(seed)`` with the iterated robust NMPC, N = 3, shared with
    :func:`fig4_spiral_data` (cached, see :func:`closed_loop`).

    Parameters
    ----------
    seed : int, optional
        Wind seed, default 0.
    fast : bool, optional
        :data:`FAST_STEPS` steps only; default :func:`contractive_mpc.settings.fast_mode`.

    Returns
    -------
    dict
        ``times`` (K,) s; ``position``, ``reference`` (K, 3) ``(n, e, h)`` m; ``psi``,
        ``psi_ref`` (K,) rad; ``centre`` (2,) ``(n, e)`` m of the spiral axis;
        ``heading_error`` (K,) rad, see :func:`heading_error`; ``yaw_error`` (K,) rad,
        ``|psi - psi_ref|``; ``heading_window`` (2,) s, the interval of the statistics
        ``heading_error_max_deg`` and ``heading_error_rms_deg`` (degrees; NaN when the run is
        too short); ``heading_every`` (samples between arrows); ``touchdown_index``; and
        ``horizon``, ``algorithm``, ``seed``, ``Ts``, ``n_steps``, ``fast``, ``scenario``,
        ``solver``, ``wind_estimate``, ``touchdown_time``, ``warm_start``, ``bounds``, ``caption``.
    """
    fast = _fast(fast)
    result, scenario = _spiral(seed, fast)
    K = result.n_steps
    return {
        "times": np.array(result.t),
        "position": np.array(result.x[:K, :3]),
        "reference": np.array(result.x_ref[:, :3]),
        "psi": np.array(result.x[:K, 8]),
        "psi_ref": np.array(result.x_ref[:, 8]),
        **_spiral_heading(result, scenario),
        "heading_every": np.array(int(round(HEADING_ARROW_PERIOD / scenario.Ts))),
        "touchdown_index": np.array(int(round(scenario.values["touchdown_time"][0] / scenario.Ts))),
        "spiral_start_time": np.array(scenario.values["spiral_start_time"][0]),
        "horizon": np.array(HORIZON),
        "algorithm": np.array(ALGORITHM),
        **_common(result, scenario, fast),
        "caption": np.array(_spiral_caption(result, scenario, "Fig. 3")),
    }


def fig4_spiral_data(seed: int = SEED, fast: bool | None = None) -> dict[str, np.ndarray]:
    """The numbers behind Fig. 4: rotor speeds and costs of the spiral descent (Sec. 5.2).

    The same run as :func:`fig3_spiral_data`.

    Returns
    -------
    dict
        ``times`` (K,) s; ``u`` (K, 4) rad/s; ``hover_speed`` rad/s; ``J``, ``J0``, ``J_delta``,
        ``J0_delta`` (K,); ``iterations`` (K,); ``fallback_count``; the heading arrays of
        :func:`fig3_spiral_data` (``heading_error`` ... ``heading_error_rms_deg``); what Sec. 5.2
        says of the figure: ``spiral_window`` (2,) s, ``rotor_std_spiral`` and ``rotor_range_spiral``
        (4,) rad/s over it, ``J_percentiles_spiral`` (5th, 50th, 95th), ``J_median_after_touchdown``,
        ``J_last``; and
        ``horizon``, ``algorithm``, ``seed``, ``Ts``, ``n_steps``, ``fast``, ``scenario``,
        ``solver``, ``wind_estimate``, ``touchdown_time``, ``warm_start``, ``bounds``, ``caption``.
    """
    fast = _fast(fast)
    result, scenario = _spiral(seed, fast)
    return {
        "times": np.array(result.t),
        **_inputs_and_costs(result),
        **_spiral_heading(result, scenario),
        **_spiral_constancy(result, scenario),
        "horizon": np.array(HORIZON),
        "algorithm": np.array(ALGORITHM),
        **_common(result, scenario, fast),
        "caption": np.array(_spiral_caption(result, scenario, "Fig. 4")),
    }


@register("fig3_spiral", paper="Fig. 3", data=fig3_spiral_data, runs=_spiral_runs)
def fig3_spiral(out_dir: Path, fast: bool = False) -> list[Path]:
    """Fig. 3: the spiral in 3-D and from above, with the heading every 2 s; ``fig3_spiral.png``."""
    out_dir = Path(out_dir)
    data = fig3_spiral_data(fast=bool(fast) or fast_mode())
    K = int(data["n_steps"])
    k_td = int(data["touchdown_index"])
    centre = data["centre"]
    t = data["times"]
    # Arrows every HEADING_ARROW_PERIOD on the spiral itself: during the climb and the hover the
    # vehicle sits above the take-off point and the arrows would pile up there.
    t0 = float(data["spiral_start_time"])
    arrows = np.flatnonzero((np.arange(K) % int(data["heading_every"]) == 0) & (t >= t0 - 1e-9)
                            & (t <= float(data["touchdown_time"]) + 1e-9))
    if arrows.size == 0:  # a fast run ends before the spiral: show the heading where it is
        arrows = np.arange(0, K, int(data["heading_every"]))
    common = {"psi": data["psi"], "heading_every": arrows, "touchdown_index": k_td if k_td < K else None}
    with plotting.style():
        fig = plotting.blank_figure()
        gs = fig.add_gridspec(2, 2, width_ratios=(1.25, 1.0), height_ratios=(1.0, 0.28))
        ax3 = fig.add_subplot(gs[:, 0], projection="3d")
        ax2 = fig.add_subplot(gs[0, 1])
        legend_ax = fig.add_subplot(gs[1, 1])
        legend_ax.axis("off")
        h_top = max(float(np.max(data["reference"][:, 2])), float(np.max(data["position"][:, 2])))
        tower = np.array([[centre[0], centre[1], 0.0], [centre[0], centre[1], h_top]])  # (n, e, h)
        ax3.plot(tower[:, 1], tower[:, 0], tower[:, 2], color="0.5", linewidth=2.5, label="spiral centre (tower)",
                 zorder=0)
        plotting.plot_path(ax3, data["position"], data["reference"], arrow_length=0.45, **common)
        plotting.equal_aspect_3d(ax3, data["position"], data["reference"], tower, min_span=2.0, max_ticks=3,
                                 zoom=0.92)
        ax3.view_init(elev=40, azim=-60)
        ax3.tick_params(labelsize=10, pad=1)
        plotting.plot_path(ax2, data["position"], data["reference"], arrow_length=0.35, **common)
        ax2.plot(centre[1], centre[0], marker="o", color="0.5", markersize=9, linestyle="none", zorder=0,
                 label="spiral centre (tower)")
        # Ticks and label of the top view on the right, clear of the 3-D panel's altitude label.
        # At least 2 m each way around everything drawn, so a short (fast) run stays readable.
        pts = np.vstack([data["position"][:, :2], data["reference"][:, :2], centre[None, :]])
        mid, half = (pts.min(axis=0) + pts.max(axis=0)) / 2, np.maximum(np.ptp(pts, axis=0) / 2 + 0.2, 1.0)
        ax2.set_xlim(mid[1] - half[1], mid[1] + half[1])
        ax2.set_ylim(mid[0] - half[0], mid[0] + half[0])
        ax2.yaxis.set_major_locator(MultipleLocator(1.0))
        ax2.xaxis.set_major_locator(MultipleLocator(1.0))
        ax2.yaxis.tick_right()
        ax2.yaxis.set_label_position("right")
        ax2.spines["right"].set_visible(True)
        ax2.spines["left"].set_visible(False)
        ax2.set_title("seen from above", fontsize=12)
        handles, labels = ax2.get_legend_handles_labels()
        legend_ax.legend(handles, labels, loc="center", ncols=2, frameon=False, fontsize=10)
        fig.suptitle("Fig. 3: spiral descent looking at the centre (Sec. 5.2)")
        hmax = float(data["heading_error_max_deg"])
        stat = (f" Heading error {HEADING_TRANSIENT:g} s after the spiral starts until touchdown: max {hmax:.0f} deg, "
                f"RMS {float(data['heading_error_rms_deg']):.0f} deg." if np.isfinite(hmax) else "")
        plotting.add_caption(fig, f"Iterated robust NMPC, N = {int(data['horizon'])}, Ts = {float(data['Ts']):g} s, "
                                  f"seed {int(data['seed'])}; arrows: body x-axis every {HEADING_ARROW_PERIOD:g} s."
                                  f"{stat}{_fast_note(data)}")
        png = save_figure(fig, out_dir / "fig3_spiral.png")
    return [png, _save_data(out_dir, "fig3_spiral", data)]


@register("fig4_spiral", paper="Fig. 4", data=fig4_spiral_data, runs=_spiral_runs)
def fig4_spiral(out_dir: Path, fast: bool = False) -> list[Path]:
    """Fig. 4 as two PNGs: ``fig4a_rotor_speeds``, ``fig4b_costs``; data in ``data/fig4_spiral.npz``."""
    out_dir = Path(out_dir)
    data = fig4_spiral_data(fast=bool(fast) or fast_mode())
    t = data["times"]
    t_td, t_end = float(data["touchdown_time"]), float(t[-1])
    setting = _setting(data)
    note = _fast_note(data)
    paths = []
    with plotting.style():
        fig, ax = plotting.new_figure()
        plotting.plot_rotor_speeds(ax, t, data["u"], hover_speed=float(data["hover_speed"]))
        _mark_touchdown(ax, t_td, t_end, where="bottom")
        ax.legend(loc="upper right", ncols=5, frameon=False, fontsize=10)
        _headroom(ax, 0.22)
        ax.set_title("Fig. 4(a): rotor speeds, spiral descent (Sec. 5.2)")
        lo, hi = (float(v) for v in data["spiral_window"])
        steady = (f" From t = {lo:g} s to {hi:g} s (spiralling) each rotor speed has a standard deviation of at most "
                  f"{np.max(data['rotor_std_spiral']):.3f} rad/s: constant, as in the paper (no wind, Sec. 5.2)."
                  if np.all(np.isfinite(data["rotor_std_spiral"])) else "")
        plotting.add_caption(fig, f"{setting}; the same run as Fig. 3.{steady}{note}")
        paths.append(save_figure(fig, out_dir / "fig4a_rotor_speeds.png"))

        settle = ""
        p5, p50, p95 = (float(v) for v in data["J_percentiles_spiral"])
        if t_td <= t_end and np.isfinite(p50):
            settle = (f" Spiralling, J stays between {p5:.3f} and {p95:.3f} (5th-95th percentile); after touchdown it "
                      f"falls to {float(data['J_last']):.1e} (median {float(data['J_median_after_touchdown']):.1e}).")
        paths.append(_cost_figure(
            data, r"Fig. 4(b): $\mathcal{J}(k)$ with its bound $\mathcal{J}_0(k)$, N = 3",
            f"{setting}. J <= J0 at every step.{settle}{note}", out_dir / "fig4b_costs.png"))
    return paths + [_save_data(out_dir, "fig4_spiral", data)]


# ---------------------------------------------------------------------------------------------
# Fig. 5: iterated robust NMPC against classical (plain) NMPC (Sec. 5.3)
# ---------------------------------------------------------------------------------------------

_FIG5_PLAIN = (HORIZON, *FIG5_PLAIN_HORIZONS)


def _fig5_runs(seed: int, fast: bool) -> list[RunKey]:
    return [_run_key("climb_forward_land", ALGORITHM, HORIZON, seed, fast)] + [
        _run_key("climb_forward_land", "plain", N, seed, fast) for N in _FIG5_PLAIN]


def fig5_comparison_data(seed: int = SEED, fast: bool | None = None) -> dict[str, np.ndarray]:
    """The numbers behind Fig. 5: how long a horizon plain NMPC needs to match Algorithm 2 at N = 3.

    Runs Sec. 5.1 (``climb_forward_land(seed)``, one wind realisation) with the iterated robust
    NMPC at N = 3 and with plain NMPC (14) (no contractive constraints, one linearization per
    step) at N = 3 and at every N of :data:`FIG5_PLAIN_HORIZONS`. The matching horizon is the
    smallest of those whose RMS position error is at most the iterated N = 3 one times
    ``1 + compare.EQUAL_ACCURACY_TOLERANCE`` (2 %: the rule of ``compare.equal_accuracy_ratio``);
    when none is, the one with the smallest RMS error (``matched`` is then False).

    Parameters
    ----------
    seed : int, optional
        Wind seed, default 0.
    fast : bool, optional
        :data:`FAST_STEPS` steps only; default :func:`contractive_mpc.settings.fast_mode`.

    Returns
    -------
    dict
        ``times`` (K,) s; ``iterated_position_error`` (K,) m and ``iterated_rms`` m (N = 3);
        ``plain_horizons`` (P,) = (3, 5, 10, 15, 20); ``plain_position_errors`` (P, K) m;
        ``plain_rms`` (P,) m; ``plain_fallback_counts`` (P,); ``matching_horizon``;
        ``matched`` (bool); ``match_tolerance``; ``iterated_fallback_count``; ``horizon`` (3); and ``seed``,
        ``Ts``, ``n_steps``, ``fast``, ``scenario``, ``solver``, ``wind_estimate``,
        ``touchdown_time``, ``warm_start``, ``bounds``, ``caption`` (with every RMS value).
    """
    fast = _fast(fast)
    keys = _fig5_runs(seed, fast)
    _run_all(keys)
    iterated, *plain = (_cached(k) for k in keys)
    scenario = _scenario("climb_forward_land", seed)
    it_err = iterated.position_error
    it_rms = float(_rms(it_err))
    pl_err = np.stack([r.position_error for r in plain])
    pl_rms = _rms(pl_err)
    tried = {N: float(r) for N, r in zip(_FIG5_PLAIN, pl_rms, strict=True) if N in FIG5_PLAIN_HORIZONS}
    good = [N for N in FIG5_PLAIN_HORIZONS if tried[N] <= it_rms * (1.0 + EQUAL_ACCURACY_TOLERANCE)]
    matched = bool(good)
    match = good[0] if matched else min(FIG5_PLAIN_HORIZONS, key=lambda N: tried[N])
    listing = ", ".join(f"N = {N}: {tried[N]:.3f} m" for N in FIG5_PLAIN_HORIZONS)
    verdict = (f"the smallest N whose RMS error is within {100 * EQUAL_ACCURACY_TOLERANCE:g} % of the iterated "
               f"N = {HORIZON} one (or below it) is N = {match}" if matched else
               f"no tried N reaches the iterated N = {HORIZON} RMS error; the closest is N = {match}")
    caption = (
        f"Fig. 5: position errors on Sec. 5.1 (one wind realisation, seed {scenario.seed}, {iterated.n_steps} steps). "
        f"Iterated robust NMPC (Algorithm 2), N = {HORIZON}: RMS {it_rms:.3f} m. Plain NMPC (14), no contractive "
        f"constraints, N = {HORIZON}: RMS {float(pl_rms[0]):.3f} m; tried {listing}: {verdict}. Solver {SOLVER}, "
        f"wind estimate '{iterated.wind_estimate}'. " + scenario.caption()
    )
    return {
        "times": np.array(iterated.t),
        "iterated_position_error": np.array(it_err),
        "iterated_rms": np.array(it_rms),
        "iterated_fallback_count": np.array(iterated.fallback_count),
        "plain_horizons": np.array(_FIG5_PLAIN),
        "plain_position_errors": pl_err,
        "plain_rms": pl_rms,
        "plain_fallback_counts": np.array([r.fallback_count for r in plain]),
        "matching_horizon": np.array(match),
        "matched": np.array(matched),
        "match_tolerance": np.array(EQUAL_ACCURACY_TOLERANCE),
        "horizon": np.array(HORIZON),
        **_common(iterated, scenario, fast),
        "caption": np.array(caption),
    }


@register("fig5_comparison", paper="Fig. 5", data=fig5_comparison_data, runs=_fig5_runs)
def fig5_comparison(out_dir: Path, fast: bool = False) -> list[Path]:
    """Fig. 5: iterated robust NMPC at N = 3 against plain NMPC at N = 3 and at the matching N."""
    out_dir = Path(out_dir)
    data = fig5_comparison_data(fast=bool(fast) or fast_mode())
    t = data["times"]
    N3, match = int(data["horizon"]), int(data["matching_horizon"])
    horizons = [int(n) for n in data["plain_horizons"]]
    rms = dict(zip(horizons, data["plain_rms"], strict=True))
    err = dict(zip(horizons, data["plain_position_errors"], strict=True))
    with plotting.style():
        fig, ax = plotting.new_figure()
        plotting.plot_position_errors(ax, t, err[match], **plotting.algorithm_style(
            "plain", linestyle="--", linewidth=1.6, label=f"plain NMPC (14), N = {match} (RMS {rms[match]:.2f} m)"))
        plotting.plot_position_errors(ax, t, err[N3], **plotting.algorithm_style(
            "plain", label=f"plain NMPC (14), N = {N3} (RMS {rms[N3]:.2f} m)"))
        it_label = f"iterated robust NMPC, N = {N3} (RMS {float(data['iterated_rms']):.2f} m)"
        plotting.plot_position_errors(ax, t, data["iterated_position_error"],
                                      **plotting.algorithm_style("iterated", linewidth=2.2, label=it_label))
        _mark_touchdown(ax, float(data["touchdown_time"]), float(t[-1]))
        ax.set_ylim(bottom=0.0)
        _headroom(ax, 0.3)
        ax.legend(loc="upper left", frameon=False, fontsize=10)
        ax.set_title("Fig. 5: iterated robust NMPC vs. classical NMPC (Sec. 5.3)")
        tried = ", ".join(f"{N}: {rms[N]:.2f}" for N in FIG5_PLAIN_HORIZONS)
        tol = 100 * float(data["match_tolerance"])
        how = (f"N = {match} is the smallest with RMS <= iterated N = {N3} (+{tol:g} %)" if bool(data["matched"]) else
               f"none matches the iterated N = {N3}; N = {match} is the closest")
        plotting.add_caption(fig, f"Sec. 5.1, seed {int(data['seed'])}, warm start '{data['warm_start']}' for both. "
                                  f"Plain NMPC RMS errors [m] for N = {tried}: {how}.{_fast_note(data)}")
        png = save_figure(fig, out_dir / "fig5_comparison.png")
    return [png, _save_data(out_dir, "fig5_comparison", data)]


# ---------------------------------------------------------------------------------------------
# Sec. 5.3 in CPU time: accuracy against cost, every controller in one lockstep run
# ---------------------------------------------------------------------------------------------

#: Horizons of plain NMPC in the accuracy-against-cost plot (those of Fig. 5).
SEC53_PLAIN_HORIZONS = (3, 5, 10, 15, 20)
#: Passes of Algorithm 2 at N = 3 in that plot ("the iteration loop could have been stopped with fewer
#: iterations", Sec. 5.3).
SEC53_PASSES = (1, 2, 3)
#: Horizons of the IPOPT baseline (the full NLP) in that plot.
SEC53_IPOPT_HORIZONS = (3, 10)
#: Steps left out of the CPU statistics: the first solves compile the problems.
SEC53_TIMED_FROM = 10


def _sec53_controllers(scenario) -> list[tuple[str, str, int, int, object]]:
    """(label, family, N, passes, controller) of every controller of the plot, on one model."""
    from .algorithms import TubeRobustNMPC
    from .baselines import CannonTubeNMPC, IpoptNMPC

    model = DiscreteModel(Quadcopter())
    Q, R, b = scenario.Q, scenario.R, scenario.wind_bound
    # Every controller with its default solvers, the ones a user gets: the package's controllers then
    # take the fast route where it applies (docs/design.md, decision 17); SOLVER/QP_SOLVER of the other
    # figures would put plain NMPC on the cvxpy path.
    rows = [(f"plain NMPC, N = {N}", "plain", N, 1, PlainNMPC(model, Q, R, horizon=N))
            for N in SEC53_PLAIN_HORIZONS]
    rows += [(f"iterated, N = {HORIZON}, {q} pass{'es' if q > 1 else ''}", "iterated", HORIZON, q,
              IteratedRobustNMPC(model, Q, R, horizon=HORIZON, wind_bound=b, max_iterations=q))
             for q in SEC53_PASSES]
    rows.append((f"tube robust, N = {HORIZON}", "tube", HORIZON, 1,
                 TubeRobustNMPC(model, Q, R, horizon=HORIZON, wind_bound=b)))
    rows += [(f"IPOPT (full NLP), N = {N}", "ipopt", N, 0, IpoptNMPC(model, Q, R, horizon=N))
             for N in SEC53_IPOPT_HORIZONS]
    rows.append((f"Cannon et al., N = {HORIZON}", "cannon", HORIZON, 10,
                 CannonTubeNMPC(model, Q, R, horizon=HORIZON, wind_bound=b)))
    return rows


def sec53_cost_data(seed: int = SEED, fast: bool | None = None) -> dict[str, np.ndarray]:
    """Sec. 5.3's computational claim measured: RMS position error against CPU time per step.

    Flies Sec. 5.1 (``climb_forward_land(seed)``) with plain NMPC (14) at N = 3, 5, 10, 15, 20, the
    iterated robust NMPC (Algorithm 2) at N = 3 with at most 1, 2 and 3 passes, the tube robust
    NMPC at N = 3, the full NLP by IPOPT at N = 3 and 10 (``baselines/ipopt.py``) and Cannon et
    al.'s tube NMPC at N = 3 (``baselines/cannon.py``), all in one :func:`contractive_mpc.timing.lockstep`
    run (one step of each in turn, process CPU time, one BLAS thread). The CPU statistics leave out
    the first :data:`SEC53_TIMED_FROM` steps. Unlike every other figure's data, the CPU times change
    from run to run and from machine to machine; the RMS errors and the counts do not.

    Parameters
    ----------
    seed : int, optional
        Wind seed, default 0.
    fast : bool, optional
        :data:`FAST_STEPS` steps only; default :func:`contractive_mpc.settings.fast_mode`.

    Returns
    -------
    dict
        Per controller (C of them, in the order above): ``labels``, ``family`` ("plain",
        "iterated", "tube", "ipopt", "cannon"), ``horizons``, ``max_passes`` (0 for IPOPT), ``rms``
        (m), ``cpu_ms`` (C, K) per step, ``cpu_mean_ms``, ``cpu_median_ms``, ``cpu_p90_ms`` (steps
        :data:`SEC53_TIMED_FROM`+), and per step on average over all K steps: ``iterations``
        (passes; IPOPT's Newton iterations), ``linearizations`` (rollouts linearized), ``stages``
        (stage Jacobians), ``qp``, ``sqp``, ``socp`` (passes settled by each route), and
        ``fallbacks`` (count); ``matching_horizon`` (the smallest plain N whose RMS is within
        ``compare.EQUAL_ACCURACY_TOLERANCE`` of the iterated N = 3 with 3 passes, 0 when none);
        ``cost_ratio_plain`` (mean CPU of that iterated step over plain NMPC's at the matching N),
        ``cost_ratio_ipopt`` (IPOPT N = 3 over the iterated step); ``seed``, ``n_steps``,
        ``timed_from``, ``fast``, ``scenario``, ``caption``.
    """
    from .timing import lockstep

    fast = _fast(fast)
    scenario = _scenario("climb_forward_land", seed)
    n_steps = min(FAST_STEPS, scenario.n_steps) if fast else scenario.n_steps
    rows = _sec53_controllers(scenario)
    log = lockstep({label: c for label, _, _, _, c in rows}, scenario, n_steps)
    labels = [label for label, *_ in rows]
    cpu = 1e3 * np.stack([log[label]["cpu"] for label in labels])
    timed = cpu[:, SEC53_TIMED_FROM:]

    def mean_of(field):
        return np.array([float(np.mean(log[label][field])) for label in labels])

    rms = np.array([float(log[label]["rms"]) for label in labels])
    family = [f for _, f, *_ in rows]
    horizons = np.array([N for _, _, N, _, _ in rows])
    passes = np.array([q for _, _, _, q, _ in rows])
    reference = labels.index(f"iterated, N = {HORIZON}, {max(SEC53_PASSES)} passes")
    plain = [i for i, f in enumerate(family) if f == "plain" and horizons[i] > HORIZON]
    good = [i for i in plain if rms[i] <= rms[reference] * (1.0 + EQUAL_ACCURACY_TOLERANCE)]
    match = good[0] if good else None
    mean_ms = timed.mean(axis=1)
    ipopt3 = labels.index(f"IPOPT (full NLP), N = {HORIZON}")
    ratio_plain = float(mean_ms[reference] / mean_ms[match]) if match is not None else float("nan")
    ratio_ipopt = float(mean_ms[ipopt3] / mean_ms[reference])
    listing = "; ".join(f"{label}: RMS {r:.3f} m, {m:.2f} ms" for label, r, m in zip(labels, rms, mean_ms, strict=True))
    verdict = (f"plain NMPC first matches at N = {horizons[match]}; the iterated N = {HORIZON} step costs "
               f"{ratio_plain:.2f} times its mean CPU" if match is not None else "no plain horizon matches")
    caption = (f"Sec. 5.3 in CPU time: Sec. 5.1, seed {scenario.seed}, {n_steps} steps, all controllers in one "
               f"lockstep run (process CPU per step, one BLAS thread, means over steps {SEC53_TIMED_FROM}+). "
               f"{listing}. {verdict}; IPOPT at N = {HORIZON} costs {ratio_ipopt:.1f} times the iterated step. "
               + scenario.caption())
    return {
        "labels": np.array(labels),
        "family": np.array(family),
        "horizons": horizons,
        "max_passes": passes,
        "rms": rms,
        "cpu_ms": cpu,
        "cpu_mean_ms": mean_ms,
        "cpu_median_ms": np.median(timed, axis=1),
        "cpu_p90_ms": np.percentile(timed, 90, axis=1),
        **{field: mean_of(field) for field in ("iterations", "linearizations", "stages", "qp", "sqp", "socp")},
        "fallbacks": np.array([int(log[label]["fallbacks"]) for label in labels]),
        "matching_horizon": np.array(horizons[match] if match is not None else 0),
        "cost_ratio_plain": np.array(ratio_plain),
        "cost_ratio_ipopt": np.array(ratio_ipopt),
        "match_tolerance": np.array(EQUAL_ACCURACY_TOLERANCE),
        "seed": np.array(scenario.seed),
        "Ts": np.array(scenario.Ts),
        "n_steps": np.array(n_steps),
        "timed_from": np.array(SEC53_TIMED_FROM),
        "fast": np.array(fast),
        "scenario": np.array(scenario.name),
        "warm_start": np.array(WARM_START),
        "bounds": np.array(BOUNDS),
        "caption": np.array(caption),
    }


_SEC53_MARKERS = {"plain": "o", "iterated": "s", "tube": "^", "ipopt": "D", "cannon": "v"}
_SEC53_LABEL_OFFSETS = {"plain": (-7, -3, "right"), "iterated": (0, 8, "center"), "tube": (6, -12, "left"),
                        "ipopt": (6, 3, "left"), "cannon": (-4, -13, "right")}


def sec53_cost_figure(data):
    """The accuracy-against-cost figure of :func:`sec53_cost_data`'s ``data`` (a matplotlib Figure).

    Left: RMS position error against mean CPU time per step, both logarithmic, plain NMPC's horizons
    and Algorithm 2's passes joined by lines. Right: what each step computes, counted (no machine
    changes it): stage Jacobians, QP solves and cone solves per step, and IPOPT's iterations.
    """
    labels, family = [str(s) for s in data["labels"]], [str(s) for s in data["family"]]
    rms, mean_ms = np.asarray(data["rms"]), np.asarray(data["cpu_mean_ms"])
    colors = {"plain": plotting.algorithm_style("plain")["color"],
              "iterated": plotting.algorithm_style("iterated")["color"],
              "tube": "#7f7f7f", "ipopt": "#9467bd", "cannon": "#8c564b"}
    with plotting.style():
        fig, (ax, bx) = plotting.new_figure(ncols=2, figsize=(13, 5.2))
        for fam in ("plain", "iterated"):
            idx = [i for i, f in enumerate(family) if f == fam]
            ax.plot(mean_ms[idx], rms[idx], color=colors[fam], linewidth=1.2, alpha=0.6, zorder=1)
        for i, (label, fam) in enumerate(zip(labels, family, strict=True)):
            ax.scatter(mean_ms[i], rms[i], marker=_SEC53_MARKERS[fam], s=55, color=colors[fam], zorder=2,
                       edgecolor="white", linewidth=0.6)
            short = (label.replace("plain NMPC, ", "").replace("iterated, N = 3, ", "")
                     .replace("IPOPT (full NLP), ", "IPOPT "))
            dx, dy, ha = _SEC53_LABEL_OFFSETS[fam]   # the N = 3 points of three families nearly coincide
            ax.annotate(short, (mean_ms[i], rms[i]), xytext=(dx, dy), textcoords="offset points", fontsize=8,
                        color=colors[fam], ha=ha)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.margins(x=0.12, y=0.1)
        ax.yaxis.set_major_locator(FixedLocator([0.05, 0.1, 0.2, 0.3, 0.5, 1.0, 2.0]))
        ax.xaxis.set_major_locator(FixedLocator([0.2, 0.5, 1, 2, 5, 10, 20, 50, 100]))
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_formatter(ScalarFormatter())
            axis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(f"mean CPU time per step [ms] (steps {int(data['timed_from'])}+, one lockstep run)")
        ax.set_ylabel("RMS position error [m]")
        handles = [ax.scatter([], [], marker=_SEC53_MARKERS[f], color=colors[f], label=name) for f, name in (
            ("plain", "plain NMPC (14), N = 3-20"), ("iterated", "iterated robust NMPC, N = 3, 1-3 passes"),
            ("tube", "tube robust NMPC, N = 3"), ("ipopt", "IPOPT, full NLP"), ("cannon", "Cannon et al., N = 3"))]
        ax.legend(handles=handles, loc="lower left", fontsize=8, frameon=False)
        ax.set_title("accuracy against CPU time per step")
        y = np.arange(len(labels))
        counts = (("stages", "stage Jacobians"), ("qp", "QP solves"),
                  ("cone", "cone solves (sqp + socp)"), ("iterations", "IPOPT iterations"))
        cone = np.asarray(data["sqp"]) + np.asarray(data["socp"])
        height = 0.2
        for j, (key, name) in enumerate(counts):
            values = cone if key == "cone" else np.asarray(data[key], dtype=float)
            if key == "iterations":
                values = np.where(np.array(family) == "ipopt", values, 0.0)
            bx.barh(y + (j - 1.5) * height, values, height=height, label=name)
        bx.set_yticks(y, [label.replace("IPOPT (full NLP)", "IPOPT") for label in labels], fontsize=8)
        bx.invert_yaxis()
        bx.set_xlabel("per step, mean over the run")
        bx.legend(loc="lower right", fontsize=8, frameon=False)
        bx.set_title("what a step computes (counted)")
        match = int(data["matching_horizon"])
        how = (f"Plain NMPC matches the iterated N = 3 (3 passes) from N = {match}; that iterated step costs "
               f"{float(data['cost_ratio_plain']):.2f}x plain N = {match}'s mean CPU, IPOPT N = 3 "
               f"{float(data['cost_ratio_ipopt']):.1f}x the iterated step." if match else "No plain N matches.")
        plotting.add_caption(fig, f"Sec. 5.1, seed {int(data['seed'])}, {int(data['n_steps'])} steps, warm start "
                                  f"'{data['warm_start']}', process CPU time (host-dependent; the counts are not). "
                                  f"{how}{_fast_note(data)}", width=150)
    return fig


@register("sec53_cost", paper="Sec. 5.3", data=sec53_cost_data)
def sec53_cost(out_dir: Path, fast: bool = False) -> list[Path]:
    """Sec. 5.3's computation claim: RMS error against CPU per step, every controller in one run."""
    out_dir = Path(out_dir)
    data = sec53_cost_data(fast=bool(fast) or fast_mode())
    png = save_figure(sec53_cost_figure(data), out_dir / "sec53_cost.png")
    return [png, _save_data(out_dir, "sec53_cost", data)]
