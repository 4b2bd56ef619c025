"""The controllers of a comparison: built by name, by a factory or given, once per process.

:func:`make_controller` builds one of :data:`ALGORITHM_NAMES` for a scenario (its ``Q``,
``R`` and wind bound). A case's controller is built in the process that flies it and cached
there per configuration, so its cvxpy problem (or CasADi function) is compiled once per
process; :func:`simulate <contractive_mpc.simulation.simulate>` resets it before every run.
Before the first case every (label, horizon) of the grid is built once, so an algorithm that
cannot be built fails before the others ran (module docstring of :mod:`contractive_mpc.compare`).

This is the lowest layer of :mod:`contractive_mpc.compare`: it imports none of its siblings.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

from ..errors import ContractiveMPCError, InvalidInputError, ProblemTooLargeError

__all__ = ["ALGORITHM_NAMES", "ROBUST", "make_controller"]

#: Algorithms the harness knows, in the order tables list them.
ALGORITHM_NAMES = ("iterated", "tube", "contractive", "plain", "ipopt", "cannon")
#: Algorithms that take the wind bound (robust tubes).
ROBUST = ("tube", "iterated", "cannon")


def _is_controller(obj) -> bool:
    return all(hasattr(obj, a) for a in ("model", "horizon", "solve", "reset"))


class _NamedAlgorithm:
    """A built-in algorithm under another label (``{"plain N=3": "plain"}``): a picklable factory."""

    def __init__(self, name: str):
        self.name = name

    def __call__(self, model, scenario, horizon, **kwargs):
        return make_controller(self.name, model, scenario, horizon, **kwargs)


@lru_cache(maxsize=1)
def _model():
    from ..discretization import DiscreteModel
    from ..models import Quadcopter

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
    from ..algorithms import ALGORITHMS
    from ..baselines import BASELINES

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
    from ..scenarios import SCENARIOS

    sc = SCENARIOS[scenario](0, wind_amplitude=wind_amplitude)  # Q, R and the wind bound do not depend on the seed
    return make_controller(name, _model(), sc, horizon, solver=solver, **dict(options))


# Controllers built by factories, per process: (factory, label, N, scenario, amplitude) -> controller.
_FACTORY_CACHE: dict = {}
_FACTORY_CACHE_SIZE = 64


def _controller_for(case, *, cache: bool = True):
    """The controller that flies ``case`` (a :class:`~contractive_mpc.compare.Case`) in this process.

    Built and cached per configuration, or the instance itself.
    """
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
    from ..scenarios import SCENARIOS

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


def _check_controllers(cases: Sequence, *, in_process: bool) -> None:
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
