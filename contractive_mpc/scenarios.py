"""The two maneuvers of Section 5: the references, cost weights and wind that go with them.

Every number the paper leaves open lives in this module and nowhere else (docs/design.md,
decision 5). Each :class:`Scenario` carries them in :attr:`Scenario.values`, as
``name -> (value, unit)``, and :meth:`Scenario.caption` prints them, so a figure or a lesson
says which values it used.

Maneuvers
---------
``climb_forward_land`` (Sec. 5.1, eq. (23))
    Start on the ground at rest. Climb at ``hdot = 0.15`` m/s from ``t = 0`` and reach
    ``h = 3`` m at ``t = 20`` s; from ``t = 10`` s also move north at 0.3 m/s (our choice);
    at ``t = 25`` s stop and descend at a constant 0.3 m/s, so that ``h = 0`` at ``t = 35`` s;
    then stay on the ground. Colored wind gusts between -1 N and 1 N act throughout (Fig. 1).
``spiral_descent`` (Sec. 5.2, eq. (24))
    Climb from the ground to 3 m at 0.3 m/s, hover for 5 s, then descend along a helix of
    radius 1.5 m around a fixed vertical axis, one full turn in 40 s at 0.075 m/s, landing on
    the take-off point; rest. Throughout, the yaw reference turns the body x-axis to the
    centre of the spiral (the "looking at a tower" maneuver). All of these values are ours:
    the paper gives only the shape of the maneuver. Without wind, as in the paper: only
    Sec. 5.1 and the caption of Fig. 2 mention wind (docs/design.md, decision 8). The robust
    controllers are still designed for 1 N gusts (:data:`DESIGN_WIND_BOUND`).
``spiral_descent_gusts``
    The same spiral flown in the colored gusts of Sec. 5.1: a variant the paper does not fly,
    kept to show what wind does to Fig. 4.

The reference
-------------
The reference state is *kinematically consistent*: position, yaw and their rates, expressed as
the model's states (43). With a level attitude (``phi = theta = 0``) the position rows of (45)
reduce to

    ndot = cos(psi) u - sin(psi) v,    edot = sin(psi) u + cos(psi) v,    hdot = -w,
    psidot = r,

so the reference body velocities are the inertial path velocity rotated by ``-psi`` and
``w_ref = -hdot_ref`` (the body z-axis points down, footnote 5). The reference input is the
hover input (docs/design.md, decision 1). Position profiles are piecewise linear in time, as the
paper states them (constant climb, forward and landing rates); their rates are
right-continuous, i.e. at a break point the rate of the segment that starts there, which is
the value held over the sampling interval ``[t_k, t_k + Ts)``.

The wind
--------
``d`` is a force at the CG in newtons in the inertial frame (north, east, up), docs/design.md,
decision 4. :func:`colored_wind` draws it once per scenario from a seeded generator, so every
algorithm run on the same :class:`Scenario` sees the same realisation.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from .errors import InvalidInputError
from .models.quadcopter import Quadcopter
from .validation import as_array, nonnegative_float, positive_float, positive_int, weight_matrix
from .validation import seed as check_seed

__all__ = [
    "DESIGN_WIND_BOUND", "SCENARIOS", "Scenario", "climb_forward_land", "colored_wind", "spiral_descent",
    "spiral_descent_gusts",
]

NX = 12  # states (43)
NU = 4  # rotor speeds (44)
ND = 3  # wind force components (north, east, up)

# State indices of (43), named so the reference code reads like the paper.
N_, E_, H_, U_, V_, W_, PHI, THETA, PSI, P_, Q_, R_ = range(NX)

# ---------------------------------------------------------------------------------------------
# Values the paper does not give (docs/design.md, decision 5). Paper values are marked "paper".
# ---------------------------------------------------------------------------------------------

WIND_CORRELATION_TIME = 2.0  # s; time constant of the gusts, read off the smoothness of Fig. 1
# N; the gust bound of Sec. 5.1 ("between -1.0 [N] and 1.0 [N]"), paper. The bound the robust
# controllers are designed for when a scenario flies without wind (the Sec. 5.2 spiral).
DESIGN_WIND_BOUND = 1.0

# Sec. 5.1
CFL_CLIMB_RATE = 0.15  # m/s, paper
CFL_ALTITUDE = 3.0  # m, paper (h_sp); reached at t = 20 s, i.e. 0.15 m/s * 20 s
CFL_T_FORWARD = 10.0  # s, paper says "approximately t = 10"; we take it exactly
CFL_FORWARD_SPEED = 0.3  # m/s, ours: a gentle walking pace, 4.5 m of travel in 15 s
CFL_T_LAND = 25.0  # s, paper
CFL_T_GROUND = 35.0  # s, paper: "after 10 seconds ... back in the ground"; rate 3 m / 10 s = 0.3 m/s
CFL_DURATION = 40.0  # s, ours: 5 s on the ground show that the landing settles

# Eq. (23). Note the weight 0 on psi: the yaw is free in Sec. 5.1 (its reference is 0 anyway).
Q_23 = np.diag([10.0, 1.0, 100.0, 10.0, 0.0, 10.0, 0.0, 10.0, 0.0, 10.0, 0.0, 10.0])
R_23 = np.diag([0.1, 0.1, 0.1, 0.1])

# Sec. 5.2, all ours. Gentle rates: speeds <= 0.3 m/s, yaw rate 0.157 rad/s.
SPI_CLIMB_RATE = 0.3  # m/s
SPI_ALTITUDE = 3.0  # m, the altitude at which the spiral starts
SPI_HOVER_TIME = 5.0  # s at the top before the spiral, so the climb transient settles first
SPI_RADIUS = 1.5  # m
SPI_TURNS = 1.0  # full turns during the descent
SPI_DESCENT_RATE = 0.075  # m/s, 3 m in 40 s
SPI_REST_TIME = 10.0  # s on the ground after touchdown
# The spiral starts where the climb ends, at the take-off point, with the centre SPI_RADIUS due
# north of it: the body x-axis already points at the centre with psi = 0 = psi(x0), so position
# and yaw references are continuous and the vehicle never has to turn on the spot.
SPI_CENTRE = (SPI_RADIUS, 0.0)  # (north, east), m
SPI_PSI_WEIGHT = 10.0  # Q[psi, psi]; eq. (24) has 0 there, see spiral_descent

# Eq. (24).
Q_24 = np.diag([100.0, 1.0, 100.0, 10.0, 0.0, 10.0, 0.0, 10.0, 0.0, 10.0, 0.0, 10.0])
R_24 = np.diag([0.1, 0.1, 0.1, 0.1])
for _m in (Q_23, R_23, Q_24, R_24):
    _m.flags.writeable = False  # shared module constants: scenarios copy them, nobody edits them
del _m


# ---------------------------------------------------------------------------------------------
# Wind
# ---------------------------------------------------------------------------------------------


def _seed(value) -> int:
    """Check a seed for ``numpy.random.default_rng``: an integer in [0, 2**63) (logs store it as int64)."""
    return check_seed("seed", value)


def colored_wind(
    n_steps: int,
    Ts: float,
    *,
    seed: int,
    amplitude: float = 1.0,
    correlation_time: float = 2.0,
    n_channels: int = 3,
) -> np.ndarray:
    """Seeded colored wind gusts, a force in newtons bounded by ``amplitude``.

    Each channel is an independent first-order Gauss-Markov process (white noise through
    a first-order low-pass filter with time constant ``correlation_time``), sampled exactly:

        g[k+1] = a g[k] + sqrt(1 - a^2) xi[k],    a = exp(-Ts / correlation_time),

    started in its stationary distribution ``g[0] ~ N(0, 1)``. Each channel of the realisation
    is then mapped linearly onto ``[-amplitude, amplitude]`` (its minimum to ``-amplitude``,
    its maximum to ``+amplitude``): the wind "varies randomly between -1.0 N and 1.0 N" as in
    Fig. 1 of the paper, spanning the whole band, and ``|d_j| <= amplitude`` holds exactly,
    which is the bound a robust controller is given. The shift leaves a small random mean per
    channel, a steady wind under the gusts.

    Parameters
    ----------
    n_steps : int
        Number of samples, >= 1. Sample ``k`` acts over ``[k Ts, (k + 1) Ts)``.
    Ts : float
        Sampling period (s), > 0.
    seed : int
        Seed of ``numpy.random.default_rng``; the same seed gives the same array.
    amplitude : float, optional
        Bound of every component (N), > 0. Default 1.0 (Sec. 5.1).
    correlation_time : float, optional
        Filter time constant (s), > 0. Default 2.0 s: gusts that change over a few
        seconds, like Fig. 1. Not given by the paper.
    n_channels : int, optional
        Number of independent channels, default 3 (north, east, up).

    Returns
    -------
    numpy.ndarray, shape (n_steps, n_channels)
        Wind force (N), inertial frame (north, east, up) for three channels.

    Raises
    ------
    InvalidInputError
        If an argument is out of range; the message names it.

    Notes
    -----
    Because of the final mapping the realisation depends on ``n_steps``: the first 100
    samples of a 400-sample realisation are not the 100-sample realisation of the same seed.
    Store the array (a :class:`Scenario` does) rather than regenerate a prefix. With
    ``n_steps = 1`` there is no range to map and the single sample is 0.

    Examples
    --------
    >>> d = colored_wind(400, 0.1, seed=0)
    >>> d.shape, float(d.min()), float(d.max())
    ((400, 3), -1.0, 1.0)
    """
    n_steps = positive_int("n_steps", n_steps)
    Ts = positive_float("Ts", Ts)
    seed = _seed(seed)
    amplitude = positive_float("amplitude", amplitude)
    correlation_time = positive_float("correlation_time", correlation_time)
    n_channels = positive_int("n_channels", n_channels)

    rng = np.random.default_rng(seed)
    xi = rng.standard_normal((n_steps, n_channels))
    # Exact discretisation of dg/dt = -g / tau + white noise with unit stationary variance,
    # so the colour does not depend on Ts (only on Ts / tau).
    a = math.exp(-Ts / correlation_time)
    b = math.sqrt(1.0 - a * a)
    g = np.empty_like(xi)
    g[0] = xi[0]
    for k in range(1, n_steps):
        g[k] = a * g[k - 1] + b * xi[k]
    lo, hi = g.min(axis=0), g.max(axis=0)
    mid, half = 0.5 * (hi + lo), 0.5 * (hi - lo)
    half[half == 0.0] = 1.0  # a constant channel (only with n_steps = 1) maps to 0
    # Clip only against rounding: the map already sends [lo, hi] onto [-1, 1].
    return amplitude * np.clip((g - mid) / half, -1.0, 1.0)


# ---------------------------------------------------------------------------------------------
# Scenario
# ---------------------------------------------------------------------------------------------


def _frozen(arr: np.ndarray) -> np.ndarray:
    """A read-only float copy, so a frozen Scenario cannot be changed through its arrays."""
    out = np.array(arr, dtype=float, copy=True)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class Scenario:
    """One maneuver: initial state, reference, cost weights and wind realisation.

    Build one with :func:`climb_forward_land` or :func:`spiral_descent` (or look it up in
    :data:`SCENARIOS`). The object is immutable: its arrays are read-only and
    :attr:`values` is a read-only mapping; use :func:`dataclasses.replace` for a variant.

    Attributes
    ----------
    name : str
        Short identifier, the key in :data:`SCENARIOS`.
    description : str
        What the maneuver is and where it comes from in the paper.
    Ts : float
        Sampling period (s).
    duration : float
        Length of the simulation (s), a multiple of ``Ts``.
    x0 : numpy.ndarray, shape (12,)
        Initial state, order (43).
    Q : numpy.ndarray, shape (12, 12)
        State weight of the cost (12).
    R : numpy.ndarray, shape (4, 4)
        Input weight of the cost (12).
    wind : numpy.ndarray, shape (n_steps, 3)
        Wind force realisation (N; north, east, up); ``wind[k]`` acts over ``[t_k, t_k + Ts)``.
    wind_bound : float
        Bound ``|d_j| <= wind_bound`` (N) known to the robust controllers: the bound they are
        designed for. At least the largest wind of the realisation; without wind
        (``wind`` all zero) the design bound :data:`DESIGN_WIND_BOUND`.
    seed : int
        Seed the wind was drawn with.
    values : Mapping[str, tuple[float, str]]
        Every maneuver value the paper does not give, as ``name -> (value, unit)``.
    u_ref : numpy.ndarray, shape (4,)
        Reference input, the hover rotor speeds (rad/s), docs/design.md, decision 1.
    """

    name: str
    description: str
    Ts: float
    duration: float
    x0: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    wind: np.ndarray
    wind_bound: float
    seed: int
    values: Mapping[str, tuple[float, str]]
    u_ref: np.ndarray
    # Maps a 1-D array of times to the (len(t), 12) reference states. Private: call reference().
    _reference: Callable[[np.ndarray], np.ndarray] = field(repr=False)

    def __post_init__(self):
        set_ = object.__setattr__  # the dataclass is frozen; normalise the fields once here
        Ts = positive_float("Ts", self.Ts)
        duration = positive_float("duration", self.duration)
        n = round(duration / Ts)
        if n < 1 or abs(n * Ts - duration) > 1e-9 * max(1.0, duration):
            raise InvalidInputError(f"duration: expected a positive multiple of Ts = {Ts}, got {self.duration!r}")
        set_(self, "Ts", Ts)
        set_(self, "duration", duration)
        set_(self, "x0", _frozen(as_array("x0", self.x0, (NX,))))
        set_(self, "Q", _frozen(weight_matrix("Q", self.Q, NX, definite=False)))
        set_(self, "R", _frozen(weight_matrix("R", self.R, NU, definite=True)))
        set_(self, "u_ref", _frozen(as_array("u_ref", self.u_ref, (NU,))))
        wind_bound = positive_float("wind_bound", self.wind_bound)
        set_(self, "wind_bound", wind_bound)
        wind = as_array("wind", self.wind, (n, ND))
        if np.abs(wind).max() > wind_bound * (1.0 + 1e-12):
            raise InvalidInputError(f"wind: exceeds wind_bound = {wind_bound} N, max |d| = {np.abs(wind).max():.6g}")
        set_(self, "wind", _frozen(wind))
        set_(self, "seed", _seed(self.seed))
        set_(self, "values", MappingProxyType(dict(self.values)))
        if not callable(self._reference):
            raise InvalidInputError("_reference: expected a callable t -> x_ref")

    @property
    def n_steps(self) -> int:
        """Number of sampling intervals, ``round(duration / Ts)``."""
        return round(self.duration / self.Ts)

    @property
    def times(self) -> np.ndarray:
        """Sampling instants ``t_k = k Ts``, ``k = 0 .. n_steps - 1`` (s)."""
        return np.arange(self.n_steps) * self.Ts

    def reference(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Reference state and input at the times ``t``.

        Parameters
        ----------
        t : float or array_like, shape (m,)
            Times (s). Before 0 and after the end of the maneuver the reference holds its
            first and last values, so predictions beyond ``duration`` are defined.

        Returns
        -------
        x_ref : numpy.ndarray, shape (m, 12)
            Reference states, order (43); ``m = 1`` for a scalar ``t``.
        u_ref : numpy.ndarray, shape (m, 4)
            Reference inputs: the hover speeds at every time.
        """
        if np.isscalar(t) or (isinstance(t, np.ndarray) and t.ndim == 0):
            t = [t]
        t = as_array("t", t, (None,))
        x_ref = np.asarray(self._reference(t), dtype=float)
        return x_ref, np.tile(self.u_ref, (t.size, 1))

    def caption(self) -> str:
        """One paragraph listing the scenario's settings and chosen values, for figure captions."""
        chosen = "; ".join(f"{k.replace('_', ' ')} {_fmt(v)} {u}".rstrip() for k, (v, u) in self.values.items())
        return (
            f"Scenario '{self.name}': {self.description} "
            f"Ts = {_fmt(self.Ts)} s, duration {_fmt(self.duration)} s, "
            + (f"wind: colored gusts bounded by {_fmt(float(np.abs(self.wind).max()))} N per axis (seed {self.seed}), "
               if np.any(self.wind) else "no wind, ")
            + f"robust controllers designed for |d| <= {_fmt(self.wind_bound)} N. "
            f"Values not given in the paper: {chosen}."
        )


