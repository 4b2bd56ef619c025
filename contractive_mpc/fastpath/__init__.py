"""The fast path of a pass: compiled functions for its data, a structured solve of its cone program.

* :mod:`.compiled`: a CasADi function compiled like the rollout Jacobians (docs/design.md, decision 13)
  and called in place through a ``FunctionBuffer``;
* :mod:`.passdata`: the data of one pass around a linearization (the condensed QP over the input
  moves, the tube of (20), ``J0`` and ``J0^Delta``) from one compiled call;
* :mod:`.conefunction`: the cone program's functions, derivatives and KKT residuals in one compiled call;
* :mod:`.conesolve`: the cone program of (15) and (21) on the condensed inputs, by a sequential QP
  certified by its KKT conditions;
* :mod:`.tubefunction`: the reported tube of decision 9 (the prediction under the applied sequence and the
  tube (20) along it) from one compiled call;
* :mod:`.fastpass`: one pass: the data, the box QP (its free minimizer, else DAQP), the cone checks, the cone solve.

``contractive_mpc.algorithms.fast`` puts it behind ``ConvexController.solve_pass`` (decision 17).
"""
