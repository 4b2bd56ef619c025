"""The public extension point of the problem classes: constraints of your own, by label.

A controller's problem is written in the deviations ``dx = x - x^r`` and ``du = u - u^r``
from the linearization trajectory ``(x^r, u^r)`` (docs/design.md, decision 1), which moves at
every instant. A constraint on the *state* must therefore be written on ``x^r + dx``, not on
``dx``. :class:`Prediction` hands you both, as cvxpy expressions::

    ctrl.add_constraint("roll", lambda p: cp.abs(p.x[1:, 6]) <= 0.1)            # hard, stages 1..N
    ctrl.add_constraint("roll", lambda p: cp.abs(p.x[1:, 6]) <= 0.1, soft=100)  # softened

``p.x`` is affine in the decision (a Parameter plus a Variable), so such a constraint keeps
the problem DPP (cvxpy compiles it once) and, being linear, keeps the QP-first screening
exact. A constraint that needs a cone (``cp.norm(...) <= ...``) joins (15) and (21) among the
cone constraints the screening checks.

Soft constraints (``soft=w``): ``g(x, u) <= h`` becomes ``g <= h + s``, ``s >= 0``, and
``w * sum(s)`` joins the objective. This is an exact penalty: when the hard constraint is
feasible and ``w`` exceeds its multiplier, the softened problem has the same solution; when it
is not (a roll already beyond the bound at the measured state), the slack absorbs the
violation instead of the solve failing.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass

import cvxpy as cp

from ..errors import ConstraintError, InvalidInputError


@dataclass(frozen=True)
class Prediction:
    """The predicted trajectory of one instant, as cvxpy expressions (time-major).

    Attributes
    ----------
    x : cvxpy.Expression, shape (N + 1, nx)
        Predicted states ``x_{k+i|k} = x^r_i + dx_i``; ``x[0]`` is the measured state.
    u : cvxpy.Expression, shape (N, nu)
        Predicted inputs ``u_{k+i|k} = u^r_i + du_i``.
    dx, du : cvxpy.Variable
        The decision: deviations from the linearization trajectory, (10).
    x_lin, u_lin : cvxpy.Parameter
        The linearization trajectory ``x^r``, ``u^r`` (the nonlinear prediction under the warm
        start (16), or under the previous pass in Algorithm 2).
    x_ref, u_ref : cvxpy.Parameter
        The maneuver's reference over the horizon.
    J : cvxpy.Expression
        The cost (12).
    horizon : int
        N.
    """

    x: cp.Expression
    u: cp.Expression
    dx: cp.Variable
    du: cp.Variable
    x_lin: cp.Parameter
    u_lin: cp.Parameter
    x_ref: cp.Parameter
    u_ref: cp.Parameter
    J: cp.Expression
    horizon: int


class ConstraintGroups(Mapping):
    """The constraints of a problem grouped by label (the paper's equation numbers), read-only.

    ``ctrl.constraints["(15)"]`` is a tuple of cvxpy constraints; print one to see it, read its
    ``dual_value`` after a solve. To add a group use ``ctrl.add_constraint(label, rule)``:
    changing this mapping would not change the compiled problem, so it refuses.

    Parameters
    ----------
    groups : dict of str to tuple of cvxpy.Constraint
        The groups by label (copied).
    """

    def __init__(self, groups: dict[str, tuple]):
        self._groups = dict(groups)

    def __getitem__(self, label: str) -> tuple:
        try:
            return self._groups[label]
        except KeyError:
            raise KeyError(f"label: expected one of {list(self._groups)}, got {label!r}") from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._groups)

    def __len__(self) -> int:
        return len(self._groups)

    def __setitem__(self, label, value):
        raise TypeError("constraints is read-only: add a group with ctrl.add_constraint(label, rule) "
                        "(see contractive_mpc.algorithms.extension)")

    __delitem__ = __setitem__

    def __repr__(self) -> str:
        return f"ConstraintGroups({', '.join(f'{k!r}: {len(v)}' for k, v in self._groups.items())})"


def build_group(label: str, rule: Callable[[Prediction], object], prediction: Prediction, soft) -> tuple:
    """Call a user's rule and return ``(constraints, penalty)`` for the group ``label``.

    Parameters
    ----------
    label : str
        The group's name.
    rule : callable
        ``rule(prediction)`` returning a cvxpy constraint or a list of them.
    prediction : Prediction
        The predicted trajectory the rule is stated on.
    soft : float or None
        Penalty weight of the slack (``None``: a hard constraint).

    Returns
    -------
    tuple of (tuple of cvxpy.Constraint, cvxpy.Expression or None)

    Raises
    ------
    ConstraintError
        When the rule does not return DCP cvxpy constraints, or ``soft`` is given for an equality.
    """
    if not callable(rule):
        raise ConstraintError(f"rule: expected a callable prediction -> constraint(s) for {label!r}, "
                              f"got {type(rule).__name__}")
    made = rule(prediction)
    group = list(made) if isinstance(made, (list, tuple)) else [made]
    if not group or not all(isinstance(c, cp.Constraint) for c in group):
        raise ConstraintError(f"rule of {label!r}: expected a cvxpy constraint or a list of them "
                              f"(e.g. cp.abs(p.x[1:, 6]) <= 0.1), got {made!r}")
    for con in group:
        if not con.is_dcp():
            raise ConstraintError(f"{label!r}: {con} is not DCP (a convex expression <= a concave one, "
                                  "or an affine equality), so no convex solver can take it")
        for param in con.parameters():
            if param.value is None:
                raise ConstraintError(f"{label!r}: Parameter {param.name()!r} has no value; set it before adding")
    if soft is None:
        return tuple(group), None
    weight = soft
    if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not weight > 0 or weight == float("inf"):
        raise InvalidInputError(f"soft: expected a positive penalty weight (float), got {soft!r}")
    softened, penalty = [], 0
    for con in group:
        if not isinstance(con, cp.constraints.Inequality):
            raise ConstraintError(f"soft: only inequalities (<=, >=) can be softened; {label!r} has {con}")
        lhs, rhs = con.args
        slack = cp.Variable(con.shape, nonneg=True, name=f"slack_{label}")
        softened.append(lhs <= rhs + slack)
        penalty = penalty + float(weight) * cp.sum(slack)
    return tuple(softened), penalty
