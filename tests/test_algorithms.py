"""Claims about the four algorithms: problems (14), (17), (22) and Algorithm 2.

Every closed-loop claim runs the paper's maneuvers with the paper's weights, N = 3 and
the seeded 1 N colored wind (Sec. 5.1; the spiral of Sec. 5.2 without wind); the runs are
module-scoped fixtures shared by the tests. The controllers here read the last move of the
warm start (16) as hover (``warm_start="hover"``, the reading of the proof of Theorem 1);
the paper's literal reading has its own tests in ``tests/test_paper_results.py``.
"""

from __future__ import annotations

import warnings

import cvxpy as cp
import numpy as np
import pytest
import scipy.optimize
from conftest import ROBUST, make_controller

import contractive_mpc as cm
from contractive_mpc.algorithms import PassBounds, PassOutcome
from contractive_mpc.algorithms.iterated import iterate
from contractive_mpc.errors import InvalidInputError, SolverNotSupportedError
from contractive_mpc.linearization import linearize_rollout
from contractive_mpc.simulation import simulate

SOLVER = "CLARABEL"
WARM_START = "hover"
CONTRACTIVE = ("contractive", "tube", "iterated")


def make(name, model, scenario, **kwargs):
    """The controller of these claims: N = 3, CLARABEL and the hover warm start unless ``kwargs`` say otherwise."""
    kwargs.setdefault("warm_start", WARM_START)
    return make_controller(name, model, scenario, horizon=3, solver=SOLVER, **kwargs)


@pytest.fixture(scope="module")
def runs(model, climb):
    """Sec. 5.1 closed loop for every algorithm (40 s, 400 steps)."""
    out = {}
    for name in cm.ALGORITHMS:
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)  # a stopped run must fail loudly here
            out[name] = simulate(make(name, model, climb), climb)
    return out


@pytest.fixture(scope="module")
def spiral_runs(model, spiral):
    return {name: simulate(make(name, model, spiral), spiral) for name in cm.ALGORITHMS}


def touchdown_step(scenario) -> int:
    """Step at which the reference reaches the ground (``Scenario.values['touchdown_time']``)."""
    return int(round(scenario.values["touchdown_time"][0] / scenario.Ts))


def assert_lands(r, scenario, model):
    """No failed step; on the ground (|h| <= 5 cm) at touchdown and never below -5 cm before it; U respected."""
    k = touchdown_step(scenario)
    assert r.error == "" and r.n_steps == scenario.n_steps
    assert r.fallback_count == 0, r.fallback_reasons
    assert abs(r.x[k, 2]) <= 0.05, r.x[k, 2]
    assert r.x[: k + 1, 2].min() >= -0.05, r.x[: k + 1, 2].min()
    m = model.model
    assert np.all(r.u >= m.input_lower - 1e-6) and np.all(r.u <= m.input_upper + 1e-6)


def hover_step_inputs(scenario, k=0, N=3):
    x_ref, u_ref = scenario.reference(scenario.Ts * (k + np.arange(N + 1)))
    return x_ref, u_ref[:N]


# ---------------------------------------------------------------- construction
@pytest.mark.parametrize("name", list(cm.ALGORITHMS))
def test_every_problem_is_dpp(model, climb, name):
    ctrl = make(name, model, climb)
    assert ctrl.problem.is_dcp(dpp=True)


@pytest.mark.parametrize("name", CONTRACTIVE)
def test_osqp_is_refused_for_cone_problems_with_the_solvers_that_can(model, climb, name):
    with pytest.raises(SolverNotSupportedError, match="CLARABEL.*SCS"):
        cm.ALGORITHMS[name](model, climb.Q, climb.R, solver="OSQP")


def test_unknown_solver_is_refused_by_name(model, climb):
    with pytest.raises(SolverNotSupportedError, match="solver"):
        cm.PlainNMPC(model, climb.Q, climb.R, solver="GUROBI_NOT_HERE")


