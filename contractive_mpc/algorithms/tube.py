"""Tube-robust NMPC: problem (22), i.e. (17) plus the robust contractive constraint (21).

The outer bounding tube
-----------------------
By (20) the true state obeys the LTV model plus the Taylor remainder ``R_1`` and the
disturbance deviation. Along a linearization trajectory ``(x^r, u^r, d^)`` and for a
disturbance anywhere in the box ``|d - d^| <= rho_d``, the deviation ``e = x - x^r`` of
the *nonlinear* trajectory under ``u^r`` obeys ``e_{i+1} = A_i e_i + B_d,i dd_i + R_1``.
With :class:`~contractive_mpc.linearization.RemainderBound` giving
``|R_1| <= r(w, rho_d)`` for ``|e| <= w``, the recursion (element-wise ``|.|``)

    w_{i+1} = |A_i| w_i + |B_d,i| rho_d + r(w_i, rho_d),     w_0 = 0

bounds ``|x_i - x^r_i| <= w_i`` for every admissible disturbance: the outer tube.

Decision: the tube inside the problem bounds the disturbance, the reported tube bounds the truth
-------------------------------------------------------------------------------------------------
A box on the decision ``du`` would add ``|B_u| rho_u`` to every step and, through the
state-state block of the Hessians, makes the tube useless within two steps for the
quadcopter (a 20 rad/s box gives a roll half-width of 30 rad at ``i = 2``). So inside the
problem, for (21), ``w`` is computed along the linearization trajectory and centred on the
candidate's LTV prediction ``x^(du)``: the linearization error of the decision itself is what
the inner iteration of Algorithm 2 removes (at its fixed point ``du = 0``).

The tube a :class:`~contractive_mpc.algorithms.result.SolveResult` reports
(``tube_lower``, ``tube_upper``) is the outer bound of (20) for the inputs actually chosen:
centred on the *nonlinear* prediction from ``x_k`` under the solution ``u*`` and the
disturbance estimate, with ``w`` computed by the recursion above along the Jacobians of that
prediction (:meth:`TubeRobustNMPC.applied_tube`). Centred on the LTV prediction instead, it
missed the decision's own remainder: in a Monte Carlo over 400 admissible winds from 52 states
of both maneuvers not one true trajectory lay inside (by at most 1.6e-4, pitch rate, stage 3);
around the nonlinear prediction every one does (``tests/test_tube_containment.py``,
docs/design.md, decision 9). The rotation states get width zero, and rightly: the wind is a
force at the centre of gravity, so under fixed inputs it never reaches the attitude.

The worst-case cost ``J^Delta`` ("maximizing R_1", footnote 4)
--------------------------------------------------------------
``J^Delta(k)`` is the cost (12) of the worst trajectory inside the tube, bounded by the
triangle inequality, stage by stage:

    max_{|t| <= w_i} |L (x^_i + t - x_ref,i)|^2  <=  ( |L (x^_i - x_ref,i)| + |L w_i| )^2,

with ``L = L_Q`` for the stages and ``L_P`` for the terminal state. Each term is the
square of a non-negative convex function of ``du``, so ``J^Delta`` is convex (DCP and
DPP) and (21) ``J^Delta(k) <= J0^Delta(k)`` is a second-order cone constraint.
``J0^Delta(k)`` is the same expression at ``du = 0``.

As for (15) (:mod:`~contractive_mpc.algorithms.contractive`), ``J^Delta = |v|^2`` for the
stacked vector ``v = (|L_Q x^_i - ..| + |L_Q w_i|)_i, |L_R (u - u_ref)|, |L_P ..| + |L_P w_N|``,
so (21) is written ``|v| <= sqrt(J0^Delta)``: N + 1 small cones for the stage norms and
one for ``|v|``, instead of a cone and an epigraph per squared term (it grows more slowly with N;
measured: docs/design.md, "Facts measured").
"""

from __future__ import annotations

from functools import lru_cache

import cvxpy as cp
import numpy as np

from ..discretization import DiscreteModel
from ..errors import InvalidInputError
from ..linearization import Linearization, RemainderBound, linearize_rollout
from ..validation import positive_float
from .base import PassBounds, assign
from .contractive import ContractiveNMPC


@lru_cache(maxsize=8)
def envelope_remainder_bound(model: DiscreteModel, wind_bound: float) -> RemainderBound:
    """The remainder bound over the model's state envelope, inputs U and winds ``|d| <= wind_bound``.

    Cached per model, since sampling the Hessians takes a noticeable fraction of a second.
    """
    m = model.model
    x_lo, x_hi = m.state_envelope
    lower = np.concatenate([x_lo, m.input_lower, np.full(m.nd, -wind_bound)])
    upper = np.concatenate([x_hi, m.input_upper, np.full(m.nd, wind_bound)])
    return RemainderBound.from_envelope(model, lower, upper)


