"""Homework 4: the stopping rule (Step 6) and the inner loop of Algorithm 2.

Handed out: :func:`pendulum_solver`, a ``solve(u)`` for the pendulum that linearizes along
``u`` and solves problem (14) once (Steps 2-5), to run a loop on a real plant.

How the loop is graded: the grader hands ``iterate`` a scripted ``solve`` whose answers it
knows, records every argument the loop passes to it, and compares the calls, the returned
sequence and the step sizes with the reference's. The scripted numbers are multiples of
powers of two, so the arithmetic is exact and ``||.||_inf == eps`` can be tested as such.
Tolerances: ``atol = 1e-12``.
"""

from __future__ import annotations

import numpy as np

from ..checks import AnswerError, Check, array, mismatch
from . import _driver
from ._driver import Exercise

__all__ = ["pendulum_solver", "try_on_pendulum"]

EXERCISE = Exercise(
    name="algorithm2_loop",
    title="The stopping rule and the inner loop of Algorithm 2",
    functions=("converged", "iterate"),
    forbidden=("contractive_mpc.algorithms", "contractive_mpc.simulation"),
)


def pendulum_solver(x0=(1.0, 0.0), theta_ref: float = 0.0, horizon: int = 10):
    """A real ``solve`` for the pendulum, and the warm start to begin from.

    Parameters
    ----------
    x0 : array_like, shape (2,)
        Current state ``x_{k|k}``.
    theta_ref : float
        Target angle (rad); the reference input holds it.
    horizon : int
        N.

    Returns
    -------
    solve : callable
        ``solve(u) -> u*`` : linearize along the prediction under ``u`` (Step 2-3), solve
        (14) (Step 4), return ``u + du*`` (Step 5), or None if the solve failed.
    u0 : numpy.ndarray, shape (N, 1)
        A warm start: the reference input over the horizon.
    """
    from ....discretization import DiscreteModel
    from ....linearization import linearize_rollout
    from ....models.pendulum import Pendulum
    from .contractive_constraint import plain_problem

    pendulum = Pendulum()
    model = DiscreteModel(pendulum, Ts=0.1)
    p = pendulum.params
    x_ref = np.array([theta_ref, 0.0])
    u_ref = np.full((horizon, 1), p.mass * p.g * p.length * np.sin(theta_ref))
    Q, R, P = np.diag([10.0, 1.0]), np.array([[0.1]]), np.diag([100.0, 10.0])

    def solve(u):
        u = np.asarray(u, dtype=float).reshape(horizon, 1)
        lin = linearize_rollout(model, np.asarray(x0, dtype=float), u)
        plain = plain_problem(lin.A, lin.B_u, lin.x[:horizon] - x_ref, u - u_ref, lin.x[horizon] - x_ref, Q, R, P,
                              pendulum.input_lower - u, pendulum.input_upper - u)
        plain.problem.solve(solver="CLARABEL")
        return None if plain.problem.status != "optimal" else u + plain.du.value

    return solve, u_ref.copy()


def try_on_pendulum(iterate, x0=(1.0, 0.0), eps: float = 1e-3, max_iterations: int = 10) -> None:
    """Run a student's ``iterate`` with :func:`pendulum_solver` and print the steps (skipped while grading)."""
    from ..public import in_sandbox

    if in_sandbox():
        return
    solve, u_start = pendulum_solver(x0=x0)
    try:
        u_final, steps = iterate(solve, u_start, eps, max_iterations)
    except NotImplementedError as exc:
        print(f"not written yet: {exc}")
        return
    print(f"{len(steps)} solve(s); steps ||u*q - u^q||_inf: {np.round(np.asarray(steps, dtype=float), 6)}")
    print(f"first move u*_(k|k) = {np.asarray(u_final, dtype=float).ravel()[0]:.4f} N m")


# ----------------------------------------------------------------------------- grading interface
PUBLIC_INSTANCES = (("tests", 41), ("converges", 42), ("max_iterations", 43))

_LOOP_KINDS = ("converges", "max_iterations", "tie", "fails", "fails_first")


