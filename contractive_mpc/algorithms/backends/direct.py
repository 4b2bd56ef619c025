"""The direct path: a compiled problem and a solver driven in place."""

from __future__ import annotations

import cvxpy as cp

from .compiled import CompiledProblem
from .inplace import IN_PLACE_SOLVERS
from .outcome import SolveOutcome


class DirectSolve:
    """Solve a DPP problem by updating a solver's data in place (:mod:`.compiled`, :mod:`.inplace`).

    Parameters
    ----------
    problem : cvxpy.Problem
        The problem (DPP).
    solver : str
        A key of :data:`~contractive_mpc.algorithms.backends.inplace.IN_PLACE_SOLVERS`.
    options : dict
        The solver's settings by name, over the adapter's defaults.
    path : str
        The :attr:`SolveOutcome.path` this problem stands for (``"qp"`` or ``"socp"``).

    Attributes
    ----------
    compiled : CompiledProblem
    adapter : InPlaceSolver
    last : RawSolution or None
        The solver's answer at the last solve.
    """

    def __init__(self, problem: cp.Problem, solver: str, options: dict, path: str):
        self.problem, self.solver, self.path = problem, solver, path
        adapter_class = IN_PLACE_SOLVERS[solver]
        adapter_class.check_options({**adapter_class.defaults, **options})  # before the compilation
        self.compiled = CompiledProblem(problem, solver)
        self.adapter = adapter_class(self.compiled, options)
        self.last = None

    def reset(self) -> None:
        """Rebuild the solver at the next solve, so that no state carries over."""
        self.adapter.reset()

    def solve(self) -> SolveOutcome:
        """Solve in place, write the Variables and dual values; a solver's exception is a failed solve.

        Returns
        -------
        SolveOutcome
        """
        try:
            raw = self.adapter.solve()
        except (KeyboardInterrupt, SystemExit):
            raise
        except BaseException as exc:  # a Rust panic arrives as a BaseException
            self.compiled.clear()
            self.adapter.reset()
            return SolveOutcome(f"solver_error: {type(exc).__name__}: {exc}".splitlines()[0][:200], float("nan"),
                                self.path, solver=self.solver)
        self.last = raw
        if raw.x is None:
            self.compiled.clear()
        else:
            self.compiled.write(raw.x, raw.z)
        return SolveOutcome(raw.status, raw.value, self.path, raw.solver_time, raw.iterations, self.solver)
