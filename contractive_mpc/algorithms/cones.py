"""One declaration per cone bound: :class:`ConeBound`, ``|r| <= sqrt(bound)``.

(15) and (21) are each such a cone (``J = |r|^2`` bounded by ``J0``, ``J^Delta = |v|^2`` by
``J0^Delta``), declared once in a problem class with :meth:`ConvexController.cone
<contractive_mpc.algorithms.base.ConvexController.cone>` together with the numpy twin of its
residual. Everything else about the bound is derived here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from .backends import SCREEN_RTOL, ConeCheck


@dataclass(frozen=True)
class ConeBound:
    """One constraint ``|r| <= sqrt(bound)``, declared once (:meth:`ConvexController.cone`).

    (15) and (21) are each such a cone: ``J = |r|^2`` bounded by ``J0``, ``J^Delta = |v|^2`` by
    ``J0^Delta``. From this one declaration the package derives the constraint itself, the
    QP-first screening's test (:meth:`holds`), the relative margin of the active set
    (:meth:`margin`) and the multiplier of the paper's form ``J <= bound`` (:meth:`paper_dual`).

    Attributes
    ----------
    label : str
        The group's label, e.g. ``"(15)"``.
    residual : cvxpy.Expression
        ``r``, a vector whose squared norm is the bounded quantity.
    root : cvxpy.Parameter
        ``sqrt(bound)``, set at every pass.
    value : callable () -> numpy.ndarray
        The numpy twin of ``residual``: its value at the Variables' current values (tested
        equal to ``residual.value``; cvxpy's own evaluation costs about 0.16 ms).
    constraint : cvxpy.Constraint
        ``cp.norm(residual) <= root``.
    """

    label: str
    residual: cp.Expression
    root: cp.Parameter
    value: Callable[[], np.ndarray]
    constraint: cp.Constraint

    def norm(self) -> float:
        """``|r|`` at the Variables' current values, in numpy."""
        return float(np.linalg.norm(self.value()))

    def holds(self) -> bool:
        """Whether ``|r| <= sqrt(bound)`` holds at the current values, to :data:`SCREEN_RTOL` relative."""
        return self.norm() <= float(self.root.value) * (1.0 + SCREEN_RTOL)

    def margin(self) -> float:
        """Relative margin ``1 - |r| / sqrt(bound)``."""
        return 1.0 - self.norm() / max(float(self.root.value), 1e-300)

    def paper_dual(self, mu: float) -> float:
        """The multiplier of ``|r|^2 <= bound`` from the multiplier ``mu`` of the cone: ``mu / (2 sqrt(bound))``.

        The two Lagrangians have the same stationary point.

        Parameters
        ----------
        mu : float
            The cone's multiplier, as the solver reports it.

        Returns
        -------
        float
        """
        return float(mu) / (2.0 * max(float(self.root.value), 1e-12))

    def check(self) -> ConeCheck:
        """The screening's test of this group (:mod:`.backends.screening`)."""
        return ConeCheck(self.label, (self.constraint,), self.holds)
