"""Table-driven claim: every public function and command of the README refuses bad input with a typed error.

The rule (contractive_mpc.validation, docs/design.md "Argument checking"): a bad argument raises a
ContractiveMPCError (InvalidInputError for bad input, a ValueError) whose message starts with, or names, the
argument and says what was expected; nothing is coerced silently (a str for a number, a float for an int, a
bool for a number, a complex number, a seed a log cannot store). A command line with a bad option exits
with status 2 and a message naming the option, never a traceback.

Rows whose fix belongs to code outside this worktree's files are marked ``xfail(strict=True)`` with the owner:
they document the expected behaviour and turn into failures the moment the fix lands, so the mark is removed.
"""

from __future__ import annotations

import io
import re
import subprocess
import sys
import textwrap
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import replace
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from contractive_mpc import (
    ContractiveNMPC,
    DiscreteModel,
    IteratedRobustNMPC,
    PlainNMPC,
    Quadcopter,
    QuadcopterParameters,
    RemainderBound,
    TubeRobustNMPC,
    iterate,
    linearize,
    linearize_rollout,
    terminal_weight,
    trajectory_cost,
)
from contractive_mpc import compare as cmp
from contractive_mpc.__main__ import main
from contractive_mpc.baselines import CannonTubeNMPC, IpoptNMPC, maneuver_remainder_bound
from contractive_mpc.errors import (
    ContractiveMPCError,
    InvalidInputError,
    NonFinitePredictionError,
    ProblemTooLargeError,
    SchedulerUnreachableError,
    SolverNotSupportedError,
)
from contractive_mpc.models import Pendulum, PendulumParameters
from contractive_mpc.scenarios import climb_forward_land, colored_wind, spiral_descent
from contractive_mpc.simulation import SimulationResult, simulate

NAN, INF = float("nan"), float("inf")


# ------------------------------------------------------------------------------ shared objects
@cache
def dm() -> DiscreteModel:
    return DiscreteModel(Quadcopter())


@cache
def sc():
    return climb_forward_land(0)


@cache
def plain() -> PlainNMPC:
    return PlainNMPC(dm(), sc().Q, sc().R)


@cache
def iterated() -> IteratedRobustNMPC:
    return IteratedRobustNMPC(dm(), sc().Q, sc().R)


@cache
def run() -> SimulationResult:
    return simulate(plain(), sc(), n_steps=3)


def step_args(N=3):
    """A valid (x, x_ref, u_ref, d) for a controller of horizon N."""
    x_ref, u_ref = sc().reference(0.1 * np.arange(N + 1))
    return np.zeros(12), x_ref, u_ref[:N], np.zeros((N, 3))


def solve_with(ctrl, **override):
    x, x_ref, u_ref, d = step_args(ctrl.horizon)
    args = {"x": x, "x_ref": x_ref, "u_ref": u_ref, "d": d, **override}
    return ctrl.solve(args["x"], args["x_ref"], args["u_ref"], args["d"])


def hover():
    return np.zeros(12), Quadcopter().equilibrium_input(), np.zeros(3)


def with_entry(value, index, entry):
    out = np.array(value, dtype=object)
    out[index] = entry
    return out


def fast_state():
    x = np.zeros(12)
    x[3] = 1000.0  # 1000 m/s forward
    return x


class ScenarioWithHugeSeed:
    """A stand-in scenario whose seed a log cannot store (int64)."""

    def __init__(self):
        base = sc()
        self.Ts, self.x0, self.wind, self.n_steps, self.name = base.Ts, base.x0, base.wind, base.n_steps, "huge"
        self.reference, self.seed = base.reference, 2**70


def compare_small(**kwargs):
    """compare() with cheap defaults; the bad argument overrides one of them."""
    args = {"algorithms": ["plain"], "seeds": [0], "n_steps": 3, **kwargs}
    return cmp.compare(args.pop("algorithms"), **args)


def sweep_small(**kwargs):
    args = {"algorithms": ["plain"], "wind_amplitudes": [1.0], "seeds": [0], **kwargs}
    return cmp.robustness_sweep(args.pop("algorithms"), args.pop("wind_amplitudes"), args.pop("seeds"), **args)


def tmp_file() -> Path:
    import tempfile

    folder = Path(tempfile.mkdtemp(prefix="bad-inputs-"))
    (folder / "FILE").write_text("not a folder")
    return folder / "FILE"


def not_an_npz() -> Path:
    path = tmp_file().with_name("log.npz")
    path.write_text("this is not a zip archive")
    return path


def row(i: int):
    return {"algorithm": "plain", "N": 3, "scenario": "s", "wind_N": 1.0, "seed": i, "rms_error_m": 0.1,
            "max_error_m": 0.1, "landing_error_m": 0.1, "success": None, "solves_per_step": 1.0,
            "contractive_active": 0, "fallbacks": 0, "lost": False, "step_times_ms": np.ones(3)}


