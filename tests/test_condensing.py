"""The condensed DAQP path solves the same QP as cvxpy: the same Variables, objective and dual values.

Claims: the QP of every controller (problem (14), and the problem without its cones that the
QP-first screening solves) condensed to its free variables and solved by DAQP gives
``Problem.solve``'s primal solution (to 1e-6), objective (to 1e-8 relative) and the dual value
of every labelled constraint group, equalities included (to 1e-5 relative), at several
horizons and off-reference states, with the input box loose or binding; infeasible problems
are reported infeasible; bounded variables (the slacks of soft constraints), hard rows on the
states, equality rows the plan cannot eliminate and dependent variables with inequality rows
are handled; the inputs are the free variables of the package's problems and every pivot is a
constant of the problem (Parameter-independent); closed loops equal the uncondensed DAQP path;
a problem that cannot be condensed falls back to it with the reason.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from conftest import make_controller as make

from contractive_mpc.algorithms.backends import CompilationError, CompiledProblem, DirectSolve
from contractive_mpc.algorithms.backends.condensing import CondensingPlan, DaqpCondensed
from contractive_mpc.algorithms.backends.inplace import IN_PLACE_SOLVERS, DaqpInPlace
from contractive_mpc.algorithms.fast import ROUTE_ENV
from contractive_mpc.errors import InvalidInputError
from contractive_mpc.simulation import simulate

# Clarabel far below its defaults: the reference must be tighter than the claims.
TIGHT_CLARABEL = {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12}
PRIMAL_ATOL, OBJECTIVE_RTOL, DUAL_RTOL = 1e-6, 1e-8, 1e-5


# Off-reference instants of Sec. 5.1: (instant k, position offset (m), velocity offset (m/s),
# roll/pitch/yaw offsets (rad)).
STATES = {
    "near": (120, [0.2, 0.6, 0.3], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
    "far": (40, [-1.5, 2.0, -1.0], [0.8, -0.5, 0.4], [0.2, -0.15, 0.5]),
    "landing": (330, [0.5, -0.4, 0.8], [-0.3, 0.2, -0.6], [-0.1, 0.1, -0.3]),
}



@pytest.fixture(autouse=True)
def cvxpy_path(monkeypatch):
    """These tests are of the condensed backend of the cvxpy path: the fast route (decision 17) stays off."""
    monkeypatch.setenv(ROUTE_ENV, "0")


def instant(scenario, N, state):
    k, dp, dv, da = STATES[state]
    x_ref, u_ref = scenario.reference(scenario.Ts * (k + np.arange(N + 1)))
    x = x_ref[0].copy()
    x[0:3] += dp
    x[3:6] += dv
    x[6:9] += da
    return x, x_ref, u_ref[:N], np.tile([0.3, 0.1, -0.2], (N, 1))


def bind_the_box(ctrl):
    """Input bounds close around hover, so that the optimum of (14) sits on them."""
    ctrl.u_lower = np.full(4, 207.0)
    ctrl.u_upper = np.full(4, 218.0)


def capture(ctrl, labels):
    """Every Variable's value (by name) and the dual of each labelled group, as copies."""
    primal = {v.name(): np.array(v.value, dtype=float) for v in ctrl.problem.variables()}
    duals = {label: np.array(ctrl.dual(label), dtype=float) for label in labels}
    return primal, duals


def assert_same_solution(got, ref, value, ref_value):
    (primal, duals), (primal_ref, duals_ref) = got, ref
    assert primal.keys() == primal_ref.keys()
    for name in primal:
        np.testing.assert_allclose(primal[name], primal_ref[name], atol=PRIMAL_ATOL, rtol=0, err_msg=name)
    assert value == pytest.approx(ref_value, rel=OBJECTIVE_RTOL)
    for label in duals:
        scale = max(1.0, float(np.max(np.abs(duals_ref[label]))))
        np.testing.assert_allclose(duals[label], duals_ref[label], atol=DUAL_RTOL * scale, rtol=0, err_msg=label)


