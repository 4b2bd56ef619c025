"""Tests of the closed-loop simulator (Algorithm 1) with a linear state-feedback stand-in controller."""

from __future__ import annotations

import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from contractive_mpc.algorithms.result import Controller, SolveResult
from contractive_mpc.discretization import DiscreteModel
from contractive_mpc.errors import InvalidInputError
from contractive_mpc.models import Pendulum
from contractive_mpc.simulation import SimulationResult, simulate

TS = 0.1
N = 4


@pytest.fixture(scope="module")
def model() -> DiscreteModel:
    return DiscreteModel(Pendulum(), Ts=TS)


@dataclass(frozen=True)
class PendulumRegulation:
    """Stand-in for ``contractive_mpc.scenarios.Scenario``: bring the pendulum to rest."""

    name: str = "pendulum-regulation"
    Ts: float = TS
    duration: float = 2.0
    x0: np.ndarray = field(default_factory=lambda: np.array([0.5, 0.0]))
    seed: int | None = 7
    nan_reference_at: float | None = None  # time from which the reference is NaN

    @property
    def n_steps(self) -> int:
        return round(self.duration / self.Ts)

    @property
    def times(self) -> np.ndarray:
        return self.Ts * np.arange(self.n_steps)

    @property
    def wind(self) -> np.ndarray:
        return 0.2 * np.random.default_rng(self.seed).standard_normal((self.n_steps, 1))

    def reference(self, t):
        t = np.asarray(t, dtype=float)
        x_ref = np.zeros((t.size, 2))
        x_ref[:, 0] = 0.05 * t  # a slow ramp, so that the logged reference is not trivial
        if self.nan_reference_at is not None:
            x_ref[t >= self.nan_reference_at - 1e-12] = np.nan
        return x_ref, np.zeros((t.size, 1))


class FeedbackController:
    """``u = -K (x - x_ref)`` held over the horizon; records what it was given."""

    def __init__(self, model: DiscreteModel, gain=(3.0, 1.0), horizon: int = N, fail_at: int | None = None):
        self.model = model
        self.horizon = horizon
        self.name = "feedback"
        self.gain = np.asarray(gain, dtype=float)
        self.fail_at = fail_at
        self.calls: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1
        self.calls.clear()

    def solve(self, x, x_ref, u_ref, d) -> SolveResult:
        k = len(self.calls)
        self.calls.append((x.copy(), x_ref.copy(), u_ref.copy(), d.copy()))
        if self.fail_at is not None and k == self.fail_at:
            raise RuntimeError("solver exploded")
        start = time.perf_counter()
        u0 = u_ref[0] - self.gain @ (x - x_ref[0]) * np.ones(1)
        u = np.tile(u0, (self.horizon, 1))
        fallback = k % 4 == 3
        active = {0: (), 1: ("(15)",), 2: ("(15)", "(21)")}.get(k % 3, ())
        tube = k % 2 == 0
        nx = self.model.nx
        return SolveResult(
            status="infeasible" if fallback and k % 8 == 3 else ("max_iter" if fallback else "optimal"),
            u=u,
            x=np.zeros((self.horizon + 1, nx)),
            J=float(x @ x),
            J0=float(x @ x) + 1.0,
            solve_time=time.perf_counter() - start,
            fallback=fallback,
            J_delta=float(k),
            iterations=1 + k % 3,
            active=active,
            tube_lower=np.full((self.horizon + 1, nx), -1.0 - k) if tube else None,
            tube_upper=np.full((self.horizon + 1, nx), 1.0 + k) if tube else None,
        )


class BlowUpPlant:
    """Wraps a DiscreteModel; its step returns NaN from the call of index ``at`` (0-based) on."""

    def __init__(self, model: DiscreteModel, at: int):
        self.model, self.at, self.calls = model, at, 0
        self.Ts, self.nx, self.nu, self.nd = model.Ts, model.nx, model.nu, model.nd

    def step(self, x, u, d=None):
        self.calls += 1
        out = self.model.step(x, u, d)
        return np.full_like(out, np.nan) if self.calls > self.at else out


def test_stand_in_controller_follows_protocol(model):
    assert isinstance(FeedbackController(model), Controller)


