"""The solver paths solve the same problems as ``Problem.solve``, and the QP-first screening is exact.

Claims: a problem compiled once and driven in place (CLARABEL, DAQP, PIQP) gives cvxpy's own
primal and dual solution; it hears Parameters set by hand; it reports infeasibility; the
screening gives the same inputs and the same closed loops as always solving the cone program,
and a screened point never violates a cone; solvers are accepted by capability and refused
with a reason; the cone forms of (15) and (21) report the multiplier of the paper's form
``J <= bound`` (envelope theorem, checked by finite differences).
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from conftest import make_controller as make

import contractive_mpc as cm
from contractive_mpc.algorithms.backends import SCREEN_RTOL, DirectSolve
from contractive_mpc.algorithms.base import assign
from contractive_mpc.errors import InvalidInputError, NonFinitePredictionError, SolverNotSupportedError
from contractive_mpc.scenarios import climb_forward_land, spiral_descent
from contractive_mpc.simulation import simulate

CONES = ("contractive", "tube", "iterated")


def off_hover_step(scenario, N=3):
    """An instant of Sec. 5.1 away from the reference, with a wind estimate: every bound matters."""
    x = np.zeros(12)
    x[[1, 2, 3]] = [0.2, 0.6, 0.3]
    x_ref, u_ref = scenario.reference(scenario.Ts * (120 + np.arange(N + 1)))
    return x, x_ref, u_ref[:N], np.tile([0.3, 0.1, -0.2], (N, 1))


# ---------------------------------------------------------------- in place = Problem.solve
@pytest.mark.parametrize("N", [3, 10])
@pytest.mark.parametrize("name", list(cm.ALGORITHMS))
def test_direct_and_cvxpy_backends_give_the_same_solution(model, climb, name, N):
    step = off_hover_step(climb, N)
    direct = make(name, model, climb, horizon=N, solver="CLARABEL", qp_solver=None, backend="direct")
    via_cvxpy = make(name, model, climb, horizon=N, solver="CLARABEL", qp_solver=None, backend="cvxpy")
    a, b = direct.solve(*step), via_cvxpy.solve(*step)
    assert a.status == b.status == cp.OPTIMAL
    # Clarabel's tolerance (1e-7) carried through up to three re-linearizations for iterated.
    np.testing.assert_allclose(a.u, b.u, atol=1e-4 if name == "iterated" else 1e-6)
    assert a.J == pytest.approx(b.J, rel=1e-6 if name == "iterated" else 1e-7)
    assert a.J0 == b.J0 and a.active == b.active and a.iterations == b.iterations
    np.testing.assert_allclose(direct.dual("U"), via_cvxpy.dual("U"), atol=1e-6)


@pytest.mark.parametrize("solver", ["DAQP", "PIQP", "CLARABEL"])
def test_each_in_place_solver_matches_problem_solve_primal_and_dual(model, climb, solver):
    step = off_hover_step(climb)
    ctrl = make("plain", model, climb, solver=solver)
    assert ctrl.backend == "direct"
    res = ctrl.solve(*step)
    du = ctrl.du.value.copy()
    duals = {label: np.copy(ctrl.dual(label)) for label in ("U", "(14) LTV model (9)", "(14) initial state")}
    ctrl.problem.solve(solver=solver)  # cvxpy's own path on the same Parameters
    assert ctrl.problem.status == cp.OPTIMAL
    np.testing.assert_allclose(du, ctrl.du.value, atol=1e-5)
    assert res.J == pytest.approx(float(ctrl.J.value), rel=1e-6)
    for label, dual in duals.items():
        np.testing.assert_allclose(dual, ctrl.dual(label), atol=1e-4 * (1 + np.abs(dual).max()), err_msg=label)


def test_a_parameter_set_by_hand_is_heard(model, climb):
    ctrl = make("contractive", model, climb, qp_solver=None)
    ctrl.solve(*off_hover_step(climb))
    ctrl.du_upper.value = np.minimum(ctrl.du_upper.value, 1.0)  # the validated setter, as a student would
    assert ctrl.optimize().status == cp.OPTIMAL
    du_direct = ctrl.du.value.copy()
    duals_direct = [np.copy(c.dual_value) for c in ctrl.problem.constraints]
    ctrl.problem.solve(solver=cp.CLARABEL, **ctrl.solver_options)
    assert np.max(ctrl.du.value) <= 1.0 + 1e-7  # the new bound is in force
    np.testing.assert_allclose(du_direct, ctrl.du.value, atol=1e-7)
    for con, dual in zip(ctrl.problem.constraints, duals_direct, strict=True):
        np.testing.assert_allclose(dual, con.dual_value, atol=1e-6)


@pytest.mark.parametrize("qp_solver", [None, "DAQP"])
def test_infeasibility_is_reported_and_clears_the_variables(model, climb, qp_solver):
    ctrl = make("contractive", model, climb, qp_solver=qp_solver)
    ctrl.solve(*off_hover_step(climb))
    assign(ctrl.sqrt_J0, 0.0)  # J <= 0: impossible, the initial state is off the reference
    outcome = ctrl.optimize()
    assert outcome.status == cp.INFEASIBLE and outcome.path == "socp"
    assert ctrl.du.value is None and ctrl.dx.value is None


# ---------------------------------------------------------------- QP-first screening
def _closed_loop(name, model, scenario, n_steps, **kwargs):
    return simulate(make(name, model, scenario, **kwargs), scenario, n_steps=n_steps)


@pytest.mark.parametrize("scenario_name", ["climb_forward_land", "spiral_descent"])
@pytest.mark.parametrize("warm_start", ["paper", "hover"])
@pytest.mark.parametrize("name", CONES)
def test_screening_and_always_socp_fly_the_same_closed_loop(model, name, warm_start, scenario_name):
    scenario = climb_forward_land(0) if scenario_name == "climb_forward_land" else spiral_descent(0)
    screened = _closed_loop(name, model, scenario, 120, warm_start=warm_start)
    always = _closed_loop(name, model, scenario, 120, warm_start=warm_start, qp_solver=None)
    assert screened.fallback_count == always.fallback_count == 0
    # The closed loop carries the cone solver's tolerance: the always-SOCP path itself moves by
    # 9.6e-4 rad/s (1.5e-5 m) between Clarabel's tolerances 1e-7 and 1e-10 on the iterated
    # climb (measured), the screened path by 8.6e-4 rad/s from it: the same within tolerance.
    np.testing.assert_allclose(screened.u, always.u, atol=5e-3)  # rad/s, of 212 at hover
    np.testing.assert_allclose(screened.x, always.x, atol=1e-4)
    rms = [r.summary()["rms_position_error"] for r in (screened, always)]
    assert rms[0] == pytest.approx(rms[1], abs=1e-4)  # the same tracking, to 0.1 mm


@pytest.mark.parametrize("name", CONES)
def test_a_screened_point_never_violates_a_cone(model, climb, name):
    ctrl = make("tube" if name == "iterated" else name, model, climb, warm_start="hover")
    x, x_ref, u_ref, d = off_hover_step(climb)
    seen = {"qp": 0, "socp": 0}
    for _ in range(40):
        res = ctrl.solve(x, x_ref, u_ref, d)
        seen[res.path] += 1
        if res.path == "qp":
            assert res.J <= res.J_bound * (1 + SCREEN_RTOL) + 1e-12
            if name != "contractive":
                assert res.J_delta <= res.J_delta_bound * (1 + SCREEN_RTOL) + 1e-12
            assert ctrl.dual("(15)") == 0.0
        x = model.step(x, res.u0, d[0])
    assert seen["qp"] > 0
    print(name, seen)


def test_the_path_of_every_solve_is_recorded(model, climb):
    ctrl = make("iterated", model, climb)
    res = ctrl.solve(*off_hover_step(climb))
    assert len(res.iteration_paths) == res.iterations or res.fallback
    assert set(res.iteration_paths) <= {"qp", "sqp", "socp"}  # "sqp": the fast route's cone solve (algorithms/fast.py)
    assert res.path == ("qp" if set(res.iteration_paths) == {"qp"} else "socp")
    assert make("plain", model, climb).solve(*off_hover_step(climb)).path == "qp"


# ---------------------------------------------------------------- solvers by capability
def test_any_installed_solver_that_can_take_the_problem_is_accepted(model, climb):
    assert make("plain", model, climb, solver="OSQP").backend == "cvxpy"
    assert make("plain", model, climb, solver="HIGHS").solver == "HIGHS"
    assert make("tube", model, climb, solver="SCS").backend == "cvxpy"
    assert make("contractive", model, climb, qp_solver="OSQP").qp_solver == "OSQP"


def test_a_qp_solver_is_refused_for_the_cone_program_with_the_reason(model, climb):
    with pytest.raises(SolverNotSupportedError, match=r"second-order cone.*CLARABEL.*SCS"):
        make("contractive", model, climb, solver="OSQP")
    with pytest.raises(SolverNotSupportedError, match=r"HIGHS cannot take"):
        make("tube", model, climb, solver="HIGHS")


def test_a_solver_that_is_not_installed_is_refused_naming_those_that_are(model, climb):
    with pytest.raises(SolverNotSupportedError, match=r"ECOS is not installed.*CLARABEL"):
        make("contractive", model, climb, solver="ECOS")
    with pytest.raises(InvalidInputError, match="solver: expected a solver name"):
        make("plain", model, climb, solver=3)


@pytest.mark.parametrize("solver, options, match", [
    ("SCS", {"max_iter": 10}, "SCS refused"),  # SCS spells it max_iters
    ("CLARABEL", {"max_iters": 10}, "CLARABEL has no setting 'max_iters'"),
    ("DAQP", {"iterations": 10}, "DAQP has no setting"),
    ("CLARABEL", {"max_iter": "many"}, "cannot be 'many'"),
])
def test_solver_options_are_checked_when_the_controller_is_built(model, climb, solver, options, match):
    with pytest.raises(InvalidInputError, match=match):
        make("tube" if solver != "DAQP" else "plain", model, climb, solver=solver, solver_options=options)


def test_qp_solver_options_that_no_screening_would_use_are_refused_when_the_controller_is_built(model, climb):
    """Options of the screening QP are refused where no screening runs, instead of being dropped in silence."""
    with pytest.raises(InvalidInputError, match="qp_solver_options.*named without qp_solver"):
        make("contractive", model, climb, solver="SCS", qp_solver_options={"primal_tol": 1e-8})
    with pytest.raises(InvalidInputError, match="qp_solver_options.*no cone constraint.*solver_options"):
        make("plain", model, climb, qp_solver_options={"primal_tol": 1e-8})
    screened = make("contractive", model, climb, solver="SCS", qp_solver="DAQP", qp_solver_options={"primal_tol": 1e-8})
    assert screened.qp_solver == "DAQP"  # where the screening runs, they are its solver's


def test_the_solver_cannot_be_changed_after_construction(model, climb):
    ctrl = make("plain", model, climb)
    with pytest.raises(cm.ContractiveMPCError, match="fixed when the controller is built"):
        ctrl.solver = "OSQP"
    assert ctrl.solver == "DAQP"


def test_backend_is_checked_by_name(model, climb):
    with pytest.raises(InvalidInputError, match="backend"):
        make("plain", model, climb, backend="fast")
    with pytest.raises(SolverNotSupportedError, match="direct"):
        make("plain", model, climb, solver="SCS", backend="direct")
    assert make("plain", model, climb).backend == "direct"
    assert make("plain", model, climb, solver="OSQP").backend == "cvxpy"


# ---------------------------------------------------------------- history independence
@pytest.mark.parametrize("name", list(cm.ALGORITHMS))
def test_a_reset_controller_is_bit_identical_to_a_fresh_one(model, climb, name):
    used = make(name, model, climb)
    simulate(used, climb, n_steps=30)
    again = simulate(used, climb, n_steps=10)
    fresh = simulate(make(name, model, climb), climb, n_steps=10)
    np.testing.assert_array_equal(again.u, fresh.u)
    np.testing.assert_array_equal(again.J, fresh.J)


# ---------------------------------------------------------------- the cone forms of (15) and (21)
def test_dual_of_21_is_the_multiplier_of_the_paper_form_envelope_theorem(model, climb):
    """``dual("(21)")`` is lambda of ``J^Delta <= J0^Delta``: dJ*/dJ0^Delta = -lambda."""
    ctrl = make("tube", model, climb, qp_solver=None)
    ctrl.solve(*off_hover_step(climb))
    others = [c for label, group in ctrl.constraints.items() if label not in ("(15)", "(21)") for c in group]

    def optimum(J0_delta):
        assign(ctrl.sqrt_J0_delta, np.sqrt(J0_delta))
        outcome = ctrl.optimize()
        assert outcome.status == cp.OPTIMAL
        return outcome.value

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
    # The numeric checks of the screening compute the same quantities.
    assert ctrl.cost_value() == pytest.approx(float(ctrl.J.value), rel=1e-12)
    assert np.sum(ctrl.worst_case_residual_value() ** 2) == pytest.approx(float(ctrl.J_delta.value), rel=1e-12)


def test_the_compiled_data_are_cvxpys(model, climb):
    """The data formed from cvxpy's parameter tensors equal ``ParamConeProg.apply_parameters``."""
    ctrl = make("tube", model, climb)
    ctrl.solve(*off_hover_step(climb))
    full = ctrl._backend_impl.full
    assert isinstance(full, DirectSolve)
    full.compiled._check_against(None)  # raises on a difference
    data = full.compiled.form()
    assert data.A.shape == (full.compiled.m, full.compiled.n)


