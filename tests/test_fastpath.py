"""The fast path of a pass (contractive_mpc/fastpath/) against the cvxpy problem it stands for.

At recorded states of both maneuvers (Sec. 5.1 climb_forward_land, Sec. 5.2 spiral): the compiled
pass data equal the data cvxpy compiles from the controller's problem (the condensed QP's Hessian and
gradient, to 1e-10 relative), the rollout, the tube and the bounds equal the package's; the pass's
solution equals ``Problem.solve``'s; the structured cone solve gives Clarabel's optimal value to 1e-6
relative on every cone solve of the recorded passes, and its certificate refuses a point that is not
the optimum.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import make_controller

from contractive_mpc.algorithms.base import PassBounds
from contractive_mpc.fastpath import conesolve
from contractive_mpc.fastpath.fastpass import FastPass
from contractive_mpc.fastpath.passdata import PassData, PassFunction
from contractive_mpc.simulation import simulate

STEPS = 40  # closed-loop steps per maneuver whose passes are recorded
EVERY = 4  # a recorded state every EVERY steps


def fast_pass(ctrl, compiled=False, **kwargs) -> FastPass:
    cones = [label for label in ("(15)", "(21)") if label in ctrl.constraints]
    return FastPass(ctrl.model, ctrl.horizon, ctrl._L_Q, ctrl._L_R, ctrl.u_lower, ctrl.u_upper, cones=cones,
                    remainder_M=ctrl.remainder.M, wind_bound=ctrl.wind_bound, compiled=compiled, **kwargs)


def pass_data(fp, ctrl, x, u, d, x_ref, u_ref):
    """The pass data around the rollout from x under u, with the controller's terminal weight there (Sec. 5.1)."""
    lin = ctrl.linearize(x, u, d)
    ctrl._update_terminal(lin)
    return fp.data(lin, x_ref, u_ref, ctrl._L_P)


class Recorder:
    """Wraps a controller for ``simulate``; keeps every pass's inputs (x, u, d, x_ref, u_ref, bounds)."""

    def __init__(self, ctrl):
        self.ctrl = ctrl
        self.model, self.horizon, self.name = ctrl.model, ctrl.horizon, ctrl.name
        self.passes = []
        original = ctrl.solve_pass

        def recording(lin, x_ref, u_ref, bounds):
            self.passes.append((lin.x[0].copy(), lin.u.copy(), lin.d.copy(), x_ref.copy(), u_ref.copy(),
                                {"J0": bounds.J0, "J0_delta": bounds.J0_delta}))
            return original(lin, x_ref, u_ref, bounds)

        ctrl.solve_pass = recording

    def reset(self):
        self.ctrl.reset()

    def solve(self, x, x_ref, u_ref, d):
        return self.ctrl.solve(x, x_ref, u_ref, d)


@pytest.fixture(scope="module", params=["climb", "spiral"])
def recorded(request, model, climb, spiral):
    """Every pass of the iterated controller (defaults, and the hover reading of (16) where (15) binds)."""
    scenario = climb if request.param == "climb" else spiral
    out = []
    for warm in ("paper", "hover"):
        ctrl = make_controller("iterated", model, scenario, warm_start=warm, qp_solver=None)  # the cvxpy path
        rec = Recorder(ctrl)
        simulate(rec, scenario, n_steps=STEPS, raise_errors=True)
        out.append((make_controller("iterated", model, scenario, warm_start=warm), rec.passes))
    return request.param, out


def _cvxpy_condensed(ctrl):
    """H and f of the condensed QP cvxpy compiles from the problem without its cones, on ``du`` stage-major."""
    adapter = ctrl._backend_impl.qp.adapter
    compiled, plan = adapter.compiled, adapter.plan
    compiled.read_parameters()
    P_values, q, A_values, b, _ = compiled.form_values()
    H, f, _, _ = plan.condense(P_values, q, A_values, b)
    du_index, du_sign = next((index, sign) for var, index, sign in compiled._primal_maps if var is ctrl.du)
    position = {int(p): k for k, p in enumerate(du_index.ravel())}  # program column -> du entry (C order)
    free = plan.perm[plan.n_pivots:]
    order = np.array([position[int(col)] for col in free])
    sign = du_sign.ravel()[order]
    n = order.size
    H_du, f_du = np.zeros((n, n)), np.zeros(n)
    H_du[np.ix_(order, order)] = H * np.outer(sign, sign)
    f_du[order] = f * sign
    return H_du, f_du


