"""One plot style for every figure of the package: the CLI's figures, the lessons, the comparisons.

The same algorithm has the same color and line style in every figure, and so has the same
axis (north, east, up), so a reader who learned the colors in Fig. 1 reads Fig. 5 without a
legend hunt. Colors are the Okabe-Ito palette (distinguishable with the common kinds of
color blindness); the line styles differ too, so a greyscale print still separates them.

Usage
-----
::

    from contractive_mpc import plotting

    with plotting.style():
        fig, ax = plotting.new_figure()
        ax.plot(t, x, **plotting.algorithm_style("iterated"))
        plotting.add_caption(fig, "Scenario ..., seed 0")
        plotting.save_figure(fig, "figures/fig2_position.png")

Plot helpers
------------
The figures of :mod:`contractive_mpc.figures` and the lessons draw the same quantities with the
same helpers. Each takes the :class:`~matplotlib.axes.Axes` to draw on and either a
:class:`~contractive_mpc.simulation.SimulationResult` or plain arrays (time first), and returns
the artists it drew:

- :func:`plot_positions`: ``n``, ``e``, ``h`` against time on three axes, with the reference;
- :func:`plot_path`: the path in 3-D (or seen from above on 2-D axes), optionally with the
  heading (body x-axis) as arrows;
- :func:`plot_rotor_speeds`: the four rotor speeds with the hover speed marked;
- :func:`plot_costs`: ``J(k)`` and its bound ``J0(k)``;
- :func:`plot_position_errors`: one curve of the Euclidean position error;
- :func:`equal_aspect_3d`: the same scale on the three axes of a 3-D path.

Horizons of one algorithm get :func:`horizon_style`, rotors :func:`rotor_style`.

:func:`new_figure` returns a :class:`matplotlib.figure.Figure` that is *not* registered with
``pyplot``: building figures this way needs no display, does not change the backend a
notebook uses, and does not leak figures (no ``plt.close`` to forget). In a notebook the
returned figure displays itself when it is the value of a cell. :func:`save_figure` draws
it with the Agg canvas.
"""

from __future__ import annotations

import textwrap
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = [
    "AFTER_TOUCHDOWN_COLOR", "ALGORITHM_COLORS", "ALGORITHM_LABELS", "ALGORITHM_LINESTYLES", "AXIS_COLORS",
    "AXIS_LABELS", "DPI", "FIGSIZE", "HORIZON_COLORS", "HORIZON_LINESTYLES", "HOVER_STYLE", "POSITION_LABELS",
    "REFERENCE_STYLE", "ROTOR_COLORS", "ROTOR_LINESTYLES", "RC_PARAMS", "TIME_LABEL", "add_caption",
    "algorithm_style", "axis_style", "blank_figure", "equal_aspect_3d", "horizon_style", "new_figure",
    "plot_costs", "plot_path", "plot_position_errors", "plot_positions", "plot_rotor_speeds", "rotor_style",
    "save_figure", "style",
]

#: Slide size (inches): 16:9, 1200 x 675 pixels at :data:`DPI`.
FIGSIZE = (8.0, 4.5)
DPI = 150

#: Okabe-Ito colors, one per algorithm of the package (the keys of ``ALGORITHMS``).
ALGORITHM_COLORS = {
    "plain": "#E69F00",  # orange
    "contractive": "#0072B2",  # blue
    "tube": "#009E73",  # bluish green
    "iterated": "#CC79A7",  # reddish purple
    "nlp": "#7F7F7F",  # grey: the full NLP NMPC baseline of Sec. 5.3
}
ALGORITHM_LINESTYLES = {"plain": "-", "contractive": "--", "tube": "-.", "iterated": "-", "nlp": ":"}
ALGORITHM_LABELS = {
    "plain": "plain NMPC (14)",
    "contractive": "contractive NMPC (15)-(17)",
    "tube": "tube-robust NMPC (19)-(22)",
    "iterated": "iterated robust NMPC (Alg. 2)",
    "nlp": "NLP NMPC (CasADi + IPOPT)",
}

#: Colors of the inertial axes (north, east, up): wind components, positions, errors.
AXIS_COLORS = {"north": "#D55E00", "east": "#56B4E9", "up": "#332288"}  # vermillion, sky blue, indigo
AXIS_LABELS = {"north": "north", "east": "east", "up": "up"}
AXES = ("north", "east", "up")

