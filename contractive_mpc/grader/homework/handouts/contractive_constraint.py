"""Homework 3: the contractive constraint (15) in cvxpy, on top of a given plain problem (14).

Handed out: :class:`PlainProblem` and :func:`plain_problem`, the convex problem (14) in the
deviations ``dx``, ``du`` of (10) around one linearization, with the bound ``J0`` as a
``cp.Parameter``; :func:`pendulum_plain_problem` builds one for the pendulum to play with.
The package's controllers contain (15) already, so the grader refuses their import.

How a cvxpy answer is graded: by what it computes, not by its text. The grader solves the
student's problem for several values of ``J0`` (optimal values, infeasibility), minimizes
random linear functions of ``du`` over its feasible set, and asks whether given probe
points are feasible; the reference does the same. Tolerances: optimal values
``rtol = 1e-5``, ``atol = 1e-7``; solutions ``atol = 1e-4``; probe points lie at least 15 %
(in cost) away from the boundary ``J = J0``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from ..checks import AnswerError, Check, array, mismatch, scalar
from . import _driver
from ._driver import Exercise

__all__ = ["PlainProblem", "plain_problem", "pendulum_plain_problem"]

EXERCISE = Exercise(
    name="contractive_constraint",
    title="The contractive constraint (15) added to the plain problem (14)",
    functions=("contractive_problem", "effort_problem"),
    forbidden=("contractive_mpc.algorithms", "contractive_mpc.simulation"),
)

SOLVER = "CLARABEL"


@dataclass(frozen=True)
class PlainProblem:
    """Problem (14) around one linearization, in the deviations of (10).

    Attributes
    ----------
    dx : cvxpy.Variable, shape (N + 1, nx)
        ``x~_{k+i|k}``, the deviation from the linearization trajectory.
    du : cvxpy.Variable, shape (N, nu)
        ``u~_{k+i|k}``.
    J : cvxpy.Expression
        The cost (12) as a function of ``dx`` and ``du``.
    J0 : cvxpy.Parameter
        The bound ``J0(k)`` of (15); its value is the cost of ``du = 0`` (the warm start).
    constraints : list of cvxpy.Constraint
        ``dx_0 = 0``, the LTV model (9) and the input bounds U.
    problem : cvxpy.Problem
        ``minimize J subject to constraints``: problem (14).
    """

    dx: cp.Variable
    du: cp.Variable
    J: cp.Expression
    J0: cp.Parameter
    constraints: list
    problem: cp.Problem


def plain_problem(A, B, e_x, e_u, e_N, Q, R, P, du_lower, du_upper) -> PlainProblem:
    """Build problem (14).

    Parameters
    ----------
    A : array_like, shape (N, nx, nx)
        ``A_{k+i|k}`` of (11).
    B : array_like, shape (N, nx, nu)
        ``B_{k+i|k}`` of (11).
    e_x : array_like, shape (N, nx)
        ``x^r_i - x_ref_i``: where the linearization trajectory is, seen from the reference.
    e_u : array_like, shape (N, nu)
        ``u^r_i - u_ref_i``.
    e_N : array_like, shape (nx,)
        ``x^r_N - x_ref_N``.
    Q, R, P : array_like
        Weights of (12).
    du_lower, du_upper : array_like, shape (N, nu)
        The set U shifted by the linearization inputs.

    Returns
    -------
    PlainProblem
        With ``J = sum_i (dx_i + e_x,i)^T Q (dx_i + e_x,i) + (du_i + e_u,i)^T R (du_i + e_u,i)
        + (dx_N + e_N)^T P (dx_N + e_N)``.
    """
    A, B, e_x, e_u, e_N, Q, R, P = (np.asarray(a, dtype=float) for a in (A, B, e_x, e_u, e_N, Q, R, P))
    N, nx, nu = B.shape
    dx = cp.Variable((N + 1, nx), name="dx")
    du = cp.Variable((N, nu), name="du")
    J = (sum(cp.quad_form(dx[i] + e_x[i], Q) + cp.quad_form(du[i] + e_u[i], R) for i in range(N))
         + cp.quad_form(dx[N] + e_N, P))
    constraints = [dx[0] == 0]
    constraints += [dx[i + 1] == A[i] @ dx[i] + B[i] @ du[i] for i in range(N)]
    constraints += [du >= np.asarray(du_lower, dtype=float), du <= np.asarray(du_upper, dtype=float)]
    J_warm = float(sum(e_x[i] @ Q @ e_x[i] + e_u[i] @ R @ e_u[i] for i in range(N)) + e_N @ P @ e_N)
    J0 = cp.Parameter(nonneg=True, name="J0", value=J_warm)
    return PlainProblem(dx=dx, du=du, J=J, J0=J0, constraints=constraints,
                        problem=cp.Problem(cp.Minimize(J), constraints))


def pendulum_plain_problem(seed: int = 0, horizon: int = 4) -> PlainProblem:
    """Problem (14) for the pendulum around a random warm start (to try things on)."""
    return _plain_from(_pendulum_data(np.random.default_rng(seed), horizon))


def _pendulum_data(rng, N: int) -> dict:
    from ....discretization import DiscreteModel
    from ....linearization import linearize_rollout
    from ....models.pendulum import Pendulum

    model = DiscreteModel(Pendulum(), Ts=0.1)
    x0 = rng.uniform([-1.0, -1.5], [1.0, 1.5])
    u_r = rng.uniform(-2.0, 2.0, size=(N, 1))
    lin = linearize_rollout(model, x0, u_r)
    x_ref = np.array([rng.uniform(-0.5, 0.5), 0.0])
    L = rng.normal(size=(2, 2))
    Q = np.diag(rng.uniform(1, 10, size=2))
    return {"A": lin.A.tolist(), "B": lin.B_u.tolist(), "e_x": (lin.x[:N] - x_ref).tolist(),
            "e_u": u_r.tolist(), "e_N": (lin.x[N] - x_ref).tolist(), "Q": Q.tolist(),
            "R": [[float(rng.uniform(0.05, 0.5))]], "P": (L @ L.T + 5 * Q).tolist(),
            "du_lower": (-5.0 - u_r).tolist(), "du_upper": (5.0 - u_r).tolist()}


_PLAIN_FIELDS = ("A", "B", "e_x", "e_u", "e_N", "Q", "R", "P", "du_lower", "du_upper")


def _plain_from(data: dict) -> PlainProblem:
    return plain_problem(*(data[k] for k in _PLAIN_FIELDS))


def _cost(data: dict, dx: np.ndarray, du: np.ndarray) -> float:
    e_x, e_u, e_N, Q, R, P = (np.asarray(data[k], dtype=float) for k in ("e_x", "e_u", "e_N", "Q", "R", "P"))
    N = len(e_x)
    ex, eu, eN = dx[:N] + e_x, du + e_u, dx[N] + e_N
    return float(np.einsum("ij,jk,ik->", ex, Q, ex) + np.einsum("ij,jk,ik->", eu, R, eu) + eN @ P @ eN)


def _ltv(data: dict, du: np.ndarray) -> np.ndarray:
    A, B = np.asarray(data["A"], dtype=float), np.asarray(data["B"], dtype=float)
    dx = np.zeros((len(A) + 1, A.shape[1]))
    for i in range(len(A)):
        dx[i + 1] = A[i] @ dx[i] + B[i] @ du[i]
    return dx


# ----------------------------------------------------------------------------- grading interface
PUBLIC_INSTANCES = (("random", 31),)


def make_instance(kind: str, seed: int, id: str) -> dict:
    """A pendulum problem (14), bounds J0 on both sides of its optimum, directions and probes."""
    rng = np.random.default_rng(seed)
    while True:
        data = _pendulum_data(rng, int(rng.integers(3, 6)))
        plain = _plain_from(data)
        plain.problem.solve(solver=SOLVER)
        J_star, J_warm = float(plain.problem.value), float(plain.J0.value)
        if plain.problem.status == cp.OPTIMAL and J_star > 1e-2 and J_warm > 1.3 * J_star:
            break
    N, nu = np.shape(data["e_u"])
    gap = J_warm - J_star
    lo, hi = np.asarray(data["du_lower"]), np.asarray(data["du_upper"])
    probes = []
    for factor in rng.permutation([0.7, 0.85, 1.15, 1.4, 0.8, 1.25]):
        du = rng.uniform(0.25 * lo, 0.25 * hi)
        dx = _ltv(data, du)
        probes.append({"dx": dx.tolist(), "du": du.tolist(), "J0": float(factor) * _cost(data, dx, du)})
    directions = rng.normal(size=(3, N, nu))
    directions /= np.linalg.norm(directions.reshape(3, -1), axis=1)[:, None, None]
    return {
        "id": id, "kind": kind, "calls": list(EXERCISE.functions), **data,
        "J0_above": J_warm, "J0_below": 0.8 * J_star, "J0_directions": J_star + 0.5 * gap,
        "directions": directions.tolist(), "probes": probes,
        "J0_effort": [J_star + 0.25 * gap, J_star + 0.6 * gap],
    }


def _solve(problem: cp.Problem, *, with_du: cp.Variable | None = None) -> dict:
    try:
        problem.solve(solver=SOLVER)
    except (cp.SolverError, cp.DCPError, cp.DPPError) as exc:
        return {"status": f"error: {type(exc).__name__}: {str(exc)[:200]}", "value": None}
    status = str(problem.status)
    out = {"status": status, "value": float(problem.value) if status in cp.settings.SOLUTION_PRESENT else None}
    if with_du is not None:
        out["du"] = None if with_du.value is None or out["value"] is None else _driver.floats(with_du.value, "du")
    return out


def _require_problem(prob, call: str) -> cp.Problem:
    if not isinstance(prob, cp.Problem):
        raise TypeError(f"{call} must return a cvxpy Problem, got a {type(prob).__name__}")
    return prob


def run_call(call: str, fn, instance: dict):
    """Build the plain problem, call the student's function, and solve what it returned."""
    fn = _driver.need(fn, call)
    plain = _plain_from(instance)
    prob = _require_problem(fn(plain), call)
    if call == "effort_problem":
        solves = []
        for J0 in instance["J0_effort"]:
            plain.J0.value = J0
            solves.append(_solve(prob, with_du=plain.du))
        return {"solves": solves}
    out = {}
    for label in ("above", "below"):
        plain.J0.value = instance[f"J0_{label}"]
        out[label] = _solve(prob)
    plain.J0.value = instance["J0_directions"]
    c = cp.Parameter(plain.du.shape)  # one parametrized problem for every direction
    linear = cp.Problem(cp.Minimize(cp.sum(cp.multiply(c, plain.du))), prob.constraints)
    out["directions"] = []
    for direction in instance["directions"]:
        c.value = np.asarray(direction, dtype=float)
        out["directions"].append(_solve(linear))
    # Feasibility of probe points: fix dx and du with Parameters and ask whether the student's
    # constraints admit them (this works whatever auxiliary variables the answer introduced).
    p_dx, p_du = cp.Parameter(plain.dx.shape), cp.Parameter(plain.du.shape)
    probe = cp.Problem(cp.Minimize(0), list(prob.constraints) + [plain.dx == p_dx, plain.du == p_du])
    out["probes"] = []
    for point in instance["probes"]:
        plain.J0.value, p_dx.value, p_du.value = point["J0"], np.asarray(point["dx"]), np.asarray(point["du"])
        out["probes"].append(_solve(probe)["status"])
    return out


