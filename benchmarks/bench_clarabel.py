"""Clarabel's iterative refinement on recorded tube solves of both maneuvers (issue 12).

Run from the repository root::

    .venv/bin/python benchmarks/bench_clarabel.py            # both maneuvers, full length, about 2 min
    .venv/bin/python benchmarks/bench_clarabel.py --quick    # 100 steps of each

1. Record: the iterated controller (Algorithm 2 around problem (22), N = 3, the package's defaults but
   ``qp_solver=None``, so that every pass reaches Clarabel) flies Sec. 5.1 (``climb_forward_land(0)``) and
   Sec. 5.2 (``spiral_descent(0)``); every Clarabel solve of the tube problem is recorded as the data the
   in-place adapter (``backends.clarabel_solver.ClarabelInPlace``) hands Clarabel (P, q, A, b; the sparsity patterns
   and cones are fixed per controller).
2. Replay: the recorded problems are solved again, in order, by one ``clarabel.DefaultSolver`` per setting
   that is updated in place before each solve (exactly what the adapter does), with the package's
   settings (``ClarabelInPlace.defaults`` plus presolve off) and ``iterative_refinement_max_iter`` set to
   10 (Clarabel's default), 2, 1 and 0 (refinement off). The settings are replayed in turn, problem by
   problem, so that load on the machine hits them alike.

Printed per maneuver and setting: solves, the median wall time of ``solve()`` (``time.perf_counter``), the
ratio to the default, the iteration count, how many solves did not end "Solved" (with the statuses; passes
q >= 1 of Algorithm 2 can be infeasible by design, iterated.py) and how many ended otherwise than under the
default setting, and the largest difference of the solution from the default's where both are "Solved".
The script asserts nothing.
"""

from __future__ import annotations

import argparse
import collections
import time

import numpy as np
from _machine import package_revision, print_machine_section  # benchmarks/ is sys.path[0] when run as a script
from _report import table

SETTINGS = (10, 2, 1, 0)  # iterative_refinement_max_iter; 10 is Clarabel's default


def record(scenario, n_steps: int | None):
    """Fly the iterated controller and return the fixed problem structure and every solve's data."""
    from contractive_mpc import DiscreteModel, IteratedRobustNMPC, Quadcopter
    from contractive_mpc.simulation import simulate

    # qp_solver=None: every pass goes to Clarabel (with the QP-first screening most would not).
    ctrl = IteratedRobustNMPC(DiscreteModel(Quadcopter()), scenario.Q, scenario.R, horizon=3,
                              wind_bound=scenario.wind_bound, qp_solver=None)
    program = ctrl._backend_impl.adapter  # backends.clarabel_solver.ClarabelInPlace
    solves: list = []
    original = program.clarabel_data

    def recording():
        out = original()
        solves.append(tuple(np.array(a, copy=True) if isinstance(a, np.ndarray) else a for a in out))
        return out

    program.clarabel_data = recording
    try:
        res = simulate(ctrl, scenario, n_steps=n_steps)
    finally:
        del program.clarabel_data
    return program, solves, res


def copy_settings(settings, **changes):
    """A copy of Clarabel settings (``verbose`` off) with some fields changed.

    Parameters
    ----------
    settings : clarabel.DefaultSettings
        The settings to copy (a controller's: ``ClarabelInPlace.settings``).
    **changes
        Fields to set on the copy.

    Returns
    -------
    clarabel.DefaultSettings
    """
    import clarabel

    out = clarabel.DefaultSettings()
    for key in dir(settings):
        if not key.startswith("_"):
            try:
                setattr(out, key, getattr(settings, key))
            except (AttributeError, TypeError):
                pass
    for key, value in changes.items():
        setattr(out, key, value)
    out.verbose = False
    return out


def replay(program, solves, max_iters) -> dict:
    """Solve every recorded problem with each setting; one in-place-updated solver per setting."""
    import clarabel

    solvers, out = {}, {m: {"wall": [], "iters": [], "status": [], "x": []} for m in max_iters}
    for P_values, q, A_values, b, _ in solves:
        for m in max_iters:
            if m not in solvers:
                # the controller's settings, refinement changed
                settings = copy_settings(program.settings, iterative_refinement_max_iter=m,
                                         iterative_refinement_enable=m > 0)
                P, A = program.matrices(P_values, A_values)
                solvers[m] = clarabel.DefaultSolver(P, q, A, b, program.cones, settings)
            else:
                solvers[m].update(P=P_values, q=q, A=A_values, b=b)
            start = time.perf_counter()
            sol = solvers[m].solve()
            rec = out[m]
            rec["wall"].append(time.perf_counter() - start)
            rec["iters"].append(int(sol.iterations))
            rec["status"].append(str(sol.status))
            rec["x"].append(np.asarray(sol.x, dtype=float))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="100 steps of each maneuver")
    args = parser.parse_args()

    from contractive_mpc.scenarios import climb_forward_land, spiral_descent
    from contractive_mpc.threads import pin_blas_threads

    start = time.perf_counter()
    print_machine_section(f"- package: {package_revision()}")
    pin_blas_threads(1)
    rows = []
    for sc in (climb_forward_land(0), spiral_descent(0)):
        program, solves, res = record(sc, 100 if args.quick else None)
        out = replay(program, solves, SETTINGS)
        ref = out[SETTINGS[0]]
        for m in SETTINGS:
            rec = out[m]
            bad = collections.Counter(s for s in rec["status"] if s != "Solved")
            changed = sum(a != b for a, b in zip(rec["status"], ref["status"], strict=True))
            both = [(a, b) for a, b, sa, sb in zip(rec["x"], ref["x"], rec["status"], ref["status"], strict=True)
                    if sa == sb == "Solved"]
            diff = max(float(np.max(np.abs(a - b) / (1 + np.abs(b)))) for a, b in both)
            rows.append([sc.name, m if m else "0 (off)", len(solves), f"{np.median(rec['wall']) * 1e3:.3f}",
                         f"{np.median(ref['wall']) / np.median(rec['wall']):.2f}", f"{np.mean(rec['iters']):.2f}",
                         sum(bad.values()), ", ".join(f"{k} {v}" for k, v in bad.items()) or "-", changed,
                         f"{diff:.1e}"])
        print(f"  {sc.name}: {len(res.solve_time)} steps, {len(solves)} tube solves recorded", flush=True)
    table(["maneuver", "iterative_refinement_max_iter", "solves", "solve() median (ms)", "default / this",
           "iterations (mean)", "not Solved", "statuses", "status differs from default",
           "max rel. diff of x (both Solved)"],
          rows, "Clarabel's iterative refinement on recorded tube solves (iterated NMPC, N = 3)")
    print(f"\nTotal benchmark time: {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
