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
