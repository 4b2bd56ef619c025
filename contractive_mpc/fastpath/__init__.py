"""The fast path of a pass: one compiled function for its data, a structured solve of its cone program.

* :mod:`.passdata`: the data of one pass (rollout, Jacobians, the condensed QP over the input
  moves, the tube of (20), ``J0`` and ``J0^Delta``) from one compiled CasADi function;
* :mod:`.conesolve`: the cone program of (15) and (21) on the condensed inputs, by a
  sequential QP that uses its structure, certified by its KKT conditions.
"""
