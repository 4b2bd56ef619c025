"""Fixtures and helpers shared by the test modules: the quadcopter model, the paper's maneuvers, controllers.

The fixtures are module-scoped, as they were in each module: every test module gets a model and
scenarios of its own. A module that defines a fixture of the same name (``tests/test_simulation.py``
has a pendulum ``model``) uses its own. Helper functions are imported by name:
``from conftest import make_controller``.
"""

from __future__ import annotations

import numpy as np
import pytest

import contractive_mpc as cm
from contractive_mpc.models import Model
from contractive_mpc.scenarios import climb_forward_land, spiral_descent

#: The algorithms whose constructor takes the wind bound ``b`` of (19): the two tube controllers.
ROBUST = ("tube", "iterated")


@pytest.fixture(scope="module")
def model():
    """The quadcopter of Sec. 5 (43) behind the RK4 map ``F`` of the package's defaults."""
    return cm.DiscreteModel(cm.Quadcopter())


@pytest.fixture(scope="module")
def climb():
    """The climb, forward flight and landing of Sec. 5.1 with the seed-0 colored wind."""
    return climb_forward_land(seed=0)


@pytest.fixture(scope="module")
def spiral():
    """The spiral descent of Sec. 5.2, seed 0."""
    return spiral_descent(seed=0)


class OneDofForcePlant(Model):
    """A user-written plant of one degree of freedom: states (pos, vel), a force input and a force disturbance.

    The input box is ``[-1, 1]`` and the equilibrium input zero. A subclass writes the
    ``dynamics`` and the ``state_envelope``.
    """

    state_names = ("pos", "vel")
    input_names = ("force",)
    disturbance_names = ("push",)

    def equilibrium_input(self):
        return np.zeros(1)

    @property
    def input_lower(self):
        return np.array([-1.0])

    @property
    def input_upper(self):
        return np.array([1.0])


def make_controller(name, model, scenario, **kwargs):
    """Construct the package's algorithm ``name`` with the weights of ``scenario``.

    Parameters
    ----------
    name : str
        A key of ``contractive_mpc.ALGORITHMS``.
    model : contractive_mpc.DiscreteModel
        The discrete model the controller predicts with.
    scenario : contractive_mpc.scenarios.Scenario
        Gives the weights ``Q`` and ``R`` and, for the algorithms of :data:`ROBUST`, the
        wind bound ``wind_bound``.
    **kwargs
        Passed to the constructor (``horizon``, ``solver``, ``backend``, ...).

    Returns
    -------
    Controller
        A new controller.
    """
    extra = {"wind_bound": scenario.wind_bound} if name in ROBUST else {}
    return cm.ALGORITHMS[name](model, scenario.Q, scenario.R, **extra, **kwargs)
