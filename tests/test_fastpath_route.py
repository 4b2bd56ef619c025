"""The fast route behind ``solve_pass`` (contractive_mpc/algorithms/fast.py) against the cvxpy path it replaces.

Closed loops of every algorithm with the fast route and with ``CONTRACTIVE_MPC_FAST_ROUTE=0`` (the cvxpy path):
the same steps to the cone solver's tolerance, the same RMS error to 1e-6 m; after a step the cvxpy
objects (Variables, dual values of every group) hold what the cvxpy path leaves there; and the route is
taken exactly when the docs say (the package's classes, no constraint of yours, the default solvers).
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from conftest import make_controller

import contractive_mpc as cm
from contractive_mpc.algorithms.fast import ROUTE_ENV, ineligibility
from contractive_mpc.simulation import simulate

STEPS = 40


def build(name, model, scenario, monkeypatch, fast: bool, **kwargs):
    monkeypatch.setenv(ROUTE_ENV, "1" if fast else "0")
    return make_controller(name, model, scenario, **kwargs)


def rms(res):
    return res.summary()["rms_position_error"]


@pytest.mark.parametrize("name", ["plain", "contractive", "tube", "iterated"])
def test_closed_loop_equals_the_cvxpy_path(name, model, climb, monkeypatch):
    runs = {}
    for fast in (True, False):
        ctrl = build(name, model, climb, monkeypatch, fast)
        runs[fast] = (simulate(ctrl, climb, n_steps=STEPS, raise_errors=True), ctrl)
        assert (ctrl.fast_route() is not None) == fast
    (a, _), (b, _) = runs[True], runs[False]
    assert abs(rms(a) - rms(b)) <= 1e-6
    np.testing.assert_allclose(a.x, b.x, atol=1e-4)
    np.testing.assert_allclose(a.u, b.u, atol=1e-2)  # rad/s, of 400-700: Clarabel's 1e-7 through the loop
    assert list(a.solve_path) == list(b.solve_path)


def test_spiral_closed_loop_equals_the_cvxpy_path(model, spiral, monkeypatch):
    runs = [simulate(build("iterated", model, spiral, monkeypatch, fast), spiral, n_steps=STEPS, raise_errors=True)
            for fast in (True, False)]
    assert abs(rms(runs[0]) - rms(runs[1])) <= 1e-6
    np.testing.assert_allclose(runs[0].x, runs[1].x, atol=1e-4)


def _step_at(ctrl, climb, k=12):
    """Solve the instant of step k of Sec. 5.1 from the reference state (a fresh controller, its first solve)."""
    t = np.arange(ctrl.horizon + 1) * climb.Ts + k * climb.Ts
    x_ref, u_ref = climb.reference(t)
    x = x_ref[0] + np.array([0.05, -0.05, -0.1] + [0.0] * 9)
    return ctrl.solve(x, x_ref, u_ref[:-1], np.zeros((ctrl.horizon, 3)))


@pytest.mark.parametrize("name", ["plain", "contractive", "tube", "iterated"])
def test_cvxpy_objects_hold_what_the_cvxpy_path_leaves(name, model, climb, monkeypatch):
    results, values = {}, {}
    for fast in (True, False):
        ctrl = build(name, model, climb, monkeypatch, fast)
        res = _step_at(ctrl, climb)
        results[fast] = res
        values[fast] = {
            "du": ctrl.du.value.copy(), "dx": ctrl.dx.value.copy(),
            "duals": {label: np.array(ctrl.dual(label), dtype=float) for label in ctrl.constraints},
            "parameters": {p.name(): np.copy(p.value) for p in ctrl.problem.parameters()},
            "active": ctrl.active_constraints(),
        }
    fast, slow = results[True], results[False]
    assert all(p in ("qp", "sqp") for p in fast.iteration_paths)
    np.testing.assert_allclose(fast.u, slow.u, atol=1e-3)
    assert fast.J == pytest.approx(slow.J, rel=1e-6)
    assert fast.active == slow.active
    if fast.tube_lower is not None:
        np.testing.assert_allclose(fast.tube_lower, slow.tube_lower, atol=1e-5)  # u* to the cone solver's 1e-7
    for key in ("du", "dx"):
        np.testing.assert_allclose(values[True][key], values[False][key], atol=1e-3)
    # On the QP path the multipliers are DAQP's on both routes; where a cone binds, Clarabel's interior point
    # gives them to a few digits less than its primal (measured: 8e-5 relative on the LTV model's).
    tol = 1e-7 if fast.path == "qp" else 1e-3
    for label, dual in values[False]["duals"].items():
        scale = 1.0 + np.abs(dual).max()
        np.testing.assert_allclose(values[True]["duals"][label], dual, atol=tol * scale, err_msg=label)
    for pname, value in values[False]["parameters"].items():
        np.testing.assert_allclose(values[True]["parameters"][pname], value, rtol=1e-12, atol=1e-12, err_msg=pname)
    assert values[True]["active"] == values[False]["active"]


@pytest.mark.parametrize("name", ["plain", "tube", "iterated"])
def test_cvxpy_objects_read_after_lazy_steps(name, model, climb, monkeypatch):
    """The fast route writes the cvxpy objects only when they are read: after a closed loop read nothing in
    between, a read through the controller gives what the cvxpy path leaves after the same loop."""
    values = {}
    for fast in (True, False):
        ctrl = build(name, model, climb, monkeypatch, fast)
        kept = ctrl.du  # a reference from before the loop: the same Variable, brought up to date by a read
        simulate(ctrl, climb, n_steps=15, raise_errors=True)
        if fast:
            assert ctrl.fast_route().pending is not None  # nothing written during the loop
            stale = None if kept.value is None else kept.value.copy()
        values[fast] = {
            "du": ctrl.du.value.copy(), "dx": ctrl.dx.value.copy(),
            "duals": {label: np.array(ctrl.dual(label), dtype=float) for label in ctrl.constraints},
            "parameters": {p.name(): np.copy(p.value) for p in ctrl.problem.parameters()},
            "active": ctrl.active_constraints(),
        }
        if fast:
            assert ctrl.fast_route().pending is None
            assert kept is ctrl.du and stale is None  # nothing was written before the read
        values[fast, "reset"] = _after_reset(ctrl, climb)
    for key in ("du", "dx"):
        np.testing.assert_allclose(values[True][key], values[False][key], atol=1e-3)
    for label, dual in values[False]["duals"].items():  # to the cone solver's digits (see above)
        np.testing.assert_allclose(values[True]["duals"][label], dual, atol=1e-3 * (1.0 + np.abs(dual).max()),
                                   err_msg=label)
    for pname, value in values[False]["parameters"].items():  # the loops agree to 1e-7 in u (Clarabel's)
        np.testing.assert_allclose(values[True]["parameters"][pname], value, rtol=1e-5, atol=1e-6, err_msg=pname)
    assert values[True]["active"] == values[False]["active"]
    # reset() keeps the last solve's values on both routes (the fast route writes its last pass first)
    np.testing.assert_allclose(values[True, "reset"], values[False, "reset"], atol=1e-3)


def _after_reset(ctrl, climb):
    """``du`` after a second loop of 5 steps, a reset and nothing read: that loop's last solution."""
    simulate(ctrl, climb, n_steps=5, raise_errors=True)
    before = ctrl.fast_route()
    pending = before is not None and before.pending is not None
    ctrl.reset()
    assert before is None or pending  # on the fast route the reset found the last pass unwritten
    return ctrl.du.value.copy()