def reference_solve(problem):
    """``Problem.solve`` with Clarabel at tight tolerances (cvxpy's own path, not this package's)."""
    problem.solve(solver=cp.CLARABEL, **TIGHT_CLARABEL)
    assert problem.status == cp.OPTIMAL
    return float(problem.value)


def condensed_adapter(backend) -> DaqpCondensed:
    assert isinstance(backend, DirectSolve)
    adapter = backend.adapter
    assert isinstance(adapter, DaqpCondensed) and adapter.condensed, getattr(adapter, "reason", "")
    return adapter


# ---------------------------------------------------------------- the package's problems
@pytest.mark.parametrize("box", ["loose", "binding"])
@pytest.mark.parametrize("state", list(STATES))
@pytest.mark.parametrize("N", [3, 10, 20])
def test_plain_condensed_equals_problem_solve(model, climb, N, state, box):
    ctrl = make("plain", model, climb, horizon=N, solver="DAQP")
    condensed_adapter(ctrl._backend_impl)
    if box == "binding":
        bind_the_box(ctrl)
    res = ctrl.solve(*instant(climb, N, state))
    assert res.status == cp.OPTIMAL and not res.fallback
    value = ctrl._backend_impl.last.value
    got = capture(ctrl, ctrl.constraints)
    ref_value = reference_solve(ctrl.problem)
    assert_same_solution(got, capture(ctrl, ctrl.constraints), value, ref_value)
    if box == "binding":  # the claim covers the active set, not only the unconstrained optimum
        assert np.max(got[1]["U"]) > 1.0


@pytest.mark.parametrize("box", ["loose", "binding"])
@pytest.mark.parametrize("N", [3, 10])
@pytest.mark.parametrize("name", ["contractive", "tube"])
def test_the_screening_qp_condensed_equals_problem_solve(model, climb, name, N, box):
    ctrl = make(name, model, climb, horizon=N, qp_solver="DAQP")
    qp = ctrl._backend_impl.qp
    condensed_adapter(qp)
    if box == "binding":
        bind_the_box(ctrl)
    ctrl.solve(*instant(climb, N, "far"))  # sets every Parameter
    outcome = qp.solve()  # the QP alone, condensed
    assert outcome.status == cp.OPTIMAL
    qp_ids = {c.id for c in qp.problem.constraints}
    labels = [label for label, group in ctrl.constraints.items() if all(c.id in qp_ids for c in group)]
    assert {"U", "(14) LTV model (9)", "(14) initial state"} <= set(labels)
    got = capture(ctrl, labels)
    ref_value = reference_solve(qp.problem)
    assert_same_solution(got, capture(ctrl, labels), outcome.value, ref_value)


def test_soft_constraints_bounded_slacks_are_handled(model, climb):
    """Soft roll limit (slack >= 0: a bounded variable, free in the condensed QP) that binds."""
    N = 10
    ctrl = make("plain", model, climb, horizon=N, solver="DAQP")
    ctrl.add_constraint("roll", lambda p: cp.abs(p.x[1:, 6]) <= 0.1, soft=100.0)
    adapter = condensed_adapter(ctrl._backend_impl)
    assert adapter.plan.n_bounds > 0  # the slacks' bounds reach DAQP as simple bounds
    x, x_ref, u_ref, d = instant(climb, N, "far")
    x[6] = 0.3  # rolled beyond the limit: the slack must take up the difference
    res = ctrl.solve(x, x_ref, u_ref, d)
    assert res.status == cp.OPTIMAL
    value = ctrl._backend_impl.last.value
    got = capture(ctrl, ctrl.constraints)
    assert np.max(got[0]["slack_roll"]) > 1e-2 and np.max(np.abs(got[1]["roll"])) > 1.0
    ref_value = reference_solve(ctrl.problem)
    assert_same_solution(got, capture(ctrl, ctrl.constraints), value, ref_value)


