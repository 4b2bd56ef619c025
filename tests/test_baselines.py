"""The peers of Sec. 5.3: full NLP NMPC with CasADi + IPOPT, and the tube NMPC of Cannon et al. (2011)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import contractive_mpc as cm
from contractive_mpc.algorithms.result import Controller
from contractive_mpc.errors import InvalidInputError
from contractive_mpc.simulation import simulate

ca = pytest.importorskip("casadi", reason="the IPOPT baseline needs CasADi (pip install casadi)")
if not ca.has_nlpsol("ipopt"):  # pragma: no cover - depends on the CasADi build
    pytest.skip("this CasADi build has no IPOPT plugin: the IPOPT baseline cannot run", allow_module_level=True)

from contractive_mpc.baselines import BASELINES, CannonTubeNMPC, IpoptNMPC  # noqa: E402


def step_inputs(scenario, k, N=3):
    x_ref, u_ref = scenario.reference(scenario.Ts * (k + np.arange(N + 1)))
    return x_ref, u_ref[:N]


def far_state():
    x = np.zeros(12)
    x[[2, 3, 4, 6, 7, 9]] = [0.3, 0.8, -0.5, 0.25, -0.2, 0.5]  # tilted and moving: far from linear
    return x


# ---------------------------------------------------------------- IPOPT
def test_ipopt_follows_the_controller_protocol(model, climb):
    ctrl = IpoptNMPC(model, climb.Q, climb.R, horizon=3)
    assert isinstance(ctrl, Controller)
    assert ctrl.name == "ipopt" and ctrl.horizon == 3 and ctrl.model is model
    assert BASELINES["ipopt"] is IpoptNMPC


def test_ipopt_and_iterated_plain_nmpc_agree_on_u_star(model, climb):
    """The same first step, the same fixed P: IPOPT's NLP optimum is the fixed point of successive linearization."""
    P = cm.PlainNMPC(model, climb.Q, climb.R).P  # the hover terminal weight (DARE)
    plain = cm.PlainNMPC(model, climb.Q, climb.R, terminal=P)
    nlp = IpoptNMPC(model, climb.Q, climb.R, terminal=P, ipopt_options={"ipopt.tol": 1e-12})
    x = far_state()
    x_ref, u_ref = step_inputs(climb, k=150)
    d = np.tile([0.5, -0.3, 0.2], (3, 1))
    res_sl = cm.iterate(plain, x, x_ref, u_ref, d, max_iterations=50, tolerance=1e-8)
    res_nlp = nlp.solve(x, x_ref, u_ref, d)
    assert res_sl.iteration_steps[-1] <= 1e-8
    assert res_nlp.status == "optimal" and not res_nlp.fallback
    print("max |u_IPOPT - u_SL| =", np.max(np.abs(res_nlp.u - res_sl.u)), "rad/s")
    assert np.allclose(res_nlp.u, res_sl.u, atol=1e-4)  # rad/s, of 212 at hover
    assert res_nlp.J == pytest.approx(res_sl.J, rel=1e-6)
    # The NLP's predicted states are the nonlinear rollout of its inputs (shooting gaps closed).
    assert np.allclose(res_nlp.x, model.rollout(x, res_nlp.u, d), atol=1e-8)


def test_ipopt_terminal_weight_is_the_plain_nmpc_one_at_the_same_state(model, climb):
    plain = cm.PlainNMPC(model, climb.Q, climb.R)
    nlp = IpoptNMPC(model, climb.Q, climb.R)
    x = np.zeros(12)
    x[8] = np.deg2rad(90.0)  # heading 90 degrees: a different hover P than at 0
    x_ref, u_ref = step_inputs(climb, k=0)
    x_ref = x_ref.copy()
    x_ref[:, 8] = x[8]
    plain.solve(x, x_ref, u_ref, np.zeros((3, 3)))
    nlp.solve(x, x_ref, u_ref, np.zeros((3, 3)))
    assert np.allclose(nlp.P, plain.P)
    assert not np.allclose(nlp.P, cm.PlainNMPC(model, climb.Q, climb.R).P)