# ------------------------------------------------------------------------------ the table
# (id, call, expected error type, regex the message must match: it names the argument)
E = InvalidInputError
CASES = [
    # --- models
    ("Quadcopter(input_range='ab')", lambda: Quadcopter(input_range="ab"), E, r"^input_range: expected a pair"),
    ("Quadcopter(input_range=(0,))", lambda: Quadcopter(input_range=(0.0,)), E, r"^input_range: expected a pair"),
    ("Quadcopter(input_range=('0', 1.6))", lambda: Quadcopter(input_range=("0", 1.6)), E, r"^input_range\[0\]"),
    ("Quadcopter(input_range=(0, nan))", lambda: Quadcopter(input_range=(0, NAN)), E, r"^input_range\[1\]"),
    ("Quadcopter(input_range=(0.5, 0.9))", lambda: Quadcopter(input_range=(0.5, 0.9)), E, r"^input_range: .*hover"),
    ("Quadcopter(params=3)", lambda: Quadcopter(params=3), E, r"^params: expected QuadcopterParameters"),
    ("QuadcopterParameters(m=-1)", lambda: QuadcopterParameters(m=-1), E, r"^m: expected a positive"),
    ("QuadcopterParameters(m='1')", lambda: QuadcopterParameters(m="1"), E, r"^m: expected a positive"),
    ("QuadcopterParameters(b=0)", lambda: QuadcopterParameters(b=0.0), E, r"^b: expected a positive"),
    ("QuadcopterParameters(Ix=nan)", lambda: QuadcopterParameters(Ix=NAN), E, r"^Ix: expected a positive"),
    ("QuadcopterParameters(g=True)", lambda: QuadcopterParameters(g=True), E, r"^g: expected"),
    ("QuadcopterParameters(mu=-1e-5)", lambda: QuadcopterParameters(mu=-1e-5), E, r"^mu: expected a finite number"),
    ("replace(QuadcopterParameters(), m=0)", lambda: replace(QuadcopterParameters(), m=0), E, r"^m: "),
    ("Pendulum(params='x')", lambda: Pendulum(params="x"), E, r"^params: expected PendulumParameters"),
    ("PendulumParameters(length=-1)", lambda: PendulumParameters(length=-1), E, r"^length: expected a positive"),
    ("equilibrium_near(NaN state)", lambda: Quadcopter().equilibrium_near(np.full(12, NAN)), NonFinitePredictionError,
     r"^x: the state is not finite"),
    ("equilibrium_near(inf yaw)", lambda: Quadcopter().equilibrium_near(with_entry(np.zeros(12), 8, INF)
                                                                          .astype(float)),
     NonFinitePredictionError, r"^x: the state is not finite"),
    ("equilibrium_near('abc')", lambda: Quadcopter().equilibrium_near("abc"), E, r"^x: expected a numeric array"),
    ("equilibrium_near(shape (3,))", lambda: Quadcopter().equilibrium_near(np.zeros(3)), E, r"^x: expected shape"),
    ("Pendulum.equilibrium_near(NaN)", lambda: Pendulum().equilibrium_near([NAN, 0.0]), NonFinitePredictionError,
     r"^x: "),
    ("Quadcopter.f(complex x)", lambda: Quadcopter().f(np.zeros(12) + 1j, *hover()[1:]), E,
     r"^x: expected a numeric array of real numbers, got a complex array"),
    ("Quadcopter.f(bool u)", lambda: Quadcopter().f(np.zeros(12), np.ones(4, dtype=bool)), E, r"^u: .*bool array"),
    # --- discretization (another engineer)
    ("DiscreteModel('quad')", lambda: DiscreteModel("quad"), E, r"^model: expected a contractive_mpc Model"),
    ("DiscreteModel(Ts='0.1')", lambda: DiscreteModel(Quadcopter(), Ts="0.1"), E, r"^Ts: expected a positive"),
    ("DiscreteModel(Ts=True)", lambda: DiscreteModel(Quadcopter(), Ts=True), E, r"^Ts: expected a positive"),
    ("DiscreteModel(Ts=0)", lambda: DiscreteModel(Quadcopter(), Ts=0), E, r"^Ts: expected a positive"),
    ("DiscreteModel(substeps=2.0)", lambda: DiscreteModel(Quadcopter(), substeps=2.0), E, r"^substeps: expected"),
    ("step(x='abc')", lambda: dm().step("abc", hover()[1]), E, r"^x: expected a numeric array"),
    ("step(x complex)", lambda: dm().step(np.zeros(12) + 0j, hover()[1]), E, r"^x: .*complex"),
    ("step(x object array)", lambda: dm().step(with_entry(np.zeros(12), 0, "1"), hover()[1]), E, r"^x: .*object"),
    ("step(x with 2**70)", lambda: dm().step([2**70] + [0] * 11, hover()[1]), E, r"^x: .*object"),
    ("step(u NaN)", lambda: dm().step(np.zeros(12), np.full(4, NAN)), E, r"^u: contains NaN"),
    ("step(d shape)", lambda: dm().step(np.zeros(12), hover()[1], np.zeros(2)), E, r"^d: expected shape \(3,\)"),
    ("rollout(u (nu,))", lambda: dm().rollout(np.zeros(12), hover()[1]), E, r"^u: expected shape \(any, 4\)"),
    ("rollout(x0 ragged)", lambda: dm().rollout([[0.0], [0.0, 1.0]], np.tile(hover()[1], (3, 1))), E, r"^x0: "),
    ("jacobians(x str)", lambda: dm().jacobians("x", hover()[1], hover()[2]), E, r"^x: "),
    # --- linearization (another engineer)
    ("linearize_rollout('m')", lambda: linearize_rollout("m", np.zeros(12), np.tile(hover()[1], (3, 1))), E,
     r"^model: expected a DiscreteModel"),
    ("linearize('m')", lambda: linearize("m", np.zeros((4, 12)), np.tile(hover()[1], (3, 1))), E, r"^model: "),
    ("linearize_rollout(u str)", lambda: linearize_rollout(dm(), np.zeros(12), "u"), E, r"^u: "),
    ("RemainderBound.from_envelope(lower str)", lambda: RemainderBound.from_envelope(dm(), "lo", np.ones(19)), E,
     r"^lower: "),
    ("RemainderBound.from_envelope(n_vertices=2.5)",
     lambda: RemainderBound.from_envelope(dm(), -np.ones(19), np.ones(19), n_vertices=2.5), E, r"^n_vertices: "),
    ("RemainderBound.from_envelope(seed=-1)",
     lambda: RemainderBound.from_envelope(dm(), -np.ones(19), np.ones(19), seed=-1), E, r"^seed: "),
    # --- cost
    ("terminal_weight(A='A')", lambda: terminal_weight("A", np.zeros((12, 4)), sc().Q, sc().R), E, r"^A: "),
    ("terminal_weight(method='x')", lambda: terminal_weight(np.eye(12), np.zeros((12, 4)), sc().Q, sc().R, "x"), E,
     r"^method: "),
    ("terminal_weight(regularization='1')",
     lambda: terminal_weight(np.eye(12), np.zeros((12, 4)), sc().Q, sc().R, regularization="1"), E,
     r"^regularization: "),
    ("trajectory_cost(Q='Q')", lambda: trajectory_cost(np.zeros((4, 12)), np.zeros((3, 4)), np.zeros((4, 12)),
                                                       np.zeros((3, 4)), "Q", sc().R, np.eye(12)), E, r"^Q: "),
    # --- scenarios
    ("climb_forward_land(seed=-1)", lambda: climb_forward_land(-1), E, r"^seed: expected an integer in \[0, 2\*\*63\)"),
    ("climb_forward_land(seed=1.5)", lambda: climb_forward_land(1.5), E, r"^seed: "),
    ("climb_forward_land(seed='0')", lambda: climb_forward_land("0"), E, r"^seed: "),
    ("climb_forward_land(seed=True)", lambda: climb_forward_land(True), E, r"^seed: "),
    ("climb_forward_land(seed=2**70)", lambda: climb_forward_land(2**70), E, r"^seed: .*int64"),
    ("climb_forward_land(wind_amplitude=-0.5)", lambda: climb_forward_land(wind_amplitude=-0.5), E,
     r"^wind_amplitude: "),
    ("climb_forward_land(wind_amplitude='1')", lambda: climb_forward_land(wind_amplitude="1"), E,
     r"^wind_amplitude: "),
    ("climb_forward_land(wind_amplitude=nan)", lambda: climb_forward_land(wind_amplitude=NAN), E, r"^wind_amplitude: "),
    ("climb_forward_land(Ts='0.1')", lambda: climb_forward_land(Ts="0.1"), E, r"^Ts: expected a positive"),
    ("climb_forward_land(duration=0.15)", lambda: climb_forward_land(duration=0.15), E, r"^duration: .*multiple"),
    ("spiral_descent(seed=None)", lambda: spiral_descent(None), E, r"^seed: "),
    ("spiral_descent(wind_amplitude=1j)", lambda: spiral_descent(wind_amplitude=1j), E, r"^wind_amplitude: "),
    ("colored_wind(n_steps=2.7)", lambda: colored_wind(2.7, 0.1, seed=0), E, r"^n_steps: expected an integer"),
    ("colored_wind(Ts=-1)", lambda: colored_wind(10, -1, seed=0), E, r"^Ts: "),
    ("colored_wind(seed='a')", lambda: colored_wind(10, 0.1, seed="a"), E, r"^seed: "),
    ("colored_wind(amplitude=inf)", lambda: colored_wind(10, 0.1, seed=0, amplitude=INF), E, r"^amplitude: "),
    ("colored_wind(correlation_time=0)", lambda: colored_wind(10, 0.1, seed=0, correlation_time=0), E,
     r"^correlation_time: "),
    ("colored_wind(n_channels=0)", lambda: colored_wind(10, 0.1, seed=0, n_channels=0), E, r"^n_channels: "),
    ("scenario.reference('abc')", lambda: sc().reference("abc"), E, r"^t: expected a numeric array"),
    ("scenario.reference([[1.0]])", lambda: sc().reference([[1.0]]), E, r"^t: expected shape"),
    ("scenario.reference([nan])", lambda: sc().reference([NAN]), E, r"^t: contains NaN"),
    ("scenario.reference(1+2j)", lambda: sc().reference(1 + 2j), E, r"^t: .*complex"),
    ("scenario.reference(True)", lambda: sc().reference(True), E, r"^t: .*bool"),
    # --- the algorithms (lead)
    ("PlainNMPC(model='quad')", lambda: PlainNMPC("quad", sc().Q, sc().R), E, r"^model: expected a DiscreteModel"),
    ("PlainNMPC(Q shape)", lambda: PlainNMPC(dm(), np.eye(3), sc().R), E, r"^Q: expected shape"),
    ("PlainNMPC(R='abc')", lambda: PlainNMPC(dm(), sc().Q, "abc"), E, r"^R: "),
    ("PlainNMPC(R indefinite)", lambda: PlainNMPC(dm(), sc().Q, -np.eye(4)), E, r"^R: expected a positive definite"),
    ("PlainNMPC(horizon=2.7)", lambda: PlainNMPC(dm(), sc().Q, sc().R, horizon=2.7), E, r"^horizon: expected an int"),
    ("PlainNMPC(horizon=True)", lambda: PlainNMPC(dm(), sc().Q, sc().R, horizon=True), E, r"^horizon: "),
    ("PlainNMPC(horizon='3')", lambda: PlainNMPC(dm(), sc().Q, sc().R, horizon="3"), E, r"^horizon: "),
    ("PlainNMPC(horizon=0)", lambda: PlainNMPC(dm(), sc().Q, sc().R, horizon=0), E, r"^horizon: "),
    ("PlainNMPC(solver='NOPE')", lambda: PlainNMPC(dm(), sc().Q, sc().R, solver="NOPE"), SolverNotSupportedError,
     r"^solver: "),
    ("PlainNMPC(solver=3)", lambda: PlainNMPC(dm(), sc().Q, sc().R, solver=3), E, r"^solver: "),
    ("ContractiveNMPC(solver='OSQP')", lambda: ContractiveNMPC(dm(), sc().Q, sc().R, solver="OSQP"),
     SolverNotSupportedError, r"^solver: OSQP cannot take the problem \(a second-order cone program\)"),
    ("PlainNMPC(backend='fast')", lambda: PlainNMPC(dm(), sc().Q, sc().R, backend="fast"), E, r"^backend: "),
    ("PlainNMPC(backend='direct', solver='SCS')",
     lambda: PlainNMPC(dm(), sc().Q, sc().R, solver="SCS", backend="direct"), SolverNotSupportedError, r"^backend: "),
    ("PlainNMPC(terminal='abc')", lambda: PlainNMPC(dm(), sc().Q, sc().R, terminal="abc"), E, r"^terminal: "),
    ("PlainNMPC(terminal=eye(11))", lambda: PlainNMPC(dm(), sc().Q, sc().R, terminal=np.eye(11)), E,
     r"^terminal: expected shape"),
    pytest.param("PlainNMPC(solver_options='abc')",
                 lambda: PlainNMPC(dm(), sc().Q, sc().R, solver_options="abc"), E, r"^solver_options: ",
                 id="PlainNMPC(solver_options='abc')"),
    pytest.param("PlainNMPC(solver='SCS', solver_options={'max_iter': 5})",
                 lambda: PlainNMPC(dm(), sc().Q, sc().R, solver="SCS", backend="cvxpy",
                                   solver_options={"max_iter": 5}), E, r"^solver_options: .*max_iter",
                 id="PlainNMPC(solver='SCS', solver_options={'max_iter': 5})"),
    ("TubeRobustNMPC(wind_bound='1')", lambda: TubeRobustNMPC(dm(), sc().Q, sc().R, wind_bound="1"), E,
     r"^wind_bound: "),
    ("TubeRobustNMPC(wind_bound=-1)", lambda: TubeRobustNMPC(dm(), sc().Q, sc().R, wind_bound=-1), E,
     r"^wind_bound: "),
    pytest.param("TubeRobustNMPC(remainder='abc')", lambda: TubeRobustNMPC(dm(), sc().Q, sc().R, remainder="abc"), E,
                 r"^remainder: expected a RemainderBound", id="TubeRobustNMPC(remainder='abc')"),
    ("IteratedRobustNMPC(max_iterations=2.5)",
     lambda: IteratedRobustNMPC(dm(), sc().Q, sc().R, max_iterations=2.5), E, r"^max_iterations: "),
    ("IteratedRobustNMPC(tolerance='0.1')", lambda: IteratedRobustNMPC(dm(), sc().Q, sc().R, tolerance="0.1"), E,
     r"^tolerance: "),
    pytest.param("iterate(u_init='abc')", lambda: iterate(plain(), *step_args(), u_init="abc"), E, r"^u_init: ",
                 id="iterate(u_init='abc')"),
    pytest.param("iterate(u_init shape)", lambda: iterate(plain(), *step_args(), u_init=np.zeros((2, 4))), E,
                 r"^u_init: expected shape \(3, 4\)", id="iterate(u_init shape)"),
    ("iterate(max_iterations=0)", lambda: iterate(plain(), *step_args(), max_iterations=0), E, r"^max_iterations: "),
    ("solve(x='abc')", lambda: solve_with(plain(), x="abc"), E, r"^x: expected a numeric array"),
    ("solve(x complex)", lambda: solve_with(plain(), x=np.zeros(12) + 1j), E, r"^x: .*complex"),
    ("solve(x shape)", lambda: solve_with(plain(), x=np.zeros(3)), E, r"^x: expected shape \(12,\)"),
    ("solve(x_ref shape)", lambda: solve_with(plain(), x_ref=np.zeros((3, 12))), E, r"^x_ref: expected shape"),
    ("solve(d NaN)", lambda: solve_with(plain(), d=np.full((3, 3), NAN)), E, r"^d: contains NaN"),
    ("iterated.solve(u_ref str)", lambda: solve_with(iterated(), u_ref="u"), E, r"^u_ref: "),
    ("dual('nope')", lambda: plain().dual("nope"), KeyError, r"label: expected one of"),
    # --- the baselines
    ("IpoptNMPC(model='m')", lambda: IpoptNMPC("m", sc().Q, sc().R), E, r"^model: expected a DiscreteModel"),
    ("IpoptNMPC(ipopt_options='abc')", lambda: IpoptNMPC(dm(), sc().Q, sc().R, ipopt_options="abc"), E,
     r"^ipopt_options: expected a dict"),
    ("IpoptNMPC(ipopt_options={'bogus': 1})", lambda: IpoptNMPC(dm(), sc().Q, sc().R, ipopt_options={"bogus": 1}), E,
     r"^ipopt_options: casadi.nlpsol refused them: Unknown option: bogus"),
    ("IpoptNMPC(horizon=0)", lambda: IpoptNMPC(dm(), sc().Q, sc().R, horizon=0), E, r"^horizon: "),
    ("IpoptNMPC(terminal='abc')", lambda: IpoptNMPC(dm(), sc().Q, sc().R, terminal="abc"), E, r"^terminal: "),
    ("IpoptNMPC(warm_start_multipliers='no')",
     lambda: IpoptNMPC(dm(), sc().Q, sc().R, warm_start_multipliers="no"), E, r"^warm_start_multipliers: "),
    ("CannonTubeNMPC(feedback='x')", lambda: CannonTubeNMPC(dm(), sc().Q, sc().R, feedback="x"), E, r"^feedback: "),
    ("CannonTubeNMPC(enforce_envelope='yes')",
     lambda: CannonTubeNMPC(dm(), sc().Q, sc().R, enforce_envelope="yes"), E, r"^enforce_envelope: "),
    ("CannonTubeNMPC(remainder='x')", lambda: CannonTubeNMPC(dm(), sc().Q, sc().R, remainder="x"), E,
     r"^remainder: expected a RemainderBound"),
    ("CannonTubeNMPC(tube_weight=-1)", lambda: CannonTubeNMPC(dm(), sc().Q, sc().R, tube_weight=-1), E,
     r"^tube_weight: "),
    ("CannonTubeNMPC(wind_bound='1')", lambda: CannonTubeNMPC(dm(), sc().Q, sc().R, wind_bound="1"), E,
     r"^wind_bound: "),
    ("maneuver_remainder_bound(wind_bound='1')", lambda: maneuver_remainder_bound(dm(), "1"), E, r"^wind_bound: "),
    ("maneuver_remainder_bound(rotor_band=[1.2, 0.8])",
     lambda: maneuver_remainder_bound(dm(), 1.0, rotor_band=[1.2, 0.8]), E, r"^rotor_band: expected lower < upper"),
    ("maneuver_remainder_bound(model=pendulum)", lambda: maneuver_remainder_bound(DiscreteModel(Pendulum()), 1.0), E,
     r"^model: expected the quadcopter"),
    # --- simulate and its log
    ("simulate(ctrl, 'x')", lambda: simulate(plain(), "x"), E, r"^scenario: expected a Scenario"),
    ("simulate(ctrl, None)", lambda: simulate(plain(), None), E, r"^scenario: expected a Scenario"),
    ("simulate('ctrl', scenario)", lambda: simulate("ctrl", sc()), E, r"^controller: expected a Controller"),
    ("simulate(n_steps=2.5)", lambda: simulate(plain(), sc(), n_steps=2.5), E, r"^n_steps: expected an integer"),
    ("simulate(n_steps=0)", lambda: simulate(plain(), sc(), n_steps=0), E, r"^n_steps: "),
    ("simulate(n_steps=10**6)", lambda: simulate(plain(), sc(), n_steps=10**6), E, r"^n_steps: the scenario has 400"),
    ("simulate(wind_estimate='perfecto')", lambda: simulate(plain(), sc(), wind_estimate="perfecto"), E,
     r"^wind_estimate: "),
    ("simulate(progress='yes')", lambda: simulate(plain(), sc(), progress="yes"), E, r"^progress: expected True"),
    ("simulate(raise_errors=1)", lambda: simulate(plain(), sc(), raise_errors=1), E, r"^raise_errors: "),
    ("simulate(plant='p')", lambda: simulate(plain(), sc(), plant="p"), E, r"^plant: expected a DiscreteModel"),
    ("simulate(seed 2**70)", lambda: simulate(plain(), ScenarioWithHugeSeed(), n_steps=1), E,
     r"^scenario.seed: .*int64"),
    ("SimulationResult.save(3)", lambda: run().save(3), E, r"^path: expected a file name"),
    ("SimulationResult.save(under a file)", lambda: run().save(tmp_file() / "log.npz"), E, r"^path: cannot write"),
    ("SimulationResult.load(not an npz)", lambda: SimulationResult.load(not_an_npz()), E,
     r"^path: .* is not a SimulationResult file"),
    ("SimulationResult.load(None)", lambda: SimulationResult.load(None), E, r"^path: expected a file name"),
    # --- compare
    ("compare(algorithms='plain')", lambda: compare_small(algorithms="plain"), E, r"^algorithms: expected a list"),
    ("compare(algorithms=['nope'])", lambda: compare_small(algorithms=["nope"]), E,
     r"^algorithms\[0\]: unknown algorithm 'nope'"),
    ("compare(algorithms=[3])", lambda: compare_small(algorithms=[3]), E, r"^algorithms\[0\]: expected a name"),
    ("compare(algorithms=[])", lambda: compare_small(algorithms=[]), E, r"^algorithms: expected at least one"),
    ("compare(algorithms=['plain', 'plain'])", lambda: compare_small(algorithms=["plain", "plain"]), E,
     r"^algorithms: labels must be unique"),
    ("compare(algorithms={'': 'plain'})", lambda: compare_small(algorithms={"": "plain"}), E,
     r"^algorithms: expected non-empty string labels"),
    ("compare(horizons=['a'])", lambda: compare_small(horizons=["a"]), E, r"^horizons\[0\]: expected an integer"),
    ("compare(horizons=[2.7])", lambda: compare_small(horizons=[2.7]), E, r"^horizons\[0\]: expected an integer"),
    ("compare(horizons=[0])", lambda: compare_small(horizons=[0]), E, r"^horizons\[0\]: expected an integer >= 1"),
    ("compare(horizons=3)", lambda: compare_small(horizons=3), E, r"^horizons: expected a list"),
    ("compare(horizons=[])", lambda: compare_small(horizons=[]), E, r"^horizons: expected at least one"),
    ("compare(scenarios=['x'])", lambda: compare_small(scenarios=["x"]), E, r"^scenarios: unknown \['x'\]"),
    ("compare(scenarios='climb_forward_land')", lambda: compare_small(scenarios="climb_forward_land"), E,
     r"^scenarios: expected a list"),
    ("compare(seeds=[-1])", lambda: compare_small(seeds=[-1]), E, r"^seeds\[0\]: "),
    ("compare(seeds=[1.9])", lambda: compare_small(seeds=[1.9]), E, r"^seeds\[0\]: expected an integer"),
    ("compare(seeds=['1'])", lambda: compare_small(seeds=["1"]), E, r"^seeds\[0\]: "),
    ("compare(seeds=[2**70])", lambda: compare_small(seeds=[2**70]), E, r"^seeds\[0\]: .*int64"),
    ("compare(seeds=[True])", lambda: compare_small(seeds=[True]), E, r"^seeds\[0\]: "),
    ("compare(wind_amplitudes=[0])", lambda: compare_small(wind_amplitudes=[0]), E, r"^wind_amplitudes\[0\]: "),
    ("compare(wind_amplitudes=['1'])", lambda: compare_small(wind_amplitudes=["1"]), E, r"^wind_amplitudes\[0\]: "),
    ("compare(wind_amplitudes=[nan])", lambda: compare_small(wind_amplitudes=[NAN]), E, r"^wind_amplitudes\[0\]: "),
    ("compare(n_steps=0)", lambda: compare_small(n_steps=0), E, r"^n_steps: expected an integer >= 1"),
    ("compare(n_steps=2.5)", lambda: compare_small(n_steps=2.5), E, r"^n_steps: expected an integer"),
    ("compare(n_steps=10**6)", lambda: compare_small(n_steps=10**6), E, r"^n_steps: the maneuver .* has 400 steps"),
    ("compare(n_jobs=0)", lambda: compare_small(n_jobs=0), E, r"^n_jobs: expected -1"),
    ("compare(n_jobs=1.5)", lambda: compare_small(n_jobs=1.5), E, r"^n_jobs: expected -1"),
    ("compare(n_jobs='2')", lambda: compare_small(n_jobs="2"), E, r"^n_jobs: "),
    ("compare(n_jobs=-3)", lambda: compare_small(n_jobs=-3), E, r"^n_jobs: "),
    ("compare(solver=3)", lambda: compare_small(solver=3), E, r"^solver: "),
    ("compare(solver='OSQP', iterated)", lambda: compare_small(algorithms=["plain", "iterated"], solver="OSQP"),
     SolverNotSupportedError, r"^solver: OSQP cannot take the problem.*\(algorithms\['iterated'\] at N = 3\)"),
    ("compare(solver='NOPE')", lambda: compare_small(solver="NOPE"), SolverNotSupportedError, r"^solver: "),
    ("compare(landing_bound=-1)", lambda: compare_small(landing_bound=-1), E, r"^landing_bound: "),
    ("compare(landing_bound=nan)", lambda: compare_small(landing_bound=NAN), E, r"^landing_bound: "),
    ("compare(landing_bound='0.5')", lambda: compare_small(landing_bound="0.5"), E, r"^landing_bound: "),
    ("compare(progress='yes')", lambda: compare_small(progress="yes"), E, r"^progress: "),
    ("compare(keep_runs=1)", lambda: compare_small(keep_runs=1), E, r"^keep_runs: "),
    ("compare(resume=True, no out)", lambda: compare_small(resume=True), E, r"^resume: needs out"),
    ("compare(out=3)", lambda: compare_small(out=3), E, r"^out: expected a folder name"),
    ("compare(out=a file)", lambda: compare_small(out=tmp_file()), E, r"^out: .* is a file"),
    ("compare(out=under a file)", lambda: compare_small(out=tmp_file() / "sub"), E, r"^out: cannot create"),
    ("compare(callback=3)", lambda: compare_small(callback=3), E, r"^callback: "),
    ("compare(scheduler=5)", lambda: compare_small(scheduler=5), E, r"^scheduler: expected an address"),
    ("compare(scheduler='nonsense://x')", lambda: compare_small(scheduler="nonsense://x"), E,
     r"^scheduler: 'nonsense://x' is not a scheduler address"),
    ("compare(scheduler='tcp://127.0.0.1:1')", lambda: compare_small(scheduler="tcp://127.0.0.1:1",
                                                                     scheduler_timeout=0.5),
     SchedulerUnreachableError, r"^scheduler: no Dask scheduler answered at tcp://127.0.0.1:1 within 0.5 s"),
    ("compare(scheduler_timeout=0)", lambda: compare_small(scheduler_timeout=0), E, r"^scheduler_timeout: "),
    ("compare(factory returning a str)", lambda: compare_small(algorithms={"f": lambda m, s, n: "ctrl"}), E,
     r"^algorithms\['f'\]: the factory returned str"),
    ("make_cases(horizons=['a'])", lambda: cmp.make_cases(["plain"], horizons=["a"]), E, r"^horizons\[0\]: "),
    ("make_cases(stop_on_failure='no')", lambda: cmp.make_cases(["plain"], stop_on_failure="no"), E,
     r"^stop_on_failure: "),
    ("make_cases(seeds=range(0))", lambda: cmp.make_cases(["plain"], seeds=range(0)), E,
     r"^seeds: expected at least one"),
    ("run_cases(['case'])", lambda: cmp.run_cases(["case"]), E, r"^cases: expected Case objects"),
    ("run_cases(n_jobs=0)", lambda: cmp.run_cases(cmp.make_cases(["plain"], n_steps=2), n_jobs=0), E, r"^n_jobs: "),
    ("run_case('x')", lambda: cmp.run_case("x"), E, r"^case: expected a Case"),
    ("make_controller('nope')", lambda: cmp.make_controller("nope", dm(), sc(), 3), E, r"^name: unknown algorithm"),
    ("make_controller(scenario='s')", lambda: cmp.make_controller("plain", dm(), "s", 3), E, r"^scenario: "),
    ("robustness_sweep(amplitude_step=1e-10)", lambda: sweep_small(amplitude_step=1e-10), E, r"^amplitude_step: "),
    ("robustness_sweep(amplitude_step=0)", lambda: sweep_small(amplitude_step=0), E, r"^amplitude_step: "),
    ("robustness_sweep(amplitude_step=0.001)", lambda: sweep_small(amplitude_step=0.001), E,
     r"^amplitude_step: .* makes 19001 amplitudes; at most 200"),
    ("robustness_sweep(max_amplitude=-1)", lambda: sweep_small(max_amplitude=-1), E, r"^max_amplitude: "),
    ("robustness_sweep(max_amplitude=nan)", lambda: sweep_small(max_amplitude=NAN), E, r"^max_amplitude: "),
    ("robustness_sweep(amplitudes above max)", lambda: sweep_small(wind_amplitudes=[1.0, 30.0]), E,
     r"^wind_amplitudes: 30 N is above max_amplitude"),
    ("robustness_sweep(until_failure='yes')", lambda: sweep_small(until_failure="yes"), E, r"^until_failure: "),
    ("robustness_sweep(n_steps=40)", lambda: sweep_small(n_steps=40), E, r"^n_steps: 40 steps end before"),
    ("robustness_sweep(horizon=2.7)", lambda: sweep_small(horizon=2.7), E, r"^horizons: expected a list"),
    ("robustness_sweep(horizon='3')", lambda: sweep_small(horizon="3"), E, r"^horizons: expected a list"),
    ("robustness_sweep(scenario=3)", lambda: sweep_small(scenario=3), E, r"^scenarios: expected a list"),
    ("robustness_sweep(stop_on_failure=None)", lambda: sweep_small(stop_on_failure=None), E, r"^stop_on_failure: "),
    ("equal_accuracy_ratio('x')", lambda: cmp.equal_accuracy_ratio("x"), E, r"^comparison: expected a Comparison"),
    ("equal_accuracy_ratio(tolerance=-1)", lambda: cmp.equal_accuracy_ratio(cmp.Comparison([row(0)]), tolerance=-1),
     E, r"^tolerance: "),
    ("equal_accuracy_ratio(reference=3)", lambda: cmp.equal_accuracy_ratio(cmp.Comparison([row(0)]), reference=3), E,
     r"^reference: "),
    ("equal_accuracy_ratio(reference_horizon='3')",
     lambda: cmp.equal_accuracy_ratio(cmp.Comparison([row(0)]), reference_horizon="3"), E, r"^reference_horizon: "),
    ("Comparison(runs of another length)", lambda: cmp.Comparison([row(0)], runs=[]), E, r"^runs: expected one per"),
    ("Comparison.plot(path=3)", lambda: cmp.Comparison([row(0)]).plot(3), E, r"^path: expected a file name"),
    ("Comparison([]).plot()", lambda: cmp.Comparison([]).plot(), E, r"has no rows to plot"),
    ("Comparison.to_csv(3)", lambda: cmp.Comparison([row(0)]).to_csv(3), E, r"^folder: "),
    ("Comparison.to_csv(under a file)", lambda: cmp.Comparison([row(0)]).to_csv(tmp_file() / "x"), E, r"^folder: "),
    ("ResultStore(3)", lambda: cmp.ResultStore(3), E, r"^out: "),
    ("ResultStore(resume='yes')", lambda: cmp.ResultStore(tmp_file().with_name("d"), resume="yes"), E, r"^resume: "),
]