def test_constraints_are_labelled_by_equation_number(model, climb):
    ctrl = make("iterated", model, climb)
    for label in ("(14) initial state", "(14) LTV model (9)", "U", "(15)", "(21)"):
        assert label in ctrl.constraints
        assert all(con.label == label for con in ctrl.constraints[label])
    assert "(15)" not in make("plain", model, climb).constraints
    assert "(21)" not in make("contractive", model, climb).constraints


def test_bad_step_input_raises_before_the_solver(model, climb):
    ctrl = make("plain", model, climb)
    x_ref, u_ref = hover_step_inputs(climb)
    x = np.zeros(12)
    x[3] = np.nan
    with pytest.raises(InvalidInputError, match="x: contains NaN"):
        ctrl.solve(x, x_ref, u_ref, np.zeros((3, 3)))
    with pytest.raises(InvalidInputError, match="x_ref: expected shape"):
        ctrl.solve(np.zeros(12), x_ref[:2], u_ref, np.zeros((3, 3)))
    with pytest.raises(InvalidInputError, match="horizon"):
        cm.PlainNMPC(model, climb.Q, climb.R, horizon=0)


def test_a_horizon_too_long_to_compile_is_refused_before_compiling(model, climb):
    # cvxpy's compilation of the tube problem grows as N^2 (3.7 GiB at N = 100, measured): N = 500 would need 90 GiB.
    with pytest.raises(InvalidInputError, match=r"horizon: N = 500 needs about \d+\.\d GiB"):
        cm.TubeRobustNMPC(model, climb.Q, climb.R, horizon=500)
    assert cm.TubeRobustNMPC.compile_memory_mib(100) == pytest.approx(3694, rel=0.05)


# ---------------------------------------------------------------- Algorithm 1
def test_warm_start_is_the_shifted_sequence_ending_at_hover_eq16(model, climb):
    ctrl = make("plain", model, climb)
    x_ref, u_ref = hover_step_inputs(climb)
    assert np.array_equal(ctrl.warm_start(u_ref), u_ref)  # first instant: the reference input
    res = ctrl.solve(np.zeros(12), x_ref, u_ref, np.zeros((3, 3)))
    u0 = ctrl.warm_start(u_ref)
    assert np.array_equal(u0[:-1], res.u[1:])
    assert np.array_equal(u0[-1], u_ref[-1])


def test_J0_is_the_cost_of_the_warm_start_along_its_nonlinear_prediction(model, climb):
    ctrl = make("contractive", model, climb)
    x_ref, u_ref = hover_step_inputs(climb, k=30)
    x = np.zeros(12)
    x[2] = 0.4
    res = ctrl.solve(x, x_ref, u_ref, np.zeros((3, 3)))
    x_pred = model.rollout(x, u_ref, np.zeros((3, 3)))
    assert res.J0 == pytest.approx(cm.trajectory_cost(x_pred, u_ref, x_ref, u_ref, ctrl.Q, ctrl.R, ctrl.P), rel=1e-12)


def test_a_failed_solve_falls_back_to_the_warm_start_remark3(model, climb):
    ctrl = cm.PlainNMPC(model, climb.Q, climb.R, solver="SCS", solver_options={"max_iters": 2},
                        warm_start=WARM_START)
    x_ref, u_ref = hover_step_inputs(climb)
    x = np.zeros(12)
    x[2] = -0.5
    res = ctrl.solve(x, x_ref, u_ref, np.zeros((3, 3)))
    assert res.fallback and res.status != cp.OPTIMAL
    assert np.array_equal(res.u, u_ref)  # u^0 at the first instant
    assert res.J == res.J0