def outer_tube_recursion(lin: Linearization, remainder: RemainderBound, disturbance_radius) -> np.ndarray:
    """The outer tube (20) as the loop the module docstring writes, stage by stage.

    ``w_{i+1} = |A_i| w_i + |B_d,i| rho_i + r(w_i, rho_i)``, ``w_0 = 0``, with ``r`` the
    remainder bound at the deviation ``(w_i, 0, rho_i)`` (no input deviation: the inputs are
    the linearization's). :func:`outer_tube` is its fast twin (tested equal).

    Parameters
    ----------
    lin : Linearization
        The LTV model.
    remainder : RemainderBound
        Bound of ``R_1``.
    disturbance_radius : array_like, shape (N, nd)
        ``rho_d`` at each stage.

    Returns
    -------
    numpy.ndarray, shape (N + 1, nx)
        Half-widths ``w_i``: ``|x_i - x^r_i| <= w_i`` for every admissible disturbance.
    """
    rho = np.asarray(disturbance_radius, dtype=float)
    N, nx, nu = lin.A.shape[0], lin.A.shape[1], lin.B_u.shape[2]
    w = np.zeros((N + 1, nx))
    for i in range(N):
        deviation = np.concatenate([w[i], np.zeros(nu), rho[i]])  # |e_i| <= w_i, du = 0, |dd_i| <= rho_i
        w[i + 1] = np.abs(lin.A[i]) @ w[i] + np.abs(lin.B_d[i]) @ rho[i] + remainder.bound(deviation)
    return w


def outer_tube(lin: Linearization, remainder: RemainderBound, disturbance_radius) -> np.ndarray:
    """Half-widths of the outer tube (20) along a linearization: :func:`outer_tube_recursion`, fast.

    The same recursion in the bound's block form (:meth:`RemainderBound.tube_widths`: every term
    linear in ``w`` or free of it formed for all stages at once); tested equal to the loop.

    Parameters
    ----------
    lin : Linearization
        The LTV model.
    remainder : RemainderBound
        Bound of ``R_1``.
    disturbance_radius : array_like, shape (N, nd)
        ``rho_d`` at each stage.

    Returns
    -------
    numpy.ndarray, shape (N + 1, nx)
        Half-widths ``w_i``, as :func:`outer_tube_recursion` gives them.
    """
    return remainder.tube_widths(lin.A, lin.B_d, disturbance_radius)


