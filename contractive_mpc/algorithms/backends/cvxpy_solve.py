"""The plain cvxpy path: ``Problem.solve`` at every solve, for any installed solver."""

from __future__ import annotations

import time
import warnings

import cvxpy as cp

from .outcome import SolveOutcome


class CvxpySolve:
    """Solve a problem with ``Problem.solve`` (cvxpy compiles a DPP problem once per solver).

    Parameters
    ----------
    problem : cvxpy.Problem
        The problem (DPP).
    solver : str
        Any installed cvxpy solver that can take the problem.
    options : dict
        Keyword arguments of ``Problem.solve`` (solver settings).
    path : str
        The :attr:`SolveOutcome.path` this problem stands for (``"qp"`` or ``"socp"``).
    """

    def __init__(self, problem: cp.Problem, solver: str, options: dict, path: str):
        self.problem, self.solver, self.options, self.path = problem, solver, dict(options), path

    def reset(self) -> None:
        """Nothing is kept between solves (cvxpy warm starts are off)."""

    def solve(self) -> SolveOutcome:
        """``Problem.solve`` once; a solver's exception is a failed solve, not an error.

        Returns
        -------
        SolveOutcome
        """
        start = time.perf_counter()
        try:
            with warnings.catch_warnings():
                # "Solution may be inaccurate": the status says it, and the controller decides.
                warnings.simplefilter("ignore", UserWarning)
                self.problem.solve(solver=self.solver, enforce_dpp=True, warm_start=False, **self.options)
        except (KeyboardInterrupt, SystemExit):
            raise
        except Exception as exc:  # cvxpy.SolverError and whatever a solver raises: a failed solve
            for var in self.problem.variables():
                var.save_value(None)
            return SolveOutcome(f"solver_error: {type(exc).__name__}: {exc}".splitlines()[0][:200], float("nan"),
                                self.path, time.perf_counter() - start, solver=self.solver)
        stats = self.problem.solver_stats
        value = self.problem.value
        return SolveOutcome(str(self.problem.status), float("nan") if value is None else float(value), self.path,
                            time.perf_counter() - start, int(getattr(stats, "num_iters", 0) or 0), self.solver)
