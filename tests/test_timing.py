"""Claims about contractive_mpc.timing.lockstep: the loop of simulate, side by side, with honest counts."""

from __future__ import annotations

import numpy as np
import pytest

import contractive_mpc as cm
from contractive_mpc.errors import InvalidInputError
from contractive_mpc.scenarios import climb_forward_land
from contractive_mpc.simulation import simulate
from contractive_mpc.timing import lockstep


@pytest.fixture(scope="module")
def setting():
    scenario = climb_forward_land(seed=0)
    return scenario, cm.DiscreteModel(cm.Quadcopter())


def test_bad_input_names_the_argument(setting):
    scenario, model = setting
    with pytest.raises(InvalidInputError, match="controllers"):
        lockstep({}, scenario, 3)
    with pytest.raises(InvalidInputError, match="n_steps"):
        lockstep({"plain": cm.PlainNMPC(model, scenario.Q, scenario.R, horizon=3)}, scenario, 0)


def test_lockstep_flies_simulate_s_loop_and_counts_what_a_step_computes(setting):
    scenario, model = setting
    K = 6
    plain = cm.PlainNMPC(model, scenario.Q, scenario.R, horizon=4)
    iterated = cm.IteratedRobustNMPC(model, scenario.Q, scenario.R, horizon=3, wind_bound=scenario.wind_bound)
    log = lockstep({"plain": plain, "iterated": iterated}, scenario, K)
    assert "rollout_jacobians" not in vars(model)   # the counting wrapper is gone afterwards
    p, it = log["plain"], log["iterated"]
    # plain NMPC (14): one rollout of N stages and one QP per step
    assert np.all(p["linearizations"] == 1) and np.all(p["stages"] == 4) and np.all(p["qp"] == 1)
    # Algorithm 2 on the fast route: one rollout per pass (the reported tube of decision 9 comes from the
    # compiled tube function, not from another rollout), each pass by one route
    assert np.all(it["linearizations"] == it["iterations"]) and np.all(it["stages"] == 3 * it["linearizations"])
    assert np.all(it["qp"] + it["sqp"] + it["socp"] == it["iterations"])
    assert all(v.shape == (K,) for v in (p["cpu"], it["cpu"])) and np.all(p["cpu"] >= 0)
    # The same closed loop as simulate's (the same reference times, footnote 1's wind estimate).
    sim = simulate(cm.PlainNMPC(model, scenario.Q, scenario.R, horizon=4), scenario, n_steps=K)
    np.testing.assert_allclose(p["position_error"], sim.position_error, atol=1e-9)


def test_lockstep_compiles_the_fast_route_before_the_clock(setting, monkeypatch):
    """A background compile of the route's functions would be timed: lockstep compiles them first (decision 17)."""
    from contractive_mpc.algorithms.fast import FastRoute

    scenario, model = setting
    compiled = []
    original = FastRoute.compile
    monkeypatch.setattr(FastRoute, "compile", lambda self: compiled.append(self.ctrl) or original(self))
    plain = cm.PlainNMPC(model, scenario.Q, scenario.R, horizon=3)
    lockstep({"plain": plain}, scenario, 2)
    assert compiled == [plain]


def test_compiling_the_route_keeps_the_virtual_machine_where_asked(setting, monkeypatch):
    scenario, _ = setting
    vm_only = cm.PlainNMPC(cm.DiscreteModel(cm.Quadcopter(), compiled=False), scenario.Q, scenario.R, horizon=3)
    assert set(vm_only.fast_route().compile().values()) == {"vm"}   # compiled=False: the VM, as asked
    monkeypatch.setenv("CONTRACTIVE_MPC_COMPILE", "0")
    off = cm.PlainNMPC(cm.DiscreteModel(cm.Quadcopter()), scenario.Q, scenario.R, horizon=2)
    assert set(off.fast_route().compile().values()) == {"vm"}   # compiling off ("auto"): no compile