def _fmt(v) -> str:
    """Short number formatting for captions (4 significant digits, no trailing zeros)."""
    return f"{v:.4g}" if isinstance(v, (float, int, np.floating, np.integer)) else str(v)


# ---------------------------------------------------------------------------------------------
# Reference building blocks
# ---------------------------------------------------------------------------------------------


def _piecewise_linear(t: np.ndarray, knots, values) -> tuple[np.ndarray, np.ndarray]:
    """Position and rate of a piecewise-linear profile through ``(knots, values)``.

    Outside ``[knots[0], knots[-1]]`` the position holds its end value and the rate is 0.
    The rate is right-continuous: at a knot it is the slope of the segment starting there,
    the value a zero-order hold applies over ``[t_k, t_k + Ts)``.
    """
    knots = np.asarray(knots, dtype=float)
    values = np.asarray(values, dtype=float)
    pos = np.interp(t, knots, values)
    slopes = np.diff(values) / np.diff(knots)
    seg = np.searchsorted(knots, t, side="right") - 1
    inside = (seg >= 0) & (seg < slopes.size)
    rate = np.where(inside, slopes[np.clip(seg, 0, slopes.size - 1)], 0.0)
    return pos, rate


def _level_reference(n, e, h, vn, ve, hdot, psi, psidot) -> np.ndarray:
    """Reference states (43) for a path flown with level attitude (phi = theta = 0).

    The body velocities are the inertial velocity rotated into the body frame by the yaw,
    ``[u, v] = R(psi)^T [vn, ve]``, and ``w = -hdot`` because the body z-axis points down;
    with phi = theta = 0 the Euler-rate rows of (45) give ``r = psidot``, ``p = q = 0``.
    The small tilt a curved or accelerating path needs (``R omega^2 / g`` = 0.004 rad on the
    spiral) is left to the controller: Q weighs theta at 10, the reference keeps it at 0.
    """
    x = np.zeros((np.size(n), NX))
    c, s = np.cos(psi), np.sin(psi)
    x[:, N_], x[:, E_], x[:, H_] = n, e, h
    x[:, U_] = c * vn + s * ve
    x[:, V_] = -s * vn + c * ve
    x[:, W_] = -hdot
    x[:, PSI] = psi
    x[:, R_] = psidot
    return x