def test_optimize_after_a_lazy_step_solves_that_step(model, climb, monkeypatch):
    """``optimize()`` right after a step, nothing read: the problem of the step's last pass (written first)."""
    ctrls = []
    for f in (True, False):  # the route is decided at the first pass, by the environment then
        ctrls.append(build("plain", model, climb, monkeypatch, f))
        _step_at(ctrls[-1], climb)
        _step_at(ctrls[-1], climb, k=40)
    fast, slow = ctrls
    assert fast.fast_route().pending is not None
    for ctrl in (fast, slow):
        assert ctrl.optimize().status == "optimal"
    np.testing.assert_allclose(fast.du.value, slow.du.value, atol=1e-6)


def test_a_new_terminal_heading_writes_the_last_pass_with_its_own_weight(model, climb, monkeypatch):
    """The terminal weight follows the rollout's heading (Sec. 5.1). A pass at a new heading, with the last
    pass not yet written, gets the new weight in its bound J0, and the last pass is written with its own."""
    from contractive_mpc.cost import quadratic_cost

    eager, lazy = (build("iterated", model, climb, monkeypatch, True) for _ in range(2))
    for ctrl in (eager, lazy):
        res = _step_at(ctrl, climb)
    eager.sync()  # written at once, with the step's own terminal weight
    expected = {label: np.array(eager.dual(label), dtype=float) for label in eager.constraints}
    assert lazy.fast_route().pending is not None
    t = np.arange(lazy.horizon + 1) * climb.Ts + 12 * climb.Ts
    x_ref, u_ref = climb.reference(t)
    x = x_ref[0].copy()
    x[8] += np.radians(7.0)  # seven degrees of heading: another terminal weight
    lin = lazy.linearize(x, res.u, np.zeros((lazy.horizon, 3)))
    P = lazy._terminal_weight(lin.x[-1])[0]
    assert P is not lazy.P
    bounds = lazy.bounds_at(lin, x_ref, u_ref[:-1])
    assert bounds.J0 == pytest.approx(quadratic_cost(lin.x - x_ref, lin.u - u_ref[:-1], lazy.Q, lazy.R, P),
                                      rel=1e-10)
    assert lazy.P is P
    for label, dual in expected.items():
        np.testing.assert_allclose(np.array(lazy.dual(label), dtype=float), dual, rtol=1e-12, atol=1e-12,
                                   err_msg=label)
    np.testing.assert_array_equal(lazy.L_P.value, eager.L_P.value)  # the written pass's own weight
    assert lazy.P is P  # and the controller's state of the moment kept
    lazy.set_parameters(lin, x_ref, u_ref[:-1], bounds)  # what the cvxpy path does next: the new weight
    np.testing.assert_array_equal(lazy.L_P.value, lazy._terminal_weight(lin.x[-1])[1])