VALUE_TOL = {"rtol": 1e-5, "atol": 1e-7}


def status_class(status) -> str:
    """``optimal``, ``infeasible``, ``unbounded`` or the status itself (inaccurate counts as its class)."""
    s = str(status)
    for name in ("optimal", "infeasible", "unbounded"):
        if s == name or s == f"{name}_inaccurate":
            return name
    return s


def _solve_agrees(got: dict, want: dict, what: str, *, du: bool = False) -> str | None:
    if not isinstance(got, dict) or "status" not in got:
        raise AnswerError(f"no solve result for {what}")
    gs, ws = status_class(got["status"]), status_class(want["status"])
    if gs != ws:
        return f"{what}: the solver status is {got['status']!r}; the reference's is {want['status']!r}."
    if ws != "optimal":
        return None
    msg = mismatch(scalar(got["value"], f"the optimal value of {what}"), want["value"], **VALUE_TOL,
                   what=f"the optimal value of {what}")
    if msg or not du:
        return msg
    ref = np.asarray(want["du"], dtype=float)
    return mismatch(array(got.get("du"), ref.shape, "du"), ref, rtol=0.0, atol=1e-4,
                    what=f"du at the optimum of {what}")


def compare_bounds(labels: tuple[str, ...]):
    """Compare the solves of (17) with ``J0`` above and/or below the optimum of (14)."""

    def compare(got, want, instance):
        for label in labels:
            where = {"above": "above the optimum of (14)", "below": "below the optimum of (14)"}[label]
            msg = _solve_agrees(got.get(label) if isinstance(got, dict) else None, want[label],
                                f"your problem with J0 = {instance[f'J0_{label}']:.6g} ({where})")
            if msg:
                return msg
        return None

    return compare


