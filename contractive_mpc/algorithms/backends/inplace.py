"""The solvers this package drives in place, by cvxpy name: a registry nothing imports back.

One file per solver (cvxpy's ``qp_solvers`` layout), each on the interface of :mod:`.adapter`:

* :mod:`.clarabel_solver` -- ``CLARABEL`` (interior point, cones);
* :mod:`.condensing` -- ``DAQP`` on the QP condensed to its free variables (the whole QP,
  :mod:`.daqp_solver`, when it cannot be condensed or with ``solver_options={"condense": False}``);
* :mod:`.piqp_solver` -- ``PIQP`` (proximal interior point, sparse).

Any other installed cvxpy solver runs through ``Problem.solve``
(:mod:`~contractive_mpc.algorithms.backends.cvxpy_solve`).
"""

from __future__ import annotations

from .adapter import InPlaceSolver, RawSolution
from .clarabel_solver import ClarabelInPlace
from .condensing import DaqpCondensed
from .daqp_solver import DAQP_RETRY_COLD, DaqpInPlace
from .piqp_solver import PiqpInPlace

#: The solvers this package drives in place, by cvxpy name.
IN_PLACE_SOLVERS: dict[str, type[InPlaceSolver]] = {
    "CLARABEL": ClarabelInPlace,
    "DAQP": DaqpCondensed,
    "PIQP": PiqpInPlace,
}

__all__ = ["DAQP_RETRY_COLD", "IN_PLACE_SOLVERS", "ClarabelInPlace", "DaqpCondensed", "DaqpInPlace", "InPlaceSolver",
           "PiqpInPlace", "RawSolution"]
