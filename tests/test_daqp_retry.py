"""DAQP's warm start never costs a solve: a warm-started solve that cycles is repeated from a cold start.

Claims: on the softened roll bound of lesson 10 (slacks with a linear penalty, a cost that is
singular in their directions) DAQP on the whole QP (``condense=False``) cycled from the working
set carried over at 26 of 400 instants of Sec. 5.1 before the retry (measured) and at most one
after it; the condensed default never fails there; on both routes a warm solve that cycles is
repeated once from a cold start and finds the same optimum.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

import contractive_mpc as cm
from contractive_mpc.algorithms.backends import condensing, inplace
from contractive_mpc.simulation import simulate

ROLL, PHI = 6, 0.05


def softened(model, scenario, **options):
    ctrl = cm.PlainNMPC(model, scenario.Q, scenario.R, horizon=3, solver_options=options)
    ctrl.add_constraint("roll", lambda p: cp.abs(p.x[:, ROLL]) <= PHI, soft=1e3)
    return ctrl


@pytest.mark.parametrize("options, most", [({}, 0), ({"condense": False}, 3)])
def test_the_softened_roll_bound_flies_without_solver_failures(model, climb, options, most):
    run = simulate(softened(model, climb, **options), climb, n_steps=400)
    # Measured: 0 (condensed) and 1 (whole QP) fallbacks; 26 on the whole QP without the retry.
    assert run.completed and run.fallback_count <= most


def cycling_when_warm(real, calls, condensed):
    """``real`` (an adapter's ``_daqp_solve``) reporting DAQP's cycling (-2) whenever it starts warm.

    A failed solve of the condensed route drops its workspace, as DAQP's real failures do there.
    """
    def solve(self, *args):
        calls.append(self._solver is not None)
        out = real(self, *args)
        if not calls[-1]:
            return out
        if condensed:  # (y, exitflag, info, lam)
            self._solver = None
            return out[0], -2, out[2], out[3]
        return out[0], out[1], -2, out[3]  # (x, fval, exitflag, info)

    return solve


@pytest.mark.parametrize("route", ["whole QP", "condensed"])
def test_a_cycling_warm_solve_is_repeated_from_a_cold_start(model, climb, monkeypatch, route):
    options, adapter = (({"condense": False}, inplace.DaqpInPlace) if route == "whole QP"
                        else ({}, condensing.DaqpCondensed))
    x = climb.x0.copy()
    x[ROLL] = 0.2  # beyond the bound: the slack of stage 0 is positive
    x_ref, u_ref = climb.reference(climb.Ts * np.arange(4))
    d = np.zeros((3, 3))
    reference = softened(model, climb, **options)
    for _ in range(2):  # the same two instants, unpatched: the second from the first's working set
        expected = reference.solve(x, x_ref, u_ref[:3], d)
    ctrl = softened(model, climb, **options)
    ctrl.solve(x, x_ref, u_ref[:3], d)  # the workspace now holds a working set
    calls = []
    monkeypatch.setattr(adapter, "_daqp_solve", cycling_when_warm(adapter._daqp_solve, calls, route == "condensed"))
    again = ctrl.solve(x, x_ref, u_ref[:3], d)
    assert calls == [True, False]  # warm, cycled, then once from a cold start
    assert again.status == cp.OPTIMAL and not again.fallback
    np.testing.assert_allclose(again.u, expected.u, atol=1e-6)
