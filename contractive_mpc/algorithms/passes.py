"""What one pass of a linearize-and-solve loop hands around: :class:`PassBounds`, :class:`PassOutcome`.

A pass (:meth:`ConvexController.solve_pass <contractive_mpc.algorithms.base.ConvexController.solve_pass>`)
solves the convex problem once around a linearization with the bounds of its contractive
constraints; Algorithm 1 makes one pass an instant, Algorithm 2 (:func:`~contractive_mpc.algorithms.iterated.iterate`)
several.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from ..linearization import Linearization


@dataclass(frozen=True)
class PassBounds:
    """The right-hand sides of the contractive constraints at one pass.

    Attributes
    ----------
    J0 : float
        The bound of (15): the cost (12) of ``du = 0`` around the pass's linearization, or of
        the instant's warm start (Algorithm 2, ``bounds="instant"``).
    J0_delta : float
        The bound of (21), ``J0^Delta``; NaN for problems without a tube.
    """

    J0: float
    J0_delta: float = float("nan")


@dataclass(frozen=True)
class PassOutcome:
    """What one solve of the linearized problem gave (:meth:`ConvexController.solve_pass`).

    Attributes
    ----------
    accepted : bool
        Whether the solution may be applied (:meth:`ConvexController.accept`): ``optimal``, or
        ``optimal_inaccurate`` verified feasible. When False, ``u``, ``x`` are None and ``J`` NaN.
    status : str
        The solver's status.
    lin : Linearization
        The linearization the problem was solved around.
    bounds : PassBounds
        The bounds the pass was solved with.
    path : str
        ``"qp"`` (the problem without its cones settled it), ``"socp"`` (the cone solver) or
        ``"sqp"`` (the fast route's certified cone solve on the condensed inputs, :mod:`.fast`);
        :attr:`SolveResult.path` is ``"socp"`` when any pass was ``"socp"`` or ``"sqp"``.
    solver : str
        The solver that settled the solve (the QP solver on the ``"qp"`` path of a screened
        problem, the cone solver on ``"socp"``, ``"DAQP-SQP"`` on ``"sqp"``).
    u, x : numpy.ndarray or None
        ``u^r + du*`` and ``x^r + dx*``.
    J : float
        The cost (12) of the solution under the LTV model.
    active : tuple of str
        :meth:`ConvexController.active_constraints` at the solution.
    fields : Mapping
        What the problem class adds (:meth:`ConvexController.pass_fields`), e.g. ``J_delta``.
    """

    accepted: bool
    status: str
    lin: Linearization
    bounds: PassBounds
    path: str
    solver: str
    u: np.ndarray | None = None
    x: np.ndarray | None = None
    J: float = float("nan")
    active: tuple[str, ...] = ()
    fields: Mapping = field(default_factory=lambda: MappingProxyType({}))

    @property
    def step(self) -> float:
        """``||u* - u^r||_inf``: how far the solution moved from the linearization inputs (Step 6)."""
        # Computed once (iterate reads it at Step 6 and for SolveResult.iteration_steps), kept in the
        # instance's __dict__ (the frozen dataclass's fields stay as they are; functools.cached_property
        # takes a lock in Python 3.11 that costs more than the computation).
        step = self.__dict__.get("_step")
        if step is None:
            # A dozen numbers: Python's max over floats is cheaper than numpy's reduction.
            step = (max(map(abs, (self.u - self.lin.u).ravel().tolist()), default=0.0) if self.accepted
                    else float("nan"))
            self.__dict__["_step"] = step
        return step