def _dyadic(rng, shape, scale: int) -> np.ndarray:
    """Random multiples of 2**-scale in [-4, 4]: sums and differences of them are exact."""
    return rng.integers(-4 * 2**scale, 4 * 2**scale + 1, size=shape) / 2.0**scale


def _delta(rng, shape, size: float) -> np.ndarray:
    """A step whose largest absolute entry is exactly ``size`` (a power of two times an integer)."""
    d = rng.integers(-7, 8, size=shape) * size / 8.0
    idx = tuple(int(rng.integers(0, n)) for n in shape)
    d[idx] = size * rng.choice([-1.0, 1.0])
    return d


def make_instance(kind: str, seed: int, id: str) -> dict:
    """Kinds: ``tests`` (triples for ``converged``), ``norm``, ``tie_rule`` and the loop kinds."""
    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(2, 6)), int(rng.integers(1, 4)))
    eps = 2.0 ** -int(rng.integers(2, 6))
    if kind in ("tests", "norm", "tie_rule"):
        triples = []
        for j in range(6):
            u_old = _dyadic(rng, shape, 6)
            if kind == "tie_rule":  # the largest difference is exactly eps
                d = _delta(rng, shape, eps)
            elif kind == "norm" and j % 2 == 0:  # every entry at 3/4 eps: the 2-norm exceeds eps, the inf-norm not
                d = np.where(rng.normal(size=shape) < 0, -0.75, 0.75) * eps
            elif kind == "norm" and j % 4 == 1:  # only negative differences: the signed maximum is below eps
                d = -np.abs(_delta(rng, shape, 2 * eps))
            else:
                d = _delta(rng, shape, eps * float(rng.choice([0.25, 0.5, 2.0, 4.0])))
            triples.append({"u_new": (u_old + d).tolist(), "u_old": u_old.tolist(), "eps": eps})
        return {"id": id, "kind": kind, "calls": ["converged"], "triples": triples}
    if kind not in _LOOP_KINDS:
        raise KeyError(kind)
    max_iterations = int(rng.integers(3, 8))
    n_steps = max_iterations + 2  # the script has more answers than a correct loop asks for
    q_stop = 0
    if kind == "max_iterations":
        sizes = [eps * 2.0 ** (n_steps - q) for q in range(n_steps)]  # never below eps within the budget
    else:
        q_stop = int(rng.integers(1, max_iterations - 1))
        sizes = [eps * 2.0 ** (q_stop - q) for q in range(n_steps)]
        if kind != "tie":
            sizes = [s / 2 if q == q_stop else s for q, s in enumerate(sizes)]
    deltas = [_delta(rng, shape, s).tolist() for s in sizes]
    if kind == "fails":  # a failure before convergence
        deltas[int(rng.integers(1, q_stop + 1))] = None
    elif kind == "fails_first":
        deltas[0] = None
    return {"id": id, "kind": kind, "calls": ["iterate"], "u0": _dyadic(rng, shape, 4).tolist(), "eps": eps,
            "max_iterations": max_iterations, "deltas": deltas}


class _ScriptedSolve:
    """``solve(u) = u + delta_q`` at its q-th call (None for a scripted failure); records the calls."""

    def __init__(self, deltas, shape):
        self.deltas, self.shape, self.calls = deltas, shape, []

    def __call__(self, u):
        u = np.array(u, dtype=float)
        if u.shape != self.shape:
            raise ValueError(f"solve: expected a sequence of shape {self.shape}, got {u.shape}")
        self.calls.append(u.tolist())
        q = len(self.calls) - 1
        if q >= len(self.deltas):
            raise RuntimeError(f"solve was called {len(self.calls)} times: more than max_iterations allows")
        return None if self.deltas[q] is None else u + np.asarray(self.deltas[q])