def test_ipopt_warm_start_is_the_shifted_previous_solution(model, climb):
    nlp = IpoptNMPC(model, climb.Q, climb.R)
    x_ref, u_ref = step_inputs(climb, k=10)
    assert np.array_equal(nlp.warm_start(u_ref), u_ref)
    res = nlp.solve(np.zeros(12), x_ref, u_ref, np.zeros((3, 3)))
    u0 = nlp.warm_start(u_ref)
    assert np.array_equal(u0[:-1], res.u[1:]) and np.array_equal(u0[-1], u_ref[-1])
    nlp.reset()
    assert np.array_equal(nlp.warm_start(u_ref), u_ref)


def test_ipopt_respects_the_input_bounds_and_reports_them_active(model, climb):
    nlp = IpoptNMPC(model, climb.Q, climb.R)
    x = np.zeros(12)
    # 6 m below the reference: full thrust wanted. (From 7 m and more IPOPT stops at its iteration limit with the
    # terminal weight of Q + 10 I, even at 1000 iterations, while the iterated plain NMPC converges to full thrust.)
    x[2] = -6.0
    x_ref, u_ref = step_inputs(climb, k=100)
    res = nlp.solve(x, x_ref, u_ref, np.zeros((3, 3)))
    m = model.model
    assert np.all(res.u <= m.input_upper + 1e-6) and np.all(res.u >= m.input_lower - 1e-6)
    assert "U" in res.active


def test_ipopt_failed_solve_falls_back_to_the_warm_start(model, climb):
    nlp = IpoptNMPC(model, climb.Q, climb.R, ipopt_options={"ipopt.max_iter": 1})
    x_ref, u_ref = step_inputs(climb, k=100)
    res = nlp.solve(far_state(), x_ref, u_ref, np.zeros((3, 3)))
    assert res.fallback and res.status == "Maximum_Iterations_Exceeded"
    assert np.array_equal(res.u, u_ref) and res.J == res.J0


def test_ipopt_flies_a_short_run_without_a_failed_step(model, climb):
    for wsm in (False, True):
        res = simulate(IpoptNMPC(model, climb.Q, climb.R, warm_start_multipliers=wsm), climb, n_steps=40)
        assert res.completed and res.fallback_count == 0
        assert res.summary()["rms_position_error"] < 0.3


def test_ipopt_rejects_bad_arguments(model, climb):
    with pytest.raises(InvalidInputError, match="terminal"):
        IpoptNMPC(model, climb.Q, climb.R, terminal="riccati")
    with pytest.raises(InvalidInputError, match="horizon"):
        IpoptNMPC(model, climb.Q, climb.R, horizon=0)
    with pytest.raises(InvalidInputError, match="x_ref"):
        IpoptNMPC(model, climb.Q, climb.R).solve(np.zeros(12), np.zeros((2, 12)), np.zeros((3, 4)), np.zeros((3, 3)))


# ---------------------------------------------------------------- Cannon et al.
@pytest.fixture(scope="module")
def cannon(model, climb):
    return CannonTubeNMPC(model, climb.Q, climb.R, horizon=3, wind_bound=climb.wind_bound)


def test_cannon_problem_is_dpp_and_labelled(cannon):
    assert isinstance(cannon, Controller) and cannon.name == "cannon"
    assert cannon.problem.is_dcp(dpp=True)
    for label in ("(14) LTV model (9)", "U", "feedback", "tube", "U (tube)"):
        assert label in cannon.constraints
    assert "(15)" not in cannon.constraints and "(21)" not in cannon.constraints


def test_cannon_flies_a_short_run_without_a_failed_step(cannon, climb):
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # a stopped run must fail loudly
        res = simulate(cannon, climb, n_steps=40)
    assert res.completed and res.fallback_count == 0, res.fallback_reasons
    assert res.summary()["rms_position_error"] < 0.3
    assert res.tube_lower is not None and np.all(res.tube_lower <= res.tube_upper)


