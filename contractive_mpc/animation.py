"""Animation of a quadcopter flight: the path, and the body axes at each sampling instant.

The drawing uses the same map axes as :func:`contractive_mpc.plotting.plot_path`: ``x`` = east,
``y`` = north, ``z`` = altitude ``h`` (a right-handed frame). The attitude is that of the state
(43): body axes x forward, y right, z down, rotated from the inertial north-east-down frame by
the Euler angles roll ``phi``, pitch ``theta`` and yaw ``psi`` (the rotation whose rows are the
position kinematics of (45)).

The rotors sit where the torque rows of (45) put them: the roll torque is proportional to
``-Omega_0^2 - Omega_1^2 + Omega_2^2 + Omega_3^2`` and the pitch torque to
``Omega_0^2 - Omega_1^2 - Omega_2^2 + Omega_3^2``; with the thrust along ``-z`` that places rotor
0 front right, 1 rear right, 2 rear left and 3 front left, each on an arm at 45 degrees
(:data:`ROTOR_ANGLES`).

Usage in a notebook::

    from IPython.display import HTML
    from contractive_mpc import animation

    anim = animation.animate_flight(result, max_frames=60)
    HTML(animation.to_html(anim))

:func:`to_html` is matplotlib's ``anim.to_jshtml()`` made self-contained: matplotlib's player loads
its button icons (Font Awesome) from a CDN, so offline, or on a page that must not reach the
network, the buttons would be blank and the browser would log a failed request; here the icons are
text glyphs styled inline, and the page needs nothing from the internet.

The figure is made with :func:`contractive_mpc.plotting.new_figure`, outside ``pyplot``, so the
notebook shows the animation only, not a stray still of its last frame.
"""

from __future__ import annotations

import re

import numpy as np
from matplotlib.animation import FuncAnimation

from . import plotting

__all__ = ["ROTOR_ANGLES", "animate_flight", "body_frame", "rotation_matrix", "to_html"]

#: Angle of each rotor's arm from the body x-axis towards the body y-axis (rad): rotor 0 front
#: right, 1 rear right, 2 rear left, 3 front left (see the module docstring).
ROTOR_ANGLES = np.deg2rad([45.0, 135.0, -135.0, -45.0])

