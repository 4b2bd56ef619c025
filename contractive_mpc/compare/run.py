"""One run of a comparison: a case's closed loop, its row and its verdict (executed in a worker).

:func:`run_case` builds the case's scenario from ``(scenario, seed, wind_amplitude)``, flies
it with :func:`~contractive_mpc.simulation.simulate` and returns one row of :data:`COLUMNS`:
errors, landing, step times (step 0 apart) and the success criterion (module docstring of
:mod:`contractive_mpc.compare`, "Success of a run").
"""

from __future__ import annotations

import hashlib
import time
import warnings

import numpy as np

from ..errors import InvalidInputError
from .cases import GROUND_TOLERANCE, Case
from .controllers import _controller_for

__all__ = ["COLUMNS", "TIMING_COLUMNS", "run_case", "wind_id"]

#: Columns of one run (one row of :attr:`Comparison.rows`), in CSV order.
COLUMNS = (
    "algorithm", "N", "scenario", "wind_N", "seed", "wind_id", "steps", "completed", "error",
    "rms_error_m", "max_error_m", "landing_error_m", "touchdown_altitude_m", "min_altitude_m", "evaluated_at_s",
    "step_median_ms", "step_p95_ms", "step_max_ms", "first_step_ms", "solves_per_step",
    "contractive_active", "fallbacks", "lost", "lost_at_s", "success", "failure", "wall_s",
)  # fmt: skip
#: Columns whose values are wall-clock times: they differ between any two runs of the same case.
TIMING_COLUMNS = ("step_median_ms", "step_p95_ms", "step_max_ms", "first_step_ms", "wall_s")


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
    from ..scenarios import SCENARIOS
    from ..simulation import simulate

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
    lost_step = result.lost_step
    if lost_step is not None:  # a flight that strayed from its reference failed, whatever its landing
        failure.append(f"lost at {lost_step * scenario.Ts:.1f} s")
    if reached:
        if not abs(h[-1]) <= GROUND_TOLERANCE:
            failure.append(f"altitude at touchdown {h[-1]:.3f} m")
        if not landing < case.landing_bound:
            failure.append(f"touchdown error {landing:.3f} m >= {case.landing_bound:g} m")
        success = not failure
    else:
        success = False if failure else None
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