def run_call(call: str, fn, instance: dict):
    """``converged``: a list of booleans; ``iterate``: the calls, ``u_star`` and the steps."""
    fn = _driver.need(fn, call)
    if call == "converged":
        out = []
        for t in instance["triples"]:
            r = fn(np.array(t["u_new"]), np.array(t["u_old"]), t["eps"])
            if not isinstance(r, (bool, np.bool_)):
                raise TypeError(f"converged must return True or False, got a {type(r).__name__}")
            out.append(bool(r))
        return out
    u0 = np.array(instance["u0"], dtype=float)
    solve = _ScriptedSolve(instance["deltas"], u0.shape)
    u_star, steps = _driver.pair(fn(solve, u0.copy(), instance["eps"], instance["max_iterations"]), call,
                                 ("u_star", "steps"))
    return {"calls": solve.calls, "u_star": _driver.floats(u_star, "u_star"),
            "steps": _driver.floats(list(steps), "steps")}


TOL = {"rtol": 0.0, "atol": 1e-12}


def compare_flags(got, want, instance):
    """Compare the booleans of ``converged``."""
    if not isinstance(got, list) or len(got) != len(want):
        raise AnswerError("not one answer per test")
    for j, (g, w) in enumerate(zip(got, want, strict=True)):
        if g != w:
            t = instance["triples"][j]
            d = np.asarray(t["u_new"]) - np.asarray(t["u_old"])
            return (f"test {j}: converged returned {g}, expected {w}: max |u_new - u_old| = {np.max(np.abs(d)):g}, "
                    f"2-norm {np.linalg.norm(d):g}, eps = {t['eps']:g}.")
    return None


def _calls(value, n_max=None):
    if not isinstance(value, dict) or not isinstance(value.get("calls"), list):
        raise AnswerError("no record of the calls to solve")
    return value["calls"]


def compare_call_arguments(got, want, instance):
    """Compare what was passed to ``solve``, call by call (as far as both went)."""
    g, w = _calls(got), _calls(want)
    for q in range(min(len(g), len(w))):
        msg = mismatch(array(g[q], np.shape(w[q]), f"argument of call {q}"), w[q], **TOL,
                       what=f"the argument of solve at call {q} (iteration q = {q})")
        if msg:
            return msg + ("\nCall 0 gets u^0; call q gets the solution of call q - 1." if q else "")
    return None


def compare_call_count(got, want, instance):
    """Compare how many times ``solve`` was called."""
    g, w = _calls(got), _calls(want)
    if len(g) != len(w):
        return (f"solve was called {len(g)} times; the reference calls it {len(w)} times "
                f"(max_iterations = {instance['max_iterations']}, eps = {instance['eps']:g}).")
    return None


def compare_result(got, want, instance):
    """Compare ``u_star`` and the recorded steps."""
    if not isinstance(got, dict):
        raise AnswerError("no result")
    ref = np.asarray(want["u_star"])
    msg = mismatch(array(got.get("u_star"), ref.shape, "u_star"), ref, **TOL, what="u_star")
    if msg:
        return msg
    steps = array(got.get("steps"), None, "steps").ravel()
    if steps.shape != np.shape(want["steps"]):
        return f"steps has {steps.size} entries; expected {len(want['steps'])}: {want['steps']}."
    return mismatch(steps, want["steps"], **TOL, what="steps")


def compare_all(got, want, instance):
    """Calls, count and result at once."""
    return (compare_call_count(got, want, instance) or compare_call_arguments(got, want, instance)
            or compare_result(got, want, instance))


PUBLIC_CHECKS = (
    Check("(a) converged matches the reference on the public tests", 1.0, "converged", compare_flags,
          hint="Step 6 compares max_i,j |u_new[i, j] - u_old[i, j]| (the infinity norm) with eps."),
    Check("(b) iterate on the public instance that converges", 1.0, "iterate", compare_all, kinds=("converges",),
          hint="call solve(u^q), stop as soon as converged(u^{*,q}, u^q, eps), otherwise continue from u^{*,q}."),
    Check("(b) iterate on the public instance that runs out of iterations", 1.0, "iterate", compare_all,
          kinds=("max_iterations",), hint="solve is called at most max_iterations times."),
)