def test_an_inaccurate_solve_verified_feasible_is_applied_not_thrown_away(model, climb):
    # Tolerances Clarabel cannot reach: it stops at "AlmostSolved" (cvxpy: optimal_inaccurate).
    # qp_solver=None: the cone solver itself (the QP-first screening would settle it exactly).
    ctrl = cm.ContractiveNMPC(model, climb.Q, climb.R, qp_solver=None, warm_start=WARM_START, solver_options={
        "tol_gap_abs": 1e-15, "tol_gap_rel": 1e-15, "tol_feas": 1e-15, "max_iter": 60})
    x_ref, u_ref = hover_step_inputs(climb)
    x = np.zeros(12)
    x[2] = -0.5
    res = ctrl.solve(x, x_ref, u_ref, np.zeros((3, 3)))
    assert res.status == cp.OPTIMAL_INACCURATE and not res.fallback
    assert res.J < res.J0  # a real improvement on the warm start, within (15)
    exact = cm.ContractiveNMPC(model, climb.Q, climb.R, warm_start=WARM_START).solve(x, x_ref, u_ref, np.zeros((3, 3)))
    assert np.allclose(res.u, exact.u, atol=1e-3)


# ---------------------------------------------------------------- closed loop, Sec. 5.1
@pytest.mark.parametrize("name", CONTRACTIVE)
def test_J_never_exceeds_J0_at_any_step_eq15(runs, name):
    r = runs[name]
    assert np.all(r.J <= r.J0 * (1 + 1e-6) + 1e-8), np.max(r.J - r.J0)


@pytest.mark.parametrize("name", ["tube"])
def test_J_delta_never_exceeds_J0_delta_at_any_step_eq21(runs, name):
    r = runs[name]
    assert np.all(np.isfinite(r.J_delta))
    assert np.all(r.J_delta <= r.J0_delta * (1 + 1e-6) + 1e-8), np.max(r.J_delta - r.J0_delta)


def test_every_pass_of_algorithm2_respects_its_own_bounds_eq42(model, climb):
    """With bounds="previous_pass", pass q + 1 is bounded by the cost of pass q's sequence (41)-(42)."""
    ctrl = make("iterated", model, climb)
    x = np.zeros(12)
    x[[2, 3, 6]] = [0.5, 0.4, 0.2]
    x_ref, u_ref = hover_step_inputs(climb, k=100)
    for _ in range(30):
        res = ctrl.solve(x, x_ref, u_ref, np.zeros((3, 3)))
        assert not res.fallback
        assert res.J <= res.J_bound * (1 + 1e-6) + 1e-8
        assert res.J_delta <= res.J_delta_bound * (1 + 1e-6) + 1e-8
        x = model.step(x, res.u0, np.zeros(3))


@pytest.mark.parametrize("name", list(cm.ALGORITHMS))
def test_every_algorithm_flies_sec51_and_lands(runs, model, climb, name):
    r = runs[name]
    assert_lands(r, climb, model)
    assert r.x[:, 2].max() == pytest.approx(3.0, abs=0.3)  # reaches the 3 m of Sec. 5.1
    s = r.summary()
    print(f"{name}: RMS position error {s['rms_position_error']:.3f} m, max {s['max_position_error']:.3f} m")
    assert s["rms_position_error"] < 0.5


@pytest.mark.parametrize("name", list(cm.ALGORITHMS))
def test_every_algorithm_flies_the_spiral_of_sec52_and_lands(spiral_runs, model, spiral, name):
    r = spiral_runs[name]
    assert_lands(r, spiral, model)
    print(f"{name}: RMS position error {r.summary()['rms_position_error']:.3f} m, min altitude {r.x[:, 2].min():.3f} m")


@pytest.mark.xfail(strict=True, reason=(
    "After touchdown the vehicle hovers at h = 0 (the model has no ground contact) and 1 N gusts move it by "
    "up to 0.3 m: R penalises the extra thrust that would cancel a gust (the cost is measured from hover, "
    "docs/design.md, decision 1), so the offset stays. Open: ground contact in the plant or offset-free targets."))
