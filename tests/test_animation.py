"""Claims about ``contractive_mpc.animation``: the drawn attitude is the model's, and the animation renders.

The body axes are those of the kinematic rows of (45) (the rotation whose rows give ``n', e', h'``),
the rotors sit where the torque rows of (45) put them, and each frame draws the state of its sample.
"""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.animation import FuncAnimation

from contractive_mpc import animation
from contractive_mpc.models import Quadcopter

N, E, H, U, V, W, PHI, THETA, PSI, P, Q, R = range(12)


@pytest.fixture(scope="module")
def quad() -> Quadcopter:
    return Quadcopter()


def test_rotation_matrix_is_the_kinematics_of_45(quad):
    rng = np.random.default_rng(1)
    for _ in range(20):
        x = np.zeros(12)
        x[[U, V, W]] = rng.normal(size=3)
        x[[PHI, THETA, PSI]] = rng.uniform([-0.6, -0.6, -np.pi], [0.6, 0.6, np.pi])
        Rm = animation.rotation_matrix(*x[[PHI, THETA, PSI]])
        np.testing.assert_allclose(Rm.T @ Rm, np.eye(3), atol=1e-12)
        assert np.isclose(np.linalg.det(Rm), 1.0)
        ned_rate = Rm @ x[[U, V, W]]
        rates = quad.f(x, quad.equilibrium_input(), np.zeros(3))[:3]  # (n', e', h'), h = -z
        np.testing.assert_allclose(rates, [ned_rate[0], ned_rate[1], -ned_rate[2]], atol=1e-12)


def test_rotor_layout_matches_the_torque_rows_of_45(quad):
    """Rotor i on the left (body y < 0) raises the roll rate, at the front (body x > 0) the pitch rate."""
    x, u = quad.equilibrium_state(), quad.equilibrium_input()
    h = 1e-3
    for i, angle in enumerate(animation.ROTOR_ANGLES):
        du = np.zeros(4)
        du[i] = h
        dx = (quad.f(x, u + du, np.zeros(3)) - quad.f(x, u - du, np.zeros(3))) / (2 * h)
        assert np.sign(dx[P]) == np.sign(-np.sin(angle)), i   # roll torque = -y_i T_i
        assert np.sign(dx[Q]) == np.sign(np.cos(angle)), i    # pitch torque = x_i T_i


def test_body_frame_level_and_turned():
    x = np.zeros(12)
    x[[N, E, H]] = [1.0, 2.0, 3.0]
    body = animation.body_frame(x, arm=0.5)
    np.testing.assert_allclose(body["centre"], [2.0, 1.0, 3.0])              # map axes: east, north, up
    np.testing.assert_allclose(body["axes"], [[0, 1, 0], [1, 0, 0], [0, 0, -1]], atol=1e-15)  # x north, y east, z down
    np.testing.assert_allclose(np.linalg.norm(body["rotors"] - body["centre"], axis=1), 0.5)
    assert body["rotors"][0, 1] > 1.0 and body["rotors"][0, 0] > 2.0        # rotor 0: front (north), right (east)

    x[PSI] = np.pi / 2                                                       # facing east
    np.testing.assert_allclose(animation.body_frame(x)["axes"][0], [1, 0, 0], atol=1e-15)
    x[[PSI, PHI]] = [0.0, 0.3]                                               # rolled right: thrust axis tilts east
    up = -animation.body_frame(x)["axes"][2]
    assert up[0] > 0 and np.isclose(up[0], np.sin(0.3))


def test_body_frame_rejects_bad_states():
    with pytest.raises(ValueError, match="at least 9"):
        animation.body_frame(np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        animation.body_frame(np.full(12, np.nan))


def _spiral_states(K: int) -> np.ndarray:
    t = np.linspace(0.0, 2 * np.pi, K)
    x = np.zeros((K, 12))
    x[:, N], x[:, E], x[:, H] = np.cos(t), np.sin(t), 2.0 - t / np.pi
    x[:, PSI] = t + np.pi
    x[:, PHI] = 0.1 * np.sin(3 * t)
    return x


def test_animation_frames_draw_their_states():
    states = _spiral_states(50)
    anim = animation.animate_flight(states, max_frames=7, arm=0.3)
    assert isinstance(anim, FuncAnimation)
    frames = anim.frame_indices
    assert frames[0] == 0 and frames[-1] == 49 and len(frames) == 7 and np.all(np.diff(frames) > 0)
    artists = anim._func(3)                         # draw frame 3
    flown, arms = artists[0], artists[1:5]
    k = frames[3]
    body = animation.body_frame(states[k], arm=0.3)
    for i, line in enumerate(arms):
        xs, ys, zs = line.get_data_3d()
        np.testing.assert_allclose([xs[1], ys[1], zs[1]], body["rotors"][i])
    assert len(flown.get_data_3d()[0]) == k + 1
    assert artists[-1].get_text() == f"k = {k}"
    html = anim.to_jshtml()
    assert html.count("data:image/png;base64") == 7  # one embedded frame per drawn sample


def test_animation_of_a_short_run_stops_at_non_finite_states():
    states = _spiral_states(10)
    states[6:] = np.nan                              # a run that blew up
    anim = animation.animate_flight(states, max_frames=100, t=0.1 * np.arange(10))
    assert list(anim.frame_indices) == [0, 1, 2, 3, 4, 5]
    assert anim._func(5)[-1].get_text() == "t = 0.5 s"
    anim.to_jshtml()


def test_animation_draws_on_given_axes():
    from contractive_mpc import plotting

    fig, ax = plotting.new_figure(subplot_kw={"projection": "3d"})
    landmark, = ax.plot([0.0], [0.0], [0.0], "k+")
    anim = animation.animate_flight(_spiral_states(8), ax=ax, max_frames=3)
    assert landmark in ax.lines and len(ax.lines) > 1
    anim.to_jshtml()
    _, flat = plotting.new_figure()
    with pytest.raises(ValueError, match="3-D"):
        animation.animate_flight(_spiral_states(8), ax=flat)


def test_animation_rejects_bad_arguments():
    with pytest.raises(ValueError, match="shape"):
        animation.animate_flight(np.zeros((5, 3)))
    with pytest.raises(ValueError, match="max_frames"):
        animation.animate_flight(_spiral_states(5), max_frames=0)
    with pytest.raises(ValueError, match="times"):
        animation.animate_flight(_spiral_states(5), t=np.arange(4))


def test_to_html_needs_nothing_from_the_network():
    """matplotlib's player links Font Awesome from a CDN; ``to_html`` drops every link to another host
    and draws each icon the player uses with an inline glyph rule."""
    import re

    x = np.zeros((6, 12))
    x[:, 0] = np.arange(6)
    anim = animation.animate_flight(x, max_frames=3)
    raw = anim.to_jshtml()
    html = animation.to_html(anim)
    external = r"""(?:src|href)\s*=\s*["']?(?:https?:)?//"""
    assert re.search(external, raw), "matplotlib's player no longer links anything: the test is moot"
    assert not re.search(external, html)
    icons = set(re.findall(r'class="fa ([a-z-]+)', raw))
    assert len(icons) >= 8  # the player's buttons
    for icon in icons:
        assert re.search(rf"\.{icon}::before \{{ content: \"[^\"]+\"", html), icon
    assert html.count("<img") == raw.count("<img") and "anim-buttons" in html
