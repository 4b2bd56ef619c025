"""Homework 5: the outer tube and its worst-case trajectory from a given remainder bound (20), (21).

Handed out: :class:`~contractive_mpc.linearization.Linearization` (the LTV model (9)) and
:class:`~contractive_mpc.linearization.RemainderBound` (``bound(dz)`` bounds the Taylor
remainder ``R_1`` of (20) for deviations ``|z| <= dz``), and :func:`pendulum_tube_example`.
The package's tube module computes the tube and ``J^Delta`` itself, so the grader refuses
the import of the algorithms.

Tolerances: ``rtol = 1e-9``, ``atol = 1e-12``.
"""

from __future__ import annotations

import numpy as np

from ....linearization import Linearization, RemainderBound
from ..checks import Check, array_close, scalar_close
from . import _driver
from ._driver import Exercise

__all__ = ["Linearization", "RemainderBound", "pendulum_tube_example"]

EXERCISE = Exercise(
    name="tube_worst_case",
    title="The outer tube, its worst-case trajectory and J^Delta",
    functions=("outer_tube", "worst_case_trajectory", "worst_case_cost"),
    forbidden=("contractive_mpc.algorithms", "contractive_mpc.simulation"),
)


def pendulum_tube_example(seed: int = 0, horizon: int = 5, wind: float = 0.5):
    """A pendulum linearization, its remainder bound and a disturbance radius, to try things on.

    Returns
    -------
    lin : Linearization
        Along the prediction from a random state under a random input sequence.
    remainder : RemainderBound
        Sampled over the pendulum's envelope.
    rho_d : numpy.ndarray, shape (N, 1)
        Disturbance radius ``|d - d^| <= rho_d`` at each stage (N m).
    """
    from ....discretization import DiscreteModel
    from ....linearization import linearize_rollout
    from ....models.pendulum import Pendulum

    rng = np.random.default_rng(seed)
    pendulum = Pendulum()
    model = DiscreteModel(pendulum, Ts=0.1)
    x_lo, x_hi = pendulum.state_envelope
    remainder = RemainderBound.from_envelope(
        model, np.concatenate([x_lo, pendulum.input_lower, [-wind]]),
        np.concatenate([x_hi, pendulum.input_upper, [wind]]), n_samples=64)
    lin = linearize_rollout(model, rng.uniform([-1, -1], [1, 1]), rng.uniform(-2, 2, size=(horizon, 1)))
    return lin, remainder, np.full((horizon, 1), wind)


# ----------------------------------------------------------------------------- grading interface
PUBLIC_INSTANCES = (("tube_remainder", 51), ("vertex", 52), ("cost", 53))

_CALL_OF_KIND = {"tube_linear": "outer_tube", "tube_remainder": "outer_tube",
                 "vertex": "worst_case_trajectory", "cost": "worst_case_cost"}


def _spd(rng, n: int) -> np.ndarray:
    L = rng.normal(size=(n, n))
    return L @ L.T + 0.2 * np.eye(n)


def make_instance(kind: str, seed: int, id: str) -> dict:
    """Kinds: ``tube_linear`` (M = 0), ``tube_remainder``, ``vertex``, ``cost``."""
    rng = np.random.default_rng(seed)
    N, nx, nu, nd = int(rng.integers(3, 6)), 2, 1, 1
    inst = {"id": id, "kind": kind, "calls": [_CALL_OF_KIND[kind]]}
    if kind.startswith("tube"):
        nz = nx + nu + nd
        M = np.zeros((nx, nz, nz))
        if kind == "tube_remainder":
            H = np.abs(rng.normal(size=(nx, nz, nz)))
            M = 0.2 * (H + H.transpose(0, 2, 1))
        inst.update(
            x=rng.uniform(-1, 1, size=(N + 1, nx)).tolist(), u=rng.uniform(-1, 1, size=(N, nu)).tolist(),
            d=np.zeros((N, nd)).tolist(), A=(np.eye(nx) + 0.3 * rng.normal(size=(N, nx, nx))).tolist(),
            B_u=(0.1 * rng.normal(size=(N, nx, nu))).tolist(), B_d=(0.2 * rng.normal(size=(N, nx, nd))).tolist(),
            M=M.tolist(), rho_d=rng.uniform(0.1, 1.0, size=(N, nd)).tolist(),
        )
        return inst
    width = rng.uniform(0.05, 0.6, size=(N + 1, nx))
    width[0] = 0.0
    inst.update(x=rng.uniform(-1, 1, size=(N + 1, nx)).tolist(), x_ref=rng.uniform(-1, 1, size=(N + 1, nx)).tolist(),
                width=width.tolist(), Q=_spd(rng, nx).tolist(), P=(2 * _spd(rng, nx)).tolist())
    if kind == "cost":
        inst.update(u=rng.uniform(-1, 1, size=(N, nu)).tolist(), u_ref=rng.uniform(-1, 1, size=(N, nu)).tolist(),
                    R=_spd(rng, nu).tolist())
    return inst


def run_call(call: str, fn, instance: dict):
    """Call the student's function; the answer is an array or a number."""
    fn = _driver.need(fn, call)
    if call == "outer_tube":
        x, u, d, A, B_u, B_d, M, rho_d = _driver.arrays(instance, "x", "u", "d", "A", "B_u", "B_d", "M", "rho_d")
        lin = Linearization(x=x, u=u, d=d, A=A, B_u=B_u, B_d=B_d, residual=np.zeros((len(u), x.shape[1])))
        nz = M.shape[1]
        remainder = RemainderBound(M=M, lower=np.full(nz, -10.0), upper=np.full(nz, 10.0), safety=1.0)
        return _driver.floats(fn(lin, remainder, rho_d), "width")
    x, x_ref, width, Q, P = _driver.arrays(instance, "x", "x_ref", "width", "Q", "P")
    if call == "worst_case_trajectory":
        return _driver.floats(fn(x, x_ref, width, Q, P), "x_delta")
    u, u_ref, R = _driver.arrays(instance, "u", "u_ref", "R")
    return _driver.floats(fn(x, u, x_ref, u_ref, width, Q, R, P), "J_delta")


TOL = {"rtol": 1e-9, "atol": 1e-12}

PUBLIC_CHECKS = (
    Check("(a) outer_tube matches the reference on the public instance", 1.0, "outer_tube",
          array_close(**TOL, what="width"),
          hint="w_0 = 0 and w_{i+1} = |A_i| w_i + |B_d,i| rho_i + remainder.bound(z_i) with z_i = (w_i, 0, rho_i)."),
    Check("(b) worst_case_trajectory matches the reference on the public instance", 1.0, "worst_case_trajectory",
          array_close(**TOL, what="x_delta"),
          hint="at each stage try every corner x_i + s * w_i (s a vector of +-1) and keep the one with the largest "
               "weighted deviation from x_ref,i (Q for i < N, P for i = N)."),
    Check("(c) worst_case_cost matches the reference on the public instance", 1.0, "worst_case_cost",
          scalar_close(**TOL, what="J_delta"),
          hint="stage i contributes (|x_i - x_ref,i|_Q + |w_i|_Q)^2 with |v|_Q = sqrt(v^T Q v); the inputs as "
               "in (12)."),
)
