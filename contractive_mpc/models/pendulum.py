"""A damped pendulum: the 2-state plant of the first lesson and the homework.

State ``x = [theta omega]`` (rad, rad/s), measured from the hanging position; input
``u = [tau]`` (N m), a torque at the pivot; disturbance ``d = [tau_d]`` (N m), a torque
acting beside it. Every matrix of the method fits on a screen, and it implements the
same :class:`~contractive_mpc.models.base.Model` interface as the quadcopter, which is
the interface any plant a student writes would implement.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import casadi as ca
import numpy as np

from ..errors import InvalidInputError
from ..validation import nonnegative_float, positive_float
from .base import Model


@dataclass(frozen=True)
class PendulumParameters:
    """Physical parameters of the pendulum.

    Parameters
    ----------
    g : float, optional
        Gravity, m/s^2 (default 9.81).
    length : float, optional
        Rod length, m (default 1.0).
    mass : float, optional
        Bob mass, kg (default 1.0).
    damping : float, optional
        Viscous friction at the pivot, N m s/rad (default 0.1).
    torque_limit : float, optional
        Bound on ``|tau|`` (the set U), N m (default 5.0).
    """

    g: float = 9.81
    length: float = 1.0
    mass: float = 1.0
    damping: float = 0.1
    torque_limit: float = 5.0

    def __post_init__(self):
        # Physical magnitudes: positive finite reals; the damping may be 0 (no friction).
        for f in fields(self):
            check = nonnegative_float if f.name == "damping" else positive_float
            object.__setattr__(self, f.name, check(f.name, getattr(self, f.name)))


class Pendulum(Model):
    """``theta' = omega``, ``omega' = -(g/l) sin(theta) - c omega/(m l^2) + (tau + tau_d)/(m l^2)``.

    Parameters
    ----------
    params : PendulumParameters, optional
        Physical parameters.
    """

    state_names = ("theta", "omega")
    input_names = ("tau",)
    disturbance_names = ("tau_d",)
    state_units = ("rad", "rad/s")

    def __init__(self, params: PendulumParameters | None = None):
        if params is not None and not isinstance(params, PendulumParameters):
            raise InvalidInputError(f"params: expected PendulumParameters, got {type(params).__name__}")
        self.params = PendulumParameters() if params is None else params

    def dynamics(self, x, u, d):
        P = self.params
        inertia = P.mass * P.length**2
        return ca.vertcat(
            x[1],
            -P.g / P.length * ca.sin(x[0]) - P.damping / inertia * x[1] + (u[0] + d[0]) / inertia,
        )

    def equilibrium_input(self) -> np.ndarray:
        """Zero torque holds the hanging pendulum at rest."""
        return np.zeros(1)

    @property
    def state_envelope(self) -> tuple[np.ndarray, np.ndarray]:
        """Any angle, ``|omega| <= 10`` rad/s."""
        upper = np.array([np.pi, 10.0])
        return -upper, upper

    @property
    def input_lower(self) -> np.ndarray:
        return np.array([-self.params.torque_limit])

    @property
    def input_upper(self) -> np.ndarray:
        return np.array([self.params.torque_limit])
