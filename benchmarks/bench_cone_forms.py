"""The cone program of Algorithm 2 in other forms: can Clarabel solve it much faster (issue 12)?

Run from the repository root::

    .venv/bin/python benchmarks/bench_cone_forms.py            # both maneuvers, 350 steps each, about 2 min
    .venv/bin/python benchmarks/bench_cone_forms.py --quick    # 80 steps of each

The iterated controller (Algorithm 2 around problem (22), N = 3, the package's defaults: QP-first
screening, Clarabel on the cone program) flies Sec. 5.1 (``climb_forward_land(0)``) and Sec. 5.2
(``spiral_descent(0)``). Every time a pass reaches Clarabel (a cone is violated at the QP point), the same
Parameters are handed, right after the package's own solve, to Clarabel in four forms, interleaved:

``as compiled``
    the package's problem as cvxpy compiles it (``backends.clarabel_solver.ClarabelInPlace``, its settings:
    ``iterative_refinement_max_iter = 1``);
``refinement 10``
    the same data with Clarabel's own default, 10 refinement steps (``bench_clarabel.py`` for the range);
``condensed``
    the equality rows (initial state, LTV model (9), cvxpy's auxiliary definitions) eliminated:
    ``x = x_p + N y`` with ``N`` an orthonormal basis of their null space, and Clarabel on the reduced
    problem in ``y`` (dense). Only Clarabel's solve is timed, not the elimination: the bound in favour
    of this form;
``without (15)``
    the problem compiled without the group (15) (the cone that holds at the QP point on every
    recorded solve of the paper's reading): when the optimum of this smaller problem satisfies (15), it
    is the optimum of the whole one, by the argument of the QP-first screening
    (``backends/screening.py``); the objective values are compared.

Printed per maneuver and form: solves, the median CPU time of Clarabel's ``solve()``
(``time.process_time``, BLAS pinned to one thread), the ratio to the package's form, Clarabel's iterations,
how many did not end "Solved", and the largest relative difference of the optimal value from the
package's. The script asserts nothing.
"""

from __future__ import annotations

import argparse
import collections
import time

import cvxpy as cp
import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from _machine import package_revision, print_machine_section  # benchmarks/ is sys.path[0] when run as a script
from _report import table
from bench_clarabel import copy_settings

FORMS = ("as compiled", "refinement 10", "condensed", "without (15)")


def clarabel_solver(P, q, A, b, cones, settings):
    """A fresh ``clarabel.DefaultSolver`` (P upper triangle, CSC)."""
    import clarabel

    return clarabel.DefaultSolver(sp.csc_matrix(sp.triu(P)), q, sp.csc_matrix(A), b, cones, settings)


def timed(solver):
    """Solve, and return the solution with the CPU seconds of ``solve()``."""
    start = time.process_time()
    sol = solver.solve()
    return sol, time.process_time() - start


def condensed_solver(adapter, data, settings):
    """Clarabel on the problem with its zero-cone rows eliminated (module docstring)."""
    import clarabel

    P_values, q, A_values, b, _ = data
    P, A = adapter.matrices(P_values, A_values)
    P = P.toarray()
    P = P + np.triu(P, 1).T  # the full symmetric matrix from the upper triangle
    A = A.toarray()
    zero = adapter.compiled.dims.zero
    x_p = np.linalg.lstsq(A[:zero], b[:zero], rcond=None)[0]
    basis = sla.null_space(A[:zero])
    cones = [c for c in adapter.cones if not isinstance(c, clarabel.ZeroConeT)]
    P_r, q_r = basis.T @ P @ basis, basis.T @ (P @ x_p + q)
    A_r, b_r = A[zero:] @ basis, b[zero:] - A[zero:] @ x_p
    offset = 0.5 * x_p @ P @ x_p + q @ x_p
    return clarabel_solver(sp.csc_matrix(P_r), q_r, sp.csc_matrix(A_r), b_r, cones, settings), offset


