"""Claims about failed solves: every controller falls back to its warm start (Remark 3) and the run goes on.

A solver that raises at one step (a bug in a solver, a numerical error inside CasADi) must cost that step
only: the step applies the warm start u^0 with ``fallback=True`` and a ``solver_error`` status, and the
closed loop finishes. Every backend does: the direct one (a solver driven in place), the cvxpy one
(``Problem.solve``) and IPOPT.
"""

from __future__ import annotations

import numpy as np
import pytest

from contractive_mpc import DiscreteModel, PlainNMPC, Quadcopter
from contractive_mpc.algorithms.fast import ROUTE_ENV
from contractive_mpc.baselines import IpoptNMPC
from contractive_mpc.scenarios import climb_forward_land
from contractive_mpc.simulation import simulate

STEPS, FAIL_AT = 8, (2, 5)


@pytest.fixture(scope="module")
def setting():
    return DiscreteModel(Quadcopter()), climb_forward_land(0)


class Failing:
    """Wraps a callable; raises ``exc`` on the calls whose index is in ``at``."""

    def __init__(self, inner, at, exc):
        self.inner, self.at, self.exc, self.calls = inner, set(at), exc, 0

    def __getattr__(self, name):  # everything else of the wrapped object (a CasADi Function's stats())
        return getattr(self.inner, name)

    def __call__(self, *args, **kwargs):
        k = self.calls
        self.calls += 1
        if k in self.at:
            raise self.exc
        return self.inner(*args, **kwargs)


def assert_falls_back_at(result, steps):
    assert result.completed and result.n_steps == STEPS, result.error
    assert np.flatnonzero(result.fallback).tolist() == list(steps)
    assert all(str(result.status[k]).startswith("solver_error") for k in steps)


def test_the_direct_backend_falls_back_when_the_solver_raises(setting, monkeypatch):
    model, sc = setting
    monkeypatch.setenv(ROUTE_ENV, "0")  # the cvxpy path's direct backend (the fast route has its own test below)
    ctrl = PlainNMPC(model, sc.Q, sc.R)
    assert ctrl.backend == "direct"
    adapter = ctrl._backend_impl.adapter  # the solver driven in place (backends/inplace.py)
    adapter.solve = Failing(adapter.solve, FAIL_AT, RuntimeError("solver crashed"))
    assert_falls_back_at(simulate(ctrl, sc, n_steps=STEPS), FAIL_AT)


def test_the_fast_route_falls_back_when_its_solve_raises(setting, monkeypatch):
    """The fast route's compiled value function (called once per pass, whichever way the box QP was settled)."""
    model, sc = setting
    ctrl = PlainNMPC(model, sc.Q, sc.R)
    fast = ctrl.fast_route().fast
    monkeypatch.setattr(fast, "values", Failing(fast.values, FAIL_AT, RuntimeError("compiled call crashed")))
    assert_falls_back_at(simulate(ctrl, sc, n_steps=STEPS), FAIL_AT)


def test_the_fast_route_falls_back_when_daqp_raises(setting, monkeypatch):
    """With a box narrow enough that the QP's minimizer without it lies outside at every step, DAQP settles each
    pass, and a DAQP that raises costs that step only."""
    import daqp

    _, sc = setting
    narrow = DiscreteModel(Quadcopter(input_range=(0.999, 1.001)))  # rotors within 0.1 % of hover
    ctrl = PlainNMPC(narrow, sc.Q, sc.R)
    monkeypatch.setattr(daqp, "solve", Failing(daqp.solve, FAIL_AT, RuntimeError("solver crashed")))
    result = simulate(ctrl, sc, n_steps=STEPS)
    assert_falls_back_at(result, FAIL_AT)
    assert ctrl.fast_route() is not None
    assert set(result.solved_by[[k for k in range(STEPS) if k not in FAIL_AT]]) == {"DAQP"}


def test_the_cvxpy_backend_falls_back_when_the_solver_raises(setting):
    model, sc = setting
    ctrl = PlainNMPC(model, sc.Q, sc.R, backend="cvxpy")
    ctrl.problem.solve = Failing(ctrl.problem.solve, FAIL_AT, RuntimeError("solver crashed"))
    assert_falls_back_at(simulate(ctrl, sc, n_steps=STEPS), FAIL_AT)


def test_ipopt_falls_back_when_casadi_raises(setting):
    model, sc = setting
    ctrl = IpoptNMPC(model, sc.Q, sc.R)
    ctrl.solver = Failing(ctrl.solver, FAIL_AT, RuntimeError("Error in Function::call for 'nmpc_ipopt'"))
    result = simulate(ctrl, sc, n_steps=STEPS)
    assert_falls_back_at(result, FAIL_AT)
    assert "RuntimeError" in str(result.status[FAIL_AT[0]])


def _step0(sc, N=3):
    x_ref, u_ref = sc.reference(sc.Ts * np.arange(N + 1))
    return sc.x0, x_ref, u_ref[:N], np.zeros((N, 3))