@pytest.mark.parametrize("scenario_name", ["climb", "spiral"])
def test_reported_tube_of_one_call_equals_the_linearization_route(scenario_name, model, monkeypatch, request):
    """Decision 9's tube from the fused rollout-and-tube function (fastpath/tubefunction.py) equals the tube
    around a fresh linearization (the rollout Jacobians and the pass function, the route before it) and the
    numpy recursion of ``applied_tube``, at the applied sequences of a closed loop."""
    scenario = request.getfixturevalue(scenario_name)
    ctrl = build("iterated", model, scenario, monkeypatch, True)
    states, results = [], []
    solve = ctrl.solve

    def recording(x, x_ref, u_ref, d):
        res = solve(x, x_ref, u_ref, d)
        states.append((np.array(x, dtype=float), np.array(d, dtype=float)))
        results.append(res)
        return res

    ctrl.solve = recording
    simulate(ctrl, scenario, n_steps=25, raise_errors=True)
    route = ctrl.fast_route()
    checked = 0
    for (x, d), res in zip(states, results, strict=True):
        if res.fallback:
            continue
        lower, upper = route.applied_tube(x, res.u, d)
        np.testing.assert_array_equal(lower, res.tube_lower)
        old_lower, old_upper = ctrl._tube_around(ctrl.linearize(x, res.u, d))
        np.testing.assert_allclose(lower, old_lower, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(upper, old_upper, rtol=1e-12, atol=1e-12)
        numpy_lower, numpy_upper = ctrl.applied_tube(x, res.u, d)
        np.testing.assert_allclose(upper, numpy_upper, rtol=1e-9, atol=1e-12)
        checked += 1
    assert checked >= 20


def test_the_route_is_taken_exactly_when_documented(model, climb, monkeypatch):
    monkeypatch.setenv(ROUTE_ENV, "1")
    assert ineligibility(make_controller("iterated", model, climb)) is None
    assert ineligibility(make_controller("iterated", model, climb, solver="CLARABEL", qp_solver="DAQP")) is None
    assert ineligibility(make_controller("plain", model, climb, solver="DAQP")) is None
    assert "solver" in ineligibility(make_controller("iterated", model, climb, qp_solver=None))
    assert "solver" in ineligibility(make_controller("plain", model, climb, solver="PIQP"))
    assert "options" in ineligibility(make_controller("tube", model, climb, solver_options={"tol_feas": 1e-8}))
    assert "backend" in ineligibility(make_controller("plain", model, climb, backend="cvxpy"))

    class Mine(cm.TubeRobustNMPC):
        pass

    assert "not one of the package's" in ineligibility(Mine(model, climb.Q, climb.R, wind_bound=1.0))
    ctrl = make_controller("iterated", model, climb)
    ctrl.add_constraint("roll", lambda p: cp.abs(p.x[1:, 6]) <= 0.1)
    assert "add_constraint" in ineligibility(ctrl)
    res = _step_at(ctrl, climb)  # the cvxpy path solves it, with the user's group
    assert ctrl.fast_route() is None and res.status == "optimal"
    assert all(p in ("qp", "socp") for p in res.iteration_paths)
    monkeypatch.setenv(ROUTE_ENV, "0")
    assert ROUTE_ENV in ineligibility(make_controller("plain", model, climb))
