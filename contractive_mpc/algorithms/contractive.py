"""Contractive NMPC: problem (17), i.e. (14) plus the contractive constraint (15).

(15) ``J(k) <= J0(k)``: the cost of the decision may not exceed the cost ``J0(k)`` of
the warm start ``u^0`` of (16). It is a convex quadratic constraint, so the problem is a
second-order cone program and a QP solver cannot take it whole.

How it is written
-----------------
The cost (12) is the squared norm of one stacked residual,
``J = |r|^2`` with ``r = (L_Q (x_i - x_ref,i))_i, (L_R (u_i - u_ref,i))_i, L_P (x_N - x_ref,N)``,
so (15) is the second-order cone ``|r| <= sqrt(J0)``: the same set, one cone. Written
literally as ``J <= J0``, cvxpy makes one cone per term of (12) plus their epigraph, and
Clarabel needs more iterations and time per solve (measured: docs/design.md, "Facts measured").
The Parameter is ``sqrt_J0``; :meth:`ContractiveNMPC.dual` reports the multiplier of
(15) as the paper writes it, ``lambda = mu / (2 sqrt(J0))`` for the multiplier ``mu`` of
the cone form (the two Lagrangians have the same stationary point).

Why (15) is never active in the nominal problem
-----------------------------------------------
The LTV model is linearized along the prediction under ``u^0`` itself, so ``du = 0``
reproduces that prediction exactly and costs ``J0(k)``: the minimum of (14) is at most
``J0(k)`` without (15), and (15) cannot cut it off. Its multiplier is zero, which is what
the paper reports ("this constraint is never active", Sec. 5.1): it bounds the search
space, it does not shape the solution. It can become active when the bound and the model
come from different linearizations, as in the inner iterations of Algorithm 2 with the bound
of the instant (:mod:`contractive_mpc.algorithms.iterated`). Because the problem without
(15) already satisfies it, the QP-first screening
(:mod:`contractive_mpc.algorithms.backends.screening`) settles every such solve with the QP.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from .base import PassBounds, assign
from .plain import PlainNMPC


class ContractiveNMPC(PlainNMPC):
    """Contractive NMPC, problem (17): (14) with ``J(k) <= J0(k)`` (15).

    ``solver`` must handle second-order cones (CLARABEL by default; any installed cvxpy
    solver with SOC support).

    Parameters
    ----------
    model : DiscreteModel
        The discrete map used for prediction.
    Q, R : array_like
        The stage and input weights of the cost (12).
    horizon, terminal, solver, solver_options, qp_solver, qp_solver_options, backend, warm_start : optional
        As :class:`~contractive_mpc.algorithms.base.ConvexController` describes them (defaults
        ``horizon=3``, ``terminal="dare"``, ``solver="auto"``, ``qp_solver="auto"``,
        ``backend="auto"``, ``warm_start="paper"``), with the attributes.
    """

    name = "contractive"
    #: The cone bounds of the class for the fast route of a pass (algorithms/fast.py); defined on each of the
    #: package's classes itself, so that a subclass of yours takes the cvxpy path.
    fast_cones = ("(15)",)
    fast_max_horizon = 5  # the longest horizon at which the fast route was measured faster (docs/design.md)
    compile_memory_quadratic = 0.12  # fit of the measured compile peak (docs/design.md, "Facts measured")

    def constraint_groups(self) -> dict[str, list[cp.Constraint]]:
        """(14) and (15): ``J(k) <= J0(k)`` as the cone ``|r| <= sqrt(J0)``, ``J = |r|^2``."""
        groups = super().constraint_groups()
        self.sqrt_J0 = cp.Parameter(nonneg=True, name="sqrt_J0", value=0.0)
        groups["(15)"] = self.cone("(15)", self.cost_residual, self.sqrt_J0, value=self.cost_residual_value)
        return groups

    def set_parameters(self, lin, x_ref, u_ref, bounds: PassBounds) -> None:
        """The Parameters of (14) and the bound of (15), ``sqrt(J0)``.

        Parameters
        ----------
        lin : Linearization
            The linearization of the pass.
        x_ref : numpy.ndarray, shape (N + 1, nx)
            The reference states over the horizon.
        u_ref : numpy.ndarray, shape (N, nu)
            The reference inputs over the horizon.
        bounds : PassBounds
            The right-hand sides of the contractive constraints; ``bounds.J0`` bounds (15).
        """
        super().set_parameters(lin, x_ref, u_ref, bounds)
        assign(self.sqrt_J0, np.sqrt(bounds.J0))

    def equations(self) -> list[tuple[str, str, str]]:
        return super().equations() + [
            ("(15)", r"\mathcal J(k) \le \mathcal J_0(k) \iff \|r\|_2 \le \sqrt{\mathcal J_0(k)},\quad "
                     r"\mathcal J = \|r\|_2^2 \text{ (the same set: exact)}",
             "J(k) <= J0(k), J0 the cost of the warm start (16); written as the cone |r| <= sqrt(J0) with "
             "J = |r|^2, r = (L_Q (x_i - x_ref_i), L_R (u_i - u_ref_i), L_P (x_N - x_ref_N)): the same set, exactly"),
        ]