def test_the_vehicle_stays_on_the_ground_after_touchdown(runs, spiral_runs, climb, spiral):
    worst = max(np.abs(r.x[touchdown_step(sc):, 2]).max()
                for sc, group in ((climb, runs), (spiral, spiral_runs)) for r in group.values())
    assert worst <= 0.05


def test_contractive_constraint_is_never_active_in_the_nominal_problem(runs):
    # Sec. 5.1 "this constraint is never active": du = 0 is feasible with cost J0 (contractive.py).
    assert not any("(15)" in a for a in runs["contractive"].active)


@pytest.mark.parametrize("name", ROBUST)
def test_the_robust_contractive_constraint_binds_somewhere(runs, name):
    # J^Delta weighs each stage's error by its tube width, J does not: minimizing J can raise J^Delta.
    active = sum("(21)" in a for a in runs[name].active)
    print(f"{name}: (21) active at {active} of {runs[name].n_steps} steps")
    assert active > 0


def test_iterated_records_its_inner_loop(runs):
    r = runs["iterated"]
    assert np.all((r.iterations >= 1) & (r.iterations <= 3))
    assert r.iterations.mean() > 1.0


# ---------------------------------------------------------------- (18) contractivity
def test_optimal_cost_is_non_increasing_regulating_to_hover_eq18(model, climb):
    """Remark 1: without disturbance J*(k) <= J0(k) <= J*(k-1)."""
    ctrl = make("contractive", model, climb)
    x_ref, u_ref = np.zeros((4, 12)), np.tile(model.model.equilibrium_input(), (3, 1))
    x = np.zeros(12)
    x[:3] = [0.3, -0.2, 0.25]
    costs = []
    for _ in range(80):
        res = ctrl.solve(x, x_ref, u_ref, np.zeros((3, 3)))
        assert not res.fallback
        costs.append(res.J)
        x = model.step(x, res.u0, np.zeros(3))
    costs = np.array(costs)
    assert np.all(np.diff(costs) <= 1e-6 * costs[:-1] + 1e-9), np.max(np.diff(costs))
    assert costs[-1] < 1e-3 * costs[0]


# ---------------------------------------------------------------- Algorithm 2
def test_every_inner_iterate_respects_the_instant_bound_J0(model, climb):
    ctrl = make("iterated", model, climb, bounds="instant")
    x = np.zeros(12)
    x[[2, 3, 6]] = [0.5, 0.4, 0.2]
    x_ref, u_ref = hover_step_inputs(climb, k=100)
    res = ctrl.solve(x, x_ref, u_ref, np.zeros((3, 3)))
    assert not res.fallback and len(res.iteration_costs) == res.iterations
    assert all(J <= res.J0 * (1 + 1e-6) for J in res.iteration_costs)


def test_iterated_plain_problem_reaches_the_nlp_optimum(model, climb):
    """A fixed point of successive linearization is a KKT point of the discretized NLP (5)."""
    P = cm.PlainNMPC(model, climb.Q, climb.R).P
    ctrl = cm.PlainNMPC(model, climb.Q, climb.R, terminal=P)
    x = np.zeros(12)
    x[[2, 3, 4, 6, 7, 9]] = [0.3, 0.8, -0.5, 0.25, -0.2, 0.5]  # tilted and moving: far from linear
    x_ref, u_ref = hover_step_inputs(climb, k=150)
    d = np.tile([0.5, -0.3, 0.2], (3, 1))
    res = iterate(ctrl, x, x_ref, u_ref, d, max_iterations=50, tolerance=1e-7)
    assert res.iteration_steps[-1] <= 1e-7

    def nlp_cost(v):
        u = v.reshape(3, 4)
        return cm.trajectory_cost(model.rollout(x, u, d), u, x_ref, u_ref, ctrl.Q, ctrl.R, P)

    m = model.model
    bounds = list(zip(np.tile(m.input_lower, 3), np.tile(m.input_upper, 3), strict=True))
    nlp = scipy.optimize.minimize(nlp_cost, u_ref.ravel(), method="SLSQP", bounds=bounds,
                                  options={"ftol": 1e-14, "maxiter": 500})
    assert nlp.success
    print("max |u_SL - u_NLP| =", np.max(np.abs(res.u.ravel() - nlp.x)), "rad/s")
    assert np.allclose(res.u.ravel(), nlp.x, atol=1e-2)  # rad/s, of 212 at hover
    assert nlp_cost(res.u.ravel()) == pytest.approx(nlp.fun, rel=1e-8)


