"""Homework 2: the warm start (16) and its cost J0(k), the bound of (15).

Handed out: :func:`pendulum_step`, the discrete pendulum map ``x+ = F(x, u)`` (RK4,
Ts = 0.1 s, default :class:`~contractive_mpc.models.pendulum.PendulumParameters`). The
package's cost module and controllers compute ``u^0`` and ``J0(k)`` themselves, so the
grader refuses their import.

Tolerances: costs ``rtol = 1e-9``, ``atol = 1e-9``; the warm start exactly (``atol = 1e-12``).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..checks import Check, array_close, scalar_close
from . import _driver
from ._driver import Exercise

__all__ = ["pendulum_step"]

EXERCISE = Exercise(
    name="warm_start_cost",
    title="The warm start u^0 of (16) and its cost J0(k)",
    functions=("shift_warm_start", "trajectory_cost", "warm_start_cost"),
    forbidden=("contractive_mpc.cost", "contractive_mpc.algorithms", "contractive_mpc.simulation"),
)


@lru_cache(maxsize=1)
def _pendulum_map():
    from ....discretization import DiscreteModel
    from ....models.pendulum import Pendulum

    return DiscreteModel(Pendulum(), Ts=0.1)


def pendulum_step(x, u) -> np.ndarray:
    """One sampling period of the pendulum, ``x_{k+1} = F(x_k, u_k)`` (1), with d = 0.

    Parameters
    ----------
    x : array_like, shape (2,)
        ``[theta, omega]``.
    u : array_like, shape (1,)
        ``[tau]``.

    Returns
    -------
    numpy.ndarray, shape (2,)
    """
    return _pendulum_map().step(x, u)


# ----------------------------------------------------------------------------- grading interface
PUBLIC_INSTANCES = (("shift", 21), ("cost", 22), ("j0", 23))

_CALL_OF_KIND = {"shift": "shift_warm_start", "first": "shift_warm_start", "cost": "trajectory_cost",
                 "stage": "trajectory_cost", "terminal": "trajectory_cost", "j0": "warm_start_cost"}


def _spd(rng, n: int) -> np.ndarray:
    L = rng.normal(size=(n, n))
    return L @ L.T + 0.5 * np.eye(n)


def make_instance(kind: str, seed: int, id: str) -> dict:
    """Kinds: ``shift``/``first`` (16); ``cost``/``stage``/``terminal`` (12); ``j0``."""
    rng = np.random.default_rng(seed)
    inst = {"id": id, "kind": kind, "calls": [_CALL_OF_KIND[kind]]}
    pendulum = kind == "j0"
    N = int(rng.integers(3, 8))
    nx, nu = (2, 1) if pendulum else (int(rng.integers(2, 5)), int(rng.integers(1, 4)))
    u_prev = rng.uniform(-4, 4, size=(N, nu))
    u_ref = rng.uniform(-1, 1, size=(N, nu))
    if kind in ("shift", "first"):
        inst.update(u_prev=None if kind == "first" else u_prev.tolist(), u_ref=u_ref.tolist())
        return inst
    Q, R, P = _spd(rng, nx), _spd(rng, nu), 3 * _spd(rng, nx)
    inst.update(Q=Q.tolist(), R=R.tolist(), P=P.tolist(), u_ref=u_ref.tolist())
    x_ref = rng.uniform(-1, 1, size=(N + 1, nx))
    if pendulum:
        inst.update(x0=rng.uniform([-1.5, -2.0], [1.5, 2.0]).tolist(), u_prev=u_prev.tolist(), x_ref=x_ref.tolist())
        return inst
    x = rng.uniform(-2, 2, size=(N + 1, nx))
    u = u_prev
    if kind == "stage":  # no terminal deviation: only the stage and input terms count
        x[N] = x_ref[N]
    elif kind == "terminal":  # only the terminal state deviates
        x[:N] = x_ref[:N]
        u = u_ref.copy()
    inst.update(x=x.tolist(), u=u.tolist(), x_ref=x_ref.tolist())
    return inst


def run_call(call: str, fn, instance: dict):
    """Call the student's function; the answer is an array or a number."""
    fn = _driver.need(fn, call)
    if call == "shift_warm_start":
        u_prev = None if instance["u_prev"] is None else np.array(instance["u_prev"], dtype=float)
        return _driver.floats(fn(u_prev, np.array(instance["u_ref"], dtype=float)), "u0")
    Q, R, P = _driver.arrays(instance, "Q", "R", "P")
    if call == "trajectory_cost":
        x, u, x_ref, u_ref = _driver.arrays(instance, "x", "u", "x_ref", "u_ref")
        return _driver.floats(fn(x, u, x_ref, u_ref, Q, R, P), "J")
    x0, u_prev, x_ref, u_ref = _driver.arrays(instance, "x0", "u_prev", "x_ref", "u_ref")
    return _driver.floats(fn(pendulum_step, x0, u_prev, x_ref, u_ref, Q, R, P), "J0")


COST_TOL = {"rtol": 1e-9, "atol": 1e-9}
SHIFT_TOL = {"rtol": 0.0, "atol": 1e-12}

PUBLIC_CHECKS = (
    Check("(a) shift_warm_start matches the reference on the public instance", 1.0, "shift_warm_start",
          array_close(**SHIFT_TOL, what="u0"),
          hint="drop the first move of u_prev, keep the others in order, and append the last reference input."),
    Check("(b) trajectory_cost matches the reference on the public instance", 1.0, "trajectory_cost",
          scalar_close(**COST_TOL, what="J"),
          hint="(12): Q and R weigh the stages i = 0 .. N-1, P weighs only the terminal state i = N."),
    Check("(c) warm_start_cost matches the reference on the public instance", 1.0, "warm_start_cost",
          scalar_close(**COST_TOL, what="J0"),
          hint="shift first, then simulate x[i + 1] = step(x[i], u0[i]) from x0, then evaluate (12)."),
)
