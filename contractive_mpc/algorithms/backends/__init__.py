"""Solver plumbing shared by the four problem classes: how a convex problem reaches its solver.

The problem classes in :mod:`contractive_mpc.algorithms` hold the math (Variables,
Parameters, constraints by equation number). This subpackage turns one such problem into a
*backend* with ``solve() -> SolveOutcome`` and ``reset()``:

* :mod:`.compiled` compiles a DPP problem once and re-forms its data from cvxpy's own
  parameter tensors; :mod:`.inplace` drives CLARABEL, DAQP and PIQP in place with it;
  :mod:`.direct` joins the two (``backend="direct"``);
* :mod:`.cvxpy_solve` calls ``Problem.solve`` for any other installed solver
  (``backend="cvxpy"``);
* :mod:`.screening` solves the problem without its cone constraints as a QP first and the
  whole problem only when a cone is violated (exact; see its docstring);
* :mod:`.solvers` decides which solvers can take a problem, by capability.
"""

from __future__ import annotations

from collections.abc import Sequence

import cvxpy as cp

from ...errors import InvalidInputError, SolverNotSupportedError
from .compiled import CompilationError, CompiledProblem
from .cvxpy_solve import CvxpySolve
from .direct import DirectSolve
from .inplace import IN_PLACE_SOLVERS
from .outcome import SolveOutcome
from .screening import SCREEN_RTOL, ConeCheck, Screened, generic_check
from .solvers import capable_solvers, check_installed, refusal, solver_name, trial_solve

#: How a solve reaches its solver: "direct" updates a compiled problem in place (CLARABEL,
#: DAQP, PIQP), "cvxpy" calls ``Problem.solve`` (any installed solver); "auto" is "direct"
#: where the solver has an in-place adapter.
BACKENDS = ("auto", "direct", "cvxpy")

__all__ = [
    "BACKENDS", "IN_PLACE_SOLVERS", "SCREEN_RTOL", "CompilationError", "CompiledProblem", "ConeCheck", "CvxpySolve",
    "DirectSolve", "Screened", "SolveOutcome", "capable_solvers", "generic_check", "make_backend", "solver_name",
]


def _one(problem: cp.Problem, argument: str, solver: str, options: dict, backend: str, path: str, *, cones: bool,
         kind: str):
    """A backend for one problem and one solver, compiled now (so a refusal comes before any work)."""
    check_installed(argument, solver, cones=cones)
    direct = backend == "direct" or (backend == "auto" and solver in IN_PLACE_SOLVERS)
    if backend == "direct" and solver not in IN_PLACE_SOLVERS:
        raise SolverNotSupportedError(
            f"backend: 'direct' drives {', '.join(IN_PLACE_SOLVERS)} in place, got {argument} {solver!r}; "
            "use backend='cvxpy' or 'auto'")
    try:
        if direct:
            return DirectSolve(problem, solver, options, path)
        problem.get_problem_data(solver, enforce_dpp=True)  # capability, by cvxpy's own reductions
    except cp.SolverError as exc:
        raise refusal(argument, solver, kind, cones, str(exc)) from exc
    trial_solve(argument, solver, options, cones=cones)
    return CvxpySolve(problem, solver, options, path)


def make_backend(problem: cp.Problem, cone_checks: Sequence[ConeCheck], *, solver: str, qp_solver: str | None,
                 solver_options: dict, qp_solver_options: dict, backend: str):
    """Build the backend of a controller's problem.

    Parameters
    ----------
    problem : cvxpy.Problem
        The whole problem (DPP).
    cone_checks : sequence of ConeCheck
        Its cone constraint groups with their numeric checks; empty for a QP.
    solver : str
        Solver of the whole problem (cvxpy name, upper case).
    qp_solver : str or None
        Solver of the QP-first screening; None solves the whole problem every time.
    solver_options, qp_solver_options : dict
        Settings of each solver.
    backend : {"auto", "direct", "cvxpy"}
        ``"direct"``: in place (refused for a solver without an adapter); ``"cvxpy"``: through
        ``Problem.solve``; ``"auto"``: in place when the solver has an adapter, else ``"cvxpy"``.

    Returns
    -------
    DirectSolve, CvxpySolve or Screened

    Raises
    ------
    SolverNotSupportedError
        When a solver is not installed or cannot take its problem (the message names those that can).
    InvalidInputError
        When an option is unknown to its solver or has the wrong type.
    """
    if backend not in BACKENDS:
        raise InvalidInputError(f"backend: expected one of {BACKENDS}, got {backend!r}")
    cones = bool(cone_checks)
    if not cones:
        return _one(problem, "solver", solver, solver_options, backend, "qp", cones=False, kind="problem (a QP)")
    full = _one(problem, "solver", solver, solver_options, backend, "socp", cones=True,
                kind="problem (a second-order cone program)")
    if qp_solver is None:
        return full
    left_out = {id(c) for check in cone_checks for c in check.constraints}
    qp_problem = cp.Problem(problem.objective, [c for c in problem.constraints if id(c) not in left_out])
    qp = _one(qp_problem, "qp_solver", qp_solver, qp_solver_options, backend, "qp", cones=False,
              kind="problem without its cone constraints (a QP)")
    return Screened(qp, full, cone_checks)

