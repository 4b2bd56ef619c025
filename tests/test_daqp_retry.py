"""DAQP's warm start never costs a solve: a warm-started solve that cycles is repeated from a cold start.

Claims: on the softened roll bound of lesson 10 (slacks with a linear penalty, a cost that is
singular in their directions) DAQP on the whole QP (``condense=False``) cycled from the working
set carried over at 26 of 400 instants of Sec. 5.1 before the retry (measured) and at most one
after it; the condensed default never fails there; a retried solve finds the same optimum.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

import contractive_mpc as cm
from contractive_mpc.algorithms.backends import inplace
from contractive_mpc.scenarios import climb_forward_land
from contractive_mpc.simulation import simulate

ROLL, PHI = 6, 0.05


def softened(model, scenario, **options):
    ctrl = cm.PlainNMPC(model, scenario.Q, scenario.R, horizon=3, solver_options=options)
    ctrl.add_constraint("roll", lambda p: cp.abs(p.x[:, ROLL]) <= PHI, soft=1e3)
    return ctrl


@pytest.fixture(scope="module")
def setting():
    return cm.DiscreteModel(cm.Quadcopter()), climb_forward_land(seed=0)


@pytest.mark.parametrize("options, most", [({}, 0), ({"condense": False}, 3)])
def test_the_softened_roll_bound_flies_without_solver_failures(setting, options, most):
    model, scenario = setting
    run = simulate(softened(model, scenario, **options), scenario, n_steps=400)
    # Measured: 0 (condensed) and 1 (whole QP) fallbacks; 26 on the whole QP without the retry.
    assert run.completed and run.fallback_count <= most


def test_a_cycling_warm_solve_is_repeated_from_a_cold_start(setting, monkeypatch):
    model, scenario = setting
    x = scenario.x0.copy()
    x[ROLL] = 0.2  # beyond the bound: the slack of stage 0 is positive
    x_ref, u_ref = scenario.reference(scenario.Ts * np.arange(4))
    d = np.zeros((3, 3))
    reference = softened(model, scenario, condense=False)
    for _ in range(2):  # the same two instants, unpatched: the second from the first's working set
        expected = reference.solve(x, x_ref, u_ref[:3], d)
    ctrl = softened(model, scenario, condense=False)
    ctrl.solve(x, x_ref, u_ref[:3], d)  # the workspace now holds a working set
    calls = []
    real = inplace.DaqpInPlace._daqp_solve

    def cycles_when_warm(self, q):
        calls.append(self._solver is not None)
        x_, fval, exitflag, info = real(self, q)
        return (x_, fval, -2, info) if calls[-1] else (x_, fval, exitflag, info)

    monkeypatch.setattr(inplace.DaqpInPlace, "_daqp_solve", cycles_when_warm)
    again = ctrl.solve(x, x_ref, u_ref[:3], d)
    assert calls == [True, False]  # warm, cycled, then once from a cold start
    assert again.status == cp.OPTIMAL and not again.fallback
    np.testing.assert_allclose(again.u, expected.u, atol=1e-6)