#: The reference trajectory: thin, black, dashed, drawn under the closed-loop curves.
REFERENCE_STYLE = {"color": "black", "linestyle": (0, (4, 3)), "linewidth": 1.2, "label": "reference", "zorder": 1}

#: Prediction horizons of one algorithm (Fig. 2(d), Fig. 5): a dark-to-light viridis ramp, so the
#: order of the colors is the order of N, and a line style each for greyscale prints.
HORIZON_COLORS = {3: "#440154", 5: "#375a8c", 10: "#21918c", 15: "#2fb47c", 20: "#6ece58"}
HORIZON_LINESTYLES = {3: "-", 5: "--", 10: "-.", 15: (0, (6, 1.5, 1, 1.5, 1, 1.5)), 20: ":"}

#: The four rotors Omega_0 .. Omega_3 of (44): colors (Okabe-Ito) and line styles, so overlapping
#: curves stay apart.
ROTOR_COLORS = ("#D55E00", "#0072B2", "#009E73", "#CC79A7")
ROTOR_LINESTYLES = ("-", "--", "-.", ":")

#: The hover rotor speed: a grey horizontal line under the rotor speeds.
HOVER_STYLE = {"color": "0.35", "linestyle": (0, (1, 2)), "linewidth": 1.4, "zorder": 1}

#: The part of a path flown after touchdown (no ground contact in the model): light grey.
AFTER_TOUCHDOWN_COLOR = "0.65"

#: Matplotlib settings applied by :func:`style`; every font is at least 11 pt at :data:`FIGSIZE`.
RC_PARAMS = {
    "figure.figsize": FIGSIZE,
    "figure.dpi": 100,
    "savefig.dpi": DPI,
    "savefig.facecolor": "white",
    "font.size": 12,
    "axes.titlesize": 14,
    "axes.labelsize": 13,
    "xtick.labelsize": 11,
    "ytick.labelsize": 11,
    "legend.fontsize": 11,
    "legend.framealpha": 0.9,
    "lines.linewidth": 1.8,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "figure.constrained_layout.use": True,
}

CAPTION_FONTSIZE = 11


@contextmanager
def style() -> Iterator[None]:
    """Context manager applying :data:`RC_PARAMS`; build *and* save a figure inside it."""
    with matplotlib.rc_context(RC_PARAMS):
        yield


def algorithm_style(name: str, **overrides) -> dict:
    """Line keyword arguments (color, linestyle, label) of an algorithm, e.g. ``"iterated"``.

    Parameters
    ----------
    name : str
        A key of :data:`ALGORITHM_COLORS` (``"plain"``, ``"contractive"``, ``"tube"``,
        ``"iterated"``, ``"nlp"``).
    **overrides
        Keyword arguments that replace or extend the defaults (e.g. ``label="N = 10"``).

    Raises
    ------
    KeyError
        For an unknown name; the message lists the known ones.
    """
    if name not in ALGORITHM_COLORS:
        raise KeyError(f"unknown algorithm {name!r}; known: {', '.join(ALGORITHM_COLORS)}")
    kw = {"color": ALGORITHM_COLORS[name], "linestyle": ALGORITHM_LINESTYLES[name], "label": ALGORITHM_LABELS[name]}
    kw.update(overrides)
    return kw


def axis_style(name: str, **overrides) -> dict:
    """Line keyword arguments (color, label) of an inertial axis: ``"north"``, ``"east"`` or ``"up"``."""
    if name not in AXIS_COLORS:
        raise KeyError(f"unknown axis {name!r}; known: {', '.join(AXIS_COLORS)}")
    kw = {"color": AXIS_COLORS[name], "label": AXIS_LABELS[name]}
    kw.update(overrides)
    return kw


def horizon_style(N: int, **overrides) -> dict:
    """Line keyword arguments (color, linestyle, label ``"N = <N>"``) of a prediction horizon.

    Parameters
    ----------
    N : int
        Horizon; 3, 5, 10, 15 and 20 have fixed colors (:data:`HORIZON_COLORS`), other values
        are placed on the same viridis ramp.
    **overrides
        Keyword arguments that replace or extend the defaults.
    """
    N = int(N)
    if N in HORIZON_COLORS:
        color, linestyle = HORIZON_COLORS[N], HORIZON_LINESTYLES[N]
    else:
        color = matplotlib.colors.to_hex(matplotlib.colormaps["viridis"](min(0.85, 0.04 * N)))
        linestyle = "-"
    kw = {"color": color, "linestyle": linestyle, "label": f"N = {N}"}
    kw.update(overrides)
    return kw