def test_hard_rows_on_the_states_are_handled(model, climb):
    """A binding hard limit on the predicted altitude: general rows of the condensed QP."""
    N = 10
    ctrl = make("plain", model, climb, horizon=N, solver="DAQP")
    x, x_ref, u_ref, d = instant(climb, N, "far")
    ceiling = float(x_ref[0, 2]) - 0.5
    ctrl.add_constraint("ceiling", lambda p: p.x[1:, 2] <= ceiling)
    adapter = condensed_adapter(ctrl._backend_impl)
    assert adapter.plan.rest_rows.size == N
    ctrl.solve(x, x_ref, u_ref, d)
    value = ctrl._backend_impl.last.value
    got = capture(ctrl, ctrl.constraints)
    assert np.max(got[1]["ceiling"]) > 1.0
    ref_value = reference_solve(ctrl.problem)
    assert_same_solution(got, capture(ctrl, ctrl.constraints), value, ref_value)


def test_equality_rows_that_cannot_be_eliminated_stay_equalities(model, climb):
    """Two rows on the same two inputs: no column occurs in one row only, so both stay."""
    ctrl = make("plain", model, climb, solver="DAQP")
    ctrl.add_constraint("pair", lambda p: [p.du[0, 0] + p.du[0, 1] == 0, p.du[0, 0] - p.du[0, 1] == 0])
    plan = condensed_adapter(ctrl._backend_impl).plan
    assert plan.leftover.size == 2 and plan.n_eq_rest == 2
    ctrl.solve(*instant(climb, 3, "far"))
    value = ctrl._backend_impl.last.value
    got = capture(ctrl, ctrl.constraints)
    assert np.max(np.abs(got[1]["pair"])) > 1.0
    ref_value = reference_solve(ctrl.problem)
    assert_same_solution(got, capture(ctrl, ctrl.constraints), value, ref_value)


def test_a_bounded_input_that_becomes_dependent_keeps_its_box_as_rows(model, climb):
    """``du_0 = du_1 / 2`` eliminates ``du_0``: its box rows become general rows in ``du_1``.

    (Not ``du_0 = du_1``: the two boxes would then be the same rows in ``du_1``, and their
    multipliers not unique.)
    """
    ctrl = make("plain", model, climb, solver="DAQP")
    ctrl.add_constraint("hold", lambda p: p.du[0] == 0.5 * p.du[1])
    bind_the_box(ctrl)
    plan = condensed_adapter(ctrl._backend_impl).plan
    assert plan.leftover.size == 0 and plan.n_free == 8 and plan.rest_rows.size == 8
    ctrl.solve(*instant(climb, 3, "far"))
    value = ctrl._backend_impl.last.value
    got = capture(ctrl, ctrl.constraints)
    assert np.max(got[1]["U"]) > 1.0
    ref_value = reference_solve(ctrl.problem)
    assert_same_solution(got, capture(ctrl, ctrl.constraints), value, ref_value)


# ---------------------------------------------------------------- infeasibility
@pytest.mark.parametrize("route", ["Model", "daqp.solve"])
def test_an_empty_box_is_reported_infeasible(model, climb, route):
    ctrl = make("plain", model, climb, solver="DAQP")
    condensed_adapter(ctrl._backend_impl).MODEL_MAX_FREE = 10**9 if route == "Model" else -1
    ctrl.solve(*instant(climb, 3, "near"))
    ctrl.du_lower.value = ctrl.du_upper.value + 1.0  # lower above upper: simple bounds of DAQP
    outcome = ctrl.optimize()
    assert outcome.status == cp.INFEASIBLE
    assert ctrl.du.value is None and ctrl.dx.value is None
    ctrl.problem.solve(solver=cp.CLARABEL)
    assert ctrl.problem.status == cp.INFEASIBLE


