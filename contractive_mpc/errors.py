"""Typed errors and warnings of the package.

Every error raised on bad input is a :class:`InvalidInputError`, which is also a
``ValueError``, so ``except ValueError`` keeps working for callers who do not know the
package. Its message starts with the argument's name and says what was expected
(:mod:`contractive_mpc.validation` states the rule).
"""


class ContractiveMPCError(Exception):
    """Base class of every error raised by ``contractive_mpc``."""


class InvalidInputError(ContractiveMPCError, ValueError):
    """An argument has the wrong type, shape, sign or range, or contains NaN/inf."""


class ProblemTooLargeError(InvalidInputError, MemoryError):
    """The problem an argument asks for (a horizon, a grid) would not fit in memory.

    Raised before the allocation, with the estimate and the limit in the message.
    """


class InvalidTypeError(InvalidInputError, TypeError):
    """An argument has the wrong type (a string where a model is expected, ...); also a ``TypeError``."""


class IllPosedTerminalWeightError(ContractiveMPCError, ValueError):
    """The Lyapunov equation (13) has no symmetric positive definite solution."""


class SolverNotSupportedError(InvalidInputError):
    """The requested solver cannot take the problem class (for example OSQP and an SOCP)."""


class NonFinitePredictionError(ContractiveMPCError, FloatingPointError):
    """The nonlinear prediction over the horizon is not finite (the model diverges)."""


class ProblemCompiledError(ContractiveMPCError, RuntimeError):
    """The controller's problem is compiled (it has been solved): its constraints and solver are fixed."""


class ConstraintError(InvalidInputError):
    """A constraint added with ``add_constraint`` is not a valid (DCP, DPP) cvxpy constraint."""


class SchedulerUnreachableError(ContractiveMPCError, ConnectionError):
    """No Dask scheduler answered at the given address within the timeout."""


class ComparisonInterrupted(KeyboardInterrupt):  # noqa: N818 - it is a KeyboardInterrupt, named as one
    """A comparison or sweep was stopped (Ctrl-C); every finished case is kept.

    A ``KeyboardInterrupt``, so code that does not know it still stops. Raised by
    :func:`contractive_mpc.compare.compare` and
    :func:`~contractive_mpc.compare.robustness_sweep` after the finished cases have been
    written (when they have a results folder) and the workers have been stopped.

    Parameters
    ----------
    message : str
        What was stopped and what was kept.
    comparison, finished, total, out
        The attributes below.

    Attributes
    ----------
    comparison : contractive_mpc.compare.Comparison
        The finished cases.
    finished, total : int
        Cases finished (this run and the resumed ones) and cases of the grid.
    out : pathlib.Path or None
        The results folder (``None`` when the run kept its results in memory only).
    """

    def __init__(self, message: str, *, comparison=None, finished: int = 0, total: int = 0, out=None):
        super().__init__(message)
        self.comparison = comparison
        self.finished = finished
        self.total = total
        self.out = out


class LostFlightWarning(RuntimeWarning):
    """A closed-loop run was lost: it left the tube of
    :data:`contractive_mpc.simulation.LOST_POSITION_ERROR` around its reference, or blew up."""