def rotor_style(i: int, **overrides) -> dict:
    r"""Line keyword arguments (color, linestyle, label ``$\Omega_i$``) of rotor ``i`` in 0 .. 3."""
    i = int(i)
    if not 0 <= i < len(ROTOR_COLORS):
        raise KeyError(f"unknown rotor {i!r}; known: 0 .. {len(ROTOR_COLORS) - 1}")
    kw = {"color": ROTOR_COLORS[i], "linestyle": ROTOR_LINESTYLES[i], "label": rf"$\Omega_{i}$"}
    kw.update(overrides)
    return kw


def blank_figure(*, figsize=None) -> Figure:
    """A figure outside ``pyplot`` without axes, for layouts :func:`new_figure` does not make.

    Add axes with ``fig.add_subplot`` or ``fig.add_gridspec`` (e.g. a 3-D panel beside 2-D
    ones). Call inside :func:`style`.
    """
    fig = Figure(figsize=figsize or FIGSIZE)
    FigureCanvasAgg(fig)
    return fig


def new_figure(nrows: int = 1, ncols: int = 1, *, figsize=None, **subplot_kw) -> tuple[Figure, object]:
    """A figure outside ``pyplot`` and its axes (as :meth:`Figure.subplots` returns them).

    Call inside :func:`style` so the fonts and the layout engine are the package's.
    """
    fig = Figure(figsize=figsize or FIGSIZE)
    FigureCanvasAgg(fig)  # Agg canvas: renders without a display, whatever pyplot's backend is
    axes = fig.subplots(nrows, ncols, **subplot_kw)
    return fig, axes


def add_caption(fig: Figure, text: str, *, width: int = 100) -> None:
    """Write a caption under the axes, wrapped to ``width`` characters per line.

    At :data:`FIGSIZE` and 11 pt about 105 characters fit on a line; 100 leaves a margin.

    The figure's constrained layout keeps room for it (it is a figure-level x label).
    Keep captions to one or two lines at slide size; put long texts (``Scenario.caption()``)
    into the figure's data file and ``figures/README.md`` instead.
    """
    fig.supxlabel(textwrap.fill(text, width), fontsize=CAPTION_FONTSIZE, x=0.01, ha="left", color="0.25")