def _check_common(seed, wind_amplitude, Ts, duration) -> tuple[int, float, float, float]:
    return (
        _seed(seed),
        nonnegative_float("wind_amplitude", wind_amplitude),
        positive_float("Ts", Ts),
        positive_float("duration", duration),
    )


def _wind(n_steps: int, Ts: float, seed: int, amplitude: float) -> np.ndarray:
    """The scenario's gusts (:func:`colored_wind`), or calm air when ``amplitude`` is 0."""
    if amplitude == 0.0:
        return np.zeros((n_steps, ND))
    return colored_wind(n_steps, Ts, seed=seed, amplitude=amplitude, correlation_time=WIND_CORRELATION_TIME)


def _design_bound(wind_amplitude: float, wind_bound) -> float:
    """The robust controllers' bound: ``wind_bound`` if given, else the gusts' or :data:`DESIGN_WIND_BOUND`."""
    if wind_bound is not None:
        return positive_float("wind_bound", wind_bound)
    return wind_amplitude if wind_amplitude > 0 else DESIGN_WIND_BOUND


def _n_steps(Ts: float, duration: float) -> int:
    n = round(duration / Ts)
    if n < 1 or abs(n * Ts - duration) > 1e-9 * max(1.0, duration):
        raise InvalidInputError(f"duration: expected a positive multiple of Ts = {Ts}, got {duration!r}")
    return n