def fly(scenario, n_steps):
    """Fly the controller; at each solve that reaches Clarabel, solve the four forms. Returns the records."""
    from contractive_mpc import DiscreteModel, IteratedRobustNMPC, Quadcopter
    from contractive_mpc.algorithms.backends import CompiledProblem
    from contractive_mpc.algorithms.backends.clarabel_solver import ClarabelInPlace
    from contractive_mpc.simulation import simulate

    ctrl = IteratedRobustNMPC(DiscreteModel(Quadcopter()), scenario.Q, scenario.R, horizon=3,
                              wind_bound=scenario.wind_bound)
    full = ctrl._backend_impl.full  # backends.direct.DirectSolve of the cone program
    adapter = full.adapter
    without = [c for c in ctrl._problem.constraints if all(c is not d for d in ctrl.constraints["(15)"])]
    small = ClarabelInPlace(CompiledProblem(cp.Problem(ctrl._problem.objective, without), "CLARABEL"),
                            ctrl.solver_options)
    refine10 = copy_settings(adapter.settings, iterative_refinement_max_iter=10)
    records = collections.defaultdict(lambda: {"cpu": [], "iters": [], "status": [], "value": []})
    original = full.solve

    def solve_all_forms():
        data = adapter.clarabel_data()
        out = original()  # the package's own solve (writes the Variables)
        P, A = adapter.matrices(data[0], data[2])
        offset = data[4]
        candidates = {
            "as compiled": (clarabel_solver(P, data[1], A, data[3], adapter.cones, adapter.settings), offset),
            "refinement 10": (clarabel_solver(P, data[1], A, data[3], adapter.cones, refine10), offset),
            "condensed": condensed_solver(adapter, data, adapter.settings),
        }
        s_data = small.clarabel_data()
        s_P, s_A = small.matrices(s_data[0], s_data[2])
        candidates["without (15)"] = (clarabel_solver(s_P, s_data[1], s_A, s_data[3], small.cones, small.settings),
                                      s_data[4])
        for form in FORMS:
            solver, extra = candidates[form]
            sol, cpu = timed(solver)
            rec = records[form]
            rec["cpu"].append(cpu)
            rec["iters"].append(int(sol.iterations))
            rec["status"].append(str(sol.status))
            rec["value"].append(float(sol.obj_val) + extra)
        return out

    full.solve = solve_all_forms
    try:
        simulate(ctrl, scenario, n_steps=n_steps)
    finally:
        del full.solve
    return records


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="80 steps of each maneuver")
    args = parser.parse_args()

    from contractive_mpc.scenarios import climb_forward_land, spiral_descent
    from contractive_mpc.threads import pin_blas_threads

    start = time.perf_counter()
    print_machine_section(f"- package: {package_revision()}")
    pin_blas_threads(1)
    rows = []
    for sc in (climb_forward_land(0), spiral_descent(0)):
        records = fly(sc, 80 if args.quick else 350)
        ref = records["as compiled"]
        solved = np.array([s == "Solved" for s in ref["status"]])
        for form in FORMS:
            rec = records[form]
            both = solved & np.array([s == "Solved" for s in rec["status"]])
            values, base = np.array(rec["value"]), np.array(ref["value"])
            diff = np.max(np.abs(values - base)[both] / (1 + np.abs(base[both]))) if both.any() else float("nan")
            rows.append([sc.name, form, len(rec["cpu"]), f"{np.median(rec['cpu']) * 1e3:.3f}",
                         f"{np.median(ref['cpu']) / np.median(rec['cpu']):.2f}", f"{np.mean(rec['iters']):.1f}",
                         sum(s != "Solved" for s in rec["status"]), f"{diff:.1e}"])
        print(f"  {sc.name}: {len(ref['cpu'])} solves reached Clarabel", flush=True)
    table(["maneuver", "form", "solves", "CPU median (ms)", "as compiled / this", "iterations (mean)",
           "not Solved", "max rel. diff of the optimal value"],
          rows, "The cone program of Algorithm 2 (N = 3) in four forms, Clarabel")
    print(f"\nTotal benchmark time: {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
