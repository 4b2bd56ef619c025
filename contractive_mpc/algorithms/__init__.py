"""The four algorithms of the paper, one module each, sharing one linearization module.

The math a student reads is in :mod:`.plain` (14), :mod:`.contractive` (15)-(17),
:mod:`.tube` (19)-(22) and :mod:`.iterated` (Algorithm 2); the machinery they share, and the
hooks a problem class implements, in :mod:`.base`; the extension point for constraints of
your own in :mod:`.extension`; the solver plumbing in :mod:`.backends`.
"""

from .base import ConeBound, ConvexController, PassBounds, PassOutcome
from .contractive import ContractiveNMPC
from .extension import ConstraintGroups, Prediction
from .iterated import ITERATION_BOUNDS, IteratedRobustNMPC, iterate
from .plain import WARM_STARTS, PlainNMPC
from .result import Controller, SolveResult
from .tube import TubeRobustNMPC, outer_tube, outer_tube_recursion

ALGORITHMS = {
    "plain": PlainNMPC,
    "contractive": ContractiveNMPC,
    "tube": TubeRobustNMPC,
    "iterated": IteratedRobustNMPC,
}

__all__ = [
    "ALGORITHMS", "ITERATION_BOUNDS", "WARM_STARTS", "ConeBound", "ConstraintGroups", "ContractiveNMPC", "Controller",
    "ConvexController", "IteratedRobustNMPC", "PassBounds", "PassOutcome", "PlainNMPC", "Prediction", "SolveResult",
    "TubeRobustNMPC", "iterate", "outer_tube", "outer_tube_recursion",
]
