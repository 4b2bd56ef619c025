"""Constraints of your own (``add_constraint``) and the problem printed as the paper's math.

Claims: a constraint written on the absolute predicted states is in force in the closed loop
(a roll bound holds), it joins ``constraints``, ``dual``, ``active_constraints`` and
``describe``, on every backend and with the QP-first screening; a softened one absorbs an
infeasible bound; what cannot work is refused with a clear error before any solve.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from conftest import make_controller as make

import contractive_mpc as cm
from contractive_mpc.errors import ConstraintError, InvalidInputError, ProblemCompiledError, SolverNotSupportedError
from contractive_mpc.scenarios import climb_forward_land
from contractive_mpc.simulation import simulate

ROLL = 6  # state index of phi in (43)
BOUND = 0.1  # rad: tighter than the 0.115 rad the gusts of Sec. 5.1 ask for (measured)


def roll_bound(p):
    return cp.abs(p.x[1:, ROLL]) <= BOUND  # stages 1..N: the measured roll is not the decision's


@pytest.mark.parametrize("name, kwargs", [
    ("plain", {}), ("plain", {"solver": "PIQP"}), ("plain", {"solver": "CLARABEL", "backend": "cvxpy"}),
    ("iterated", {}), ("iterated", {"qp_solver": None}),
])
def test_a_roll_bound_on_the_absolute_state_holds_in_closed_loop(model, climb, name, kwargs):
    free = simulate(make(name, model, climb, warm_start="hover", **kwargs), climb)
    ctrl = make(name, model, climb, warm_start="hover", **kwargs)
    group = ctrl.add_constraint("roll", roll_bound)
    assert ctrl.constraints["roll"] == group and all(c.label == "roll" for c in group)
    bounded = simulate(ctrl, climb)
    assert bounded.fallback_count == 0, bounded.fallback_reasons
    free_max, bounded_max = np.abs(free.x[:, ROLL]).max(), np.abs(bounded.x[:, ROLL]).max()
    print(f"{name} {kwargs}: max |roll| {free_max:.4f} rad free, {bounded_max:.4f} rad bounded")
    assert free_max > 1.1 * BOUND  # the bound matters
    # The bound holds on the prediction; the true roll is the prediction's plus the gust's effect.
    assert bounded_max <= BOUND * (1 + 1e-2)
    assert any("roll" in a for a in bounded.active)
    assert ctrl.dual("roll") is not None


def test_bounding_the_measured_stage_is_infeasible_and_softening_absorbs_it(model, climb):
    x_ref, u_ref = climb.reference(climb.Ts * np.arange(4))
    x = np.zeros(12)
    x[ROLL] = 2 * BOUND  # the measured roll is already beyond the bound
    hard = cm.PlainNMPC(model, climb.Q, climb.R, warm_start="hover")
    hard.add_constraint("roll", lambda p: cp.abs(p.x[:, ROLL]) <= BOUND)  # stage 0 included
    res = hard.solve(x, x_ref, u_ref[:3], np.zeros((3, 3)))
    assert res.fallback and res.status == cp.INFEASIBLE
    soft = cm.PlainNMPC(model, climb.Q, climb.R, warm_start="hover")
    soft.add_constraint("roll", lambda p: cp.abs(p.x[:, ROLL]) <= BOUND, soft=1e3)
    res = soft.solve(x, x_ref, u_ref[:3], np.zeros((3, 3)))
    assert not res.fallback and res.status == cp.OPTIMAL
    assert np.abs(res.x[1:, ROLL]).max() < np.abs(x[ROLL])  # the slack is used only where it must be


def test_a_soft_bound_that_can_hold_gives_the_hard_solution(model, climb):
    x_ref, u_ref = climb.reference(climb.Ts * (120 + np.arange(4)))
    x = np.zeros(12)
    x[[1, 2, 3]] = [0.2, 0.6, 0.3]
    step = (x, x_ref, u_ref[:3], np.tile([0.3, 0.1, -0.2], (3, 1)))
    hard, soft = (cm.PlainNMPC(model, climb.Q, climb.R, warm_start="hover") for _ in range(2))
    hard.add_constraint("roll", roll_bound)
    soft.add_constraint("roll", roll_bound, soft=1e4)  # exact penalty: weight above the multiplier
    a, b = hard.solve(*step), soft.solve(*step)
    np.testing.assert_allclose(a.u, b.u, atol=1e-5)
    assert a.J == pytest.approx(b.J, rel=1e-6)


def test_a_cone_constraint_of_your_own_is_screened_like_15(model, climb):
    ctrl = make("plain", model, climb, warm_start="hover")
    assert ctrl.solver == "DAQP" and ctrl.qp_solver is None  # a QP so far
    ctrl.add_constraint("speed", lambda p: cp.norm(p.x[1:, 3:5], axis=1) <= 0.25)  # body speed (u, v) per stage
    assert ctrl.solver == "CLARABEL" and ctrl.qp_solver == "DAQP"  # "auto" now picks a cone solver and screens
    calm = climb_forward_land(0, wind_amplitude=0.0)  # without gusts the prediction is the flight
    res = simulate(ctrl, calm)
    assert res.fallback_count == 0, res.fallback_reasons
    free = simulate(make("plain", model, calm, warm_start="hover"), calm)
    speeds = [np.linalg.norm(r.x[:, 3:5], axis=1).max() for r in (free, res)]
    print(f"max body speed {speeds[0]:.3f} m/s free, {speeds[1]:.3f} m/s bounded")
    assert speeds[0] > 0.26 and speeds[1] <= 0.25 * (1 + 1e-2)
    assert any("speed" in a for a in res.active)


def test_what_cannot_work_is_refused_before_any_solve(model, climb):
    ctrl = cm.PlainNMPC(model, climb.Q, climb.R)
    with pytest.raises(ConstraintError, match="cvxpy constraint"):
        ctrl.add_constraint("bad", lambda p: p.x[1, ROLL])
    with pytest.raises(ConstraintError, match="not DCP"):
        ctrl.add_constraint("bad", lambda p: cp.abs(p.x[1, ROLL]) >= 0.1)
    with pytest.raises(ConstraintError, match="not DPP"):
        ctrl.add_constraint("bad", lambda p: p.x_lin[1, ROLL] * p.x_ref[1, ROLL] * p.dx[1, ROLL] <= 1)
    with pytest.raises(ConstraintError, match="callable"):
        ctrl.add_constraint("bad", "phi <= 0.1")
    with pytest.raises(InvalidInputError, match="taken"):
        ctrl.add_constraint("U", roll_bound)
    with pytest.raises(InvalidInputError, match="soft"):
        ctrl.add_constraint("roll", roll_bound, soft=-1)
    with pytest.raises(ConstraintError, match="only inequalities"):
        ctrl.add_constraint("roll", lambda p: p.x[1, ROLL] == 0, soft=1.0)
    assert list(ctrl.constraints) == ["(14) initial state", "(14) LTV model (9)", "U"]  # nothing half-added
    qp_only = cm.PlainNMPC(model, climb.Q, climb.R, solver="DAQP")
    with pytest.raises(SolverNotSupportedError, match="second-order cone"):
        qp_only.add_constraint("speed", lambda p: cp.norm(p.x[1:, 3:6]) <= 1.0)
    assert "speed" not in qp_only.constraints


def test_the_problem_is_fixed_once_it_has_solved(model, climb):
    ctrl = cm.PlainNMPC(model, climb.Q, climb.R)
    simulate(ctrl, climb, n_steps=2)
    with pytest.raises(ProblemCompiledError, match="before the first solve"):
        ctrl.add_constraint("roll", roll_bound)
    with pytest.raises(TypeError, match="add_constraint"):
        ctrl.constraints["roll"] = (cp.abs(ctrl.prediction.x[1, ROLL]) <= 0.1,)
    with pytest.raises(ProblemCompiledError):
        ctrl.problem = cp.Problem(cp.Minimize(0))


def test_describe_prints_each_group_with_its_equation(model, climb):
    ctrl = make("iterated", model, climb)
    ctrl.add_constraint("roll", roll_bound, soft=10.0)
    text = ctrl.describe()
    for label in ("(12) cost", "(14) LTV model (9)", "U", "(15)", "(21)", "roll"):
        assert f"[{label}]" in text
    assert "the same set, exactly" in text and "softened" in text and "sqrt_J0" not in text.split("symbols:")[0]
    md = ctrl._repr_markdown_()
    assert r"\mathcal J(k) \le \mathcal J_0(k)" in md and "| `(21)` |" in md


def test_describe_names_only_the_symbols_its_equations_use(model, climb):
    """The plain problem's equations use no weight factor and no tube; the tube problem's use both; offsets and
    L_P_e_N, which no printed equation writes, are listed for neither."""
    def symbols(ctrl):
        listed = ctrl.describe().split("symbols:")[1].splitlines()
        return [line.strip().split(":")[0] for line in listed if line.strip()]

    plain, tube = make("plain", model, climb), make("tube", model, climb)
    assert symbols(plain) == ["dx, du", "x_lin, u_lin", "x_ref, u_ref", "A, B_u", "c"]
    assert {"L_Q, L_R, L_P", "sqrt_J0", "tube_weight", "sqrt_J0_delta"} <= set(symbols(tube))
    assert not {"e_x, e_u", "L_P_e_N"} & set(symbols(tube))
    assert "tube_weight" not in symbols(make("contractive", model, climb))
    assert "`sqrt_J0_delta`" in tube._repr_markdown_() and "`tube_weight`" not in plain._repr_markdown_()