# ---------------------------------------------------------------- solvers
@pytest.mark.parametrize("name, solvers", [("plain", ("SCS", "OSQP")), ("contractive", ("SCS",)), ("tube", ("SCS",))])
def test_solvers_agree_on_u_star(model, climb, name, solvers):
    x = np.zeros(12)
    x[[1, 2, 3]] = [0.2, 0.6, 0.3]
    x_ref, u_ref = hover_step_inputs(climb, k=120)
    d = np.tile([0.3, 0.1, -0.2], (3, 1))
    reference = make(name, model, climb).solve(x, x_ref, u_ref, d)
    options = {"SCS": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 200000},
               "OSQP": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 200000, "polishing": True}}
    for solver in solvers:
        other = make_controller(name, model, climb, solver=solver, solver_options=options[solver],
                                warm_start=WARM_START)
        res = other.solve(x, x_ref, u_ref, d)
        assert res.status == cp.OPTIMAL
        assert np.allclose(res.u, reference.u, atol=1e-2), np.max(np.abs(res.u - reference.u))


# ---------------------------------------------------------------- the outer tube
def test_monte_carlo_trajectories_stay_inside_the_outer_tube(model, climb, runs):
    """Nonlinear trajectories under random admissible winds stay in the tube of (20)-(21)."""
    ctrl = make("tube", model, climb)
    rng = np.random.default_rng(2024)
    r = runs["iterated"]
    escapes, total = 0, 0
    for k in (20, 120, 200, 280, 340):
        d_hat = np.tile(r.wind[k - 1], (3, 1))
        u_star = r.u[k][None, :].repeat(3, axis=0)
        lin = linearize_rollout(model, r.x[k], u_star, d_hat)
        width = ctrl.tube(lin)
        for _ in range(200):
            wind = rng.uniform(-climb.wind_bound, climb.wind_bound, size=(3, 3))
            traj = model.rollout(r.x[k], u_star, wind)
            escapes += int(np.any(np.abs(traj - lin.x) > width + 1e-12))
            total += 1
    print(f"tube containment: {total - escapes}/{total}")
    assert escapes == 0


# ---------------------------------------------------------------- the public pass methods (issue 18)
def off_reference_instant(scenario, offset=0.1, N=3):
    """An instant of Sec. 5.1 with every state 0.1 off the reference and no wind estimate."""
    x_ref, u_ref = hover_step_inputs(scenario, N=N)
    return x_ref[0] + offset, x_ref, u_ref, np.zeros((N, 3))


def test_algorithm1_is_the_composition_of_the_public_pass_methods(model, climb):
    """PlainNMPC.solve is check_inputs, warm_start (16), linearize, bounds_at, solve_pass, conclude and remember:
    composed by hand on a second controller they give the same sequence, bounds and cost, at two instants."""
    auto, manual = make("tube", model, climb), make("tube", model, climb)
    x, x_ref, u_ref, d = off_reference_instant(climb)
    for _ in range(2):
        res = auto.solve(x, x_ref, u_ref, d)
        x_c, x_ref_c, u_ref_c, d_c = manual.check_inputs(x, x_ref, u_ref, d)
        lin = manual.linearize(x_c, manual.warm_start(u_ref_c), d_c)
        bounds = manual.bounds_at(lin, x_ref_c, u_ref_c)
        outcome = manual.solve_pass(lin, x_ref_c, u_ref_c, bounds)
        assert isinstance(outcome, PassOutcome) and outcome.accepted and outcome.status == cp.OPTIMAL
        got = manual.conclude((outcome,), outcome, bounds, x=x_c, d=d_c, start=0.0)
        manual.remember(got)
        np.testing.assert_array_equal(got.u, res.u)
        assert (got.J, got.J0, got.J0_delta, got.J_delta, got.path, got.solver) == (
            res.J, res.J0, res.J0_delta, res.J_delta, res.path, res.solver)
        np.testing.assert_array_equal(got.tube_upper, res.tube_upper)
        assert bounds.J0 == pytest.approx(manual.nominal_cost(lin, x_ref_c, u_ref_c), rel=1e-15)
        x = model.step(x, res.u0, d[0])