def compare_directions(got, want, instance):
    """Compare the minima of ``c^T du`` over the feasible set."""
    for j, ref in enumerate(want["directions"]):
        answers = got.get("directions") if isinstance(got, dict) else None
        if not isinstance(answers, list) or len(answers) <= j:
            raise AnswerError("no minimum for every direction")
        msg = _solve_agrees(answers[j], ref, f"minimize c^T du over your feasible set (direction {j})")
        if msg:
            return msg
    return None


def compare_probes(got, want, instance):
    """Compare which probe points the constraints admit."""
    answers = got.get("probes") if isinstance(got, dict) else None
    if not isinstance(answers, list) or len(answers) != len(want["probes"]):
        raise AnswerError("no feasibility answer for every probe point")
    for j, (g, w) in enumerate(zip(answers, want["probes"], strict=True)):
        g_ok, w_ok = status_class(g) == "optimal", status_class(w) == "optimal"
        if g_ok != w_ok:
            point = instance["probes"][j]
            ratio = _cost(instance, np.asarray(point["dx"]), np.asarray(point["du"])) / point["J0"]
            verdict = "admits" if g_ok else "rejects"
            return (f"probe point {j}: your constraints {verdict} it (solver status {g!r}), but J(k) = "
                    f"{ratio:.3g} J0(k) there, so (15) should {'reject' if g_ok else 'admit'} it.")
    return None


def compare_effort(got, want, instance):
    """Compare the minimum-effort solves for each ``J0``."""
    answers = got.get("solves") if isinstance(got, dict) else None
    if not isinstance(answers, list) or len(answers) != len(want["solves"]):
        raise AnswerError("no solve result for every J0")
    for j, (g, w) in enumerate(zip(answers, want["solves"], strict=True)):
        msg = _solve_agrees(g, w, f"the effort problem with J0 = {instance['J0_effort'][j]:.6g}", du=True)
        if msg:
            return msg
    return None


PUBLIC_CHECKS = (
    Check("(a) contractive_problem on the public instance: the optimum of (14) above it, infeasible below", 1.5,
          "contractive_problem", compare_bounds(("above", "below")),
          hint="keep the objective and every constraint of plain.problem and add J(k) <= J0(k) with the Parameter "
               "plain.J0 (not its current value), so that the problem follows J0 when it changes."),
    Check("(b) effort_problem on the public instance", 1.5, "effort_problem", compare_effort,
          hint="minimize sum_squares(plain.du) subject to the constraints of (14) and (15)."),
)
