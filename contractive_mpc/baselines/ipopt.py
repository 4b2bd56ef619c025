"""Full nonlinear NMPC with CasADi + IPOPT: the tool a user would reach for instead (Sec. 5.3 peer).

The problem is the nonlinear program (5) with the cost (12), solved as it stands, without
linearization: at every instant ``k``

    min_{u_0..u_{N-1} in U}  sum_{i<N} |x_i - x_ref,i|^2_Q + |u_i - u_ref,i|^2_R + |x_N - x_ref,N|^2_P
    s.t.  x_0 = x_k,   x_{i+1} = F(x_i, u_i, d_i),

with exactly the ingredients of the package's controllers:

- ``F`` is the package's RK4 map, the CasADi expression ``DiscreteModel._symbolic``
  (``x, u, d -> x_next``), so the NLP predicts with the same discretization the plant is
  simulated with and the LTV models are linearized from;
- the cost (12) with the same ``Q``, ``R`` and the same terminal weight ``P``: for a method
  name (``"dare"`` by default) ``P`` is recomputed at every instant exactly as
  :class:`~contractive_mpc.algorithms.plain.PlainNMPC` does it, at the hover equilibrium
  nearest the terminal state predicted by the warm start (``Model.equilibrium_near``; hover
  at the predicted heading, cached per heading); a matrix fixes it, as ``PlainNMPC(...,
  terminal=P)`` does;
- the input bounds ``U`` of the model, as simple bounds of the NLP;
- the disturbance estimate ``d`` the simulator hands every controller.

Transcription: direct multiple shooting (decision variables ``u_0..u_{N-1}`` and
``x_1..x_N``, the shooting gaps as equality constraints), the standard choice for a stiff
12-state model at horizons up to 50. Derivatives are exact (CasADi AD, exact Hessian of the
Lagrangian); the expression graph is built once, in ``SX``, per controller.

Warm start: the shifted previous solution, ``u^0 = [u*_{1|k-1}, ..., u*_{N-1|k-1}, u_ref]``
(the same sequence (16) as the package's controllers), and its nonlinear prediction from
``x_k`` as the initial states. ``warm_start_multipliers=True`` also shifts the multipliers
and sets IPOPT's ``warm_start_init_point``; measured on the Sec. 5.1 maneuver it does not
pay off for this problem (see ``benchmarks/README.md``), so it is off by default.

What the :class:`~contractive_mpc.algorithms.result.SolveResult` holds: ``J`` and ``J0`` are
the NLP cost (12) of the solution and of the warm start, both along the nonlinear
prediction; ``iterations`` counts IPOPT iterations (Newton steps on the KKT system, not QP
solves); ``active`` is ``("U",)`` when an input bound multiplier is positive; a solve that
IPOPT does not report as converged (``Solve_Succeeded`` or ``Solved_To_Acceptable_Level``)
falls back to the warm start, like the package's controllers (Remark 3), and so does a
solve that raises inside CasADi (status ``"solver_error: ..."``); a warm-start prediction
that is not finite raises :class:`~contractive_mpc.errors.NonFinitePredictionError`, as the
package's controllers do.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from ..algorithms.result import SolveResult
from ..cost import TerminalWeights, quadratic_cost
from ..discretization import DiscreteModel
from ..errors import InvalidInputError, NonFinitePredictionError
from ..validation import as_array, flag, mapping, positive_int, weight_matrix

#: IPOPT return statuses whose iterate is used (everything else falls back to the warm start).
CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")

#: Options passed to ``casadi.nlpsol`` / IPOPT unless overridden by ``ipopt_options``.
DEFAULT_IPOPT_OPTIONS = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "ipopt.tol": 1e-8,
    "ipopt.max_iter": 200,
    "print_time": False,
}

# A bound multiplier above this marks an input bound active (IPOPT returns ~1e-9 otherwise).
_ACTIVE_TOL = 1e-5


class IpoptNMPC:
    """Nonlinear NMPC of problem (5) with cost (12), solved by IPOPT through CasADi.

    Parameters
    ----------
    model : DiscreteModel
        The discrete map; its RK4 expression is the NLP's dynamics.
    Q : array_like, shape (nx, nx) or (nx,)
        Stage weight of (12).
    R : array_like, shape (nu, nu) or (nu,)
        Input weight of (12).
    horizon : int, optional
        Prediction horizon N.
    terminal : {"dare", "lyapunov"} or array_like, optional
        Terminal weight ``P`` of (12), with the meaning it has for
        :class:`~contractive_mpc.algorithms.plain.PlainNMPC` (see the module docstring).
    ipopt_options : dict, optional
        Options for ``casadi.nlpsol`` over :data:`DEFAULT_IPOPT_OPTIONS` (keys such as
        ``"ipopt.tol"``).
    warm_start_multipliers : bool, optional
        Also shift the multipliers of the previous solution and start IPOPT from them.

    Attributes
    ----------
    P : numpy.ndarray
        The terminal weight used at the last instant.
    last_stats : dict
        ``casadi`` solver statistics of the last solve (``return_status``, ``iter_count``,
        ``t_wall_total``, ...).
    """

    name = "ipopt"

    def __init__(self, model: DiscreteModel, Q, R, *, horizon: int = 3, terminal="dare",
                 ipopt_options: dict | None = None, warm_start_multipliers: bool = False):
        if not isinstance(model, DiscreteModel):
            raise InvalidInputError(f"model: expected a DiscreteModel, got {type(model).__name__}")
        self.model = model
        self.horizon = positive_int("horizon", horizon)
        nx, nu = model.nx, model.nu
        self.Q = weight_matrix("Q", Q, nx, definite=False)
        self.R = weight_matrix("R", R, nu, definite=True)
        if isinstance(terminal, str) and terminal not in ("dare", "lyapunov"):
            raise InvalidInputError(f"terminal: expected 'dare', 'lyapunov' or a matrix, got {terminal!r}")
        options = mapping("ipopt_options", ipopt_options)
        self.warm_start_multipliers = flag("warm_start_multipliers", warm_start_multipliers)
        self._terminal_weights = TerminalWeights(model, self.Q, self.R, terminal)
        self.P = self._terminal_weight(model.model.equilibrium_state())
        self.u_lower = np.asarray(model.model.input_lower, dtype=float)
        self.u_upper = np.asarray(model.model.input_upper, dtype=float)
        self.ipopt_options = {**DEFAULT_IPOPT_OPTIONS, **options}
        if self.warm_start_multipliers:
            self.ipopt_options.setdefault("ipopt.warm_start_init_point", "yes")
        try:
            self._build()
        except RuntimeError as exc:  # CasADi refuses an option it does not know, or a value of the wrong type
            reason = str(exc).strip().splitlines()[0].split(": ", 1)[-1][:300]  # "Unknown option: bogus"
            raise InvalidInputError(f"ipopt_options: casadi.nlpsol refused them: {reason}") from exc
        self._previous: np.ndarray | None = None
        self._previous_lam: tuple[np.ndarray, np.ndarray] | None = None
        self.last_stats: dict = {}

    # ------------------------------------------------------------------ set-up
    def _terminal_weight(self, x_terminal: np.ndarray) -> np.ndarray:
        """``P`` of (12) for a predicted terminal state, as ``PlainNMPC`` computes it (cached)."""
        return self._terminal_weights(x_terminal)[0]

    def _build(self) -> None:
        N, nx, nu, nd = self.horizon, self.model.nx, self.model.nu, self.model.nd
        xs, us, ds, xn = self.model._symbolic  # the package's RK4 map, as a CasADi expression
        F = ca.Function("F", [xs, us, ds], [xn])
        U = ca.SX.sym("U", nu, N)
        X = ca.SX.sym("X", nx, N)  # x_1 .. x_N
        x0 = ca.SX.sym("x0", nx)
        Xr = ca.SX.sym("x_ref", nx, N + 1)
        Ur = ca.SX.sym("u_ref", nu, N)
        D = ca.SX.sym("d", nd, N)
        Pv = ca.SX.sym("P", nx * nx)
        P = ca.reshape(Pv, nx, nx)
        Q, R = ca.DM(self.Q), ca.DM(self.R)
        J = 0
        gaps = []
        x_prev = x0
        for i in range(N):
            ex = x_prev - Xr[:, i]
            eu = U[:, i] - Ur[:, i]
            J += ca.dot(ex, Q @ ex) + ca.dot(eu, R @ eu)
            gaps.append(F(x_prev, U[:, i], D[:, i]) - X[:, i])
            x_prev = X[:, i]
        eN = X[:, N - 1] - Xr[:, N]
        J += ca.dot(eN, P @ eN)
        w = ca.vertcat(ca.vec(U), ca.vec(X))
        p = ca.vertcat(x0, ca.vec(Xr), ca.vec(Ur), ca.vec(D), Pv)
        self.solver = ca.nlpsol("nmpc_ipopt", "ipopt", {"x": w, "p": p, "f": J, "g": ca.vertcat(*gaps)},
                                dict(self.ipopt_options))
        self._n_u = N * nu
        self._lbw = np.concatenate([np.tile(self.u_lower, N), np.full(N * nx, -np.inf)])
        self._ubw = np.concatenate([np.tile(self.u_upper, N), np.full(N * nx, np.inf)])
        self._ng = N * nx

    # ------------------------------------------------------------------ per step
    def reset(self) -> None:
        """Forget the previous solution (the next warm start is the reference input)."""
        self._previous = None
        self._previous_lam = None

    def warm_start(self, u_ref: np.ndarray) -> np.ndarray:
        """The shifted previous solution ``u^0`` of (16); the reference input at the first instant.

        Parameters
        ----------
        u_ref : numpy.ndarray, shape (N, nu)
            Reference inputs over the horizon; its last row ends the shifted sequence.

        Returns
        -------
        numpy.ndarray, shape (N, nu)
        """
        if self._previous is None:
            return u_ref.copy()
        return np.vstack([self._previous[1:], u_ref[-1:]])

    def solve(self, x, x_ref, u_ref, d) -> SolveResult:
        """Solve the NLP at one instant.

        Parameters
        ----------
        x : array_like, shape (nx,)
            Current state ``x_{k|k}``.
        x_ref : array_like, shape (N + 1, nx)
            Reference states over the horizon.
        u_ref : array_like, shape (N, nu)
            Reference inputs over the horizon.
        d : array_like, shape (N, nd)
            Disturbance estimate over the horizon.

        Returns
        -------
        SolveResult
            ``x`` is the NLP's predicted state trajectory; on a solve IPOPT does not report
            as converged, the warm start with ``fallback=True``.
        """
        start = time.perf_counter()
        N, nx, nu, nd = self.horizon, self.model.nx, self.model.nu, self.model.nd
        x = as_array("x", x, (nx,))
        x_ref = as_array("x_ref", x_ref, (N + 1, nx))
        u_ref = as_array("u_ref", u_ref, (N, nu))
        d = as_array("d", d, (N, nd))
        u0 = self.warm_start(u_ref)
        x0_traj = self.model.rollout(x, u0, d)
        if not np.all(np.isfinite(x0_traj)):
            raise NonFinitePredictionError(
                "the nonlinear prediction from x_k under the warm start u^0 (16) is not finite: the model "
                f"diverges within the horizon (N = {N}); the state or the inputs are outside the model's range")
        self.P = P = self._terminal_weight(x0_traj[-1])
        J0 = quadratic_cost(x0_traj - x_ref, u0 - u_ref, self.Q, self.R, P)
        w0 = np.concatenate([u0.ravel(), x0_traj[1:].ravel()])
        p = np.concatenate([x, x_ref.ravel(), u_ref.ravel(), d.ravel(), P.ravel(order="F")])
        kwargs = {"x0": w0, "p": p, "lbx": self._lbw, "ubx": self._ubw, "lbg": 0.0, "ubg": 0.0}
        if self.warm_start_multipliers and self._previous_lam is not None:
            kwargs["lam_x0"], kwargs["lam_g0"] = self._previous_lam
        try:
            sol = self.solver(**kwargs)
            stats = self.solver.stats()
        except (KeyboardInterrupt, SystemExit):
            raise
        except Exception as exc:  # an evaluation error inside CasADi: fall back like a failed solve (Remark 3)
            sol, stats = None, {"return_status": f"solver_error: {type(exc).__name__}: {exc}".splitlines()[0][:200]}
        self.last_stats = dict(stats)
        status = str(stats.get("return_status", "unknown"))
        iterations = int(stats.get("iter_count", 0))
        if status not in CONVERGED:
            self._previous = u0
            self._previous_lam = None
            return SolveResult(status=status, u=u0, x=x0_traj, J=J0, J0=J0, fallback=True, iterations=iterations,
                               solve_time=time.perf_counter() - start)
        wv = sol["x"].full().ravel()
        # IPOPT relaxes bounds by ``bound_relax_factor`` (1e-8 relative, 3e-6 rad/s here): clip onto U.
        u = np.clip(wv[: self._n_u].reshape(N, nu), self.u_lower, self.u_upper)
        traj = np.vstack([x, wv[self._n_u:].reshape(N, nx)])
        lam_x = sol["lam_x"].full().ravel()
        active = ("U",) if np.any(np.abs(lam_x[: self._n_u]) > _ACTIVE_TOL) else ()
        if self.warm_start_multipliers:
            lam_g = sol["lam_g"].full().ravel()
            shift_x = np.concatenate([lam_x[nu:self._n_u], np.zeros(nu), lam_x[self._n_u + nx:], np.zeros(nx)])
            shift_g = np.concatenate([lam_g[nx:], np.zeros(nx)])
            self._previous_lam = (shift_x, shift_g)
        self._previous = u
        return SolveResult(status="optimal" if status == CONVERGED[0] else "optimal_inaccurate", u=u, x=traj,
                           J=float(sol["f"]), J0=J0, iterations=iterations, active=active,
                           solve_time=time.perf_counter() - start)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(N={self.horizon})"