# ---------------------------------------------------------------------------------------------
# Sec. 5.1: climb, move forward, land
# ---------------------------------------------------------------------------------------------


def _cfl_reference(t: np.ndarray) -> np.ndarray:
    # Altitude: up at 0.15 m/s to 3 m at t = 20 s, hold, down to 0 between 25 s and 35 s.
    h, hdot = _piecewise_linear(t, [0.0, CFL_ALTITUDE / CFL_CLIMB_RATE, CFL_T_LAND, CFL_T_GROUND],
                                [0.0, CFL_ALTITUDE, CFL_ALTITUDE, 0.0])
    # North: forward at constant speed between 10 s and 25 s ("keeps moving forward for about
    # 5 seconds longer" after reaching 3 m at 20 s), then stop where the landing starts.
    n, vn = _piecewise_linear(t, [CFL_T_FORWARD, CFL_T_LAND],
                              [0.0, CFL_FORWARD_SPEED * (CFL_T_LAND - CFL_T_FORWARD)])
    zero = np.zeros_like(t)
    return _level_reference(n, zero, h, vn, zero, hdot, zero, zero)


def climb_forward_land(
    seed: int = 0, *, wind_amplitude: float = 1.0, Ts: float = 0.1, duration: float = CFL_DURATION
) -> Scenario:
    """The maneuver of Sec. 5.1: climb, move forward, land, in colored wind gusts.

    From rest on the ground (``x0 = 0``): climb at 0.15 m/s from ``t = 0`` to 3 m at
    ``t = 20`` s; from ``t = 10`` s move north at 0.3 m/s; at ``t = 25`` s stop and land at a
    constant 0.3 m/s, touching down at ``t = 35`` s; stay on the ground until ``duration``.
    Weights of eq. (23). Wind from :func:`colored_wind` with the given amplitude (1 N in the
    paper, Fig. 1).

    Parameters
    ----------
    seed : int, optional
        Seed of the wind realisation, default 0.
    wind_amplitude : float, optional
        Bound of every wind component (N), >= 0; also the ``wind_bound`` of the scenario
        (0: calm air, with the robust controllers designed for :data:`DESIGN_WIND_BOUND`).
    Ts : float, optional
        Sampling period (s), default 0.1 (Sec. 5.1).
    duration : float, optional
        Simulated time (s), a multiple of ``Ts``; default 40. A shorter duration truncates the
        maneuver (the reference is defined for all times).

    Returns
    -------
    Scenario
    """
    seed, wind_amplitude, Ts, duration = _check_common(seed, wind_amplitude, Ts, duration)
    n_steps = _n_steps(Ts, duration)
    values = {
        "forward_start_time": (CFL_T_FORWARD, "s"),
        "forward_speed": (CFL_FORWARD_SPEED, "m/s"),
        "forward_distance": (CFL_FORWARD_SPEED * (CFL_T_LAND - CFL_T_FORWARD), "m"),
        "landing_rate": (CFL_ALTITUDE / (CFL_T_GROUND - CFL_T_LAND), "m/s"),
        "touchdown_time": (CFL_T_GROUND, "s"),
        "time_on_ground_after_landing": (max(0.0, duration - CFL_T_GROUND), "s"),
        "wind_correlation_time": (WIND_CORRELATION_TIME, "s"),
    }
    description = (
        "Sec. 5.1 of the paper: from rest on the ground climb at 0.15 m/s to 3 m (reached at t = 20 s), "
        "moving north from t = 10 s; at t = 25 s stop and land at a constant rate, on the ground at t = 35 s. "
        "Level attitude, yaw reference 0. Weights Q, R of eq. (23); colored wind gusts as in Fig. 1 "
        "(first-order Gauss-Markov, mapped onto [-bound, bound])."
    )
    return Scenario(
        name="climb_forward_land",
        description=description,
        Ts=Ts,
        duration=duration,
        x0=np.zeros(NX),
        Q=Q_23,
        R=R_23,
        wind=_wind(n_steps, Ts, seed, wind_amplitude),
        wind_bound=_design_bound(wind_amplitude, None),
        seed=seed,
        values=values,
        u_ref=Quadcopter().equilibrium_input(),
        _reference=_cfl_reference,
    )


