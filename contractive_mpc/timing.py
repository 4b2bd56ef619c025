"""Closed loops flown side by side, so that their CPU time per step can be compared (Sec. 5.3).

Why
---
Sec. 5.3 argues from computation: plain NMPC needs a longer horizon to match the iterated
controller, "thus increasing the online computational workload". Step times taken from runs
flown one after the other measure the machine's load as much as the controllers. :func:`lockstep`
flies several closed loops of one scenario at once, one step of each in turn (in an order drawn anew
every step from a seed that is the step's number, so no controller runs right after the same other one,
paying for its cache-cold work, at most steps), times each
``solve`` with :func:`time.process_time` (the process's CPU time, which a loaded machine inflates
much less than the wall time) under one BLAS thread (:func:`~contractive_mpc.threads.single_blas_thread`),
and counts, beside the time, what no machine changes: the rollouts linearized
(:meth:`~contractive_mpc.discretization.DiscreteModel.rollout_jacobians` calls and their stages),
the passes by the route that settled them (``SolveResult.iteration_paths``: ``"qp"``, ``"sqp"``,
``"socp"``) and the iterations the step reports (IPOPT's Newton iterations for the IPOPT baseline,
linearize-and-solve passes for the package's controllers).

The loop is that of :func:`~contractive_mpc.simulation.simulate`: the reference times are
``k * Ts + Ts * i`` exactly as there, the disturbance estimate is the last measured wind
(footnote 1), and the position error is logged before each step. What a controller computes once
per maneuver is done before the clock starts: the terminal weights of every heading
(``precompute``), the compiled rollout Jacobians of each horizon
(:meth:`~contractive_mpc.discretization.DiscreteModel.compile_rollouts`) and the compiled functions of the
fast route (``FastRoute.compile``, docs/design.md, decision 17).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping

import numpy as np

from .errors import ContractiveMPCError, InvalidInputError
from .threads import single_blas_thread

__all__ = ["lockstep", "ROUTES"]

#: The routes a pass can be settled by (``SolveResult.path`` / ``iteration_paths``).
ROUTES = ("qp", "sqp", "socp")


class _Counter:
    """Counts the calls of a model's ``rollout_jacobians`` and the stages they linearize."""

    def __init__(self, model):
        self.model, self.calls, self.stages = model, 0, 0
        self.inner = model.rollout_jacobians

    def __call__(self, x0, u, d):
        self.calls += 1
        self.stages += int(np.shape(u)[0])
        return self.inner(x0, u, d)


def lockstep(controllers: Mapping, scenario, n_steps: int | None = None) -> dict[str, dict[str, np.ndarray]]:
    """Fly ``controllers`` on ``scenario`` side by side, one step of each in turn.

    Parameters
    ----------
    controllers : mapping of str to controller
        Labels to controllers (:class:`~contractive_mpc.algorithms.result.Controller`); each
        flies its own closed loop from ``scenario.x0`` on the scenario's wind.
    scenario : contractive_mpc.scenarios.Scenario
        The maneuver (its reference, wind, ``x0`` and ``Ts``).
    n_steps : int, optional
        Steps to fly; default the scenario's.

    Returns
    -------
    dict of str to dict
        Per label, arrays over the K steps: ``cpu`` (s, process CPU time of ``solve``),
        ``position_error`` (m, ``||p_k - p_ref,k||`` before step k), ``iterations`` (the step's
        ``SolveResult.iterations``: passes for the package's controllers, Newton iterations for
        IPOPT), ``linearizations`` (rollouts linearized in the step), ``stages``
        (stage Jacobians), ``qp``, ``sqp``, ``socp`` (passes settled by each route),
        ``fallback`` (bool); and ``rms`` (m, over the K steps), ``fallbacks`` (count).

    Raises
    ------
    contractive_mpc.errors.InvalidInputError
        For no controllers or fewer than 1 step.
    """
    if not controllers:
        raise InvalidInputError("controllers: expected at least one controller")
    n_steps = scenario.n_steps if n_steps is None else int(n_steps)
    if n_steps < 1:
        raise InvalidInputError(f"n_steps: expected at least 1, got {n_steps}")
    labels = list(controllers)
    Ts, wind = scenario.Ts, scenario.wind
    horizons = {c.horizon for c in controllers.values()}
    x_ref_all, _ = scenario.reference(Ts * np.arange(n_steps + max(horizons) + 1))
    counters: dict[int, _Counter] = {}
    for c in controllers.values():
        model = c.model
        if id(model) not in counters:
            try:   # compiled once, before the clock (docs/design.md, decision 13)
                model.compile_rollouts(sorted(h for h in horizons))
            except ContractiveMPCError:   # no compiler here: the virtual machine is timed instead
                pass
            counters[id(model)] = _Counter(model)
        route = c.fast_route() if hasattr(c, "fast_route") else None
        if route is not None:   # the fast route's functions too: a background compile would be timed (decision 17)
            route.compile()
        if hasattr(c, "precompute"):
            c.precompute(x_ref_all)
        c.reset()
    fields = ("cpu", "position_error", "iterations", "linearizations", "stages", *ROUTES, "fallback")
    log = {label: {f: [] for f in fields} for label in labels}
    x = {label: np.array(scenario.x0, dtype=float) for label in labels}
    for counter in counters.values():   # an instance attribute shadows the method while we count
        counter.model.rollout_jacobians = counter
    try:
        with single_blas_thread(), warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            for k in range(n_steps):
                # A new order every step, drawn from the step's own seed (the same in every run): a rotation
                # keeps each controller's predecessor, whose cache-cold work it would pay at nearly every step.
                for j in np.random.default_rng(k).permutation(len(labels)):
                    label = labels[j]
                    c = controllers[label]
                    counter = counters[id(c.model)]
                    N = c.horizon
                    x_ref, u_ref = scenario.reference(k * Ts + Ts * np.arange(N + 1))   # as simulate's
                    d = np.zeros((N, wind.shape[1])) if k == 0 else np.tile(wind[k - 1], (N, 1))
                    calls, stages = counter.calls, counter.stages
                    start = time.process_time()
                    res = c.solve(x[label].copy(), x_ref, u_ref[:N], d)
                    cpu = time.process_time() - start
                    entry = log[label]
                    entry["cpu"].append(cpu)
                    entry["position_error"].append(float(np.linalg.norm(x[label][:3] - x_ref[0, :3])))
                    entry["iterations"].append(int(res.iterations))
                    entry["linearizations"].append(counter.calls - calls)
                    entry["stages"].append(counter.stages - stages)
                    paths = res.iteration_paths or ((res.path,) if entry["linearizations"][-1] else ())
                    for route in ROUTES:
                        entry[route].append(sum(p == route for p in paths))
                    entry["fallback"].append(bool(res.fallback))
                    x[label] = c.model.step(x[label], res.u[0], wind[k])
    finally:
        for counter in counters.values():
            del counter.model.rollout_jacobians
    out = {}
    for label, entry in log.items():
        arrays = {f: np.array(v) for f, v in entry.items()}
        arrays["rms"] = np.sqrt(np.mean(np.square(arrays["position_error"])))
        arrays["fallbacks"] = np.array(int(arrays["fallback"].sum()))
        out[label] = arrays
    return out