def _close(a, b, rtol):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b))) <= rtol * max(1.0, float(np.max(np.abs(b))))


def test_pass_data_equal_the_cvxpy_problem(recorded):
    name, runs = recorded
    checked = 0
    for ctrl, passes in runs:
        fp = fast_pass(ctrl)
        for x, u, d, x_ref, u_ref, _ in passes[::EVERY]:
            data = pass_data(fp, ctrl, x, u, d, x_ref, u_ref)
            lin = data.lin
            ctrl.set_parameters(lin, x_ref, u_ref, ctrl.bounds_at(lin, x_ref, u_ref))
            H, f = _cvxpy_condensed(ctrl)
            assert _close(data.H, H, 1e-10), name
            assert _close(data.f, f, 1e-10), name
            assert _close(data.J0, ctrl.nominal_cost(lin, x_ref, u_ref), 1e-10)
            assert _close(data.J0_delta, ctrl.bounds_at(lin, x_ref, u_ref).J0_delta, 1e-10)
            assert _close(data.width, ctrl.tube(lin), 1e-10)
            np.testing.assert_allclose(data.lower.reshape(u.shape), ctrl.du_lower.value, rtol=0, atol=0)
            np.testing.assert_allclose(data.upper.reshape(u.shape), ctrl.du_upper.value, rtol=0, atol=0)
            # The residual and the prediction at a random point equal cvxpy's expressions there.
            y = np.random.default_rng(checked).uniform(data.lower, data.upper)
            dx = (data.S @ y).reshape(x_ref.shape)
            ctrl.du.value, ctrl.dx.value = y.reshape(u.shape), dx
            np.testing.assert_allclose(lin.predict(np.zeros(x.size), y.reshape(u.shape)), lin.x + dx, rtol=1e-12,
                                       atol=1e-12)
            r = data.M @ y + data.m
            np.testing.assert_allclose(r, ctrl.cost_residual.value, rtol=1e-10, atol=1e-10)
            values = conesolve.values(fp.cone_data(data), y)
            assert values.J_delta == pytest.approx(float(ctrl.J_delta.value), rel=1e-10)
            checked += 1
    assert checked >= 2 * STEPS // EVERY  # at least a pass per step, both readings of (16)


def test_the_box_qps_free_minimizer_settles_a_pass_only_where_it_is_daqps_answer(recorded):
    """y_free = -H^{-1} f (the pass function's Cholesky solve) is DAQP's solution of the box QP wherever it lies in
    the box; with the box narrowed so that it does not, the pass is DAQP's, and its bounds are active."""
    import daqp

    name, runs = recorded
    ctrl, passes = runs[0]
    fp = fast_pass(ctrl)
    inside = 0
    for x, u, d, x_ref, u_ref, _ in passes[::EVERY]:
        data = pass_data(fp, ctrl, x, u, d, x_ref, u_ref)
        n = data.f.size
        y, _, exitflag, info = daqp.solve(data.H, data.f, np.zeros((0, n)), data.upper, data.lower,
                                          np.zeros(n, dtype=np.int32), primal_tol=1e-9)
        assert exitflag == 1
        in_box = bool(np.all(data.y_free >= data.lower) and np.all(data.y_free <= data.upper))
        assert (data.free_margin >= 0.0) == in_box, name
        if in_box:
            inside += 1
            np.testing.assert_allclose(data.y_free, y, rtol=1e-9, atol=1e-9 * (1 + np.abs(y).max()))
            assert not np.any(info["lam"])  # DAQP finds no bound active either
            sol = fp.solve(data, 1e30, 1e30)
            assert sol.solver == "CHOLESKY" and sol.iterations == 0 and not np.any(sol.mu)
        # The same pass with the box shrunk to half the free minimizer's moves (its margin recomputed as the pass
        # function does): the free minimizer lies outside, and DAQP settles the pass, at the box.
        flat = data.flat.copy()
        (lo, k, _), (up, _, _) = data._layout["lower"], data._layout["upper"]
        big = np.abs(data.y_free) > 1e-6
        flat[lo:lo + k] = np.where(big, np.minimum(0.0, 0.5 * data.y_free), data.lower)
        flat[up:up + k] = np.where(big, np.maximum(0.0, 0.5 * data.y_free), data.upper)
        y_free = flat[data._layout["y_free"][0]:][:k]
        flat[data._layout["free_margin"][0]] = min(np.min(y_free - flat[lo:lo + k]), np.min(flat[up:up + k] - y_free))
        narrowed = PassData(data.lin, flat, data._layout)
        assert narrowed.free_margin < 0.0
        sol = fp.solve(narrowed, 1e30, 1e30)
        y, _, _, info = daqp.solve(narrowed.H, narrowed.f, np.zeros((0, n)), narrowed.upper, narrowed.lower,
                                   np.zeros(n, dtype=np.int32), primal_tol=1e-9)
        assert sol.solver == "DAQP" and np.any(sol.mu)
        np.testing.assert_array_equal(sol.du.ravel(), y)
    assert inside > 0, name  # the shortcut was exercised