def _params(cases):
    out = []
    for case in cases:
        if not hasattr(case, "marks"):  # a plain row (pytest.param rows are tuples too); a 5th entry is a mark
            out.append(pytest.param(*case[:4], id=case[0], marks=case[4:]))
        else:
            out.append(case)
    return out


@pytest.mark.parametrize("label, call, error, message", _params(CASES))
def test_a_bad_argument_raises_a_typed_error_naming_it(label, call, error, message):
    with pytest.raises(error) as info:
        call()
    if error is not KeyError:
        assert isinstance(info.value, ContractiveMPCError), f"{label}: {type(info.value).__name__} is not typed"
    text = info.value.args[0] if info.value.args else ""
    assert re.search(message, str(text)), f"{label}: {text!r} does not match {message!r}"


def test_a_state_far_outside_the_envelope_is_not_solved_without_a_word():
    """1000 m/s forward: the LTV model and the tube mean nothing there; the controller says so."""
    with pytest.warns(RuntimeWarning, match=r"^x: .*envelope"):
        solve_with(plain(), x=fast_state())


def test_a_huge_horizon_is_refused_before_it_exhausts_the_memory():
    """Built and solved once under a 3 GiB address-space limit, so the claim costs seconds and never swaps."""
    code = textwrap.dedent("""
        import resource
        resource.setrlimit(resource.RLIMIT_AS, (3 * 2**30, 3 * 2**30))
        import numpy as np
        from contractive_mpc import DiscreteModel, Quadcopter, TubeRobustNMPC
        from contractive_mpc.scenarios import climb_forward_land
        sc = climb_forward_land()
        try:
            ctrl = TubeRobustNMPC(DiscreteModel(Quadcopter()), sc.Q, sc.R, horizon=500)
            x_ref, u_ref = sc.reference(0.1 * np.arange(501))
            ctrl.solve(np.zeros(12), x_ref, u_ref[:500], np.zeros((500, 3)))
            print("solved")
        except Exception as exc:
            print(type(exc).__name__, exc)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600,
                         cwd=Path(__file__).resolve().parents[1]).stdout
    assert out.startswith(f"{ProblemTooLargeError.__name__} horizon: "), out


# ------------------------------------------------------------------------------ command lines
def cli(argv: list[str]) -> tuple[int, str]:
    """Run the command line in this process: (exit status, standard error)."""
    err, out = io.StringIO(), io.StringIO()
    with redirect_stderr(err), redirect_stdout(out):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse usage errors
            code = exc.code
    return int(code), err.getvalue()


def compare_line(*options: str) -> list[str]:
    return ["compare", "--fast", "--quiet", "--no-plot", "--jobs", "1", "--algorithms", "plain", *options]


COMMAND_LINES = [
    (compare_line("--horizons", "a"), "--horizons"),
    (compare_line("--horizons", "2.7"), "--horizons"),
    (compare_line("--horizons", "0"), "--horizons"),
    (compare_line("--seeds", "0"), "--seeds"),
    (compare_line("--seeds", "-1"), "--seeds"),
    (compare_line("--seeds", "1.5"), "--seeds"),
    (compare_line("--seed-list", "-1"), "--seed-list"),
    (compare_line("--seed-list", str(2**70)), "--seed-list"),
    (compare_line("--amplitudes", "0"), "--amplitudes"),
    (compare_line("--amplitudes", "nan"), "--amplitudes"),
    (compare_line("--amplitudes", "inf"), "--amplitudes"),
    (compare_line("--landing-bound", "-1"), "--landing-bound"),
    (compare_line("--landing-bound", "nan"), "--landing-bound"),
    (compare_line("--landing-bound", "abc"), "--landing-bound"),
    (compare_line("--jobs", "0"), "--jobs"),
    (compare_line("--jobs", "1.5"), "--jobs"),
    (compare_line("--n-steps", "0"), "--n-steps"),
    (compare_line("--n-steps", "2.5"), "--n-steps"),
    (compare_line("--n-steps", "100000"), "n_steps"),
    (["compare", "--algorithms", "nope"], "--algorithms"),
    (compare_line("--scenarios", "nope"), "--scenarios"),
    (compare_line("--solver", "OSQP", "--algorithms", "plain", "iterated"), "solver: OSQP"),
    (compare_line("--solver", "NOPE"), "solver"),
    (compare_line("--out", "{file}"), "out: "),
    (compare_line("--out", "{file}/sub"), "out: "),
    (compare_line("--out", "{results}"), "out: .* holds 1 finished case"),
    (compare_line("--sweep", "--amplitude-step", "1e-10"), "--amplitude-step"),
    (compare_line("--sweep", "--n-steps", "400", "--amplitude-step", "0.001"), "amplitude_step: .* at most"),
    (compare_line("--sweep", "--max-amplitude", "-1"), "--max-amplitude"),
    (compare_line("--sweep", "--n-steps", "400", "--max-amplitude", "0.5"), "wind_amplitudes: 1 N is above"),
    (compare_line("--amplitude-step", "1"), "--amplitude-step: applies to --sweep only"),
    (compare_line("--max-amplitude", "5"), "--max-amplitude: applies to --sweep only"),
    (compare_line("--sweep"), "n_steps: 40 steps end before the touchdown"),
    (compare_line("--scheduler", "tcp://127.0.0.1:1", "--scheduler-timeout", "0.5"), "scheduler: no Dask scheduler"),
    (compare_line("--scheduler", "nonsense://x"), "scheduler: "),
    (compare_line("--scheduler-timeout", "0"), "--scheduler-timeout"),
    (["figures", "--only", "nope"], "unknown figure"),
    (["figures", "--out", "{file}"], "--out: .* is a file"),
    (["figures", "--out", "{file}/sub"], "--out: .* is a file"),
    (["nope"], "invalid choice"),
    (["grade"], "required"),
    (["grade", "{file}", "--assignment", "nope", "--out", "r.json"], "--assignment"),
    (["grade-all", "{file}/missing", "--out", "graded"], "DIR: expected a folder or a .zip"),
    (["grade", "{file}", "--assignment", "pendulum_jacobians", "--out", "{file}/r.json"], "--out"),
]


@pytest.fixture
def places(tmp_path):
    (tmp_path / "FILE").write_text("not a folder")
    results = tmp_path / "results"
    cmp.compare(["plain"], n_steps=2, out=results)
    return {"file": str(tmp_path / "FILE"), "results": str(results)}


def _cli_params():
    out = []
    for case in COMMAND_LINES:
        if not hasattr(case, "marks"):
            argv, message = case
            out.append(pytest.param(argv, message, id=" ".join(argv[1 if argv[0] == "compare" else 0:])))
        else:
            out.append(case)
    return out


@pytest.mark.parametrize("argv, message", _cli_params())
def test_a_bad_command_line_exits_2_with_a_message_naming_the_option(argv, message, places, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = [a.format(**places) for a in argv]
    if argv[0] == "compare" and "--out" not in argv:
        argv += ["--out", str(tmp_path / "out")]
    code, err = cli(argv)
    assert code == 2, err
    assert "Traceback" not in err
    assert re.search(message, err), err
    out = tmp_path / "out" / cmp.RESULTS_FILE
    assert not out.exists() or not out.read_text().strip()  # refused before the first case
