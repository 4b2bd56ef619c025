"""Homework 1: the Jacobians (11) of the pendulum, by hand.

Handed out: :class:`PendulumParameters` (the numbers of the plant), :func:`pendulum_rhs`
(``f(x, u)`` in numpy) and :func:`rk4_step` (one step of the discrete map that part (c)
differentiates). The package's model, discretization and linearization modules compute
these Jacobians themselves, so the grader refuses their import.

Tolerances: ``atol = 1e-11``, ``rtol = 1e-10`` element-wise. Exact formulas agree with the
reference to rounding (1e-15); finite differences (1e-7 at best) do not pass.
"""

from __future__ import annotations

import numpy as np

from ....models.pendulum import PendulumParameters  # a forbidden module: ``__all__`` hands this out
from ..checks import Check, arrays_close, shapes
from . import _driver
from ._driver import Exercise

__all__ = ["PendulumParameters", "pendulum_rhs", "rk4_step"]

EXERCISE = Exercise(
    name="pendulum_jacobians",
    title="The Jacobians (11) of the pendulum: continuous time, forward Euler, RK4",
    functions=("continuous_jacobians", "euler_jacobians", "rk4_jacobians"),
    forbidden=("contractive_mpc.models", "contractive_mpc.discretization", "contractive_mpc.linearization",
               "contractive_mpc.algorithms", "contractive_mpc.simulation"),
)


def pendulum_rhs(x, u, params: PendulumParameters) -> np.ndarray:
    """``f(x, u) = [omega, -(g/l) sin(theta) - c omega / (m l^2) + tau / (m l^2)]``.

    Parameters
    ----------
    x : array_like, shape (2,)
        ``[theta, omega]`` in rad, rad/s.
    u : array_like, shape (1,)
        ``[tau]`` in N m.
    params : PendulumParameters
        ``g``, ``length``, ``mass``, ``damping``.

    Returns
    -------
    numpy.ndarray, shape (2,)
    """
    theta, omega = np.asarray(x, dtype=float)
    (tau,) = np.asarray(u, dtype=float)
    inertia = params.mass * params.length**2
    return np.array([omega, -params.g / params.length * np.sin(theta) - params.damping / inertia * omega
                     + tau / inertia])


def rk4_step(x, u, params: PendulumParameters, Ts: float) -> np.ndarray:
    """One classical Runge-Kutta step of length ``Ts`` with ``u`` held constant.

    ``k1 = f(x)``, ``k2 = f(x + Ts/2 k1)``, ``k3 = f(x + Ts/2 k2)``, ``k4 = f(x + Ts k3)``,
    ``F(x, u) = x + Ts/6 (k1 + 2 k2 + 2 k3 + k4)``.
    """
    x = np.asarray(x, dtype=float)
    k1 = pendulum_rhs(x, u, params)
    k2 = pendulum_rhs(x + Ts / 2 * k1, u, params)
    k3 = pendulum_rhs(x + Ts / 2 * k2, u, params)
    k4 = pendulum_rhs(x + Ts * k3, u, params)
    return x + Ts / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


# ----------------------------------------------------------------------------- grading interface
PUBLIC_INSTANCES = (("random", 11), ("random", 12))


def make_instance(kind: str, seed: int, id: str) -> dict:
    """A random state, input, plant and sampling period."""
    rng = np.random.default_rng(seed)
    return {
        "id": id, "kind": kind, "calls": list(EXERCISE.functions),
        "x": [float(rng.uniform(-np.pi, np.pi)), float(rng.uniform(-5, 5))],
        "u": [float(rng.uniform(-5, 5))],
        "params": {"g": float(rng.choice([9.81, 3.71, 1.62])), "length": float(rng.uniform(0.4, 2.0)),
                   "mass": float(rng.uniform(0.2, 3.0)), "damping": float(rng.uniform(0.0, 0.6))},
        "Ts": float(rng.uniform(0.02, 0.25)),
    }


def run_call(call: str, fn, instance: dict):
    """Call the student's function and return ``{"A": ..., "B": ...}``."""
    fn = _driver.need(fn, call)
    x, u = _driver.arrays(instance, "x", "u")
    params = PendulumParameters(**instance["params"])
    out = fn(x, u, params) if call == "continuous_jacobians" else fn(x, u, params, instance["Ts"])
    A, B = _driver.pair(out, call, ("A", "B"))
    return {"A": _driver.floats(A, "A"), "B": _driver.floats(B, "B")}


TOL = {"rtol": 1e-10, "atol": 1e-11}
_SHAPES = {"A": (2, 2), "B": (2, 1)}

PUBLIC_CHECKS = (
    Check("(a) continuous_jacobians returns A_c of shape (2, 2) and B_c of shape (2, 1)", 1.0,
          "continuous_jacobians", shapes(_SHAPES),
          hint="return a pair (A_c, B_c) of numpy arrays: df/dx is 2 x 2 and df/du is 2 x 1 (one column per input)."),
    Check("(a) continuous_jacobians matches the reference on the public instances", 1.0, "continuous_jacobians",
          arrays_close(_SHAPES, **TOL),
          hint="differentiate each row of f(x, u) = pendulum_rhs with respect to theta, omega and tau."),
    Check("(b) euler_jacobians matches the reference on the public instances", 0.5, "euler_jacobians",
          arrays_close(_SHAPES, **TOL), hint="the Euler map is F(x, u) = x + Ts f(x, u)."),
    Check("(c) rk4_jacobians matches the reference on the public instances", 0.5, "rk4_jacobians",
          arrays_close(_SHAPES, **TOL), hint="differentiate k1, k2, k3, k4 in turn: each one is f at a point that "
          "depends on x (and on u) through the previous k."),
)