def test_closed_loop_shapes_and_plant_map(model):
    scenario = PendulumRegulation()
    ctrl = FeedbackController(model)
    res = simulate(ctrl, scenario)
    K = scenario.n_steps
    assert res.error == "" and res.completed and res.n_steps == K
    assert ctrl.resets == 1 and len(ctrl.calls) == K
    assert res.t.shape == (K,) and np.allclose(res.t, TS * np.arange(K))
    assert res.x.shape == (K + 1, 2) and res.u.shape == (K, 1)
    assert res.x_ref.shape == (K, 2) and res.u_ref.shape == (K, 1) and res.wind.shape == (K, 1)
    for name in ("J", "J0", "J_delta", "J0_delta", "solve_time"):
        assert getattr(res, name).shape == (K,) and getattr(res, name).dtype == float
    assert res.iterations.dtype.kind == "i" and res.fallback.dtype == bool
    assert res.status.dtype.kind == "U" and res.active.dtype.kind == "U"
    assert res.tube_lower.shape == (K, N + 1, 2) and res.tube_upper.shape == (K, N + 1, 2)
    assert np.all(np.isnan(res.tube_lower[1::2])) and np.all(res.tube_lower[::2] < 0)
    np.testing.assert_array_equal(res.x[0], scenario.x0)
    np.testing.assert_array_equal(res.wind, scenario.wind)
    for k in range(K):
        np.testing.assert_array_equal(res.x[k + 1], model.step(res.x[k], res.u[k], res.wind[k]))
        # What the controller saw: the current state and the reference over the horizon.
        x_seen, x_ref_seen, u_ref_seen, d_seen = ctrl.calls[k]
        np.testing.assert_array_equal(x_seen, res.x[k])
        assert x_ref_seen.shape == (N + 1, 2) and u_ref_seen.shape == (N, 1) and d_seen.shape == (N, 1)
        np.testing.assert_allclose(x_ref_seen[:, 0], 0.05 * TS * (k + np.arange(N + 1)))
    np.testing.assert_array_equal(res.x_ref[:, 0], 0.05 * res.t)
    assert res.controller == "feedback" and res.scenario == scenario.name and res.seed == 7
    assert res.horizon == N and res.Ts == TS and res.wind_estimate == "previous"
    # The feedback regulates the pendulum towards the (slow) reference.
    assert abs(res.x[-1, 0] - res.x_ref[-1, 0]) < abs(res.x[0, 0] - res.x_ref[0, 0])


def test_n_steps_and_no_tube(model):
    class NoTube(FeedbackController):
        def solve(self, x, x_ref, u_ref, d):
            r = super().solve(x, x_ref, u_ref, d)
            return SolveResult(status=r.status, u=r.u, x=r.x, J=r.J, J0=r.J0, solve_time=r.solve_time)

    res = simulate(NoTube(model), PendulumRegulation(), n_steps=3)
    assert res.n_steps == 3 and res.x.shape == (4, 2)
    assert res.tube_lower is None and res.tube_upper is None
    assert np.all(np.isnan(res.J_delta)) and np.all(res.active == "")
    with pytest.raises(InvalidInputError, match="n_steps"):
        simulate(NoTube(model), PendulumRegulation(), n_steps=1000)


@pytest.mark.parametrize("mode", ["previous", "none", "perfect"])
def test_wind_estimate(model, mode):
    scenario = PendulumRegulation(duration=1.0)
    ctrl = FeedbackController(model)
    res = simulate(ctrl, scenario, wind_estimate=mode)
    wind = scenario.wind
    K = scenario.n_steps
    assert res.wind_estimate == mode
    for k, (_, _, _, d) in enumerate(ctrl.calls):
        if mode == "none" or (mode == "previous" and k == 0):
            expected = np.zeros((N, 1))
        elif mode == "previous":
            expected = np.tile(wind[k - 1], (N, 1))
        else:
            expected = wind[np.minimum(k + np.arange(N), K - 1)]
        np.testing.assert_array_equal(d, expected)
    if mode == "perfect":  # clamped at the end of the realisation
        np.testing.assert_array_equal(ctrl.calls[-1][3], np.tile(wind[-1], (N, 1)))


def test_bad_wind_estimate(model):
    with pytest.raises(InvalidInputError, match="wind_estimate"):
        simulate(FeedbackController(model), PendulumRegulation(), wind_estimate="oracle")


