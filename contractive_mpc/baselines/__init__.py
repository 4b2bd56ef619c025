"""Peers of the paper's algorithms for the comparisons of Sec. 5.3.

- :class:`IpoptNMPC` (``ipopt.py``): full nonlinear NMPC of problem (5) with the cost (12),
  solved by IPOPT through CasADi on the same RK4 map, cost, terminal weight and input bounds.
- :class:`CannonTubeNMPC` (``cannon.py``): robust tube NMPC after Cannon et al. (2011),
  reference [24] of the paper, with its simplifications written in the module docstring.

Both follow the :class:`~contractive_mpc.algorithms.result.Controller` protocol, so
:func:`~contractive_mpc.simulation.simulate` and :mod:`contractive_mpc.compare` run them like
the package's own algorithms. ``ipopt`` needs only CasADi (a dependency of the package);
its import is cheap because the NLP is built when a controller is constructed.
"""

from .cannon import CannonTubeNMPC, FeedbackLaw, maneuver_remainder_bound
from .ipopt import IpoptNMPC

#: The baselines by the name the comparison harness uses.
BASELINES = {"ipopt": IpoptNMPC, "cannon": CannonTubeNMPC}

__all__ = ["BASELINES", "CannonTubeNMPC", "FeedbackLaw", "IpoptNMPC", "maneuver_remainder_bound"]
