"""What one control step returns, and the protocol every controller follows."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from ..discretization import DiscreteModel


@dataclass(frozen=True)
class SolveResult:
    """Outcome of one control step (one time instant k), never ``None``.

    Attributes
    ----------
    status : str
        Solver status of the last solve (``"optimal"``, ``"infeasible"``, ...).
    u : numpy.ndarray, shape (N, nu)
        The input sequence ``u*_k``; the warm start ``u^0`` when the step fell back.
    x : numpy.ndarray, shape (N + 1, nx)
        States predicted by the LTV model (9) for ``u``.
    J : float
        Cost (12) of ``u`` under the LTV model of the last iteration.
    J0 : float
        Cost (12) of the warm start ``u^0`` (16): the bound of (15).
    J_delta, J0_delta : float
        Worst-case cost ``J^Delta`` of (21) at the solution and at ``u^0``; NaN for
        algorithms without a tube.
    J_bound, J_delta_bound : float
        The right-hand sides of (15) and (21) in the solve that gave ``u``: ``J0`` and
        ``J0_delta``, except at the later passes of Algorithm 2 with
        ``bounds="previous_pass"``, where they are the previous pass's costs (42).
    iterations : int
        Linearize-and-solve passes made at this instant (1 unless iterated).
    solve_time : float
        Wall time of the whole step in seconds (linearization, solves, bookkeeping).
    fallback : bool
        True when no solve succeeded and ``u`` is the warm start (Remark 3).
    active : tuple of str
        Labels of the inequality constraints active at the solution, e.g. ``("(15)",)``.
    iteration_costs : tuple of float
        ``J^{*,q}(k)`` of each inner iteration (Algorithm 2).
    iteration_steps : tuple of float
        ``||u^{*,q} - u^{*,q-1}||_inf`` of each inner iteration.
    tube_lower, tube_upper : numpy.ndarray or None, shape (N + 1, nx)
        The outer bounding tube (20) of the true states under ``u`` for every admissible
        disturbance, centred on the nonlinear prediction (tube algorithms only).
    path : str
        ``"qp"`` when every solve of the instant was settled by the problem without its cone
        constraints (the QP-first screening, or a problem without cones), ``"socp"`` when a
        cone constraint needed the cone solver.
    iteration_paths : tuple of str
        The path of each pass (Algorithm 2).
    solver : str
        The solver that settled the step (cvxpy name): the QP solver when ``path`` is ``"qp"``,
        the cone solver when it is ``"socp"``; ``""`` for a controller that does not say.
    iteration_solvers : tuple of str
        The solver that settled each pass (Algorithm 2).
    """

    status: str
    u: np.ndarray
    x: np.ndarray
    J: float
    J0: float
    solve_time: float
    fallback: bool = False
    J_delta: float = float("nan")
    J0_delta: float = float("nan")
    J_bound: float = float("nan")
    J_delta_bound: float = float("nan")
    iterations: int = 1
    active: tuple[str, ...] = ()
    iteration_costs: tuple[float, ...] = ()
    iteration_steps: tuple[float, ...] = ()
    tube_lower: np.ndarray | None = field(default=None, repr=False)
    tube_upper: np.ndarray | None = field(default=None, repr=False)
    path: str = "qp"
    iteration_paths: tuple[str, ...] = ()
    solver: str = ""
    iteration_solvers: tuple[str, ...] = ()

    @property
    def u0(self) -> np.ndarray:
        """The first move ``u*_{k|k}``, the one applied to the plant."""
        return self.u[0]


@runtime_checkable
class Controller(Protocol):
    """What the closed-loop simulator needs of a controller.

    ``model`` is the discrete map the controller predicts with, ``horizon`` its N.
    ``reset()`` forgets the warm start; ``solve(x, x_ref, u_ref, d)`` takes the current
    state (nx,), the reference over the horizon (N + 1, nx) and (N, nu), and the
    disturbance estimate (N, nd), and returns a :class:`SolveResult`.
    """

    model: DiscreteModel
    horizon: int
    name: str

    def reset(self) -> None:
        """Forget what the last run left behind (the warm start, solver state)."""
        ...

    def solve(self, x, x_ref, u_ref, d) -> SolveResult:
        """One instant: the input sequence to apply.

        Parameters
        ----------
        x : numpy.ndarray, shape (nx,)
            Current state.
        x_ref : numpy.ndarray, shape (N + 1, nx)
            Reference states over the horizon.
        u_ref : numpy.ndarray, shape (N, nu)
            Reference inputs over the horizon.
        d : numpy.ndarray, shape (N, nd)
            Disturbance estimate over the horizon.

        Returns
        -------
        SolveResult
        """
        ...