# ---------------------------------------------------------------------------------------------
# Sec. 5.2: spiral descent looking at the centre
# ---------------------------------------------------------------------------------------------

_SPI_T_TOP = SPI_ALTITUDE / SPI_CLIMB_RATE  # end of the climb, 10 s
_SPI_T_START = _SPI_T_TOP + SPI_HOVER_TIME  # start of the spiral, 15 s
_SPI_T_LAND = _SPI_T_START + SPI_ALTITUDE / SPI_DESCENT_RATE  # touchdown, 55 s
_SPI_ANGLE = 2.0 * math.pi * SPI_TURNS  # total angle swept around the centre, rad
_SPI_OMEGA = _SPI_ANGLE / (_SPI_T_LAND - _SPI_T_START)  # angular rate = yaw rate, 0.157 rad/s
SPI_DURATION = _SPI_T_LAND + SPI_REST_TIME  # 65 s


def _spiral_reference(t: np.ndarray) -> np.ndarray:
    h, hdot = _piecewise_linear(t, [0.0, _SPI_T_TOP, _SPI_T_START, _SPI_T_LAND],
                                [0.0, SPI_ALTITUDE, SPI_ALTITUDE, 0.0])
    # Angle swept around the centre since the spiral started; 0 before, _SPI_ANGLE after.
    a, adot = _piecewise_linear(t, [_SPI_T_START, _SPI_T_LAND], [0.0, _SPI_ANGLE])
    cn, ce = SPI_CENTRE
    # Position on the circle: the vehicle sits at -radius * [cos a, sin a] from the centre,
    # so at a = 0 it is at the take-off point (0, 0), the centre due north of it.
    n = cn - SPI_RADIUS * np.cos(a)
    e = ce - SPI_RADIUS * np.sin(a)
    vn = SPI_RADIUS * np.sin(a) * adot
    ve = -SPI_RADIUS * np.cos(a) * adot
    # Yaw that points the body x-axis at the centre: psi = atan2(ce - e, cn - n), which on
    # this circle is exactly a, computed through atan2 and unwrapped so it stays continuous
    # (it ends at 2 pi, not 0, after the full turn) and equals the integral of r = adot.
    psi = np.arctan2(ce - e, cn - n)
    psi = psi + 2.0 * math.pi * np.round((a - psi) / (2.0 * math.pi))
    return _level_reference(n, e, h, vn, ve, hdot, psi, adot)


