"""The grid of a comparison: :class:`Case`, one closed-loop run, and :func:`make_cases`.

A comparison is the product algorithms x horizons x scenarios x wind amplitudes x wind
seeds; every argument is checked here, before anything runs, with the package's rule (a
typed error naming the argument). A case is identified by its label and settings
(:attr:`Case.key`), which is how a resumed comparison finds the cases it has finished.
The success criterion's bounds (:data:`GROUND_TOLERANCE`, :data:`LANDING_BOUND`) live here
because a case carries its ``landing_bound``.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field

from ..errors import InvalidInputError
from ..validation import flag, integer, integers, numbers_list, positive_float
from .controllers import ALGORITHM_NAMES, _is_controller, _NamedAlgorithm

__all__ = ["GROUND_TOLERANCE", "LANDING_BOUND", "Case", "make_cases"]

#: Altitude tolerance of the success criterion (m): at the touchdown time the vehicle is within it of the
#: ground, and never deeper than it before. One second of the 0.3 m/s descent of Sec. 5.1: on the ground within
#: about a second of the schedule (why this value: docs/design.md, "What counts as a success").
GROUND_TOLERANCE = 0.3
#: Default bound of the horizontal touchdown error of the success criterion (m).
LANDING_BOUND = 0.5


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


def _scenario_lengths(scenarios) -> dict[str, tuple[int, int]]:
    """``name -> (n_steps, touchdown step)`` of each maneuver (from its seed-0 scenario)."""
    from ..scenarios import SCENARIOS

    out = {}
    for name in scenarios:
        sc = SCENARIOS[name](0)
        out[name] = (sc.n_steps, int(round(sc.values["touchdown_time"][0] / sc.Ts)))
    return out


def _checked_grid(algorithms, horizons, scenarios, seeds, wind_amplitudes, n_steps, solver, landing_bound,
                  stop_on_failure, options=None):
    """Check every axis and setting; return ``(entries, horizons, scenarios, seeds, amplitudes, settings)``."""
    from ..scenarios import SCENARIOS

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