def test_unreachable_hard_rows_are_reported_infeasible_and_the_controller_falls_back(model, climb):
    ctrl = make("plain", model, climb, solver="DAQP")
    ctrl.add_constraint("unreachable", lambda p: p.x[1:, 2] >= p.x_ref[1:, 2] + 50.0)  # 50 m in 0.1 s
    condensed_adapter(ctrl._backend_impl)
    res = ctrl.solve(*instant(climb, 3, "near"))
    assert res.status == cp.INFEASIBLE and res.fallback
    ctrl.problem.solve(solver=cp.CLARABEL)
    assert ctrl.problem.status == cp.INFEASIBLE


# ---------------------------------------------------------------- structure
@pytest.mark.parametrize("N", [3, 10])
@pytest.mark.parametrize("name", ["plain", "tube"])
def test_the_inputs_are_the_free_variables_and_every_equality_is_eliminated(model, climb, name, N):
    ctrl = make(name, model, climb, horizon=N, qp_solver="DAQP", solver="DAQP" if name == "plain" else "auto")
    backend = ctrl._backend_impl if name == "plain" else ctrl._backend_impl.qp
    plan = condensed_adapter(backend).plan
    compiled = backend.compiled
    assert plan.leftover.size == 0 and plan.n_pivots == compiled.dims.zero
    du_index = next(index for var, index, _ in compiled._primal_maps if var is ctrl.du)
    assert sorted(plan.perm[plan.n_pivots:]) == sorted(np.ravel(du_index))
    assert plan.n_free == N * 4 and plan.n_bounds == N * 4 and plan.rest_rows.size == 0
    assert plan.levels == N + 2  # initial state, the N stages, the terminal cost's residual


def test_pivots_are_constants_so_a_vanishing_parameter_is_harmless():
    """A Parameter coefficient is never a pivot: at p = 0 the condensed QP is still exact."""
    x = cp.Variable(3)
    p = cp.Parameter(value=2.0)
    target = cp.Parameter(3, value=np.array([4.0, -1.0, 0.5]))
    problem = cp.Problem(cp.Minimize(cp.sum_squares(x - target)),
                         [p * x[0] + x[1] == 1, x[2] == 2 * x[1], x[0] <= 3])
    compiled = CompiledProblem(problem, "DAQP")
    adapter = DaqpCondensed(compiled)
    assert adapter.condensed and adapter.plan.n_free == 1
    free = adapter.plan.perm[adapter.plan.n_pivots:]
    for value in (2.0, 0.0, -1e-3):
        p.value = value
        raw = adapter.solve()
        compiled.write(raw.x, raw.z)
        got = x.value.copy(), [np.copy(c.dual_value) for c in problem.constraints], raw.value
        problem.solve(solver=cp.CLARABEL, **TIGHT_CLARABEL)
        np.testing.assert_allclose(got[0], x.value, atol=PRIMAL_ATOL)
        assert got[2] == pytest.approx(problem.value, rel=OBJECTIVE_RTOL)
        for mine, ref in zip(got[1], (c.dual_value for c in problem.constraints), strict=True):
            np.testing.assert_allclose(mine, ref, atol=DUAL_RTOL * max(1.0, np.max(np.abs(ref))))
    assert free.size == 1  # x0, whose coefficient p is a Parameter, stayed free


def test_a_problem_with_nothing_free_falls_back_with_the_reason():
    x = cp.Variable(2)
    target = cp.Parameter(2, value=np.array([1.0, 2.0]))
    problem = cp.Problem(cp.Minimize(cp.sum_squares(x)), [x == target])
    compiled = CompiledProblem(problem, "DAQP")
    with pytest.raises(CompilationError, match="fix every variable"):
        CondensingPlan(compiled)
    adapter = DaqpCondensed(compiled)
    assert not adapter.condensed and "fix every variable" in adapter.reason
    raw = adapter.solve()
    assert raw.status == cp.OPTIMAL
    np.testing.assert_allclose(raw.x, [1.0, 2.0], atol=1e-9)


