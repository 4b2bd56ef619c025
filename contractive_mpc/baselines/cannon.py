"""Robust tube NMPC after Cannon, Buerger, Kouvaritakis and Raković (2011), reference [24] of the paper.

M. Cannon, J. Buerger, B. Kouvaritakis, S. Raković, "Robust tubes in nonlinear model
predictive control", IEEE Trans. Automatic Control 56(8), 2011. Sec. 5.3 of the paper flies
the Sec. 5.1 maneuver with it and reports an online burden "three or four times higher"
than the iterated robust NMPC; Sec. 3 describes it as more complex, with "many constraints".

The method (items 1-6: what is implemented of it)
-------------------------------------------------
1. **Successive linearization** of the nonlinear model about a predicted trajectory
   ``(x^0, u^0)`` (here: the nonlinear prediction of the warm start (16), then of each
   iterate), with the **linearization error treated as an additional bounded
   disturbance**, on top of the additive disturbance (the wind).
2. **Predictions under a fixed pre-stabilizing feedback**:
   ``u_i = u^0_i + K (x_i - x^0_i) + c_i``; the perturbations ``c`` are decision variables,
   ``K`` is designed off line (here the LQ gain of the hover linearization, from the same
   Riccati solution ``P`` that is the terminal weight of every controller).
3. **Tubes** ``X_i = {x : |V (x - x^0_i)| <= alpha_i}`` with *low-complexity polytopic* cross
   sections around the linearization trajectory, whose sizes ``alpha_i`` are decision
   variables too; ``alpha_0 = 0`` (the state is measured). The tube contains every
   trajectory the disturbance and the linearization error can produce:
   ``F(x, u^0_i + K (x - x^0_i) + c_i, d) in X_{i+1}`` for all ``x in X_i`` and admissible ``d``.
4. **Constraints hold on the whole tube**: the input bounds,
   ``u^0_i + c_i + K (X_i - x^0_i) in U``, and the region the error bound is valid in.
5. **A sequence of convex programs** at each instant: linearize, solve for ``(c, alpha)``,
   move the linearization trajectory to the new prediction, repeat until the update is
   small; each iterate is feasible, so the loop can stop at any pass.
6. **Cost**: the nominal cost of the predicted trajectory; here the cost (12) with the same
   ``Q``, ``R``, ``P`` as every other controller of the package.

Simplifications (written down, as the issue asks)
-------------------------------------------------
- **V = I (box cross sections).** A low-complexity polytope is ``|V e| <= alpha`` with ``V``
  square and invertible; with ``V = I`` the cross sections are boxes in the state
  coordinates and ``max_{|e| <= alpha} |M e| = |M| alpha`` element-wise. A modal ``V`` (the
  eigenvectors of ``A + B K`` at hover) was tried and is worse here: its condition number
  (26) inflates the remainder more than the better-aligned boxes save.
- **The linearization error bound.** How the note bounds the error over a cross section
  could not be checked here (see the last paragraph); we bound it with sampled Hessians, as
  the paper's own tube does (footnote 3, :class:`~contractive_mpc.linearization.RemainderBound`):
  ``|R_j| <= 1/2 |z|^T M_j |z|`` with ``|z| <= (alpha_i, beta_i, rho_i)``, where
  ``beta_i >= |K| alpha_i + |c_i|`` is the input half-width and ``rho_i = wind_bound + |d_i|``
  the disturbance half-width. The state-input block ``1/2 w^T M_vv w`` is replaced by
  ``1/2 w^T M_vv^+ w`` (the positive semidefinite part of the symmetrized ``M_vv``, an upper
  bound for ``w >= 0`` because the dropped part is negative semidefinite), which makes every
  tube constraint a second-order cone; the cross terms with ``rho`` are linear and exact.
  That is ``N * nx`` cone constraints (36 at N = 3) on top of the LTV model: the extra
  online work of the method.
- **The envelope of the bound.** ``M`` is a supremum over a box of states and inputs. Over
  the package's tube envelope (``Quadcopter.state_envelope``, inputs ``U``) the entries of
  ``M`` on the roll and yaw rows reach 8e7 (most likely because the RK4 stages started at
  its corners reach pitch angles where ``tan`` and ``sec`` blow up): the tube explodes in
  one step. The default :data:`MANEUVER_ENVELOPE` (|velocity| <= 1.5 m/s,
  |roll|, |pitch| <= 0.2 rad, |rates| <= 0.5 rad/s, rotor speeds within 20 % of hover, the
  flight of Sec. 5.1) gives tube half-widths of 6-12 cm and 0.5-1 m/s at the end of an N = 3
  horizon under 1 N gusts (first steps of the take-off).
  Keeping the tube inside that envelope (item 4 for the envelope, ``enforce_envelope=True``)
  makes the problem infeasible from the second step of the take-off at 1 N (the pitch-rate
  half-width alone is 0.34 rad/s of the 0.5 rad/s allowed at N = 3), so by default the tube
  is only required to respect ``U``, and the bound is assumed to hold along it, as the
  package's own tube does with its envelope.
- **Horizon.** With this bound the box tube under the feedback ``K`` grows like ``alpha^2``:
  measured at 1 N, the velocity half-width at the end of the horizon is 0.5-1 m/s at N = 3
  and 4 m/s at N = 4 (the full Sec. 5.1 maneuver flies without a fallback at both); at N = 5 it
  reaches 50 m/s and the tightened input bounds are infeasible at most steps (43 of 60 after
  the take-off), at N = 10 at every step. ``feedback="none"`` (``K = 0``,
  open-loop predictions) is offered for longer horizons: the tube is then that of the
  disturbance plus the effect of ``c`` (4.7 m/s at N = 10). cvxpy's compilation of this
  parametrized problem grows fast with N (first solve, and peak memory of the whole process,
  on the 2-core development machine): 1 s and 0.3 GB at N = 3, 7 s and 0.8 GB at N = 5,
  20 s and 5 GB at N = 10; N = 20 and beyond did not fit in its memory.
- **No terminal set.** The note ends the tube in a robustly invariant terminal set for ``K``,
  which gives recursive feasibility. The quadcopter tracks a moving reference and the
  comparison uses the same terminal weight ``P`` for every controller; we keep ``P`` and
  drop the terminal constraint, so the guarantees of the note are not claimed here.
- **The tail of the warm start** is the reference input (hover), as in (16) for the other
  controllers, not ``u^0 + K (x - x^0)``.
- **Tube size in the cost.** ``tube_weight * sum(alpha)`` (1e-6) is added so that the solver
  returns the tightest tube the constraints allow instead of any feasible one; the reported
  ``J`` is the nominal cost (12) without it.
- **Iterations**: at most ``max_iterations`` passes (10) with the stopping rule of Algorithm 2,
  ``||u^q - u^{q-1}||_inf <= tolerance`` (0.1 rad/s, the iterated robust NMPC's), run by the
  same :func:`~contractive_mpc.iterate` loop as the iterated robust NMPC, so the two are timed
  on the same machinery.

The text of the note was not at hand when this was written (it could not be found in the
sources available to the session). Items 1-6 are the method as it is generally described
(successive linearization about predicted trajectories, linearization errors bounded as
disturbances, tubes with low-complexity polytopic cross sections optimized on line, a
sequence of convex programs per instant) and as the paper accounts for it (Sec. 3, Sec.
5.3); they could not be checked against the note's equations. Everything beyond them is
ours and is listed above.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import NamedTuple

import cvxpy as cp
import numpy as np

from ..algorithms.base import assign
from ..algorithms.iterated import iterate
from ..algorithms.plain import PlainNMPC
from ..algorithms.result import SolveResult
from ..discretization import DiscreteModel
from ..errors import InvalidInputError
from ..linearization import RemainderBound, linearize
from ..validation import choice, flag, nonnegative_float, number, positive_float, positive_int

#: Flight envelope of the error bound (quadcopter, Sec. 5.1): half-widths of velocity (m/s),
#: roll and pitch (rad), body rates (rad/s), and the rotor-speed band as fractions of hover.
MANEUVER_ENVELOPE = {"velocity": 1.5, "tilt": 0.2, "rate": 0.5, "rotor_band": (0.8, 1.2)}

FEEDBACKS = ("lqr", "none")

#: States whose tube is kept inside the envelope (velocities, roll, pitch, rates): positions do not
#: enter ``f`` and yaw enters through sines and cosines only, so their range does not change ``M``.
ENVELOPE_STATES = (3, 4, 5, 6, 7, 9, 10, 11)


def maneuver_remainder_bound(model: DiscreteModel, wind_bound: float, velocity: float = 1.5, tilt: float = 0.2,
                             rate: float = 0.5, rotor_band: tuple[float, float] = (0.8, 1.2)) -> RemainderBound:
    """Hessian bound of the quadcopter's RK4 map over a flight envelope (cached per model and arguments).

    Parameters
    ----------
    model : DiscreteModel
        A quadcopter model (12 states ``n e h u v w phi theta psi p q r``, 4 rotor speeds, 3 winds).
    wind_bound : float
        ``|d_j| <= wind_bound`` (N).
    velocity, tilt, rate : float, optional
        Half-widths of the body velocities (m/s), roll and pitch (rad) and body rates (rad/s).
    rotor_band : tuple of float, optional
        Rotor speeds as fractions of the hover speed.

    Returns
    -------
    RemainderBound
        Positions are unbounded for ``f`` (they do not enter it) and yaw spans a full turn.

    Raises
    ------
    InvalidInputError
        For a model that is not the quadcopter's, non-positive half-widths or wind bound, or
        a rotor band that is not ``0 <= lower < upper``.
    """
    if not isinstance(model, DiscreteModel):
        raise InvalidInputError(f"model: expected a DiscreteModel, got {type(model).__name__}")
    m = model.model
    if m.nx != 12 or m.nu != 4 or not hasattr(m, "hover_speed"):
        raise InvalidInputError("model: expected the quadcopter model (12 states, 4 rotors)")
    wind_bound = positive_float("wind_bound", wind_bound)
    velocity, tilt, rate = (positive_float(n, v) for n, v in (("velocity", velocity), ("tilt", tilt), ("rate", rate)))
    if isinstance(rotor_band, (str, bytes)) or not hasattr(rotor_band, "__len__") or len(rotor_band) != 2:
        raise InvalidInputError(f"rotor_band: expected a pair (lower, upper) of fractions of hover, got {rotor_band!r}")
    band = (number("rotor_band[0]", rotor_band[0], minimum=0.0), positive_float("rotor_band[1]", rotor_band[1]))
    if not band[0] < band[1]:
        raise InvalidInputError(f"rotor_band: expected lower < upper, got {rotor_band!r}")
    return _maneuver_remainder_bound(model, wind_bound, velocity, tilt, rate, band)


@lru_cache(maxsize=8)
def _maneuver_remainder_bound(model: DiscreteModel, wind_bound: float, velocity: float, tilt: float, rate: float,
                              rotor_band: tuple[float, float]) -> RemainderBound:
    m = model.model
    half = np.array([100.0, 100.0, 100.0, velocity, velocity, velocity, tilt, tilt, math.pi, rate, rate, rate])
    hover = float(m.hover_speed)
    lower = np.concatenate([-half, np.full(4, rotor_band[0] * hover), np.full(m.nd, -wind_bound)])
    upper = np.concatenate([half, np.full(4, rotor_band[1] * hover), np.full(m.nd, wind_bound)])
    return RemainderBound.from_envelope(model, lower, upper)


def _no_screening(qp_solver):
    """``qp_solver`` for Cannon's problem: None (``"auto"`` reads as None); a named QP solver is refused.

    The QP-first screening (:mod:`~contractive_mpc.algorithms.backends.screening`) cannot settle
    a solve of this problem. Its QP leaves out the whole ``"tube"`` group (the group holds the
    cones), so ``beta`` appears nowhere in the QP and has no value at its point: the cone check
    cannot be evaluated (it raised on a None-valued expression). Nor would a value help: in the
    QP, ``alpha`` only enters ``tube_weight * sum(alpha)`` and the ``"U (tube)"`` rows, which are
    loosest at ``alpha = 0``, so the QP puts the tube at 0, and the tube inclusion needs
    ``alpha_1 >= |B_d| rho`` with ``rho >= wind_bound > 0``. Screening would be one wasted QP
    per pass at best.

    Parameters
    ----------
    qp_solver : str or None
        The argument as given.

    Returns
    -------
    None

    Raises
    ------
    InvalidInputError
        For anything other than None or ``"auto"``.
    """
    if qp_solver is None or (isinstance(qp_solver, str) and qp_solver.strip().upper() == "AUTO"):
        return None
    raise InvalidInputError(
        f"qp_solver: expected None (or 'auto', which is None here) for CannonTubeNMPC, got {qp_solver!r}: the "
        "QP-first screening cannot settle its problem (the QP without the tube cones leaves beta without a value "
        "and puts the tube at alpha = 0, which the wind bound never allows); pass qp_solver=None")


class FeedbackLaw(NamedTuple):
    """The tube's feedback law of one pass: ``u_i = u_centre[i] + K (x_i - x_centre[i]) + c[i]``.

    Attributes
    ----------
    x_centre : numpy.ndarray, shape (N + 1, nx)
        The linearization trajectory, the tube's centre.
    u_centre : numpy.ndarray, shape (N, nu)
        Its inputs.
    K : numpy.ndarray, shape (nu, nx)
        The feedback gain.
    c : numpy.ndarray, shape (N, nu)
        The perturbations of the law, the pass's decision.
    """

    x_centre: np.ndarray
    u_centre: np.ndarray
    K: np.ndarray
    c: np.ndarray


class CannonTubeNMPC(PlainNMPC):
    """Robust tube NMPC of Cannon et al. (2011) by successive linearization (see the module docstring).

    Parameters
    ----------
    model, Q, R
        As for :class:`~contractive_mpc.algorithms.plain.PlainNMPC`.
    wind_bound : float, optional
        Bound of every disturbance component, ``|d_j| <= wind_bound``.
    remainder : RemainderBound, optional
        Hessian bound of the linearization error and the envelope it holds in; by default
        :func:`maneuver_remainder_bound` over :data:`MANEUVER_ENVELOPE`.
    feedback : {"lqr", "none"}, optional
        The pre-stabilizing feedback ``K`` of the predictions: the LQ gain at hover (the
        note's choice) or zero.
    max_iterations : int, optional
        Linearize-and-solve passes at most per instant.
    tolerance : float, optional
        Stopping rule ``||u^q - u^{q-1}||_inf <= tolerance`` (rad/s for the quadcopter); the
        default of :class:`~contractive_mpc.algorithms.iterated.IteratedRobustNMPC`.
    enforce_envelope : bool, optional
        Keep the tube inside the envelope of the error bound (velocities, roll, pitch and
        rates, and the tube's inputs); off by default (see the module docstring).
    tube_weight : float, optional
        Weight of ``sum(alpha)`` in the objective (selects the tightest tube).
    **kwargs
        ``horizon``, ``terminal``, ``solver``, ``solver_options``. ``qp_solver`` may only be None
        or ``"auto"`` (both: no QP-first screening, which cannot settle this problem); a named QP
        solver raises :class:`~contractive_mpc.errors.InvalidInputError` before anything is built.

    Attributes
    ----------
    K : numpy.ndarray, shape (nu, nx)
        The feedback of the last pass attempted.
    feedback_law : FeedbackLaw or None
        The law ``u_i = u_c,i + K (x_i - x_c,i) + c_i`` of the pass whose tube the last result
        reports (the accepted pass; a later pass of the instant may have failed and left the
        cvxpy objects empty), None before the first solve and after a fallback.
    constraints : dict
        As for ``PlainNMPC`` plus ``"feedback"`` (``du = K dx + c``), ``"tube"`` (tube
        inclusion, item 3), ``"U (tube)"`` (input bounds on the whole tube) and
        ``"envelope (tube)"`` (the tube stays where the error bound holds).
    """

    name = "cannon"

    def __init__(self, model: DiscreteModel, Q, R, *, wind_bound: float = 1.0, remainder: RemainderBound | None = None,
                 feedback: str = "lqr", enforce_envelope: bool = False, max_iterations: int = 10,
                 tolerance: float = 0.1, tube_weight: float = 1e-6, **kwargs):
        if not isinstance(model, DiscreteModel):
            raise InvalidInputError(f"model: expected a DiscreteModel, got {type(model).__name__}")
        kwargs["qp_solver"] = _no_screening(kwargs.get("qp_solver"))
        self.wind_bound = positive_float("wind_bound", wind_bound)
        self.feedback = choice("feedback", feedback, FEEDBACKS)
        self.enforce_envelope = flag("enforce_envelope", enforce_envelope)
        if remainder is not None and not isinstance(remainder, RemainderBound):
            raise InvalidInputError(f"remainder: expected a RemainderBound, got {type(remainder).__name__}")
        self.max_iterations = positive_int("max_iterations", max_iterations)
        self.tolerance = positive_float("tolerance", tolerance)
        self.tube_weight_value = nonnegative_float("tube_weight", tube_weight)
        self.remainder = maneuver_remainder_bound(model, self.wind_bound) if remainder is None else remainder
        self._gain_cache: dict[tuple, np.ndarray] = {}
        super().__init__(model, Q, R, **kwargs)
        self.K = self._gain(model.model.equilibrium_state())
        self.feedback_law: FeedbackLaw | None = None

    def reset(self) -> None:
        """Forget the run (see :meth:`PlainNMPC.reset`), the gain and the feedback law included."""
        super().reset()
        self.K = self._gain(self.model.model.equilibrium_state())
        self.feedback_law = None

    # ------------------------------------------------------------------ set-up
    def _gain(self, x_terminal: np.ndarray) -> np.ndarray:
        """Feedback ``K`` at the equilibrium nearest ``x_terminal`` (LQ gain from ``P``; cached)."""
        m = self.model.model
        if self.feedback == "none":
            return np.zeros((m.nu, m.nx))
        x_eq = m.equilibrium_near(x_terminal)
        key = tuple(np.round(x_eq, 9))
        if key not in self._gain_cache:
            lin = linearize(self.model, np.tile(x_eq, (2, 1)), m.equilibrium_input()[None, :], np.zeros((1, m.nd)))
            A, B = lin.A[0], lin.B_u[0]
            P, _ = self._terminal_weight(x_eq)
            self._gain_cache[key] = -np.linalg.solve(self.R + B.T @ P @ B, B.T @ P @ A)
        return self._gain_cache[key]

    def constraint_groups(self) -> dict[str, list[cp.Constraint]]:
        constraints = super().constraint_groups()
        N, nx, nu = self.horizon, self.model.nx, self.model.nu
        nv = nx + nu
        M = self.remainder.M  # (nx, nz, nz)
        # 1/2 w^T M_vv w <= 1/2 w^T M_vv^+ w = 1/2 |L_j w|^2: the PSD part of the symmetrized block.
        Mvv = 0.5 * (M[:, :nv, :nv] + M[:, :nv, :nv].transpose(0, 2, 1))
        vals, vecs = np.linalg.eigh(Mvv)
        keep = vals > 1e-12 * max(float(vals.max()), 1e-300)  # drop the null directions: smaller cones
        self._L_rem = [np.sqrt(vals[j, keep[j]])[:, None] * vecs[j][:, keep[j]].T for j in range(nx)]
        self.dc = cp.Variable((N, nu), name="c")  # perturbation of the feedback law
        self.alpha = cp.Variable((N + 1, nx), nonneg=True, name="alpha")  # box half-widths of the tube
        self.beta = cp.Variable((N, nu), nonneg=True, name="beta")  # input half-widths over the tube
        zeros = np.zeros
        self.K_par = cp.Parameter((nu, nx), name="K", value=zeros((nu, nx)))
        self.K_abs = cp.Parameter((nu, nx), nonneg=True, name="|K|", value=zeros((nu, nx)))
        self.Phi_abs = cp.Parameter((N * nx, nx), nonneg=True, name="|A+BK|", value=zeros((N * nx, nx)))
        self.Bd_rho = cp.Parameter((N, nx), nonneg=True, name="|B_d| rho", value=zeros((N, nx)))
        self.cross = cp.Parameter((N * nx, nv), nonneg=True, name="remainder cross terms", value=zeros((N * nx, nv)))
        self.r_dd = cp.Parameter((N, nx), nonneg=True, name="remainder of rho", value=zeros((N, nx)))
        # self.x_lin, self.u_lin (PlainNMPC): the linearization trajectory, the tube's centre.
        lo, hi = self.remainder.lower, self.remainder.upper
        u_lo, u_hi = self.u_lower, self.u_upper
        if self.enforce_envelope:  # the tube's inputs stay in U and in the envelope of the bound
            u_lo, u_hi = np.maximum(u_lo, lo[nx:nv]), np.minimum(u_hi, hi[nx:nv])
        idx = list(ENVELOPE_STATES)
        feedback = [self.du[i] == self.K_par @ self.dx[i] + self.dc[i] for i in range(N)]
        tube = [self.alpha[0] == 0]
        robust_u, envelope = [], []
        for i in range(N):
            w = cp.hstack([self.alpha[i], self.beta[i]])
            quad = cp.hstack([cp.sum_squares(L @ w) if L.shape[0] else cp.Constant(0.0) for L in self._L_rem])
            remainder = 0.5 * quad + self.cross[i * nx:(i + 1) * nx] @ w + self.r_dd[i]
            tube += [self.beta[i] >= self.K_abs @ self.alpha[i] + cp.abs(self.dc[i]),
                     self.alpha[i + 1] >= self.Phi_abs[i * nx:(i + 1) * nx] @ self.alpha[i]
                     + cp.abs(self.B[i] @ self.dc[i]) + self.Bd_rho[i] + remainder]
            robust_u += [self.u_lin[i] + self.dc[i] + self.K_abs @ self.alpha[i] <= u_hi,
                         self.u_lin[i] + self.dc[i] - self.K_abs @ self.alpha[i] >= u_lo]
            if self.enforce_envelope:
                x_c, a_c = self.x_lin[i + 1, idx], self.alpha[i + 1, idx]
                envelope += [x_c + a_c <= hi[idx], x_c - a_c >= lo[idx]]
        constraints["feedback"] = feedback
        constraints["tube"] = tube
        constraints["U (tube)"] = robust_u
        if envelope:
            constraints["envelope (tube)"] = envelope
        return constraints

    def objective(self) -> cp.Expression:
        # The tube-size term (the nominal J stays self.J): selects the tightest tube.
        return super().objective() + self.tube_weight_value * cp.sum(self.alpha)

    # ------------------------------------------------------------------ per step
    def set_parameters(self, lin, x_ref, u_ref, bounds) -> None:
        super().set_parameters(lin, x_ref, u_ref, bounds)
        N, nx = self.horizon, self.model.nx
        nv = nx + self.model.nu
        K = self.K = self._gain(lin.x[-1])
        assign(self.K_par, K)
        assign(self.K_abs, np.abs(K))
        assign(self.Phi_abs, np.abs(lin.A + lin.B_u @ K).reshape(N * nx, nx))
        rho = self.wind_bound + np.abs(lin.d)  # (N, nd): the true wind is anywhere in [-b, b]
        assign(self.Bd_rho, np.einsum("ijk,ik->ij", np.abs(lin.B_d), rho))
        M = self.remainder.M
        Mvd, Mdv, Mdd = M[:, :nv, nv:], M[:, nv:, :nv], M[:, nv:, nv:]
        # 1/2 (w^T M_vd rho + rho^T M_dv w) = cross . w ;  1/2 rho^T M_dd rho = r_dd
        cross = 0.5 * (np.einsum("jad,id->ija", Mvd, rho) + np.einsum("jda,id->ija", Mdv, rho))
        assign(self.cross, cross.reshape(N * nx, nv))
        assign(self.r_dd, 0.5 * np.einsum("jab,ia,ib->ij", Mdd, rho, rho))

    def cost_value(self) -> float:
        return float(self.J.value)  # the nominal cost (12), without the tube-size term of the objective

    def pass_fields(self, lin) -> dict:
        alpha = self.alpha.value
        return {**super().pass_fields(lin), "tube_lower": lin.x - alpha, "tube_upper": lin.x + alpha,
                "feedback_law": FeedbackLaw(lin.x.copy(), lin.u.copy(), self.K.copy(), self.dc.value.copy())}

    def step_fields(self, u, lin, x, d, outcome) -> dict:
        # The accepted pass's law (iterated.iterate hands the accepted outcome here); none at a fallback.
        self.feedback_law = None if outcome is None else outcome.fields.get("feedback_law")
        return super().step_fields(u, lin, x, d, outcome)

    def solve(self, x, x_ref, u_ref, d) -> SolveResult:
        """One instant: the sequence of convex programs (item 5 of the module docstring).

        Parameters
        ----------
        x : array_like, shape (nx,)
            Current state.
        x_ref : array_like, shape (N + 1, nx)
            Reference states over the horizon.
        u_ref : array_like, shape (N, nu)
            Reference inputs over the horizon.
        d : array_like, shape (N, nd)
            Disturbance estimate over the horizon.

        Returns
        -------
        SolveResult
            With the tube (``tube_lower``, ``tube_upper``) around the last linearization
            trajectory; the warm start with ``fallback=True`` when the first pass fails.
        """
        return iterate(self, x, x_ref, u_ref, d, max_iterations=self.max_iterations, tolerance=self.tolerance)
