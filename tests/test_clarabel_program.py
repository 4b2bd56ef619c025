"""The direct Clarabel backend solves the same problems as ``Problem.solve``.

:class:`~contractive_mpc.algorithms.clarabel_program.ClarabelProgram` compiles a DPP problem
once and updates Clarabel's data in place. Claims: its data equal cvxpy's (checked at
construction), its primal and dual solutions equal cvxpy's, closed loops agree, it hears
Parameters set by hand, it reports infeasibility, and the cone forms of (15) and (21)
report the multiplier of the paper's form ``J <= bound`` (envelope theorem, checked by
finite differences).
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

import contractive_mpc as cm
from contractive_mpc.algorithms.clarabel_program import ClarabelProgram
from contractive_mpc.algorithms.plain import assign
from contractive_mpc.errors import InvalidInputError, NonFinitePredictionError, SolverNotSupportedError
from contractive_mpc.scenarios import climb_forward_land
from contractive_mpc.simulation import simulate

ROBUST = ("tube", "iterated")


@pytest.fixture(scope="module")
def model():
    return cm.DiscreteModel(cm.Quadcopter())


@pytest.fixture(scope="module")
def climb():
    return climb_forward_land(seed=0)


def make(name, model, scenario, **kwargs):
    extra = {"wind_bound": scenario.wind_bound} if name in ROBUST else {}
    return cm.ALGORITHMS[name](model, scenario.Q, scenario.R, **extra, **kwargs)


def off_hover_step(scenario, N=3):
    """An instant of Sec. 5.1 away from the reference, with a wind estimate: every bound matters."""
    x = np.zeros(12)
    x[[1, 2, 3]] = [0.2, 0.6, 0.3]
    x_ref, u_ref = scenario.reference(scenario.Ts * (120 + np.arange(N + 1)))
    return x, x_ref, u_ref[:N], np.tile([0.3, 0.1, -0.2], (N, 1))


@pytest.mark.parametrize("N", [3, 10])
@pytest.mark.parametrize("name", list(cm.ALGORITHMS))
def test_direct_and_cvxpy_backends_give_the_same_solution(model, climb, name, N):
    step = off_hover_step(climb, N)
    direct = make(name, model, climb, horizon=N, backend="direct")
    via_cvxpy = make(name, model, climb, horizon=N, backend="cvxpy")
    a, b = direct.solve(*step), via_cvxpy.solve(*step)
    assert a.status == b.status == cp.OPTIMAL
    np.testing.assert_allclose(a.u, b.u, atol=1e-6)
    assert a.J == pytest.approx(b.J, rel=1e-7)
    assert a.J0 == b.J0 and a.active == b.active and a.iterations == b.iterations
    np.testing.assert_allclose(direct.dual("U"), via_cvxpy.dual("U"), atol=1e-6)


@pytest.mark.parametrize("name", ["plain", "tube"])
def test_direct_and_cvxpy_closed_loops_agree(model, climb, name):
    runs = [simulate(make(name, model, climb, backend=b), climb, n_steps=60) for b in ("direct", "cvxpy")]
    assert runs[0].fallback_count == runs[1].fallback_count == 0
    np.testing.assert_allclose(runs[0].x, runs[1].x, atol=1e-6)


def test_program_hears_parameters_set_by_hand_and_matches_problem_solve(model, climb):
    ctrl = make("contractive", model, climb)
    ctrl.solve(*off_hover_step(climb))
    program = ClarabelProgram(ctrl.problem, ctrl.solver_options)
    ctrl.du_upper.value = np.minimum(ctrl.du_upper.value, 1.0)  # the validated setter, as a student would
    assert program.solve() == cp.OPTIMAL
    du_direct, value_direct = ctrl.du.value.copy(), program.value
    duals_direct = [np.copy(c.dual_value) for c in ctrl.problem.constraints]
    ctrl.problem.solve(solver=cp.CLARABEL, **ctrl.solver_options)
    assert np.max(ctrl.du.value) <= 1.0 + 1e-7  # the new bound is in force
    np.testing.assert_allclose(du_direct, ctrl.du.value, atol=1e-7)
    assert value_direct == pytest.approx(ctrl.problem.value, rel=1e-9)
    for con, dual in zip(ctrl.problem.constraints, duals_direct, strict=True):
        np.testing.assert_allclose(dual, con.dual_value, atol=1e-6)


def test_program_reports_infeasibility_and_clears_the_variables(model, climb):
    ctrl = make("contractive", model, climb)
    ctrl.solve(*off_hover_step(climb))
    assign(ctrl.sqrt_J0, 0.0)  # J <= 0: impossible, the initial state is off the reference
    assert ctrl._optimize() == cp.INFEASIBLE
    assert ctrl.du.value is None and ctrl.dx.value is None


def test_dual_of_21_is_the_multiplier_of_the_paper_form_envelope_theorem(model, climb):
    """``dual("(21)")`` is lambda of ``J^Delta <= J0^Delta``: dJ*/dJ0^Delta = -lambda."""
    ctrl = make("tube", model, climb)
    ctrl.solve(*off_hover_step(climb))
    others = [c for label, group in ctrl.constraints.items() if label not in ("(15)", "(21)") for c in group]

    def optimum(J0_delta):
        assign(ctrl.sqrt_J0_delta, np.sqrt(J0_delta))
        assert ctrl._optimize() == cp.OPTIMAL
        return ctrl._objective

    optimum(1e12)  # (21) out of the way: the minimizer of J
    loose = float(ctrl.J_delta.value)
    cp.Problem(cp.Minimize(ctrl.J_delta), others).solve(solver=cp.CLARABEL)
    tightest = float(ctrl.J_delta.value)
    assert tightest < loose * (1 - 1e-3)  # J^Delta and J disagree here, so (21) can bind
    bound = 0.5 * (loose + tightest)
    optimum(bound)
    assert "(21)" in ctrl.active_constraints() and "(15)" not in ctrl.active_constraints()
    multiplier = ctrl.dual("(21)")

    def central(h):
        return (optimum(bound + h) - optimum(bound - h)) / (2 * h)

    # J*(J0^Delta) is strongly curved here: Richardson's extrapolation removes the h^2 term of
    # the central difference, while h stays large against the solver tolerance (1e-7).
    h = 2e-4 * bound
    slope = (4 * central(h / 2) - central(h)) / 3
    print(f"lambda_21 = {multiplier:.6g}, -dJ*/dJ0_delta = {-slope:.6g}")
    assert multiplier > 0 and -slope == pytest.approx(multiplier, rel=1e-3)


def test_dual_of_a_group_stacks_its_constraints(model, climb):
    ctrl = make("plain", model, climb)
    assert ctrl.dual("U") is None  # before any solve
    ctrl.solve(*off_hover_step(climb))
    lower, upper = ctrl.constraints["U"]
    np.testing.assert_array_equal(ctrl.dual("U"), np.stack([lower.dual_value, upper.dual_value]))
    assert ctrl.dual("U").shape == (2, 3, 4) and ctrl.dual("(14) LTV model (9)").shape == (3, 12)
    with pytest.raises(KeyError, match="label"):
        ctrl.dual("(99)")


def test_backend_is_checked_by_name(model, climb):
    with pytest.raises(InvalidInputError, match="backend"):
        make("plain", model, climb, backend="fast")
    with pytest.raises(SolverNotSupportedError, match="CLARABEL"):
        make("plain", model, climb, solver="SCS", backend="direct")
    assert make("plain", model, climb).backend == "direct"
    assert make("plain", model, climb, solver="OSQP").backend == "cvxpy"


def test_a_diverging_prediction_raises_a_clear_error_before_the_solver(model, climb):
    ctrl = make("plain", model, climb)
    x, x_ref, u_ref, d = off_hover_step(climb)
    x[9:12] = 1e10  # body rates p, q, r: finite, but the RK4 prediction overflows to NaN
    with pytest.raises(NonFinitePredictionError, match="not finite"):
        ctrl.solve(x, x_ref, u_ref, d)


def test_the_cone_forms_of_15_and_21_are_the_paper_costs(model, climb):
    """``|cost_residual|^2`` is J of (12) and ``|worst_case_residual|^2`` is J^Delta (tube.py), at the solution."""
    ctrl = make("tube", model, climb)
    x, x_ref, u_ref, d = off_hover_step(climb)
    res = ctrl.solve(x, x_ref, u_ref, d)
    assert float(cp.norm(ctrl.cost_residual).value) ** 2 == pytest.approx(float(ctrl.J.value), rel=1e-10)
    assert res.J == pytest.approx(cm.trajectory_cost(res.x, res.u, x_ref, u_ref, ctrl.Q, ctrl.R, ctrl.P), rel=1e-6)
    assert float(cp.norm(ctrl.worst_case_residual).value) ** 2 == pytest.approx(float(ctrl.J_delta.value), rel=1e-10)
    assert float(ctrl.J_delta.value) == pytest.approx(res.J_delta, rel=1e-6)