def test_compiled_pass_function_is_the_vm_bit_for_bit(model, climb):
    ctrl = make_controller("iterated", model, climb)
    vm = fast_pass(ctrl, compiled=False).function
    compiled = fast_pass(ctrl, compiled=True).function
    assert compiled.mode == "compiled" and vm.mode == "vm"
    x_ref, u_ref = climb.reference(np.arange(4) * climb.Ts)
    rng = np.random.default_rng(1)
    for _ in range(5):
        x = climb.x0 + 0.05 * rng.standard_normal(climb.x0.size)
        u = u_ref[:3] + rng.uniform(-50, 50, (3, 4))
        d = rng.uniform(-1, 1, (3, 3))
        lin = ctrl.linearize(x, u, d)
        a, b = vm(lin, x_ref, u_ref[:3], ctrl._L_P), compiled(lin, x_ref, u_ref[:3], ctrl._L_P)
        for field in ("flat", "H", "f", "M", "m", "S", "width", "weights"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
        assert a.J0 == b.J0 and a.J0_delta == b.J0_delta


def _bounds(bounds):
    return PassBounds(J0=bounds["J0"], J0_delta=bounds["J0_delta"])


def _clarabel(ctrl, data, x_ref, u_ref, bounds):
    """The whole problem of the pass by the controller's cone solver (Clarabel, in place): status, J."""
    ctrl.set_parameters(data.lin, x_ref, u_ref, _bounds(bounds))
    outcome = ctrl._backend_impl.full.solve()  # the whole problem, by Clarabel (not the screening's QP first)
    return outcome.status, ctrl.cost_value() if ctrl.du.value is not None else np.nan


def test_pass_solution_equals_problem_solve(recorded):
    name, runs = recorded
    ctrl, passes = runs[0]
    fp = fast_pass(ctrl)
    for x, u, d, x_ref, u_ref, bounds in passes[::EVERY * 3]:
        data = pass_data(fp, ctrl, x, u, d, x_ref, u_ref)
        sol = fp.solve(data, bounds["J0"], bounds["J0_delta"])
        ctrl.set_parameters(data.lin, x_ref, u_ref, _bounds(bounds))
        value = ctrl.problem.solve(solver="CLARABEL")
        assert ctrl.problem.status == "optimal"
        assert sol.status == "optimal"
        assert sol.J == pytest.approx(value, rel=1e-6), name
        np.testing.assert_allclose(sol.du, ctrl.du.value, atol=1e-3 * (1 + np.abs(sol.du).max()))


def test_structured_cone_solve_gives_clarabels_value(recorded):
    """Every pass whose QP point violates (15) or (21): the certified cone solve against Clarabel on the whole."""
    name, runs = recorded
    seen, bound15 = 0, 0
    for ctrl, passes in runs:
        fp = fast_pass(ctrl)
        for x, u, d, x_ref, u_ref, bounds in passes:
            data = pass_data(fp, ctrl, x, u, d, x_ref, u_ref)
            sol = fp.solve(data, bounds["J0"], bounds["J0_delta"])
            if sol.path == "qp":
                continue
            seen += 1
            assert sol.path == "sqp", f"{name}: a certificate failed ({sol.certificate})"
            status, value = _clarabel(ctrl, data, x_ref, u_ref, bounds)
            assert status == "optimal"
            assert sol.J == pytest.approx(value, rel=1e-6), name
            assert all(v <= conesolve.KKT_TOL for v in sol.certificate.values())
            # The numpy form of the functions (used above CONE_FUNCTION_MAX_HORIZON) reaches the same optimum.
            start = fp.solve(data, np.inf, np.inf).du.ravel()  # the box QP's point, where the cone solve starts
            by_numpy = conesolve.solve(fp.cone_data(data), bounds["J0"], bounds["J0_delta"], start)
            assert by_numpy.certified and by_numpy.value == pytest.approx(value, rel=1e-6)
            # Where (15) and (21) are both tight the multipliers are not unique ((15) bounds the objective
            # itself); count the solves where Clarabel's interior point puts weight on (15).
            bound15 += ctrl.dual("(15)") > 1e-4
    assert seen >= 10, f"{name}: too few cone solves recorded ({seen}) for the test to mean anything"
    if name == "climb":
        assert bound15 > 0  # the hover reading makes (15) tight at later passes (docs/design.md, decision 10)


def test_certificate_refuses_a_point_that_is_not_the_optimum(recorded):
    name, runs = recorded
    ctrl, passes = runs[0]
    fp = fast_pass(ctrl)
    for x, u, d, x_ref, u_ref, bounds in passes:
        data = pass_data(fp, ctrl, x, u, d, x_ref, u_ref)
        sol = fp.solve(data, bounds["J0"], bounds["J0_delta"])
        if sol.path != "sqp":
            continue
        cone = fp.cone_data(data)
        good = conesolve.kkt_residuals(cone, bounds["J0"], bounds["J0_delta"], sol.du.ravel(), sol.lam15, sol.lam21,
                                       sol.mu)
        assert max(good.values()) <= conesolve.KKT_TOL
        for y, lam21 in ((sol.du.ravel() * (1 + 1e-3), sol.lam21), (sol.du.ravel(), 0.0),
                         (sol.du.ravel(), 2 * sol.lam21)):
            bad = conesolve.kkt_residuals(cone, bounds["J0"], bounds["J0_delta"], y, sol.lam15, lam21, sol.mu)
            assert max(bad.values()) > conesolve.KKT_TOL
        # With one iteration the certificate fails (the start is the QP point) and the fallback settles the pass.
        called = []

        def fallback(pass_data, called=called):
            called.append(pass_data)
            return "fallback"

        short = fast_pass(ctrl, cone_iterations=1)
        assert short.solve(data, bounds["J0"], bounds["J0_delta"], fallback=fallback) == "fallback"
        assert called and called[0] is data
        return
    pytest.skip(f"{name}: no cone solve among the recorded passes")


def test_pass_function_refuses_wrong_constants(model, climb):
    ctrl = make_controller("iterated", model, climb)
    from contractive_mpc.errors import InvalidInputError

    with pytest.raises(InvalidInputError, match="L_Q"):
        PassFunction(model, 3, np.eye(3), ctrl._L_R, ctrl.u_lower, ctrl.u_upper, compiled=False)
    with pytest.raises(InvalidInputError, match="cones"):
        FastPass(model, 3, ctrl._L_Q, ctrl._L_R, ctrl.u_lower, ctrl.u_upper, cones=("(99)",))


def test_scalar_form_compiles_the_zeros_in_and_keeps_the_values():
    """compiled.scalar_form: where the marked zeros hold, the same values; a marked entry is not read."""
    import casadi as ca

    from contractive_mpc.fastpath.compiled import scalar_form, structural_nonzeros

    a, b = ca.MX.sym("a", 4), ca.MX.sym("b", 3)
    fn = ca.Function("f", [a, b], [ca.vertcat(a[0] * b[0] + a[1] * a[2], ca.sin(a[3]) * b[2], b[1] * a[1])])
    mask = np.array([True, False, True, True])
    sx = scalar_form(fn, (mask, None))
    assert sx.is_a("SXFunction") and sx.n_instructions() < scalar_form(fn).n_instructions()
    rng = np.random.default_rng(0)
    for _ in range(5):
        x, y = rng.standard_normal(4), rng.standard_normal(3)
        x[1] = 0.0
        np.testing.assert_array_equal(sx(x, y).full(), fn(x, y).full())
        x[1] = 5.0  # not read: the entry is compiled as 0
        np.testing.assert_array_equal(sx(x, y).full(), fn(np.where(mask, x, 0.0), y).full())
    np.testing.assert_array_equal(structural_nonzeros(sx), [True, True, False])


def test_compiled_cone_functions_equal_the_numpy_forms(recorded):
    """The value function and the cone function (values, certificate, DAQP's subproblem) against conesolve's numpy."""
    name, runs = recorded
    ctrl, passes = runs[0]
    fp = fast_pass(ctrl)
    assert fp.evaluate is not None  # N = 3: the compiled cone function
    rng = np.random.default_rng(3)
    checked = 0
    for x, u, d, x_ref, u_ref, _ in passes[::EVERY]:
        data = pass_data(fp, ctrl, x, u, d, x_ref, u_ref)
        cone = fp.cone_data(data)
        y = rng.uniform(data.lower, data.upper)
        J, J_delta = conesolve.cone_values(cone, y)
        J_c, J_delta_c, x_c = fp.values(data.flat, y, data.lin.x)
        assert np.allclose((J_c, J_delta_c), (J, J_delta), rtol=1e-12, atol=0), name
        np.testing.assert_allclose(x_c, data.lin.x + (data.S @ y).reshape(data.lin.x.shape), rtol=1e-13, atol=1e-12)
        b15, b21 = 1.1 * J, 0.9 * J_delta
        lam15, lam21, mu = 0.3, 1.7, rng.standard_normal(y.size)
        fp.evaluate.bind(data.flat)
        by_c = conesolve.compiled_evaluator(fp.evaluate, b15, b21)(y, lam15, lam21, mu)
        by_numpy = conesolve.numpy_evaluator(cone, b15, b21)(y, lam15, lam21, mu)
        assert by_numpy[-1] is None  # the numpy form leaves every subproblem to DAQP
        for got, want in zip(by_c[:-1], by_numpy[:-1], strict=True):
            assert _close(got, want, 1e-10), name
        checked += 1
    assert checked >= STEPS // EVERY


def test_the_cone_functions_closed_form_step_is_daqps_solution_of_the_subproblem(recorded):
    """Where the compiled cone function offers the subproblem's solution with one row alone active, DAQP's solution of
    that subproblem is the same point with the same multipliers, and no bound of the box is active in it."""
    import daqp

    name, runs = recorded
    ctrl, passes = runs[0]
    fp = fast_pass(ctrl)
    rng = np.random.default_rng(5)
    offered = declined = 0
    for x, u, d, x_ref, u_ref, _ in passes[::EVERY]:
        data = pass_data(fp, ctrl, x, u, d, x_ref, u_ref)
        fp.evaluate.bind(data.flat)
        for shrink15, shrink21 in ((1.1, 0.9), (0.95, 5.0), (0.97, 0.97)):
            y = data.y_free + 0.1 * rng.standard_normal(data.f.size)
            J, J_delta = conesolve.cone_values(fp.cone_data(data), y)
            b15, b21 = shrink15 * J, shrink21 * J_delta
            _, _, _, W, q, A, upper, lower, candidate = fp.evaluate(y, 0.2, 1.3, None, b15, b21)
            n = q.size
            p, _, exitflag, info = daqp.solve(W, q, A, upper, lower, np.zeros(n + 2, dtype=np.int32), primal_tol=1e-9)
            if candidate is None:
                declined += 1
                continue
            offered += 1
            assert exitflag == 1, name
            step, lam15, lam21 = candidate
            scale = 1 + np.abs(p).max()
            np.testing.assert_allclose(step, p, rtol=0, atol=1e-8 * scale)
            np.testing.assert_allclose([lam15, lam21], info["lam"][n:], rtol=1e-6, atol=1e-9)
            assert not np.any(info["lam"][:n])
    assert offered > 0 and declined > 0, (name, offered, declined)  # both routes exercised