def test_save_load_round_trip(model, tmp_path):
    res = simulate(FeedbackController(model), PendulumRegulation(duration=1.0))
    path = res.save(tmp_path / "run")
    assert path.suffix == ".npz" and path.exists()
    with np.load(path, allow_pickle=False) as npz:  # nothing pickled
        assert all(npz[name].dtype != object for name in npz.files)
    back = SimulationResult.load(path)
    assert back == res
    for name in ("t", "x", "u", "x_ref", "u_ref", "wind", "J", "J0", "J_delta", "J0_delta", "iterations",
                 "status", "fallback", "solve_time", "active", "tube_lower", "tube_upper"):  # fmt: skip
        a, b = getattr(res, name), getattr(back, name)
        assert a.dtype.kind == b.dtype.kind
        np.testing.assert_array_equal(a, b)
    for name in ("controller", "horizon", "scenario", "seed", "Ts", "error", "wind_estimate"):
        assert getattr(back, name) == getattr(res, name) and type(getattr(back, name)) is type(getattr(res, name))
    assert back.summary() == res.summary()
    # seed None and a partial run with an error also survive, without a tube
    with pytest.warns(RuntimeWarning):
        partial = simulate(FeedbackController(model, fail_at=2), PendulumRegulation(seed=None))
    back = SimulationResult.load(partial.save(tmp_path / "partial.npz"))
    assert back == partial and back.seed is None and back.error == partial.error != ""
    assert back != res


def test_controller_raising_keeps_log(model):
    scenario = PendulumRegulation()
    with pytest.warns(RuntimeWarning, match="solver exploded"):
        res = simulate(FeedbackController(model, fail_at=5), scenario)
    assert res.n_steps == 5 and res.x.shape == (6, 2) and res.u.shape == (5, 1)
    assert len(res.status) == 5 and len(res.active) == 5 and res.tube_lower.shape[0] == 5
    assert res.error == "Step5: RuntimeError: solver exploded" and not res.completed
    reference = simulate(FeedbackController(model), scenario, n_steps=5)
    np.testing.assert_array_equal(res.x, reference.x)
    np.testing.assert_array_equal(res.u, reference.u)


def test_raise_errors_attaches_partial_result(model):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning when re-raising
        with pytest.raises(RuntimeError, match="solver exploded") as info:
            simulate(FeedbackController(model, fail_at=5), PendulumRegulation(), raise_errors=True)
    partial = info.value.partial_result
    assert isinstance(partial, SimulationResult)
    assert partial.n_steps == 5 and partial.error.startswith("Step5: RuntimeError")


def test_nan_state_detected_before_controller(model):
    ctrl = FeedbackController(model)
    with pytest.warns(RuntimeWarning, match="NaN"):
        res = simulate(ctrl, PendulumRegulation(), plant=BlowUpPlant(model, at=2))
    # Steps 0..2 fine, step 2 produced x[3] = NaN, caught at step 3 before solve().
    assert len(ctrl.calls) == 3 and res.n_steps == 3
    assert res.error.startswith("Step3: InvalidInputError")
    assert np.all(np.isnan(res.x[3])) and np.all(np.isfinite(res.x[:3]))

    ctrl = FeedbackController(model)
    with pytest.raises(InvalidInputError, match="NaN") as info:
        simulate(ctrl, PendulumRegulation(), plant=BlowUpPlant(model, at=2), raise_errors=True)
    assert len(ctrl.calls) == 3 and info.value.partial_result.n_steps == 3


def test_nan_final_state_is_reported(model):
    scenario = PendulumRegulation(duration=0.5)
    with pytest.warns(RuntimeWarning):
        res = simulate(FeedbackController(model), scenario, plant=BlowUpPlant(model, at=scenario.n_steps - 1))
    assert res.n_steps == scenario.n_steps and res.error.startswith(f"Step{scenario.n_steps}: InvalidInputError")


def test_nan_reference_detected_before_controller(model):
    ctrl = FeedbackController(model)
    # The horizon of step k reaches t_k + N Ts: NaN from t = 1.0 s is first seen at k = 10 - N.
    with pytest.warns(RuntimeWarning, match="reference"):
        res = simulate(ctrl, PendulumRegulation(nan_reference_at=1.0))
    assert len(ctrl.calls) == 10 - N and res.n_steps == 10 - N
    assert "InvalidInputError" in res.error


def test_ts_mismatch(model):
    with pytest.raises(InvalidInputError, match="Ts"):
        simulate(FeedbackController(model), PendulumRegulation(Ts=0.05))
    other = DiscreteModel(Pendulum(), Ts=0.2)
    with pytest.raises(InvalidInputError, match="Ts"):
        simulate(FeedbackController(model), PendulumRegulation(), plant=other)


def test_model_mismatch_plant(model):
    plant = DiscreteModel(Pendulum(), Ts=TS, substeps=5)
    res = simulate(FeedbackController(model), PendulumRegulation(duration=0.5), plant=plant)
    for k in range(res.n_steps):
        np.testing.assert_array_equal(res.x[k + 1], plant.step(res.x[k], res.u[k], res.wind[k]))