# (north, east, down) -> map axes (east, north, up)
_NED_TO_MAP = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def rotation_matrix(phi: float, theta: float, psi: float) -> np.ndarray:
    """Rotation from body axes to the inertial north-east-down frame, ``R = R_z(psi) R_y(theta) R_x(phi)``.

    Parameters
    ----------
    phi, theta, psi : float
        Roll, pitch and yaw (rad), the states 7-9 of (43).

    Returns
    -------
    numpy.ndarray, shape (3, 3)
        ``R`` with ``v_ned = R @ v_body``; its columns are the body axes in north-east-down
        coordinates, and ``R @ [u, v, w]`` is the velocity of the first three rows of (45)
        (with ``h = -z``).
    """
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    return np.array([
        [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
        [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
        [-st, sf * ct, cf * ct],
    ])


def body_frame(x, *, arm: float = 0.24) -> dict[str, np.ndarray]:
    """The body of the quadcopter at state ``x`` in map coordinates (east, north, up).

    Parameters
    ----------
    x : array_like, shape (12,) or (nx >= 9,)
        A state (43): ``x[:3]`` the position ``(n, e, h)`` (m), ``x[6:9]`` the Euler angles (rad).
    arm : float, optional
        Length of the drawn arms, centre to rotor (m); the model's is 0.24 m. Pass a larger
        value to see the attitude on a path that spans many metres.

    Returns
    -------
    dict
        ``"centre"``, shape (3,): the centre of gravity; ``"axes"``, shape (3, 3): the unit body
        axes x (forward), y (right), z (down) as rows; ``"rotors"``, shape (4, 3): the rotor
        positions in the order of the inputs (44), at distance ``arm`` from the centre.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.shape[0] < 9:
        raise ValueError(f"x: expected a state of at least 9 entries (position, velocity, Euler angles), "
                         f"got shape {x.shape}")
    if not np.all(np.isfinite(x[:9])):
        raise ValueError("x: position and attitude must be finite")
    n, e, h = x[:3]
    axes = (_NED_TO_MAP @ rotation_matrix(*x[6:9])).T  # rows: body x, y, z in map coordinates
    centre = np.array([e, n, h])
    directions = np.cos(ROTOR_ANGLES)[:, None] * axes[0] + np.sin(ROTOR_ANGLES)[:, None] * axes[1]
    return {"centre": centre, "axes": axes, "rotors": centre + arm * directions}


def animate_flight(result, *, reference=None, t=None, max_frames: int = 60, arm: float | None = None,
                   speed: float = 8.0, title: str = "", ax=None, figsize=(6.4, 5.2), dpi: int = 80) -> FuncAnimation:
    """An animation of a flight: the path so far, the reference, and the vehicle's body at each frame.

    Each frame draws the vehicle at one sampling instant: the four arms (the front pair in the
    heading color), the body x-axis (heading, forward) and the thrust axis (``-z``, up at
    hover), the path flown up to that instant, and the time. Render it in a notebook with
    ``IPython.display.HTML(animation.to_html(anim))``, or save it with ``anim.save("flight.gif")``.

    Parameters
    ----------
    result : SimulationResult or array_like, shape (K, >= 9)
        A closed-loop run (its states ``x[:K]``, reference ``x_ref`` and times ``t``), or the
        states themselves.
    reference : array_like, shape (K, >= 3), optional
        Reference positions ``(n, e, h)`` (m); the result's ``x_ref`` by default. Drawn dashed.
    t : array_like, shape (K,), optional
        Times (s) for the label; the result's ``t`` by default, else the sample index.
    max_frames : int, optional
        At most this many frames, evenly spaced over the run (the last state always included).
        Rendering takes roughly 0.1 s per frame.
    arm : float, optional
        Drawn arm length (m); by default 6 % of the largest extent of the path, and at least
        the model's 0.24 m, so the attitude stays visible on a long path.
    speed : float, optional
        Playback speed relative to real time when times are known (8: a 40 s flight plays in
        5 s); without times a frame lasts 100 ms.
    title : str, optional
        Title of the axes.
    ax : mpl_toolkits.mplot3d.axes3d.Axes3D, optional
        A 3-D axes to draw on, for example one on which landmarks are already drawn (the
        axis limits are set here, from the path and the reference). By default a new figure
        outside ``pyplot`` (:func:`contractive_mpc.plotting.new_figure`) of size ``figsize``.
    figsize : tuple of float, optional
        Size (inches) of the new figure when ``ax`` is not given.
    dpi : int, optional
        Resolution of the rendered frames (:func:`to_html` embeds one PNG per frame).

    Returns
    -------
    matplotlib.animation.FuncAnimation
        The animation; ``anim.frame_indices`` holds the sample index drawn in each frame.
    """
    if hasattr(result, "x") and hasattr(result, "t"):
        K = int(np.asarray(result.t).shape[0])
        states = np.asarray(result.x, dtype=float)[:K]
        reference = result.x_ref if reference is None else reference
        t = result.t if t is None else t
    else:
        states = np.asarray(result, dtype=float)
        if states.ndim != 2 or states.shape[1] < 9:
            raise ValueError(f"result: expected a SimulationResult or states of shape (K, >= 9), got {states.shape}")
        K = states.shape[0]
    if K < 1:
        raise ValueError("result: no states to animate")
    if int(max_frames) < 1:
        raise ValueError(f"max_frames: expected a positive integer, got {max_frames!r}")
    times = np.arange(K, dtype=float) if t is None else np.asarray(t, dtype=float).reshape(-1)
    if times.shape[0] != K:
        raise ValueError(f"t: expected {K} times, got {times.shape[0]}")
    if reference is not None:
        reference = np.asarray(reference, dtype=float)[:K, :3]
    finite = np.all(np.isfinite(states[:, :9]), axis=1)
    K = int(np.argmin(finite)) if not finite.all() else K  # stop at the first non-finite state
    if K < 1:
        raise ValueError("result: the first state is not finite")
    frames = np.unique(np.linspace(0, K - 1, min(int(max_frames), K)).round().astype(int))

    path = states[:K, [1, 0, 2]]  # map axes: east, north, up
    extent = np.ptp(np.vstack([path] + ([reference[:K, [1, 0, 2]]] if reference is not None else [])), axis=0)
    arm = max(0.24, 0.06 * float(extent.max())) if arm is None else float(arm)
    if float(speed) <= 0:
        raise ValueError(f"speed: expected a positive number, got {speed!r}")
    step = (times[frames[-1]] - times[frames[0]]) / (frames.size - 1) if frames.size > 1 else 0.0
    interval = 100.0 if t is None or step <= 0 else max(20.0, 1000.0 * step / float(speed))  # ms per frame

    with plotting.style():
        if ax is None:
            fig, ax = plotting.new_figure(figsize=figsize, subplot_kw={"projection": "3d"})
        elif getattr(ax, "name", "") != "3d":
            raise ValueError("ax: expected a 3-D axes (projection='3d')")
        fig = ax.figure
        fig.set_dpi(dpi)
        if reference is not None:
            ax.plot(reference[:K, 1], reference[:K, 0], reference[:K, 2], **plotting.REFERENCE_STYLE)
        ax.plot(path[:, 0], path[:, 1], path[:, 2], color="0.8", linewidth=0.8, zorder=1)
        flown, = ax.plot([], [], [], color=plotting.ALGORITHM_COLORS["iterated"], linewidth=1.6, label="flown")
        front = plotting.AXIS_COLORS["north"]
        arms = [ax.plot([], [], [], color=front if i in (0, 3) else "0.15", linewidth=2.2)[0] for i in range(4)]
        heading, = ax.plot([], [], [], color=front, linewidth=1.4, label="body $x$ (heading)")
        thrust, = ax.plot([], [], [], color=plotting.AXIS_COLORS["up"], linewidth=1.4, label="thrust axis ($-z$)")
        rotors, = ax.plot([], [], [], "o", color="0.15", markersize=3)
        label = ax.text2D(0.02, 0.95, "", transform=ax.transAxes)
        extra = [p[:, :3] for p in ([reference[:K]] if reference is not None else [])]
        plotting.equal_aspect_3d(ax, states[:K, :3], *extra, zoom=0.85)
        ax.set_xlabel("east $e$ [m]")
        ax.set_ylabel("north $n$ [m]")
        ax.set_zlabel("altitude $h$ [m]")
        ax.legend(loc="upper right", fontsize=8)
        if title:
            ax.set_title(title)

    def draw(frame: int):
        k = int(frames[frame])
        body = body_frame(states[k], arm=arm)
        c, rot = body["centre"], body["rotors"]
        flown.set_data_3d(path[:k + 1, 0], path[:k + 1, 1], path[:k + 1, 2])
        for i, line in enumerate(arms):
            line.set_data_3d([c[0], rot[i, 0]], [c[1], rot[i, 1]], [c[2], rot[i, 2]])
        tip = c + 1.8 * arm * body["axes"][0]
        heading.set_data_3d([c[0], tip[0]], [c[1], tip[1]], [c[2], tip[2]])
        top = c - 1.2 * arm * body["axes"][2]
        thrust.set_data_3d([c[0], top[0]], [c[1], top[1]], [c[2], top[2]])
        rotors.set_data_3d(rot[:, 0], rot[:, 1], rot[:, 2])
        label.set_text(f"t = {times[k]:.1f} s" if t is not None else f"k = {k}")
        return [flown, *arms, heading, thrust, rotors, label]

    draw(0)
    anim = FuncAnimation(fig, draw, frames=len(frames), interval=interval, blit=False)
    anim.frame_indices = frames
    return anim


# matplotlib's player (matplotlib/_animation_data.py) names its icons with Font Awesome classes and
# links the stylesheet from a CDN; these glyphs stand in for them (DejaVu and most system fonts have
# them), in the order of the player's buttons.
_ICON_GLYPHS = {
    "fa-minus": "\\2212", "fa-fast-backward": "\\275A\\25C0\\25C0", "fa-step-backward": "\\275A\\25C0",
    "fa-play": "\\25B6", "fa-pause": "\\275A\\275A", "fa-step-forward": "\\25B6\\275A",
    "fa-fast-forward": "\\25B6\\25B6\\275A", "fa-plus": "+",
}
#: A ``<link>`` to a stylesheet on another host (``http://``, ``https://`` or ``//``).
_EXTERNAL_LINK = re.compile(r"""<link\b[^>]*\bhref\s*=\s*["']?(?:https?:)?//[^>]*>""", flags=re.IGNORECASE)


def _icon_style() -> str:
    rules = "\n".join(f'.anim-buttons .{cls}::before {{ content: "{glyph}"; }}' for cls, glyph in _ICON_GLYPHS.items())
    return ("<style>\n.anim-buttons .fa { font-style: normal; display: inline-block; min-width: 1.2em; }\n"
            ".anim-buttons .fa-flip-horizontal { transform: scaleX(-1); }\n" + rules + "\n</style>")


def to_html(anim: FuncAnimation, **kwargs) -> str:
    """The animation as one self-contained HTML block with play controls, nothing loaded from the network.

    matplotlib's ``anim.to_jshtml(**kwargs)`` without its link to the Font Awesome stylesheet on a
    CDN (every ``<link>`` to another host is removed), and with an inline style that draws the
    buttons' icons as text glyphs instead.

    Parameters
    ----------
    anim : matplotlib.animation.Animation
        The animation, for example from :func:`animate_flight`.
    **kwargs
        Passed on to ``anim.to_jshtml`` (``fps``, ``embed_frames``, ``default_mode``).

    Returns
    -------
    str
        The HTML; show it in a notebook with ``IPython.display.HTML(to_html(anim))``.
    """
    return _icon_style() + _EXTERNAL_LINK.sub("", anim.to_jshtml(**kwargs))
