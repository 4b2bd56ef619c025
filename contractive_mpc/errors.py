"""Typed errors of the package.

Every error raised on bad input is a :class:`InvalidInputError`, which is also a
``ValueError``, so ``except ValueError`` keeps working for callers who do not know the
package.
"""


class ContractiveMPCError(Exception):
    """Base class of every error raised by ``contractive_mpc``."""


class InvalidInputError(ContractiveMPCError, ValueError):
    """An argument has the wrong shape, type, sign or contains NaN/inf."""


class IllPosedTerminalWeightError(ContractiveMPCError, ValueError):
    """The Lyapunov equation (13) has no symmetric positive definite solution."""


class SolverNotSupportedError(ContractiveMPCError, ValueError):
    """The requested solver cannot take the problem class (for example OSQP and an SOCP)."""


class NonFinitePredictionError(ContractiveMPCError, FloatingPointError):
    """The nonlinear prediction over the horizon is not finite (the model diverges)."""


class ProblemCompiledError(ContractiveMPCError, RuntimeError):
    """The controller's problem is compiled (it has been solved): its constraints and solver are fixed."""


class ConstraintError(InvalidInputError):
    """A constraint added with ``add_constraint`` is not a valid (DCP, DPP) cvxpy constraint."""