def test_a_pass_that_cannot_be_applied_says_so_and_the_result_falls_back(model, climb):
    """With du frozen at 0 (a constraint of your own) and the bound of (15) a quarter of what du = 0 costs, the pass is
    infeasible: not accepted, no sequence, and conclude applies the warm start with fallback=True (Remark 3)."""
    ctrl = make("contractive", model, climb)
    ctrl.add_constraint("freeze", lambda p: p.du == 0)
    x, x_ref, u_ref, d = ctrl.check_inputs(*off_reference_instant(climb))
    lin = ctrl.linearize(x, ctrl.warm_start(u_ref), d)
    instant = ctrl.bounds_at(lin, x_ref, u_ref)
    assert ctrl.solve_pass(lin, x_ref, u_ref, instant).accepted  # du = 0 attains J0 itself: feasible
    outcome = ctrl.solve_pass(lin, x_ref, u_ref, PassBounds(J0=0.25 * instant.J0))
    assert not outcome.accepted and outcome.u is None and np.isnan(outcome.J) and np.isnan(outcome.step)
    assert outcome.status != cp.OPTIMAL and outcome.bounds.J0 == 0.25 * instant.J0
    res = ctrl.conclude((outcome,), None, instant, x=x, d=d, start=0.0)
    assert res.fallback and res.status == outcome.status
    np.testing.assert_array_equal(res.u, lin.u)
    assert res.J == res.J0 == instant.J0


def test_iterate_uses_no_private_member_of_the_controller():
    """Algorithm 2 rests on the public pass methods only: no ``controller._name`` in iterated.py."""
    import ast
    import inspect

    from contractive_mpc.algorithms import iterated

    tree = ast.parse(inspect.getsource(iterated))
    private = [node.attr for node in ast.walk(tree) if isinstance(node, ast.Attribute)
               and isinstance(node.value, ast.Name) and node.value.id in ("controller", "self")
               and node.attr.startswith("_")]
    assert private == []


def test_a_named_solver_solves_every_problem_and_the_result_says_which(model, climb):
    """solver="auto" screens (15) with a QP solver, which settles the nominal step; a named solver solves the whole
    problem itself, unless qp_solver is named too; SolveResult.solver names the solver that settled the step."""
    step = off_reference_instant(climb, offset=0.0)
    auto = make_controller("contractive", model, climb, horizon=3)
    named = make_controller("contractive", model, climb, horizon=3, solver="SCS")
    screened = make_controller("contractive", model, climb, horizon=3, solver="SCS", qp_solver="DAQP")
    assert (auto.solver, auto.qp_solver) == ("CLARABEL", "DAQP")
    assert (named.solver, named.qp_solver) == ("SCS", None)
    assert (screened.solver, screened.qp_solver) == ("SCS", "DAQP")
    a, n, s = auto.solve(*step), named.solve(*step), screened.solve(*step)
    # the fast route: the QP's minimizer without the box lies inside it here, and settles the step (fastpath)
    assert (a.path, a.solver) == ("qp", "CHOLESKY")
    assert (n.path, n.solver) == ("socp", "SCS")
    assert (s.path, s.solver) == ("qp", "DAQP")
    np.testing.assert_allclose(n.u, a.u, atol=1e-2)  # SCS's first-order accuracy