def test_the_numpy_twins_of_15_and_21_equal_their_cvxpy_expressions_at_recorded_states(model, climb):
    """Each cone bound is declared once (ConvexController.cone) with a numpy twin of its residual; at states a
    closed loop of Sec. 5.1 recorded, after the screened solve and after the whole cone program, the twins of (15)
    and (21) equal cvxpy's value of the same expressions, and the screening's test agrees with cvxpy's violation."""
    run = simulate(make("iterated", model, climb), climb, n_steps=40)
    screened = make("tube", model, climb)
    whole = make("tube", model, climb, qp_solver=None)
    assert set(screened.cone_bounds) == {"(15)", "(21)"}
    N = screened.horizon
    for k in range(0, 40, 8):
        x_ref, u_ref = climb.reference(climb.Ts * (k + np.arange(N + 1)))
        step = (run.x[k], x_ref, u_ref[:N], np.tile(run.wind[k], (N, 1)))
        for ctrl in (screened, whole):
            ctrl.solve(*step)
            for label, bound in ctrl.cone_bounds.items():
                np.testing.assert_allclose(bound.value(), bound.residual.value, rtol=1e-11, atol=1e-11,
                                           err_msg=f"{label} at step {k}")
                violation = float(bound.constraint.violation())
                if bound.holds():  # the screening's test accepts only what cvxpy finds satisfied
                    assert violation <= SCREEN_RTOL * float(bound.root.value) * (1 + 1e-9), (label, k)
                else:
                    assert violation > 0, (label, k)
    assert run.summary()["qp_share"] < 1  # the recorded states include instants where a cone needed the cone solver