def save_figure(fig: Figure, path) -> Path:
    """Save ``fig`` as PNG at :data:`DPI` (creating the folder), and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path


# ---------------------------------------------------------------------------------------------
# Plot helpers: one way to draw each quantity of a closed-loop run
# ---------------------------------------------------------------------------------------------

#: Axis labels with units, used by the helpers below.
TIME_LABEL = "time $t$ [s]"
POSITION_LABELS = ("north $n$ [m]", "east $e$ [m]", "altitude $h$ [m]")


def _is_result(source) -> bool:
    """Duck-typed check for a :class:`~contractive_mpc.simulation.SimulationResult`."""
    return all(hasattr(source, name) for name in ("t", "x", "x_ref", "u", "J", "J0"))


def _vector(name: str, values, length: int | None = None) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1 or (length is not None and arr.shape[0] != length):
        want = "(K,)" if length is None else f"({length},)"
        raise ValueError(f"{name}: expected shape {want}, got {arr.shape}")
    return arr


def _matrix(name: str, values, rows: int, cols: int | None) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 2 or arr.shape[0] != rows or (cols is not None and arr.shape[1] != cols):
        raise ValueError(f"{name}: expected shape ({rows}, {cols if cols is not None else 'n'}), got {arr.shape}")
    return arr


def plot_positions(axes, t, position=None, reference=None, **line_kw) -> list:
    """North, east and altitude against time, one inertial axis per panel, with the reference.

    Parameters
    ----------
    axes : sequence of three matplotlib.axes.Axes
        Panels for ``n``, ``e`` and ``h`` (top to bottom); the time label goes on the last.
    t : numpy.ndarray, shape (K,), or SimulationResult
        Times (s). Given a :class:`~contractive_mpc.simulation.SimulationResult`, ``position``
        and ``reference`` default to its ``x[:K, :3]`` and ``x_ref[:, :3]``.
    position : array_like, shape (K, 3), optional
        Closed-loop position ``(n, e, h)`` (m). Required when ``t`` is an array.
    reference : array_like, shape (K, 3), optional
        Reference position (m), drawn with :data:`REFERENCE_STYLE`; omitted when None.
    **line_kw
        Keyword arguments of the closed-loop lines (e.g. ``label``, ``color``). By default each
        panel uses its axis color (:data:`AXIS_COLORS`) and the label ``"closed loop"``.

    Returns
    -------
    list of matplotlib.lines.Line2D
        The closed-loop lines, one per panel.
    """
    if _is_result(t):
        res = t
        K = res.t.shape[0]
        position = res.x[:K, :3] if position is None else position
        reference = res.x_ref[:, :3] if reference is None else reference
        t = res.t
    t = _vector("t", t)
    if position is None:
        raise ValueError("position: required when t is an array")
    position = _matrix("position", position, t.shape[0], 3)
    reference = None if reference is None else _matrix("reference", reference, t.shape[0], 3)
    if len(axes) != 3:
        raise ValueError(f"axes: expected three Axes (north, east, up), got {len(axes)}")
    lines = []
    for j, (ax, axis) in enumerate(zip(axes, AXES, strict=True)):
        if reference is not None:
            ax.plot(t, reference[:, j], **REFERENCE_STYLE)
        kw = {"color": AXIS_COLORS[axis], "label": "closed loop"}
        kw.update(line_kw)
        lines.extend(ax.plot(t, position[:, j], **kw))
        ax.set_ylabel(POSITION_LABELS[j])
        ax.set_xlim(t[0], t[-1])
    axes[-1].set_xlabel(TIME_LABEL)
    return lines


def plot_path(ax, position, reference=None, *, psi=None, heading_every: int | None = None,
              arrow_length: float = 0.4, touchdown_index: int | None = None, **line_kw) -> list:
    """The flown path in 3-D, or seen from above on 2-D axes, optionally with the heading.

    The axes are a map: ``x`` = east, ``y`` = north, ``z`` = altitude ``h`` (a right-handed
    frame, so a turn seen from above turns the way it does in the sky).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        A 3-D axes (``projection="3d"``) or a 2-D one (top view, equal aspect).
    position : array_like, shape (K, 3), or SimulationResult
        Positions ``(n, e, h)`` (m). Given a result: its ``x[:K, :3]``; ``reference`` and
        ``psi`` then default to its ``x_ref[:, :3]`` and its yaw ``x[:K, 8]``.
    reference : array_like, shape (K, 3), optional
        Reference path (m), drawn with :data:`REFERENCE_STYLE`.
    psi : array_like, shape (K,), optional
        Yaw (rad) for the heading arrows.
    heading_every : int or array_like of int, optional
        Draw the body x-axis ``[cos psi, sin psi]`` (north, east) as an arrow at every
        ``heading_every``-th sample, or at the given sample indices (with level attitude it
        is the horizontal heading). No arrows when None.
    arrow_length : float, optional
        Arrow length (m).
    touchdown_index : int, optional
        Samples from this index on (after touchdown) are drawn in light grey
        (:data:`AFTER_TOUCHDOWN_COLOR`) with the label ``"after touchdown"``.
    **line_kw
        Keyword arguments of the path line; by default the iterated algorithm's color and the
        label ``"closed loop"``.

    Returns
    -------
    list
        The artists drawn (lines and the arrows' quiver).
    """
    if _is_result(position):
        res = position
        K = res.t.shape[0]
        reference = res.x_ref[:, :3] if reference is None else reference
        psi = res.x[:K, 8] if psi is None else psi
        position = res.x[:K, :3]
    position = np.asarray(position, dtype=float)
    if position.ndim != 2 or position.shape[1] != 3:
        raise ValueError(f"position: expected shape (K, 3), got {position.shape}")
    K = position.shape[0]
    three_d = getattr(ax, "name", "") == "3d"

    def coords(p):  # map axes: east, north (, up)
        return (p[:, 1], p[:, 0], p[:, 2]) if three_d else (p[:, 1], p[:, 0])

    artists = []
    if reference is not None:
        reference = _matrix("reference", reference, K, 3)
        artists.extend(ax.plot(*coords(reference), **REFERENCE_STYLE))
    kw = {"color": ALGORITHM_COLORS["iterated"], "label": "closed loop", "zorder": 2}
    kw.update(line_kw)
    end = K if touchdown_index is None else min(max(int(touchdown_index), 1), K)
    artists.extend(ax.plot(*coords(position[:end]), **kw))
    if end < K:
        after = {"color": AFTER_TOUCHDOWN_COLOR, "linewidth": kw.get("linewidth", 1.4), "label": "after touchdown",
                 "zorder": 1}
        artists.extend(ax.plot(*coords(position[end - 1:]), **after))
    if heading_every is not None:
        if psi is None:
            raise ValueError("psi: required for heading arrows")
        psi = _vector("psi", psi, K)
        idx = (np.arange(0, K, int(heading_every)) if np.ndim(heading_every) == 0
               else np.asarray(heading_every, dtype=int))
        p = position[idx]
        de, dn = np.sin(psi[idx]), np.cos(psi[idx])  # body x-axis (north, east) = (cos psi, sin psi)
        style = {"color": "black", "label": "heading (body $x$-axis)"}
        if three_d:
            artists.append(ax.quiver(p[:, 1], p[:, 0], p[:, 2], de, dn, np.zeros_like(de), length=arrow_length,
                                     normalize=True, arrow_length_ratio=0.35, linewidth=1.1, **style))
        else:
            artists.append(ax.quiver(p[:, 1], p[:, 0], de * arrow_length, dn * arrow_length, angles="xy",
                                     scale_units="xy", scale=1.0, width=0.004, zorder=3, **style))
    ax.set_xlabel("east $e$ [m]")
    ax.set_ylabel("north $n$ [m]")
    if three_d:
        ax.set_zlabel("altitude $h$ [m]")
    else:
        ax.set_aspect("equal", adjustable="box")
    return artists


def plot_rotor_speeds(ax, t, u=None, *, hover_speed: float | None = None, **line_kw) -> list:
    """The four rotor speeds against time, with the hover speed marked.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    t : numpy.ndarray, shape (K,), or SimulationResult
        Times (s). Given a result, ``u`` defaults to its ``u`` and ``hover_speed`` to its
        reference input ``u_ref[0, 0]`` (the hover speed, docs/design.md, decision 1).
    u : array_like, shape (K, 4), optional
        Rotor speeds ``Omega_0 .. Omega_3`` (rad/s).
    hover_speed : float, optional
        Drawn as a horizontal line (:data:`HOVER_STYLE`) when given.
    **line_kw
        Keyword arguments for every rotor line (e.g. ``linewidth``); colors, styles and labels
        come from :func:`rotor_style`.

    Returns
    -------
    list of matplotlib.lines.Line2D
        The four rotor lines.
    """
    if _is_result(t):
        res = t
        u = res.u if u is None else u
        if hover_speed is None and res.u_ref.shape[0]:
            hover_speed = float(res.u_ref[0, 0])
        t = res.t
    t = _vector("t", t)
    if u is None:
        raise ValueError("u: required when t is an array")
    u = _matrix("u", u, t.shape[0], 4)
    if hover_speed is not None:
        ax.axhline(float(hover_speed), label=rf"hover $\bar\Omega$ = {float(hover_speed):.1f} rad/s", **HOVER_STYLE)
    lines = []
    for i in range(4):
        lines.extend(ax.plot(t, u[:, i], **rotor_style(i, **line_kw)))
    ax.set_xlim(t[0], t[-1])
    ax.set_xlabel(TIME_LABEL)
    ax.set_ylabel(r"rotor speed $\Omega_i$ [rad/s]")
    return lines


def plot_costs(ax, t, J=None, J0=None, *, log: bool = True, algorithm: str = "iterated", **line_kw) -> list:
    """The optimal cost ``J(k)`` and its bound ``J0(k)`` (the cost of the warm start, (15)).

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    t : numpy.ndarray, shape (K,), or SimulationResult
        Times (s). Given a result, ``J`` and ``J0`` default to its own.
    J, J0 : array_like, shape (K,), optional
        Costs (12), dimensionless (weighted squares of mixed units).
    log : bool, optional
        Logarithmic y axis (default): the costs span several decades.
    algorithm : str, optional
        Whose color ``J`` is drawn in (:func:`algorithm_style`).
    **line_kw
        Keyword arguments of the ``J`` line.

    Returns
    -------
    list of matplotlib.lines.Line2D
        ``[J0 line, J line]``.
    """
    if _is_result(t):
        res = t
        J = res.J if J is None else J
        J0 = res.J0 if J0 is None else J0
        t = res.t
    t = _vector("t", t)
    if J is None or J0 is None:
        raise ValueError("J, J0: required when t is an array")
    J, J0 = _vector("J", J, t.shape[0]), _vector("J0", J0, t.shape[0])
    bound = ax.plot(t, J0, color="0.2", linestyle=(0, (4, 2)), linewidth=1.4,
                    label=r"$\mathcal{J}_0(k)$: cost of the warm start $\mathbf{u}^0$ (bound (15))", zorder=2)
    kw = algorithm_style(algorithm, linestyle="-", label=r"$\mathcal{J}(k)$: optimal cost", zorder=3)
    kw.update(line_kw)
    cost = ax.plot(t, J, **kw)
    if log:
        ax.set_yscale("log")
    ax.set_xlim(t[0], t[-1])
    ax.set_xlabel(TIME_LABEL)
    ax.set_ylabel("cost (12) [-]")
    return bound + cost


def plot_position_errors(ax, t, error=None, **line_kw):
    """One curve of the position error ``||p(k) - p_ref(k)||`` (m) against time.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    t : numpy.ndarray, shape (K,), or SimulationResult
        Times (s). Given a result, ``error`` defaults to its
        :attr:`~contractive_mpc.simulation.SimulationResult.position_error` and the label to
        ``"<algorithm label>, N = <horizon>"``.
    error : array_like, shape (K,), optional
        Euclidean distance between position and reference position (m).
    **line_kw
        Keyword arguments of the line (``label``, ``color``, ... e.g. from
        :func:`horizon_style` or :func:`algorithm_style`).

    Returns
    -------
    matplotlib.lines.Line2D
    """
    kw = {}
    if _is_result(t):
        res = t
        error = res.position_error if error is None else error
        name = str(res.controller)
        kw = algorithm_style(name) if name in ALGORITHM_COLORS else {}
        kw["label"] = f"{ALGORITHM_LABELS.get(name, name)}, N = {int(res.horizon)}"
        t = res.t
    t = _vector("t", t)
    if error is None:
        raise ValueError("error: required when t is an array")
    error = _vector("error", error, t.shape[0])
    kw.update(line_kw)
    (line,) = ax.plot(t, error, **kw)
    ax.set_xlim(t[0], t[-1])
    ax.set_xlabel(TIME_LABEL)
    ax.set_ylabel("position error [m]")
    return line


def equal_aspect_3d(ax, *positions, min_span: float = 2.0, max_ticks: int = 4, zoom: float = 1.0) -> None:
    """Equal scale on the three axes of a :func:`plot_path` 3-D panel, each at least ``min_span`` wide.

    Parameters
    ----------
    ax : mpl_toolkits.mplot3d.axes3d.Axes3D
    *positions : array_like, shape (K, 3)
        The ``(n, e, h)`` point sets the limits must contain (path, reference, ...).
    min_span : float, optional
        Smallest range of an axis (m), so an almost straight path does not look like noise.
    max_ticks : int, optional
        At most this many ticks per axis, so tick labels do not collide.
    zoom : float, optional
        Size of the box in its axes (below 1 leaves room for tick labels the layout engine does
        not see).
    """
    from matplotlib.ticker import MaxNLocator

    pts = np.vstack([np.asarray(p, dtype=float)[:, :3] for p in positions])
    pts = pts[np.all(np.isfinite(pts), axis=1)][:, [1, 0, 2]]  # map axes: east, north, up
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, span = (lo + hi) / 2, np.maximum(hi - lo, min_span) * 1.05
    lo, hi = centre - span / 2, centre + span / 2
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(span / span.max()), zoom=zoom)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(max_ticks))