def test_fallback_and_summary_match_log(model):
    res = simulate(FeedbackController(model), PendulumRegulation())
    K = res.n_steps
    k = np.arange(K)
    np.testing.assert_array_equal(res.fallback, k % 4 == 3)
    assert res.fallback_count == int(np.sum(k % 4 == 3))
    reasons = res.fallback_reasons
    assert reasons == {"infeasible": int(np.sum(k % 8 == 3)), "max_iter": int(np.sum(k % 8 == 7))}
    assert sum(reasons.values()) == res.fallback_count
    err = np.linalg.norm(res.x[:K] - res.x_ref, axis=1)  # the pendulum has only 2 states
    np.testing.assert_allclose(res.position_error, err)
    s = res.summary()
    assert s["n_steps"] == K
    assert s["fallback_count"] == res.fallback_count
    assert s["rms_position_error"] == pytest.approx(np.sqrt(np.mean(err**2)))
    assert s["max_position_error"] == pytest.approx(err.max())
    assert s["solve_time_median"] == pytest.approx(np.median(res.solve_time))
    assert s["solve_time_p95"] == pytest.approx(np.percentile(res.solve_time, 95))
    assert s["solve_time_max"] == pytest.approx(res.solve_time.max())
    assert s["mean_iterations"] == pytest.approx(np.mean(1 + k % 3))
    assert s["active_15_count"] == int(np.sum(k % 3 != 0))
    assert s["active_21_count"] == int(np.sum(k % 3 == 2))
    assert set(res.active) == {"", "(15)", "(15),(21)"}
    assert all(isinstance(v, (int, float)) for v in s.values())


def test_empty_summary_is_nan(model):
    with pytest.warns(RuntimeWarning):
        res = simulate(FeedbackController(model, fail_at=0), PendulumRegulation())
    assert res.n_steps == 0 and res.x.shape == (1, 2)
    s = res.summary()
    assert s["n_steps"] == 0 and s["fallback_count"] == 0 and np.isnan(s["rms_position_error"])


def test_progress_bar_runs(model, capsys):
    res = simulate(FeedbackController(model), PendulumRegulation(duration=0.3), progress=True)
    assert res.n_steps == 3


# ---------------------------------------------------------------- lost flights
class Quad3:
    """A 3-state stand-in plant (a point mass drifting at constant velocity): it has a position."""

    Ts, nx, nu, nd = TS, 3, 1, 1

    def step(self, x, u, d=None):
        return x + np.array([0.5, 0.0, 0.0])  # 5 m/s north, whatever the input


class Hold3:
    name, horizon = "hold", 2

    def __init__(self):
        self.model = Quad3()

    def reset(self):
        pass

    def solve(self, x, x_ref, u_ref, d):
        return SolveResult(status="optimal", u=np.zeros((2, 1)), x=np.zeros((3, 3)), J=0.0, J0=0.0, solve_time=0.0)


@dataclass(frozen=True)
class Still3:
    """Reference at rest at the origin, 1 s long."""

    name: str = "still"
    Ts: float = TS
    n_steps: int = 10
    x0: np.ndarray = field(default_factory=lambda: np.zeros(3))
    seed: int | None = None

    @property
    def wind(self):
        return np.zeros((self.n_steps, 1))

    def reference(self, t):
        t = np.atleast_1d(t)
        return np.zeros((t.size, 3)), np.zeros((t.size, 1))


def test_a_flight_beyond_the_lost_bound_is_flagged_warned_and_counted():
    from contractive_mpc.errors import LostFlightWarning
    from contractive_mpc.simulation import LOST_POSITION_ERROR

    with pytest.warns(LostFlightWarning, match=r"hold \(N = 2\) on still: flight lost at t = 0.4 s: position error "
                                               r"2.00 m > LOST_POSITION_ERROR = 1.5 m"):
        res = simulate(Hold3(), Still3())
    assert res.completed and res.n_steps == 10  # a flag, not an error: the run is whole
    k = res.lost_step
    assert k == 4 and res.position_error[k] > LOST_POSITION_ERROR >= res.position_error[k - 1]
    assert res.lost and res.summary()["lost"] == 1
    assert SimulationResult.load(res.save(Path(tempfile.mkdtemp()) / "lost.npz")).lost_step == 4  # from the log


def test_a_flight_within_the_bound_is_not_lost_and_a_blow_up_is():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no LostFlightWarning
        res = simulate(Hold3(), Still3(n_steps=3))
    assert res.lost_step is None and not res.lost and res.summary()["lost"] == 0

    model = DiscreteModel(Pendulum(), Ts=TS)
    with pytest.warns(RuntimeWarning) as record:
        res = simulate(FeedbackController(model), PendulumRegulation(), plant=BlowUpPlant(model, at=2))
    assert res.lost_step == res.n_steps == 3  # x[3] is NaN
    assert any("the state blew up to NaN or inf" in str(w.message) for w in record)