class TubeRobustNMPC(ContractiveNMPC):
    """Tube-robust NMPC, problem (22): (17) with ``J^Delta(k) <= J0^Delta(k)`` (21).

    Parameters
    ----------
    model, Q, R
        As for :class:`~contractive_mpc.algorithms.plain.PlainNMPC`.
    wind_bound : float, optional
        Bound of every disturbance component, ``|d_j| <= wind_bound`` (N for the
        quadcopter; 1 N in Sec. 5.1).
    remainder : RemainderBound, optional
        Bound of ``R_1``; by default sampled over the model's envelope.
    **kwargs
        ``horizon``, ``terminal``, ``solver``, ``solver_options``, ... (:class:`PlainNMPC`).
    """

    name = "tube"
    #: The cone bounds of the class for the fast route of a pass (algorithms/fast.py); defined on each of the
    #: package's classes itself, so that a subclass of yours takes the cvxpy path.
    fast_cones = ("(15)", "(21)")
    fast_max_horizon = 5  # the longest horizon at which the fast route was measured faster (docs/design.md)
    compile_memory_quadratic = 0.37  # fit of the measured compile peaks (docs/design.md, "Facts measured")

    def __init__(self, model: DiscreteModel, Q, R, *, wind_bound: float = 1.0,
                 remainder: RemainderBound | None = None, **kwargs):
        if not isinstance(model, DiscreteModel):
            raise InvalidInputError(f"model: expected a DiscreteModel, got {type(model).__name__}")
        self.wind_bound = positive_float("wind_bound", wind_bound)
        if remainder is not None and not isinstance(remainder, RemainderBound):
            raise InvalidInputError(f"remainder: expected a RemainderBound (or None for the envelope's), "
                                    f"got {type(remainder).__name__}")
        self.remainder = envelope_remainder_bound(model, self.wind_bound) if remainder is None else remainder
        self._tube_cache: tuple[Linearization, np.ndarray, np.ndarray] | None = None
        super().__init__(model, Q, R, **kwargs)

    # ------------------------------------------------------------------ (21)
    def constraint_groups(self) -> dict[str, list[cp.Constraint]]:
        """(14), (15) and (21): ``J^Delta(k) <= J0^Delta(k)`` as the cone ``|v| <= sqrt(J0^Delta)``."""
        groups = super().constraint_groups()
        N = self.horizon
        # |L_Q w_i| for the stages and |L_P w_N| for the terminal state.
        self.tube_weight = cp.Parameter(N + 1, nonneg=True, name="tube_weight", value=np.zeros(N + 1))
        self.sqrt_J0_delta = cp.Parameter(nonneg=True, name="sqrt_J0_delta", value=0.0)
        # |L_Q (x^_i - x_ref,i)| + |L_Q w_i| for every stage at once: one vector expression
        # keeps the DPP compilation linear in N (N separate terms do not: docs/design.md, "Facts measured").
        stages = cp.norm((self.dx[:N] + self.e_x) @ self._L_Q.T, 2, axis=1) + self.tube_weight[:N]
        terminal = cp.norm(self.L_P @ self.dx[N] + self.L_P_e_N) + self.tube_weight[N]
        # |L_R (u - u_ref)| in one entry: every entry of v is then a non-negative convex expression,
        # so |v| is convex by the composition rule (|.| increases in non-negative arguments).
        inputs = cp.norm(cp.vec((self.du + self.e_u) @ self._L_R.T, order="C"))
        self.worst_case_residual = cp.hstack([stages, cp.reshape(inputs, (1,), order="C"),
                                              cp.reshape(terminal, (1,), order="C")])
        self.J_delta = cp.sum_squares(self.worst_case_residual)  # J^Delta of the module docstring, for reading
        groups["(21)"] = self.cone("(21)", self.worst_case_residual, self.sqrt_J0_delta,
                                   value=self.worst_case_residual_value)
        return groups

    def worst_case_residual_value(self) -> np.ndarray:
        """The numpy twin of ``worst_case_residual`` (``v`` of (21)) at the Variables' current values."""
        return self._worst_case_residual(self.x_lin.value + self.dx.value - self.x_ref.value,
                                         self.u_lin.value + self.du.value - self.u_ref.value, self.tube_weight.value)

    def _worst_case_residual(self, ex: np.ndarray, eu: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """``v`` of (21) for the deviations ``ex = x - x_ref`` (N + 1, nx), ``eu = u - u_ref`` and tube weights."""
        stages = np.linalg.norm(ex[:-1] @ self._L_Q.T, axis=1) + weights[:-1]
        inputs = np.linalg.norm(eu @ self._L_R.T)
        terminal = np.linalg.norm(self._L_P @ ex[-1]) + weights[-1]
        return np.concatenate([stages, [inputs, terminal]])

    def worst_case_cost(self, x, u, x_ref, u_ref, width) -> float:
        """``J^Delta = |v|^2`` of a trajectory ``x``, ``u`` with tube half-widths ``width`` (module docstring).

        Parameters
        ----------
        x : numpy.ndarray, shape (N + 1, nx)
            The predicted states.
        u : numpy.ndarray, shape (N, nu)
            The inputs.
        x_ref : numpy.ndarray, shape (N + 1, nx)
            The reference states over the horizon.
        u_ref : numpy.ndarray, shape (N, nu)
            The reference inputs over the horizon.
        width : numpy.ndarray, shape (N + 1, nx)
            The tube's half-widths along ``x`` (:meth:`tube`).

        Returns
        -------
        float
        """
        return self._worst_case_cost(x - x_ref, u - u_ref, self._tube_weights(width))

    def _worst_case_cost(self, ex: np.ndarray, eu: np.ndarray, weights: np.ndarray) -> float:
        """``|v|^2`` for deviations from the reference, its input entry squared as the sum of squares it is."""
        v = self._worst_case_residual(ex, eu, weights)
        return float(np.sum(v[:-2] ** 2) + np.sum((eu @ self._L_R.T) ** 2) + v[-1] ** 2)

    # ------------------------------------------------------------------ one pass
    def bounds_at(self, lin: Linearization, x_ref: np.ndarray, u_ref: np.ndarray) -> PassBounds:
        """``J0`` of (15) and ``J0^Delta`` of (21): the costs of ``du = 0`` around ``lin``.

        Parameters
        ----------
        lin : Linearization
            The linearization of the pass.
        x_ref : numpy.ndarray, shape (N + 1, nx)
            The reference states over the horizon.
        u_ref : numpy.ndarray, shape (N, nu)
            The reference inputs over the horizon.

        Returns
        -------
        PassBounds
        """
        route = self.fast_route()
        if route is not None:  # from the pass function's arrays (algorithms/fast.py)
            data = route.data(lin, x_ref, u_ref)
            return PassBounds(J0=data.J0, J0_delta=data.J0_delta)
        J0 = super().bounds_at(lin, x_ref, u_ref).J0
        return PassBounds(J0=J0, J0_delta=self._worst_case_cost(lin.x - x_ref, lin.u - u_ref,
                                                                self._tube_and_weights(lin)[1]))

    def set_parameters(self, lin, x_ref, u_ref, bounds: PassBounds) -> None:
        super().set_parameters(lin, x_ref, u_ref, bounds)
        assign(self.tube_weight, self._tube_and_weights(lin)[1])
        assign(self.sqrt_J0_delta, np.sqrt(bounds.J0_delta))

    def pass_fields(self, lin: Linearization) -> dict:
        v = self.worst_case_residual_value()  # J^Delta = |v|^2 at the solution (the quantity (21) bounds)
        return {**super().pass_fields(lin), "J_delta": float(np.sum(v**2))}

    def step_fields(self, u, lin, x, d, outcome) -> dict:
        # The applied sequence's own prediction (decision 9); at a fallback u = u^0 it is ``lin`` itself.
        # On the fast route the prediction and the tube are one compiled call (algorithms/fast.py).
        route = self.fast_route() if u is not lin.u else None
        tube = route.applied_tube(x, u, d) if route is not None else None
        if tube is None:
            tube = self._tube_around(lin if u is lin.u else self.linearize(x, u, d))
        lower, upper = tube
        return {**super().step_fields(u, lin, x, d, outcome), "tube_lower": lower, "tube_upper": upper}

    # ------------------------------------------------------------------ the tube
    def tube(self, lin: Linearization) -> np.ndarray:
        """Half-widths (N + 1, nx) of the outer tube along ``lin`` (cached for the last one).

        Parameters
        ----------
        lin : Linearization
            The linearization the tube (20) is taken along.

        Returns
        -------
        numpy.ndarray, shape (N + 1, nx)
        """
        return self._tube_and_weights(lin)[0]

    def _tube_and_weights(self, lin: Linearization) -> tuple[np.ndarray, np.ndarray]:
        """The half-widths along ``lin`` and their weights ``|L_Q w_i|``, ``|L_P w_N|`` (cached for the last)."""
        if self._tube_cache is not None and self._tube_cache[0] is lin:
            return self._tube_cache[1:]
        route = self.fast_route() if self._solved else None
        if route is not None:  # the pass function's widths (algorithms/fast.py): the same recursion, compiled
            data = route.data(lin)
            self._tube_cache = (lin, data.width, data.weights)
            return data.width, data.weights
        rho_d = self.wind_bound + np.abs(lin.d)  # the true disturbance is anywhere in [-b, b]
        width = outer_tube(lin, self.remainder, rho_d)
        weights = self._tube_weights(width)
        self._tube_cache = (lin, width, weights)
        return width, weights

    def _tube_weights(self, width: np.ndarray) -> np.ndarray:
        return np.append(np.linalg.norm(width[:-1] @ self._L_Q.T, axis=1), np.linalg.norm(self._L_P @ width[-1]))

    def applied_tube(self, x, u, d) -> tuple[np.ndarray, np.ndarray]:
        """The outer tube (20) of the states under an input sequence, for every admissible wind.

        Parameters
        ----------
        x : array_like, shape (nx,)
            The current state ``x_k``.
        u : array_like, shape (N, nu)
            The inputs to be applied (the solution ``u*``).
        d : array_like, shape (N, nd)
            The disturbance estimate; the true wind is anywhere with ``|d_j| <= wind_bound``.

        Returns
        -------
        lower, upper : numpy.ndarray, shape (N + 1, nx)
            Centred on the nonlinear prediction from ``x`` under ``u`` and ``d``, half-widths
            from :func:`outer_tube` along its Jacobians (module docstring).
        """
        return self._tube_around(linearize_rollout(self.model, x, u, d))

    def _tube_around(self, lin: Linearization) -> tuple[np.ndarray, np.ndarray]:
        width = self.tube(lin)
        return lin.x - width, lin.x + width

    def reset(self) -> None:
        """Forget the run, the last tube included (see :meth:`PlainNMPC.reset`)."""
        super().reset()
        self._tube_cache = None

    def equations(self) -> list[tuple[str, str, str]]:
        return super().equations() + [
            ("(21)", r"\mathcal J^\Delta(k) \le \mathcal J^\Delta_0(k),\quad \mathcal J^\Delta = "
                     r"\sum_{i<N}\big(\|L_Q(x_i - x^{ref}_i)\| + \|L_Q w_i\|\big)^2 + \|L_R(u - u^{ref})\|^2"
                     r" + \big(\|L_P(x_N - x^{ref}_N)\| + \|L_P w_N\|\big)^2 \iff \|v\|_2 \le "
                     r"\sqrt{\mathcal J^\Delta_0(k)}",
             "J^Delta(k) <= J0^Delta(k): the cost (12) of the worst trajectory in the outer tube of half-widths w_i "
             "(20), bounded stage by stage by the triangle inequality; written as the cone |v| <= sqrt(J0^Delta) "
             "with J^Delta = |v|^2: the same set, exactly"),
        ]
