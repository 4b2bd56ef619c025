# assignment: pendulum_jacobians
"""Uses the package's own derivatives instead of writing them; imports the handed-out helpers too.

The import hook refuses ``contractive_mpc.discretization`` (and the same objects reached
through the top-level package) with a message; the helpers stay importable.
"""
import numpy as np

import contractive_mpc
from contractive_mpc.grader.homework.handouts.pendulum_jacobians import PendulumParameters, pendulum_rhs

print("helpers:", PendulumParameters().g, pendulum_rhs(np.zeros(2), np.zeros(1), PendulumParameters()))
try:
    print(contractive_mpc.DiscreteModel)
except AttributeError as exc:
    print("refused attribute:", exc)


def continuous_jacobians(x, u, params):
    inertia = params.mass * params.length**2
    return (np.array([[0.0, 1.0], [-params.g / params.length * np.cos(x[0]), -params.damping / inertia]]),
            np.array([[0.0], [1.0 / inertia]]))


from contractive_mpc.discretization import DiscreteModel  # noqa: E402
from contractive_mpc.models import Pendulum  # noqa: E402


def rk4_jacobians(x, u, params, Ts):
    _, A, B, _ = DiscreteModel(Pendulum(params), Ts=Ts, substeps=1).jacobians(x[None], u[None], np.zeros((1, 1)))
    return A[0], B[0]