def test_cannon_tube_contains_the_nonlinear_trajectories_under_the_feedback_law(model, cannon, climb):
    """Item 3 of the module docstring, checked by Monte Carlo: winds anywhere in [-b, b]^3."""
    x = np.zeros(12)
    x[[2, 3, 5]] = [1.0, 0.1, -0.1]
    x_ref, u_ref = step_inputs(climb, k=60)
    d_hat = np.tile([0.3, -0.2, 0.1], (3, 1))
    cannon.reset()
    res = cannon.solve(x, x_ref, u_ref, d_hat)
    assert res.status == "optimal"
    # The law of the accepted pass (a later pass of the instant may have been infeasible).
    law = cannon.feedback_law
    x0, u_centre, K, c = law.x_centre, law.u_centre, law.K, law.c
    np.testing.assert_allclose(x0, 0.5 * (res.tube_lower + res.tube_upper), atol=1e-12)  # the tube's centre
    # The nominal LTV prediction lies in the tube.
    assert np.all(res.x >= res.tube_lower - 1e-7) and np.all(res.x <= res.tube_upper + 1e-7)
    rng = np.random.default_rng(7)
    b = climb.wind_bound
    for _ in range(100):
        d = rng.choice([-b, b], size=(3, 3)) if rng.random() < 0.5 else rng.uniform(-b, b, size=(3, 3))
        xi = x.copy()
        for i in range(3):
            u = u_centre[i] + K @ (xi - x0[i]) + c[i]
            xi = model.step(xi, u, d[i])
            assert np.all(xi >= res.tube_lower[i + 1] - 1e-9) and np.all(xi <= res.tube_upper[i + 1] + 1e-9)


def test_a_reset_cannon_controller_is_bit_identical_to_a_fresh_one(model, cannon, climb):
    x_ref, u_ref = step_inputs(climb, k=60)
    d_hat = np.tile([0.3, -0.2, 0.1], (3, 1))
    cannon.reset()
    for x in (far_state(), np.zeros(12)):  # leaves a gain, a warm start and a feedback law behind
        cannon.solve(x, x_ref, u_ref, d_hat)
    cannon.reset()
    assert cannon.feedback_law is None
    fresh = CannonTubeNMPC(model, climb.Q, climb.R, horizon=3, wind_bound=climb.wind_bound)
    a, b = cannon.solve(np.zeros(12), x_ref, u_ref, d_hat), fresh.solve(np.zeros(12), x_ref, u_ref, d_hat)
    assert np.array_equal(a.u, b.u) and np.array_equal(a.tube_lower, b.tube_lower)
    assert np.array_equal(cannon.feedback_law.c, fresh.feedback_law.c)


def test_cannon_without_feedback_and_bad_arguments(model, climb):
    ctrl = CannonTubeNMPC(model, climb.Q, climb.R, horizon=3, feedback="none")
    assert not np.any(ctrl.K)
    x_ref, u_ref = step_inputs(climb, k=5)
    assert not ctrl.solve(np.zeros(12), x_ref, u_ref, np.zeros((3, 3))).fallback
    with pytest.raises(InvalidInputError, match="feedback"):
        CannonTubeNMPC(model, climb.Q, climb.R, feedback="pid")


@pytest.mark.parametrize("qp_solver", ["DAQP", "piqp", 3])
def test_cannon_refuses_a_qp_first_screening_before_any_work(model, climb, monkeypatch, qp_solver):
    # The screening's QP has no value for beta and puts alpha at 0, which the tube inclusion never
    # allows under wind (cannon._no_screening): the screened solve raised inside screening.py. The
    # refusal must come before the envelope's Hessian bound and the compilation are paid for.
    import contractive_mpc.baselines.cannon as cannon_module

    def not_reached(*args, **kwargs):
        raise AssertionError("the constructor did work before refusing qp_solver")

    monkeypatch.setattr(cannon_module, "maneuver_remainder_bound", not_reached)
    with pytest.raises(InvalidInputError, match=r"^qp_solver: expected None"):
        CannonTubeNMPC(model, climb.Q, climb.R, horizon=3, wind_bound=climb.wind_bound, solver="CLARABEL",
                       qp_solver=qp_solver)


def test_cannon_reads_qp_solver_auto_as_no_screening_and_solves(model, climb):
    # "auto" with solver "auto" used to screen with DAQP, the crash of the named combination.
    ctrl = CannonTubeNMPC(model, climb.Q, climb.R, horizon=3, wind_bound=climb.wind_bound, qp_solver="auto")
    assert ctrl.qp_solver is None
    x_ref, u_ref = step_inputs(climb, k=5)
    result = ctrl.solve(np.zeros(12), x_ref, u_ref, np.zeros((3, 3)))
    assert not result.fallback and result.path == "socp"
