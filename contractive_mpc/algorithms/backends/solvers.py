"""Which solvers can take a problem: by capability, as cvxpy's own reductions decide.

There is no whitelist. A solver name is accepted when it is installed and cvxpy can compile
the problem for it (``Problem.get_problem_data``): a QP solver takes a problem whose
constraints are linear and whose objective is quadratic, a conic solver one whose cones it
supports. A refusal names the reason and the installed solvers that can take the problem.
Options are checked when the controller is built: by the in-place adapters against the
solver's own settings, otherwise by a trial solve of a tiny problem of the same kind.
"""

from __future__ import annotations

import warnings

import cvxpy as cp
from cvxpy.reductions.solvers import defines

from ...errors import InvalidInputError, SolverNotSupportedError


def solver_name(argument: str, value) -> str:
    """Return a solver name in cvxpy's spelling (upper case), after checking its type.

    Parameters
    ----------
    argument : str
        The argument's name, for the error message (``solver``, ``qp_solver``, ...).
    value : str
        The name as given.

    Returns
    -------
    str
    """
    if not isinstance(value, str) or not value.strip():
        raise InvalidInputError(f"{argument}: expected a solver name (str) such as 'CLARABEL', got {value!r}")
    return value.strip().upper()


def is_linear_constraint(con: cp.Constraint) -> bool:
    """A constraint that compiles to linear rows (equalities, inequalities, abs/max of affine, ...).

    Parameters
    ----------
    con : cvxpy.Constraint
        The constraint.

    Returns
    -------
    bool
    """
    if isinstance(con, (cp.constraints.Zero, cp.constraints.Equality)):
        return con.is_dcp() and con.expr.is_affine()
    if isinstance(con, (cp.constraints.Inequality, cp.constraints.NonNeg, cp.constraints.NonPos)):
        return con.expr.is_pwl()
    return False


def capable_solvers(cones: bool) -> list[str]:
    """Installed solvers that can take a problem with a quadratic objective and, if ``cones``, SOCs.

    Parameters
    ----------
    cones : bool
        Whether the problem has second-order cones.

    Returns
    -------
    list of str
    """
    out = []
    for name in cp.installed_solvers():
        conic = defines.SOLVER_MAP_CONIC.get(name)
        soc = conic is not None and cp.constraints.SOC in conic.SUPPORTED_CONSTRAINTS and not conic.MIP_CAPABLE
        if soc or (not cones and name in defines.SOLVER_MAP_QP):
            out.append(name)
    return out


def check_installed(argument: str, name: str, *, cones: bool) -> None:
    """Refuse a solver that is not installed, naming those that are and can take the problem.

    Parameters
    ----------
    argument : str
        The argument's name, for the error message (``solver``, ``qp_solver``, ...).
    name : str
        The solver (cvxpy name).
    cones : bool
        Whether the problem has second-order cones.
    """
    if name not in cp.installed_solvers():
        raise SolverNotSupportedError(
            f"{argument}: {name} is not installed; installed solvers that can take this problem: "
            f"{', '.join(capable_solvers(cones))}")


def refusal(argument: str, name: str, problem_kind: str, cones: bool, reason: str) -> SolverNotSupportedError:
    """The error for a solver cvxpy cannot compile the problem for.

    Parameters
    ----------
    argument : str
        The argument's name, for the error message (``solver``, ``qp_solver``, ...).
    name : str
        The solver (cvxpy name).
    problem_kind : str
        What the problem is, for the message (``"problem (a QP)"``, ...).
    cones : bool
        Whether the problem has second-order cones.
    reason : str
        cvxpy's message (its first line is kept).

    Returns
    -------
    SolverNotSupportedError
    """
    return SolverNotSupportedError(
        f"{argument}: {name} cannot take the {problem_kind} ({reason.splitlines()[0]}); installed solvers that "
        f"can: {', '.join(capable_solvers(cones))}")


def trial_solve(argument: str, name: str, options: dict, *, cones: bool) -> None:
    """Solve a tiny problem of the same kind with the options, so a bad option fails now.

    Parameters
    ----------
    argument : str
        The argument's name, for the error message (``solver``, ``qp_solver``, ...).
    name : str
        The solver (cvxpy name).
    options : dict
        The settings to try.
    cones : bool
        Whether the problem has second-order cones.
    """
    x = cp.Variable(2)
    constraints = [x >= -1, x[0] + x[1] == 0.5]
    if cones:
        constraints.append(cp.norm(x) <= 2)
    try:
        with warnings.catch_warnings():  # an inaccurate trial solve is fine: only refusals matter here
            warnings.simplefilter("ignore")
            cp.Problem(cp.Minimize(cp.sum_squares(x - 1)), constraints).solve(solver=name, **options)
    except (TypeError, ValueError, KeyError, cp.SolverError) as exc:
        raise InvalidInputError(f"solver_options: {name} refused {options!r}: {exc}") from exc


def check_options(argument: str, options) -> dict:
    """``options`` as a dict of setting names (str) to values.

    Parameters
    ----------
    argument : str
        The argument's name, for the error message (``solver``, ``qp_solver``, ...).
    options : dict or None
        The settings as given (None: none).

    Returns
    -------
    dict
    """
    if options is None:
        return {}
    if not isinstance(options, dict) or not all(isinstance(k, str) for k in options):
        raise InvalidInputError(f"{argument}: expected a dict of solver settings by name, got {options!r}")
    return dict(options)