def test_a_pendulum_swinging_fast_is_not_a_lost_flight(model):
    """The pendulum's 'position error' mixes its angle and rate: only a blow-up makes it lost."""
    res = simulate(FeedbackController(model, gain=(0.0, 0.0)), PendulumRegulation(x0=np.array([3.0, 0.0])))
    assert res.position_error.max() > 1.5 and not res.lost


# ---------------------------------------------------------------- the log on disk
def test_save_is_atomic_a_failed_write_leaves_the_previous_log(model, tmp_path, monkeypatch):
    first = simulate(FeedbackController(model), PendulumRegulation(duration=0.5))
    path = first.save(tmp_path / "run.npz")
    second = simulate(FeedbackController(model), PendulumRegulation(duration=1.0))

    def crash(fh, **arrays):
        fh.write(b"PK\x03\x04 half a zip")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(np, "savez_compressed", crash)
    with pytest.raises(InvalidInputError, match=r"^path: cannot write .*No space left on device"):
        second.save(path)
    monkeypatch.undo()
    assert SimulationResult.load(path) == first  # the previous log, whole
    assert [p.name for p in tmp_path.iterdir()] == ["run.npz"]  # no temporary file left


def test_a_seed_a_log_cannot_store_is_refused_before_the_first_step(model):
    ctrl = FeedbackController(model)
    with pytest.raises(InvalidInputError, match=r"^scenario.seed: expected an integer in \[0, 2\*\*63\)"):
        simulate(ctrl, PendulumRegulation(seed=2**70))
    assert ctrl.calls == [] and ctrl.resets == 0
    res = simulate(FeedbackController(model), PendulumRegulation(seed=2**63 - 1, duration=0.2))
    assert SimulationResult.load(res.save(Path(tempfile.mkdtemp()) / "big")).seed == 2**63 - 1


def test_the_log_records_how_each_step_was_solved_and_counts_every_active_label():
    import cvxpy as cp

    import contractive_mpc as cm
    from contractive_mpc.scenarios import climb_forward_land

    sc = climb_forward_land(0)
    ctrl = cm.TubeRobustNMPC(cm.DiscreteModel(cm.Quadcopter()), sc.Q, sc.R, warm_start="hover")
    ctrl.add_constraint("roll", lambda p: cp.abs(p.x[1:, 6]) <= 0.05)
    r = cm.simulation.simulate(ctrl, sc, n_steps=80)
    assert set(r.solve_path) <= {"qp", "socp"} and len(r.solve_path) == r.n_steps
    s = r.summary()
    assert s["qp_share"] == pytest.approx(np.mean(r.solve_path == "qp"))
    assert 0 < s["qp_share"] <= 1
    counts = r.active_counts
    assert counts.get("roll", 0) > 0 and s["active[roll]"] == counts["roll"]
    assert counts.get("(21)", 0) == s["active_21_count"]
    assert sum("roll" in a for a in r.active) == counts["roll"]
    # Which solver settled each step: DAQP where the QP-first screening did, CLARABEL where a cone needed it.
    np.testing.assert_array_equal(r.solved_by == "DAQP", r.solve_path == "qp")
    np.testing.assert_array_equal(r.solved_by == "CLARABEL", r.solve_path == "socp")
    assert s["solved_by[DAQP]"] + s.get("solved_by[CLARABEL]", 0) == r.n_steps
    loaded = SimulationResult.load(r.save(Path(tempfile.mkdtemp()) / "solvers"))
    np.testing.assert_array_equal(loaded.solved_by, r.solved_by)


def test_a_named_solver_shows_in_the_summary():
    """solver="SCS" solves every step itself (no screening unless qp_solver is named), and summary() says so."""
    import contractive_mpc as cm
    from contractive_mpc.scenarios import climb_forward_land

    sc = climb_forward_land(0)
    model = cm.DiscreteModel(cm.Quadcopter())
    named = cm.simulation.simulate(cm.ContractiveNMPC(model, sc.Q, sc.R, solver="SCS"), sc, n_steps=10).summary()
    default = cm.simulation.simulate(cm.ContractiveNMPC(model, sc.Q, sc.R), sc, n_steps=10).summary()
    assert named["solved_by[SCS]"] == 10 and named["qp_share"] == 0
    # the default takes the fast route, where the QP's minimizer without its box settles these steps (fastpath)
    assert default["solved_by[CHOLESKY]"] == 10 and "solved_by[SCS]" not in default
