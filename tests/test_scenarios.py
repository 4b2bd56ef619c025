"""Claims about the maneuvers of Sec. 5.1 and 5.2 and their wind (contractive_mpc.scenarios)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from contractive_mpc.errors import InvalidInputError
from contractive_mpc.models.quadcopter import Quadcopter
from contractive_mpc.scenarios import SCENARIOS, Scenario, climb_forward_land, colored_wind, spiral_descent

N, E, H, U, V, W, PHI, THETA, PSI, P, Q, R = range(12)


@pytest.fixture(scope="module")
def cfl() -> Scenario:
    return climb_forward_land(seed=0)


def _x(scenario: Scenario, t) -> np.ndarray:
    return scenario.reference(np.asarray(t, dtype=float))[0]


# --- wind -------------------------------------------------------------------------------------


def test_same_seed_same_wind_and_reference():
    a, b = climb_forward_land(seed=3), climb_forward_land(seed=3)
    np.testing.assert_array_equal(a.wind, b.wind)
    np.testing.assert_array_equal(_x(a, a.times), _x(b, b.times))
    np.testing.assert_array_equal(colored_wind(50, 0.1, seed=7), colored_wind(50, 0.1, seed=7))


def test_different_seeds_different_wind():
    assert not np.allclose(colored_wind(400, 0.1, seed=0), colored_wind(400, 0.1, seed=1))
    gusts = SCENARIOS["spiral_descent_gusts"]
    assert not np.allclose(gusts(seed=0).wind, gusts(seed=1).wind)


def test_the_spiral_of_sec52_is_flown_without_wind_as_in_the_paper():
    """Only Sec. 5.1 and Fig. 2 mention wind; the robust controllers keep their 1 N design bound."""
    calm, gusts = spiral_descent(seed=3), SCENARIOS["spiral_descent_gusts"](seed=3)
    assert not np.any(calm.wind) and calm.wind_bound == 1.0
    assert np.abs(gusts.wind).max() == pytest.approx(1.0) and gusts.name == "spiral_descent_gusts"
    np.testing.assert_array_equal(calm.reference(calm.times)[0], gusts.reference(gusts.times)[0])
    assert "no wind" in calm.caption() and "colored gusts" in gusts.caption()


@pytest.mark.parametrize("amplitude", [1.0, 0.3])
@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_wind_bounded_spanning_and_colored(seed, amplitude):
    d = colored_wind(400, 0.1, seed=seed, amplitude=amplitude)
    assert d.shape == (400, 3)
    assert np.all(np.abs(d) <= amplitude)
    # "vary randomly between -1.0 N and 1.0 N" (Fig. 1): every channel covers most of the band.
    span = d.max(axis=0) - d.min(axis=0)
    assert np.all(span >= 0.7 * 2 * amplitude)
    # Colored, not white: consecutive samples 0.1 s apart are strongly correlated.
    for j in range(3):
        assert np.corrcoef(d[:-1, j], d[1:, j])[0, 1] > 0.8


def test_wind_channels_independent():
    d = colored_wind(4000, 0.1, seed=0)
    c = np.corrcoef(d.T)
    # With tau = 2 s, 4000 samples hold about 200 correlation times: |rho| ~ 0.07 by chance.
    assert np.all(np.abs(c[np.triu_indices(3, 1)]) < 0.3)


def test_scenario_wind_matches_colored_wind_and_bound(cfl):
    assert cfl.wind.shape == (cfl.n_steps, 3)
    np.testing.assert_array_equal(cfl.wind, colored_wind(cfl.n_steps, cfl.Ts, seed=0, amplitude=1.0))
    assert cfl.wind_bound == 1.0
    s = climb_forward_land(seed=0, wind_amplitude=0.5)
    assert s.wind_bound == 0.5 and np.abs(s.wind).max() <= 0.5


# --- the Scenario object -----------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_scenario_shapes_and_immutability(name):
    s = SCENARIOS[name](seed=0)
    assert s.name == name
    assert s.n_steps == round(s.duration / s.Ts)
    np.testing.assert_allclose(s.times, np.arange(s.n_steps) * s.Ts)
    assert s.x0.shape == (12,) and np.all(s.x0 == 0)
    assert s.Q.shape == (12, 12) and s.R.shape == (4, 4)
    np.testing.assert_allclose(s.R, 0.1 * np.eye(4))
    x_ref, u_ref = s.reference(s.times)
    assert x_ref.shape == (s.n_steps, 12) and u_ref.shape == (s.n_steps, 4)
    np.testing.assert_allclose(u_ref, np.tile(Quadcopter().equilibrium_input(), (s.n_steps, 1)))
    x1, u1 = s.reference(3.0)
    assert x1.shape == (1, 12) and u1.shape == (1, 4)
    for arr in (s.x0, s.Q, s.R, s.wind, s.u_ref):
        with pytest.raises(ValueError):
            arr[0] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.Ts = 0.2
    with pytest.raises(TypeError):
        s.values["x"] = (1.0, "m")
    assert all(isinstance(v, tuple) and len(v) == 2 and isinstance(v[1], str) for v in s.values.values())
    caption = s.caption()
    assert "\n" not in caption
    assert ("wind correlation time 2 s" in caption) == bool(np.any(s.wind))


def test_weights_are_the_papers(cfl, spiral):
    np.testing.assert_array_equal(np.diag(cfl.Q), [10, 1, 100, 10, 0, 10, 0, 10, 0, 10, 0, 10])  # (23)
    # (24) with the one documented departure: a weight on psi, else the yaw is not controlled.
    np.testing.assert_array_equal(np.diag(spiral.Q), [100, 1, 100, 10, 0, 10, 0, 10, 10, 10, 0, 10])
    assert spiral.values["Q_psi_weight"][0] == 10
    assert "psi" in spiral.description


# --- Sec. 5.1 reference ------------------------------------------------------------------------


def test_climb_forward_land_altitude(cfl):
    x = _x(cfl, cfl.times)
    t = cfl.times
    assert _x(cfl, 0.0)[0, H] == 0.0
    assert _x(cfl, 20.0)[0, H] == pytest.approx(3.0, abs=1e-12)
    climbing = t < 20.0
    # hdot = 0.15 m/s before 20 s; w_ref = -hdot because the body z-axis points down.
    np.testing.assert_allclose(-x[climbing, W], 0.15)
    np.testing.assert_allclose(x[climbing, H], 0.15 * t[climbing], atol=1e-12)
    np.testing.assert_allclose(x[(t >= 20) & (t <= 25), H], 3.0)
    assert _x(cfl, 35.0)[0, H] == pytest.approx(0.0, abs=1e-12)
    on_ground = _x(cfl, np.linspace(35.0, 60.0, 51))
    np.testing.assert_allclose(on_ground[:, H], 0.0, atol=1e-12)
    np.testing.assert_allclose(on_ground[:, [U, V, W]], 0.0)


def test_climb_forward_land_north(cfl):
    t = cfl.times
    x = _x(cfl, t)
    before = t <= 10.0
    np.testing.assert_allclose(x[before, N], 0.0)
    forward = (t >= 10.0) & (t <= 25.0)
    assert np.all(np.diff(x[forward, N]) > 0)
    np.testing.assert_allclose(x[t >= 25.0, N], x[t == 25.0, N][0])
    np.testing.assert_allclose(x[:, [E, V, PHI, THETA, PSI, P, Q, R]], 0.0)
    assert cfl.values["forward_speed"] == (0.3, "m/s")


def _check_kinematics(scenario: Scenario, t: np.ndarray) -> None:
    """The reference rates agree with the numerical derivative of the reference path.

    Rates come from the model's own kinematic rows of (45) at the reference state, so the
    reference is consistent with the plant and not only with itself.
    """
    model = Quadcopter()
    eps = 1e-6
    x = _x(scenario, t)
    dx = (_x(scenario, t + eps) - _x(scenario, t - eps)) / (2 * eps)
    rates = np.array([model.f(xi, scenario.u_ref) for xi in x])
    for i in (N, E, H, PSI):
        np.testing.assert_allclose(rates[:, i], dx[:, i], atol=1e-6, err_msg=model.state_names[i])


def test_climb_forward_land_velocity_consistent(cfl):
    # Mid-interval times, away from the break points of the piecewise-linear profile.
    _check_kinematics(cfl, np.arange(0.0, 40.0, 0.5) + 0.25)


# --- Sec. 5.2 reference ------------------------------------------------------------------------


def test_spiral_yaw_points_at_centre(spiral):
    c = np.array([spiral.values["spiral_centre_north"][0], spiral.values["spiral_centre_east"][0]])
    t = np.linspace(0.0, spiral.duration, 1301)
    x = _x(spiral, t)
    to_centre = c - x[:, [N, E]]
    heading = np.column_stack([np.cos(x[:, PSI]), np.sin(x[:, PSI])])
    # Angle between the body x-axis and the direction to the centre, at every time.
    cross = heading[:, 0] * to_centre[:, 1] - heading[:, 1] * to_centre[:, 0]
    dot = np.sum(heading * to_centre, axis=1)
    assert np.all(np.abs(np.arctan2(cross, dot)) < 1e-6)
    # During the spiral the vehicle is on the circle of the chosen radius.
    during = (t >= spiral.values["spiral_start_time"][0]) & (t <= spiral.values["touchdown_time"][0])
    np.testing.assert_allclose(np.linalg.norm(to_centre[during], axis=1), spiral.values["spiral_radius"][0])


def test_spiral_continuous_and_lands(spiral):
    t = np.arange(0.0, spiral.duration + 5.0, 0.01)
    x = _x(spiral, t)
    # Continuous position and (unwrapped) yaw: no step larger than the rates allow.
    assert np.abs(np.diff(x[:, [N, E, H]], axis=0)).max() < 0.01 * 0.5
    assert np.abs(np.diff(x[:, PSI])).max() < 0.01 * 0.2
    assert x[-1, H] == pytest.approx(0.0, abs=1e-12)
    assert _x(spiral, spiral.duration)[0, H] == pytest.approx(0.0, abs=1e-12)
    assert np.all(x[:, H] >= -1e-12)
    assert x[-1, PSI] == pytest.approx(2 * np.pi)  # one full turn, unwrapped
    # Gentle rates, as promised in the values.
    assert np.abs(x[:, [U, V, W]]).max() <= 0.5 and np.abs(x[:, R]).max() <= 0.2


def test_spiral_velocity_consistent(spiral):
    _check_kinematics(spiral, np.arange(0.0, spiral.duration, 0.5) + 0.25)


# --- bad inputs --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"n_steps": 0}, "n_steps"),
        ({"n_steps": 2.5}, "n_steps"),
        ({"Ts": -0.1}, "Ts"),
        ({"Ts": 0.0}, "Ts"),
        ({"amplitude": 0.0}, "amplitude"),
        ({"amplitude": -1.0}, "amplitude"),
        ({"correlation_time": 0.0}, "correlation_time"),
        ({"seed": -1}, "seed"),
        ({"seed": 1.5}, "seed"),
        ({"n_channels": 0}, "n_channels"),
    ],
)
def test_colored_wind_bad_inputs(kwargs, name):
    args = {"n_steps": 10, "Ts": 0.1, "seed": 0} | kwargs
    with pytest.raises(InvalidInputError, match=rf"^{name}:"):
        colored_wind(**args)


@pytest.mark.parametrize("factory", [climb_forward_land, spiral_descent])
@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"Ts": -0.1}, "Ts"),
        ({"wind_amplitude": -1.0}, "wind_amplitude"),
        ({"wind_amplitude": float("nan")}, "wind_amplitude"),
        ({"duration": 0.0}, "duration"),
        ({"duration": 10.05}, "duration"),
        ({"seed": -3}, "seed"),
    ],
)
def test_scenario_bad_inputs(factory, kwargs, name):
    with pytest.raises(InvalidInputError, match=rf"^{name}:"):
        factory(**kwargs)


def test_reference_bad_times(cfl):
    with pytest.raises(InvalidInputError, match=r"^t:"):
        cfl.reference(np.array([0.0, np.nan]))


def test_scenario_rejects_wind_beyond_bound(cfl):
    with pytest.raises(InvalidInputError, match=r"^wind:"):
        dataclasses.replace(cfl, wind_bound=0.5)
