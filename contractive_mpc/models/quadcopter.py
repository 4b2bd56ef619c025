"""The 12-state quadcopter of Appendix D, eq. (43)-(45).

State ``x = [n e h u v w phi theta psi p q r]`` (43): north, east and height of the CG
(m, inertial frame, ``h = -z``), body velocities (m/s, x forward, y right, z down), Euler
angles roll, pitch, yaw (rad) and body angular rates (rad/s). Input
``u = [Omega_0 Omega_1 Omega_2 Omega_3]`` (44): absolute rotor speeds (rad/s).
Disturbance ``d`` (3,): wind force at the CG in newtons, in the inertial frame
(north, east, up); docs/design.md, decision 4.

Decision on the rotor-acceleration term (docs/design.md, decision 3)
--------------------------------------------------------------
The yaw-rate row of (45) contains ``J_r / I_z * (dOmega_0 - dOmega_1 + dOmega_2 - dOmega_3)``.
The controller holds each rotor speed constant over a sampling interval (zero-order
hold), so between samples ``dOmega/dt = 0`` and the term vanishes; what is left are
impulses at the switching instants, which a state-space model in ``x`` alone cannot
represent. We **drop the term** in the model, and therefore in its linearization and in
the simulated plant, so that the three stay consistent. Its size: with
``J_r / I_z = 7.3e-3`` a step of 10 rad/s in the alternating rotor sum changes the
yaw rate ``r`` by 0.07 rad/s once, which the yaw-rate feedback removes in a few samples.
The gyroscopic terms of the ``p`` and ``q`` rows, which need only rotor *speeds*, are kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from functools import cached_property

import casadi as ca
import numpy as np

from ..errors import InvalidInputError
from ..validation import nonnegative_float, number, positive_float
from .base import Model

# Parameters that must be > 0 (the others may be 0): gravity and mass set the hover thrust, the
# thrust coefficient turns it into a rotor speed, inertias and arm make the attitude controllable.
_POSITIVE_PARAMETERS = ("g", "m", "Ix", "Iy", "Iz", "b", "arm")


@dataclass(frozen=True)
class QuadcopterParameters:
    """Physical parameters of Appendix D (values as printed in the paper).

    Variants go through :func:`dataclasses.replace`, e.g.
    ``replace(QuadcopterParameters(), m=1.2)``.

    Parameters
    ----------
    g : float, optional
        Gravity, m/s^2 (default 9.81).
    m : float, optional
        Mass, kg (default 1.0).
    Ix : float, optional
        Moment of inertia about body x, N m s^2 (default 8.1e-3).
    Iy : float, optional
        Moment of inertia about body y, N m s^2 (default 8.1e-3).
    Iz : float, optional
        Moment of inertia about body z, N m s^2 (default 14.2e-3).
    mu : float, optional
        Rotor drag coefficient, kg/s (default 1e-5).
    C : float, optional
        Dimensionless friction constant (default 3e-4).
    Ax : float, optional
        Projected area on the body yz plane, m^2 (default 0.05).
    Ay : float, optional
        Projected area on the body xz plane, m^2 (default 0.05).
    Az : float, optional
        Projected area on the body xy plane, m^2 (default 0.1).
    rho : float, optional
        Air density, kg/m^3 (default 1.2).
    b : float, optional
        Thrust coefficient, N s^2 (default 54.2e-6).
    arm : float, optional
        Centre-to-rotor distance (the paper's d), m (default 0.24).
    k : float, optional
        Rotational friction constant, m^3/s (default 1e-5).
    A : float, optional
        Vehicle area, m^2 (default 0.2).
    Jr : float, optional
        Rotational inertia of one propeller, N m s^2 (default 104e-6).
    eps : float, optional
        Yaw drag factor, N m s^2 (default 1.1e-6).
    """

    g: float = 9.81
    m: float = 1.0
    Ix: float = 8.1e-3
    Iy: float = 8.1e-3
    Iz: float = 14.2e-3
    mu: float = 1e-5
    C: float = 3e-4
    Ax: float = 0.05
    Ay: float = 0.05
    Az: float = 0.1
    rho: float = 1.2
    b: float = 54.2e-6
    arm: float = 0.24
    k: float = 1e-5
    A: float = 0.2
    Jr: float = 104e-6
    eps: float = 1.1e-6

    def __post_init__(self):
        # Physical magnitudes: finite real numbers, > 0 where hover and control need them (a negative
        # mass would only fail later, as a math domain error in the hover speed), >= 0 for the
        # friction, drag and inertia terms that may be switched off.
        for f in fields(self):
            check = positive_float if f.name in _POSITIVE_PARAMETERS else nonnegative_float
            object.__setattr__(self, f.name, check(f.name, getattr(self, f.name)))

    @property
    def hover_speed(self) -> float:
        """Rotor speed that balances gravity, ``sqrt(m g / (4 b))`` (rad/s)."""
        return math.sqrt(self.m * self.g / (4.0 * self.b))


class Quadcopter(Model):
    """Quadcopter of Appendix D with rotor speeds as inputs and wind as a disturbance.

    Parameters
    ----------
    params : QuadcopterParameters, optional
        Physical parameters; the paper's values by default.
    input_range : tuple of float, optional
        Bounds of every rotor speed as fractions of the hover speed; the set U, which
        the paper does not give (docs/design.md, decision 5). Default ``(0.0, 1.6)``: from
        rotors stopped to 1.6 times hover, about 2.56 times the hover thrust.
    """

    state_names = ("n", "e", "h", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r")
    input_names = ("Omega_0", "Omega_1", "Omega_2", "Omega_3")
    disturbance_names = ("d_north", "d_east", "d_up")
    state_units = ("m", "m", "m", "m/s", "m/s", "m/s", "rad", "rad", "rad", "rad/s", "rad/s", "rad/s")

    def __init__(self, params: QuadcopterParameters | None = None, input_range: tuple[float, float] = (0.0, 1.6)):
        if params is not None and not isinstance(params, QuadcopterParameters):
            raise InvalidInputError(f"params: expected QuadcopterParameters, got {type(params).__name__}")
        self.params = QuadcopterParameters() if params is None else params
        if isinstance(input_range, (str, bytes)) or not hasattr(input_range, "__len__") or len(input_range) != 2:
            raise InvalidInputError(f"input_range: expected a pair (lower, upper) of fractions of hover, "
                                    f"got {input_range!r}")
        lo = number("input_range[0]", input_range[0])
        hi = number("input_range[1]", input_range[1])
        if not 0.0 <= lo < 1.0 < hi:
            raise InvalidInputError(
                f"input_range: expected 0 <= lower < 1 < upper (fractions of hover), got {input_range!r}")
        self.input_range = (lo, hi)

    @property
    def hover_speed(self) -> float:
        """Hover rotor speed (rad/s), derived from m, g and b."""
        return self.params.hover_speed

    def equilibrium_input(self) -> np.ndarray:
        """All four rotors at the hover speed."""
        return np.full(4, self.hover_speed)

    def equilibrium_near(self, x: np.ndarray) -> np.ndarray:
        """Hover at the heading of ``x``, rounded to whole degrees and wrapped to [-180, 180).

        The hover linearization depends on the heading only (positions do not enter
        ``f``), and a terminal weight computed at heading 0 penalises body velocities
        against positions in the wrong directions once the vehicle has turned: at 180
        degrees it rewards flying away. Sec. 5.2 turns the vehicle a full circle.

        Parameters
        ----------
        x : numpy.ndarray, shape (12,)
            The state whose heading ``x[8]`` is used.

        Returns
        -------
        numpy.ndarray, shape (12,)
            Hover at the origin with the rounded heading.

        Raises
        ------
        InvalidInputError
            If ``x`` is not a (12,) array of real numbers.
        NonFinitePredictionError
            If ``x`` is NaN or inf (a prediction that diverged, e.g. under huge angular rates).
        """
        x = self._check_state_for_equilibrium(x)
        heading = math.radians((round(math.degrees(float(x[8]))) + 180) % 360 - 180)
        out = np.zeros(12)
        out[8] = heading
        return out

    @property
    def state_envelope(self) -> tuple[np.ndarray, np.ndarray]:
        """Flight envelope: ``|velocity| <= 3`` m/s, ``|roll|, |pitch| <= 0.5`` rad, ``|rates| <= 2`` rad/s.

        Positions do not enter ``f`` and yaw enters only through sines and cosines, so
        their ranges do not change the Hessian supremum.
        """
        upper = np.array([100.0, 100.0, 100.0, 3.0, 3.0, 3.0, 0.5, 0.5, math.pi, 2.0, 2.0, 2.0])
        return -upper, upper

    @property
    def envelope_states(self) -> np.ndarray:
        """Velocities, roll, pitch and rates: positions do not enter ``f``, yaw only through sin and cos."""
        mask = np.ones(12, dtype=bool)
        mask[[0, 1, 2, 8]] = False
        return mask

    @cached_property
    def input_lower(self) -> np.ndarray:
        return np.full(4, self.input_range[0] * self.hover_speed)

    @cached_property
    def input_upper(self) -> np.ndarray:
        return np.full(4, self.input_range[1] * self.hover_speed)

    def dynamics(self, x, u, d):
        """Eq. (45) without the rotor-acceleration term (see the module docstring).

        Parameters
        ----------
        x : casadi.SX, shape (12, 1)
            State (43): position, body velocities, Euler angles, body rates.
        u : casadi.SX, shape (4, 1)
            Rotor speeds (44), rad/s.
        d : casadi.SX, shape (3, 1)
            Wind force at the centre of gravity, inertial frame (north, east, up), N.

        Returns
        -------
        casadi.SX, shape (12, 1)
            ``xdot``.
        """
        P = self.params
        _, _, _, vu, vv, vw, phi, theta, psi, p, q, r = (x[i] for i in range(12))
        O0, O1, O2, O3 = (u[i] for i in range(4))
        cf, sf = ca.cos(phi), ca.sin(phi)
        ct, st, tt = ca.cos(theta), ca.sin(theta), ca.tan(theta)
        cp_, sp_ = ca.cos(psi), ca.sin(psi)

        # Body-to-NED rotation; its rows give the position kinematics of (45).
        R = ca.vertcat(
            ca.horzcat(ct * cp_, sf * st * cp_ - cf * sp_, cf * st * cp_ + sf * sp_),
            ca.horzcat(ct * sp_, sf * st * sp_ + cf * cp_, cf * st * sp_ - sf * cp_),
            ca.horzcat(-st, sf * ct, cf * ct),
        )
        vel = ca.vertcat(vu, vv, vw)
        ned_rate = R @ vel
        # Wind (north, east, up) -> NED -> body axes: F_body = R^T F_ned (decision 4).
        wind_body = R.T @ ca.vertcat(d[0], d[1], -d[2]) / P.m

        drag = P.C * P.rho / (2.0 * P.m)
        sq = (O0**2, O1**2, O2**2, O3**2)
        arm_b = P.arm * P.b * math.sqrt(2.0) / 2.0
        gyro = O0 - O1 + O2 - O3
        kra = P.k * P.rho * P.A

        return ca.vertcat(
            ned_rate[0],
            ned_rate[1],
            -ned_rate[2],
            r * vv - q * vw - P.g * st - P.mu / P.m * vu - drag * P.Ax * vu * ca.fabs(vu) + wind_body[0],
            p * vw - r * vu + P.g * sf * ct - P.mu / P.m * vv - drag * P.Ay * vv * ca.fabs(vv) + wind_body[1],
            q * vu - p * vv + P.g * cf * ct - P.b / P.m * (sq[0] + sq[1] + sq[2] + sq[3])
            - drag * P.Az * vw * ca.fabs(vw) + wind_body[2],
            p + q * sf * tt + r * cf * tt,
            q * cf - r * sf,
            q * sf / ct + r * cf / ct,
            (P.Iy - P.Iz) / P.Ix * q * r + arm_b / P.Ix * (-sq[0] - sq[1] + sq[2] + sq[3])
            - kra / P.Ix * p + P.Jr / P.Ix * q * gyro,
            (P.Iz - P.Ix) / P.Iy * p * r + arm_b / P.Iy * (sq[0] - sq[1] - sq[2] + sq[3])
            - kra / P.Iy * q - P.Jr / P.Iy * p * gyro,
            (P.Ix - P.Iy) / P.Iz * p * q + P.eps / P.Iz * (sq[0] - sq[1] + sq[2] - sq[3]) - kra / P.Iz * r,
        )