def spiral_descent(
    seed: int = 0, *, wind_amplitude: float = 0.0, wind_bound: float | None = None, Ts: float = 0.1,
    duration: float = SPI_DURATION, name: str = "spiral_descent",
) -> Scenario:
    """The maneuver of Sec. 5.2: a spiral descent with the body x-axis looking at the centre.

    From rest on the ground (``x0 = 0``): climb at 0.3 m/s to 3 m (``t = 10`` s), hover 5 s,
    then one full turn of radius 1.5 m around a vertical axis 1.5 m north of the take-off
    point while descending at 0.075 m/s (angular rate ``2 pi / 40`` = 0.157 rad/s, tangential
    speed 0.236 m/s), touching down on the take-off point at ``t = 55`` s; rest until
    ``duration``. The yaw reference ``psi_ref = atan2(c_e - e, c_n - n)`` (unwrapped) points
    the body x-axis at the centre at every time, also during the climb (where it is 0).

    The weights are those of eq. (24) except ``Q[psi, psi] = 10`` instead of 0: with a
    zero weight on psi the cost does not see the yaw at all and the controller would not
    control it, while the point of Sec. 5.2 is the controlled yaw angle.

    Parameters
    ----------
    seed : int, optional
        Seed of the wind realisation, default 0.
    wind_amplitude : float, optional
        Bound of the gusts (N), >= 0. Default 0: calm air, as in the paper, which mentions
        wind only in Sec. 5.1 and the caption of Fig. 2 (docs/design.md, decision 8).
        :func:`spiral_descent_gusts` flies the gusts of Sec. 5.1 (1 N).
    wind_bound : float, optional
        The bound the robust controllers are designed for (N), > 0; by default the gusts'
        amplitude, or :data:`DESIGN_WIND_BOUND` (1 N) in calm air: the robust NMPC of
        Sec. 5.2 is the one of Sec. 5.1.
    Ts : float, optional
        Sampling period (s), default 0.1 (Sec. 5.2).
    duration : float, optional
        Simulated time (s), a multiple of ``Ts``; default 65.
    name : str, optional
        The scenario's name (its key in :data:`SCENARIOS`).

    Returns
    -------
    Scenario
    """
    seed, wind_amplitude, Ts, duration = _check_common(seed, wind_amplitude, Ts, duration)
    n_steps = _n_steps(Ts, duration)
    Q = Q_24.copy()
    Q[PSI, PSI] = SPI_PSI_WEIGHT  # departure from (24), see the docstring
    values = {
        "climb_rate": (SPI_CLIMB_RATE, "m/s"),
        "spiral_start_altitude": (SPI_ALTITUDE, "m"),
        "hover_before_spiral": (SPI_HOVER_TIME, "s"),
        "spiral_start_time": (_SPI_T_START, "s"),
        "spiral_centre_north": (SPI_CENTRE[0], "m"),
        "spiral_centre_east": (SPI_CENTRE[1], "m"),
        "spiral_radius": (SPI_RADIUS, "m"),
        "spiral_turns": (SPI_TURNS, "turns"),
        "spiral_angular_rate": (_SPI_OMEGA, "rad/s"),
        "tangential_speed": (SPI_RADIUS * _SPI_OMEGA, "m/s"),
        "descent_rate": (SPI_DESCENT_RATE, "m/s"),
        "touchdown_time": (_SPI_T_LAND, "s"),
        "Q_psi_weight": (SPI_PSI_WEIGHT, "(0 in eq. (24))"),
    }
    if wind_amplitude > 0:
        values["wind_correlation_time"] = (WIND_CORRELATION_TIME, "s")
    description = (
        "Sec. 5.2 of the paper: climb from the ground, hover, then a spiral descent around a vertical axis "
        "with the yaw controlled so that the body x-axis always points at the centre of the spiral; "
        "landing on the take-off point. Weights of eq. (24) except Q[psi, psi] = 10 instead of 0, because "
        "with a zero weight on psi the yaw would not be controlled at all. "
        + ("Colored wind gusts as in Sec. 5.1 (the paper flies Sec. 5.2 without wind)." if wind_amplitude > 0
           else "No wind, as in the paper.")
    )
    return Scenario(
        name=str(name),
        description=description,
        Ts=Ts,
        duration=duration,
        x0=np.zeros(NX),
        Q=Q,
        R=R_24,
        wind=_wind(n_steps, Ts, seed, wind_amplitude),
        wind_bound=_design_bound(wind_amplitude, wind_bound),
        seed=seed,
        values=values,
        u_ref=Quadcopter().equilibrium_input(),
        _reference=_spiral_reference,
    )


def spiral_descent_gusts(
    seed: int = 0, *, wind_amplitude: float = 1.0, Ts: float = 0.1, duration: float = SPI_DURATION
) -> Scenario:
    """The spiral of Sec. 5.2 flown in the colored gusts of Sec. 5.1 (a variant; the paper has no wind there).

    Parameters
    ----------
    seed : int, optional
        Seed of the wind realisation, default 0.
    wind_amplitude : float, optional
        Bound of every wind component (N), > 0; also the ``wind_bound``.
    Ts, duration : float, optional
        As for :func:`spiral_descent`.

    Returns
    -------
    Scenario
        Named ``"spiral_descent_gusts"``.
    """
    return spiral_descent(seed, wind_amplitude=positive_float("wind_amplitude", wind_amplitude), Ts=Ts,
                          duration=duration, name="spiral_descent_gusts")


#: Scenario factories by name; ``SCENARIOS[name](seed)`` builds one.
SCENARIOS: dict[str, Callable[..., Scenario]] = {
    "climb_forward_land": climb_forward_land,
    "spiral_descent": spiral_descent,
    "spiral_descent_gusts": spiral_descent_gusts,
}