def test_a_cone_program_is_refused():
    x = cp.Variable(2)
    problem = cp.Problem(cp.Minimize(cp.sum(x)), [cp.norm(x) <= cp.Parameter(value=1.0)])
    with pytest.raises(CompilationError, match="cones"):
        CondensingPlan(CompiledProblem(problem, "CLARABEL"))


# ---------------------------------------------------------------- registration and options
def test_daqp_is_driven_condensed_and_the_dense_adapter_stays_available(model, climb):
    assert IN_PLACE_SOLVERS["DAQP"] is DaqpCondensed
    ctrl = make("plain", model, climb, solver="DAQP")
    assert ctrl.solver_options["condense"] is True
    dense = make("plain", model, climb, solver="DAQP", solver_options={"condense": False})
    adapter = dense._backend_impl.adapter
    assert not adapter.condensed and adapter.reason == "condense=False"
    assert isinstance(adapter._dense, DaqpInPlace)
    screened = make("contractive", model, climb)  # qp_solver "auto" at N = 3
    assert screened.qp_solver == "DAQP"
    condensed_adapter(screened._backend_impl.qp)


@pytest.mark.parametrize("options, match", [
    ({"condense": "yes"}, "'condense' must be True or False"),
    ({"iterations": 10}, "DAQP has no setting 'iterations'"),
])
def test_options_are_checked(model, climb, options, match):
    with pytest.raises(InvalidInputError, match=match):
        make("plain", model, climb, solver="DAQP", solver_options=options)


# ---------------------------------------------------------------- closed loops
# The iterated controller re-linearizes around each pass and solves a cone program with
# Clarabel whenever (21) binds: a difference of 1e-12 in a QP pass reaches Clarabel's data,
# whose answer moves within its own tolerance (an objective gap of 1e-7 is a primal error of
# about sqrt(1e-7) relative), so its closed loops agree to 3.9e-6 rad/s over 150 steps
# (measured; 3.4e-6 with Clarabel at 1e-10). Its passes per instant must agree exactly.
@pytest.mark.parametrize("name, atol", [("plain", 1e-6), ("contractive", 1e-6), ("tube", 1e-6), ("iterated", 2e-5)])
def test_closed_loops_equal_the_uncondensed_path(model, climb, name, atol):
    if name == "plain":
        condensed = make(name, model, climb, solver="DAQP")
        dense = make(name, model, climb, solver="DAQP", solver_options={"condense": False})
    else:
        condensed = make(name, model, climb, qp_solver="DAQP")
        dense = make(name, model, climb, qp_solver="DAQP", qp_solver_options={"condense": False})
    a = simulate(condensed, climb, n_steps=150)
    b = simulate(dense, climb, n_steps=150)
    assert a.fallback_count == b.fallback_count == 0
    np.testing.assert_allclose(a.u, b.u, atol=atol, rtol=0)  # rad/s
    np.testing.assert_allclose(a.x, b.x, atol=atol, rtol=0)
    np.testing.assert_allclose(a.J, b.J, rtol=1e-8 if atol <= 1e-6 else 1e-6)
    np.testing.assert_array_equal(a.iterations, b.iterations)
    if name != "iterated":  # its (15) multiplier, from Clarabel, sits at the activity threshold at times
        np.testing.assert_array_equal(a.active, b.active)