def test_a_cone_of_yours_with_a_variable_of_its_own_is_screened_without_a_crash():
    """A cone group whose epigraph variable only the group has (the QP without it leaves that variable unset) is
    "not held" at the QP point until a solve of the whole problem has given the variable a value (a value that
    then certifies the group wherever it holds with it); the closed loop flies, keeps the constraint, and is the
    closed loop of the problem solved without screening, to 1e-5."""
    sc = climb_forward_land(0)
    model = cm.DiscreteModel(cm.Quadcopter())
    runs = {}
    for qp_solver in ("DAQP", None):
        ctrl = cm.TubeRobustNMPC(model, sc.Q, sc.R, solver="CLARABEL", qp_solver=qp_solver)
        t = cp.Variable(name="t")
        ctrl.add_constraint("roll cone", lambda p, t=t: [cp.norm(p.x[1:, 6]) <= t, t <= 0.05])
        runs[qp_solver] = simulate(ctrl, sc, n_steps=30)
    screened, whole = runs["DAQP"], runs[None]
    assert screened.completed and screened.fallback.sum() == 0, screened.error
    assert screened.solve_path[0] == "socp"  # t has no value before the first whole solve
    assert np.abs(screened.x[1:, 6]).max() <= 0.05 + 1e-6
    np.testing.assert_allclose(screened.x, whole.x, atol=1e-5)