@pytest.mark.parametrize("route", ["Model", "daqp.solve"])
def test_warm_started_solves_equal_cold_ones_and_reset_forgets(model, climb, route):
    """The active set carried between solves changes the path, not the answer; reset clears it."""
    ctrl = make("plain", model, climb, horizon=10, solver="DAQP")
    bind_the_box(ctrl)
    adapter = condensed_adapter(ctrl._backend_impl)
    adapter.MODEL_MAX_FREE = 10**9 if route == "Model" else -1  # either DAQP route, at this size
    x, x_ref, u_ref, d = instant(climb, 10, "far")
    warm_iterations = []
    for _ in range(15):
        res = ctrl.solve(x, x_ref, u_ref, d)
        warm = adapter.solve()  # from the active set of the solve just made
        warm_iterations.append(warm.iterations)
        fresh = DaqpCondensed(ctrl._backend_impl.compiled)
        fresh.MODEL_MAX_FREE = adapter.MODEL_MAX_FREE
        cold = fresh.solve()
        np.testing.assert_allclose(warm.x, cold.x, atol=1e-9)
        np.testing.assert_allclose(warm.z, cold.z, atol=1e-7 * (1 + np.abs(cold.z).max()))
        x = model.step(x, res.u0, d[0])
    assert max(warm_iterations) <= 1  # a repeated solve starts at its own optimum
    assert route == "Model" or np.any(adapter._warm != adapter._cold)
    ctrl.reset()
    assert adapter._solver is None and adapter._warm is adapter._cold


# ---------------------------------------------------------------- generic QPs (the plan knows no MPC)
def _generic_problem(kind: str):
    """Small QPs that reach the paths the package's problems do not: a dense P, a bounded dependent variable."""
    x = cp.Variable(3, name="x")
    t = cp.Parameter(3, name="t", value=np.array([2.0, -1.0, 0.5]))
    if kind == "dense P":
        W = np.array([[2.0, 0.5, 0.1], [0.5, 1.0, 0.2], [0.1, 0.2, 1.5]])
        constraints = [x[0] + x[1] + x[2] == 1, x[1] == 0.5 * x[2] + t[2], x <= 1.2]
        # (x - t)' W (x - t) up to a constant, written DPP (a Parameter inside quad_form is not).
        return cp.Problem(cp.Minimize(cp.quad_form(x, W) - 2 * (W @ t) @ x), constraints), x
    # s >= 0 is the pivot of its row (the larger constant coefficient): its bound becomes a row.
    s = cp.Variable(nonneg=True, name="s")
    constraints = [x[0] + 2 * s == 1, x[0] + x[1] == t[1] + 3, x[0] <= 5, x[2] >= -1]
    return cp.Problem(cp.Minimize(cp.sum_squares(x - t) + s), constraints), x


@pytest.mark.parametrize("kind", ["dense P", "bounded dependent"])
def test_generic_qps_condense_to_problem_solve(kind):
    problem, x = _generic_problem(kind)
    compiled = CompiledProblem(problem, "DAQP")
    adapter = DaqpCondensed(compiled)
    assert adapter.condensed
    if kind == "bounded dependent":
        assert adapter.plan.dep_bounded.size == 1
    else:
        assert adapter.plan._P is not None  # the general (non-diagonal) P path
    raw = adapter.solve()
    assert raw.status == cp.OPTIMAL
    compiled.write(raw.x, raw.z)
    got = {v.name(): np.array(v.value, dtype=float) for v in problem.variables()}
    duals = [np.array(c.dual_value, dtype=float) for c in problem.constraints]
    problem.solve(solver=cp.CLARABEL, **TIGHT_CLARABEL)
    for v in problem.variables():
        np.testing.assert_allclose(got[v.name()], v.value, atol=PRIMAL_ATOL, err_msg=v.name())
    assert raw.value == pytest.approx(problem.value, rel=OBJECTIVE_RTOL)
    for mine, con in zip(duals, problem.constraints, strict=True):
        ref = np.asarray(con.dual_value, dtype=float)
        np.testing.assert_allclose(mine, ref, atol=DUAL_RTOL * max(1.0, np.max(np.abs(ref))), err_msg=str(con))
    if kind == "dense P":  # x0 <= 1.2 binds (its target is 2)
        assert np.max(duals[2]) > 1e-2
    if kind == "bounded dependent":  # the bound of s binds: x0 = 1 instead of its target 2
        assert got["s"] == pytest.approx(0.0, abs=1e-9) and got["x"][0] == pytest.approx(1.0, abs=1e-9)
