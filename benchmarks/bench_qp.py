"""QP solve benchmarks (issue 12): DAQP on the condensed QP against dense DAQP, PIQP and Clarabel.

Run from the repository root::

    PYTHONPATH=. .venv/bin/python benchmarks/bench_qp.py                 # every table, about 10 min on 2 cores
    PYTHONPATH=. .venv/bin/python benchmarks/bench_qp.py --quick         # short runs, a smoke test
    PYTHONPATH=. .venv/bin/python benchmarks/bench_qp.py --sections 1,3  # some sections only

Everything runs in this one process, BLAS pinned to one thread (threadpoolctl), so the rows of
a table were measured under the same conditions. Times are medians over every solve (or step)
of the runs, wall time (``time.perf_counter``) beside process CPU time
(``time.process_time``): on a loaded machine the wall time carries the waits, the CPU time
what the process did. The script prints Markdown tables and asserts nothing. Sections:

1. **Per solve**, along the Sec. 5.1 closed loop (``climb_forward_land(0)``): the QP of the
   plain problem (14) (``PlainNMPC(solver=...)``), the same with the input box binding
   (bounds 207-218 rad/s around hover, so that the active set is not empty), and the QP
   that the QP-first screening of the tube controller solves
   (``TubeRobustNMPC(qp_solver=...)._backend_impl.qp``), at N = 3, 5, 10, 20, 30, 40, 50. A solve is
   ``DirectSolve.solve``: reading the Parameters, forming the data, the solver (condensing
   included), writing Variables and duals. Routes: ``DAQP condensed`` (the package's
   default, ``backends/condensing.py``: a ``daqp.Model`` updated in place up to
   ``DaqpCondensed.MODEL_MAX_FREE`` free variables, ``daqp.solve`` from the last active set
   above), the same with either DAQP route forced, ``DAQP dense`` (the whole QP,
   DAQP's equality reduction: ``solver_options={"condense": False}``), ``PIQP`` (sparse),
   ``CLARABEL``. Dense DAQP is skipped above N = 20 (seconds per solve).
2. **The condensing step alone** (compiled data of one instant -> ``H, f`` and the kept rows),
   by three routes on the same partition: the package's level-by-level substitution; one
   dense triangular solve (``scipy.linalg.solve_triangular``) and a dense ``Z'PZ``; one sparse
   triangular solve (``scipy.sparse.linalg.spsolve_triangular``) and a sparse ``P Z``.
   Then DAQP on the condensed QP of that instant: ``daqp.solve`` warm (``sense`` marking the
   active set) and cold against ``daqp.Model.update`` + ``solve`` (its working set kept).
3. **Per step**: ``PlainNMPC`` and ``IteratedRobustNMPC`` at N = 3 and 10 with each QP
   solver (for iterated also ``qp_solver=None``: the cone program at every pass), with the
   package's CasADi + IPOPT baseline in the same run; ``controller.solve`` (linearization,
   solves, bookkeeping), step 0 excluded.
4. **Crossover**: at each N, condensed DAQP against PIQP (median CPU per solve, section 1).
"""

from __future__ import annotations

import argparse
import time
from functools import partial

import numpy as np
from _machine import load_line, print_machine_section, version  # benchmarks/ is sys.path[0] when run as a script
from _report import table

HORIZONS = (3, 5, 10, 20, 30, 40, 50)  # 30 and 40 to place the crossover with PIQP
DENSE_DAQP_MAX_N = 20
STEP_HORIZONS = (3, 10)
TIGHT_BOX = (207.0, 218.0)  # rad/s, around hover (212.7): the box binds along the climb


def us(seconds: float) -> str:
    return f"{seconds * 1e6:.0f}" if seconds * 1e6 >= 100 else f"{seconds * 1e6:.1f}"


def ms(seconds: float) -> str:
    return f"{seconds * 1e3:.3f}" if seconds < 1e-2 else f"{seconds * 1e3:.2f}"


class Timed:
    """Wrap a callable; record wall and process CPU time of every call."""

    def __init__(self, fn):
        self.fn, self.wall, self.cpu, self.out = fn, [], [], []

    def __call__(self, *args, **kwargs):
        w, c = time.perf_counter(), time.process_time()
        out = self.fn(*args, **kwargs)
        self.cpu.append(time.process_time() - c)
        self.wall.append(time.perf_counter() - w)
        self.out.append(out)
        return out

    def clear(self) -> None:
        self.wall.clear()
        self.cpu.clear()
        self.out.clear()


# ---------------------------------------------------------------------------------------------
# Routes
# ---------------------------------------------------------------------------------------------
ROUTES = {  # label -> (solver name, options)
    "DAQP condensed": ("DAQP", {}),
    "DAQP condensed, Model": ("DAQP", {}),  # the route forced below
    "DAQP condensed, daqp.solve": ("DAQP", {}),
    "DAQP dense": ("DAQP", {"condense": False}),
    "PIQP": ("PIQP", {}),
    "CLARABEL": ("CLARABEL", {}),
}


def force_daqp_route(adapter, route: str) -> None:
    """Make a condensed adapter take one DAQP route whatever its size (section 1's variants)."""
    adapter.MODEL_MAX_FREE = 10**9 if route == "Model" else -1


def build(problem: str, route: str, N: int, model, sc):
    """A controller whose QP goes through ``route``, and the timer around that QP's backend."""
    from contractive_mpc import PlainNMPC, TubeRobustNMPC

    solver, options = ROUTES[route]
    if problem == "screening QP (tube)":
        ctrl = TubeRobustNMPC(model, sc.Q, sc.R, horizon=N, wind_bound=sc.wind_bound, qp_solver=solver,
                              qp_solver_options=options)
        backend = ctrl._backend_impl.qp
    else:
        ctrl = PlainNMPC(model, sc.Q, sc.R, horizon=N, solver=solver, solver_options=options)
        backend = ctrl._backend_impl
        if problem.endswith("box binding"):
            ctrl.u_lower, ctrl.u_upper = np.full(4, TIGHT_BOX[0]), np.full(4, TIGHT_BOX[1])
    if route.startswith("DAQP condensed, "):
        force_daqp_route(backend.adapter, route.split(", ")[1])
    timer = Timed(backend.solve)
    backend.solve = timer
    return ctrl, timer


# ---------------------------------------------------------------------------------------------
# Section 1: per solve
# ---------------------------------------------------------------------------------------------
PROBLEMS = ("plain (14)", "plain (14), box binding", "screening QP (tube)")


def section_per_solve(model, sc, horizons, n_steps, repeats) -> dict:
    from contractive_mpc.simulation import simulate

    results = {}
    for problem in PROBLEMS:
        rows = []
        for N in horizons:
            routes = [r for r in ROUTES if not (r == "DAQP dense" and N > DENSE_DAQP_MAX_N)]
            built = {r: build(problem, r, N, model, sc) for r in routes}
            steps = n_steps if N <= 10 else max(20, n_steps // 2)
            for _ in range(repeats):  # round robin: load drifts hit every route alike
                for r in routes:
                    ctrl, timer = built[r]
                    simulate(ctrl, sc, n_steps=steps)
            for r in routes:
                ctrl, timer = built[r]
                wall, cpu = np.array(timer.wall[1:]), np.array(timer.cpu[1:])  # the first solve builds the solver
                iters = np.array([o.iterations for o in timer.out[1:]])
                status_ok = np.mean([o.status == "optimal" for o in timer.out])
                results[problem, N, r] = float(np.median(cpu))
                c = ctrl._backend_impl if problem.startswith("plain") else ctrl._backend_impl.qp
                size = f"{c.compiled.n}x{c.compiled.m}"
                rows.append([N, size, r, len(cpu), us(np.median(wall)), us(np.median(cpu)), us(np.percentile(cpu, 90)),
                             f"{iters.mean():.1f}", f"{status_ok:.0%}"])
            best = min(results[problem, N, r] for r in routes)
            for row in rows[-len(routes):]:
                row.append(f"{results[problem, N, row[2]] / best:.2f}")
        table(["N", "n x m", "route", "solves", "wall median (us)", "CPU median (us)", "CPU p90 (us)",
               "iterations", "optimal", "CPU / best"], rows, f"1. Per solve: {problem}")
    return results


# ---------------------------------------------------------------------------------------------
# Section 2: the condensing step and the DAQP call
# ---------------------------------------------------------------------------------------------
def condense_dense(plan, A_dense, P_dense, q, b):
    """Condensing by one dense triangular solve on the plan's partition (level order: lower triangular)."""
    import scipy.linalg as la

    k, nf = plan.n_pivots, plan.n_free
    M = A_dense[plan.pivot_rows]
    rhs = np.column_stack([b[plan.pivot_rows], M[:, k:]])
    Z = np.zeros((plan.n, nf + 1))
    Z[:k] = -la.solve_triangular(M[:, :k], rhs, lower=True, check_finite=False)
    Z[k:, 1:] = np.eye(nf)
    qp = q[plan.perm]
    Hf = Z.T @ (P_dense @ Z)
    return Hf[1:, 1:], Hf[1:, 0] + Z[:, 1:].T @ qp


def condense_sparse(plan, T, RHS_F, P_sparse, q, b):
    """Condensing by one sparse triangular solve and a sparse ``P Z``."""
    import scipy.sparse.linalg as spla

    k, nf = plan.n_pivots, plan.n_free
    rhs = np.column_stack([b[plan.pivot_rows], RHS_F.toarray()])
    Z = np.zeros((plan.n, nf + 1))
    Z[:k] = -spla.spsolve_triangular(T, rhs, lower=True)
    Z[k:, 1:] = np.eye(nf)
    qp = q[plan.perm]
    Hf = Z.T @ (P_sparse @ Z)
    return Hf[1:, 1:], Hf[1:, 0] + Z[:, 1:].T @ qp


def median_time(fn, reps: int) -> tuple[float, float]:
    fn()
    wall, cpu = [], []
    for _ in range(reps):
        w, c = time.perf_counter(), time.process_time()
        fn()
        cpu.append(time.process_time() - c)
        wall.append(time.perf_counter() - w)
    return float(np.median(wall)), float(np.median(cpu))


def model_update_solve(m, H, f, A, upper, lower):
    """One solve through a ``daqp.Model`` set up before: update its data, solve."""
    m.update(H=H, f=f, A=A if A.size else None, bupper=upper, blower=lower)
    return m.solve()


def section_routes(model, sc, horizons, reps) -> None:
    import daqp
    import scipy.sparse as sp

    from contractive_mpc import PlainNMPC
    from contractive_mpc.simulation import simulate

    rows, daqp_rows = [], []
    for N in horizons:
        ctrl = PlainNMPC(model, sc.Q, sc.R, horizon=N, solver="DAQP")
        ctrl.u_lower, ctrl.u_upper = np.full(4, TIGHT_BOX[0]), np.full(4, TIGHT_BOX[1])
        adapter, c = ctrl._backend_impl.adapter, ctrl._backend_impl.compiled
        force_daqp_route(adapter, "daqp.solve")  # so that adapter._warm is the last solve's active set
        simulate(ctrl, sc, n_steps=30)  # an instant of the climb, the box binding
        plan = adapter.plan
        c.read_parameters()
        P_values, q, A_values, b, _ = c.form_values()
        rows_, ptr = c.A_pattern
        cols = np.repeat(np.arange(c.n), np.diff(ptr))
        pos = plan._pos
        A_dense = np.zeros((c.m, c.n))
        A_dense[rows_, pos[cols]] = A_values
        P_rows, P_ptr = c.P_pattern
        P_cols = np.repeat(np.arange(c.n), np.diff(P_ptr))
        P_dense = np.zeros((c.n, c.n))
        P_dense[pos[P_rows], pos[P_cols]] = P_values
        A_sparse = sp.csr_array(A_dense[plan.pivot_rows])
        T, RHS_F = sp.csr_array(A_sparse[:, : plan.n_pivots]), A_sparse[:, plan.n_pivots:]
        P_sparse = sp.csr_array(P_dense)
        H_ref, f_ref, _, _ = plan.condense(P_values, q, A_values, b)
        H_d, f_d = condense_dense(plan, A_dense, P_dense, q, b)
        H_s, f_s = condense_sparse(plan, T, RHS_F, P_sparse, q, b)
        agree = max(np.abs(H_d - H_ref).max(), np.abs(H_s - H_ref).max()) / np.abs(H_ref).max()
        r = max(10, reps // N)
        for label, fn in [("levels (package)", partial(plan.condense, P_values, q, A_values, b)),
                          ("dense triangular", partial(condense_dense, plan, A_dense, P_dense, q, b)),
                          ("sparse triangular", partial(condense_sparse, plan, T, RHS_F, P_sparse, q, b))]:
            wall, cpu = median_time(fn, r)
            rows.append([N, f"{plan.n_pivots}/{plan.n_free}", label, us(wall), us(cpu), f"{agree:.0e}"])

        # DAQP on this instant's condensed QP. Both warm routes start from this instant's own
        # optimal active set (the last solve of the loop was this instant): the best case of a
        # warm start, the same for both, so the rows compare the calls themselves.
        H, f, G, qp = plan.condense(P_values, q, A_values, b)
        A, upper, lower = adapter._A, adapter._upper.copy(), adapter._lower.copy()
        warm = adapter._warm.copy()
        settings = adapter._settings
        y, _, _, info = daqp.solve(H, f, A, upper, lower, warm, **settings)
        m = daqp.Model()
        m.settings = dict(settings)
        m.setup(H, f, A, upper, lower, adapter._cold.copy())
        m.solve()
        for label, fn in [("daqp.solve, warm (sense = active set)", partial(daqp.solve, H, f, A, upper, lower,
                                                                            warm, **settings)),
                          ("daqp.solve, cold", partial(daqp.solve, H, f, A, upper, lower, adapter._cold, **settings)),
                          ("Model.update(H, f, bounds) + solve, warm",
                           partial(model_update_solve, m, H, f, A, upper, lower))]:
            wall, cpu = median_time(fn, r)
            daqp_rows.append([N, plan.n_free, int(np.sum(np.asarray(info["lam"]) != 0)), label, us(wall), us(cpu)])
    table(["N", "pivots/free", "condensing route", "wall median (us)", "CPU median (us)",
           "max |H - H_levels| / max |H|"], rows,
          "2a. The condensing step alone (one instant of the climb, box binding)")
    table(["N", "free variables", "active at the optimum", "DAQP call", "wall median (us)", "CPU median (us)"],
          daqp_rows, "2b. DAQP on the condensed QP of that instant")


# ---------------------------------------------------------------------------------------------
# Section 3: per step
# ---------------------------------------------------------------------------------------------
def section_per_step(model, sc, horizons, n_steps, repeats) -> None:
    from contractive_mpc import IteratedRobustNMPC, PlainNMPC
    from contractive_mpc.baselines import IpoptNMPC
    from contractive_mpc.simulation import simulate

    variants = []
    for N in horizons:
        for route in ("DAQP condensed", "DAQP dense", "PIQP", "CLARABEL"):
            solver, options = ROUTES[route]
            variants.append((N, "plain", route, lambda N=N, s=solver, o=options: PlainNMPC(
                model, sc.Q, sc.R, horizon=N, solver=s, solver_options=o)))
        for route in ("DAQP condensed", "DAQP dense", "PIQP", "CLARABEL", None):
            solver, options = ROUTES[route] if route else (None, {})
            variants.append((N, "iterated", route or "None (cone program every pass)",
                             lambda N=N, s=solver, o=options: IteratedRobustNMPC(
                                 model, sc.Q, sc.R, horizon=N, wind_bound=sc.wind_bound, qp_solver=s,
                                 qp_solver_options=o)))
        variants.append((N, "ipopt", "IPOPT (CasADi)", lambda N=N: IpoptNMPC(model, sc.Q, sc.R, horizon=N)))
    built = []
    for N, name, route, factory in variants:
        ctrl = factory()
        timer = Timed(ctrl.solve)
        ctrl.solve = timer  # simulate calls controller.solve
        built.append((N, name, route, ctrl, timer))
    for _ in range(repeats):
        for _, _, _, ctrl, _ in built:
            simulate(ctrl, sc, n_steps=n_steps)
            for record in (ctrl.solve.wall, ctrl.solve.cpu, ctrl.solve.out):
                record.pop(len(record) - n_steps)  # step 0 of each run
    rows = []
    ipopt = {N: np.median(t.cpu) for N, name, _, _, t in built if name == "ipopt"}
    for N, name, route, _, timer in built:
        cpu = np.median(timer.cpu)
        passes = ""
        if name == "iterated":
            passes = f"{np.mean([o.iterations for o in timer.out]):.2f}"
        rows.append([N, name, route, len(timer.cpu), ms(np.median(timer.wall)), ms(cpu), passes,
                     f"{ipopt[N] / cpu:.1f}"])
    table(["N", "controller", "QP solver", "steps", "wall median (ms)", "CPU median (ms)", "passes per step",
           "IPOPT CPU / CPU"], rows, "3. Per step, Sec. 5.1 climb")


def section_crossover(results, horizons) -> None:
    rows = []
    for problem in PROBLEMS:
        for N in horizons:
            cond, piqp = results.get((problem, N, "DAQP condensed")), results.get((problem, N, "PIQP"))
            if cond is None or piqp is None:
                continue
            rows.append([problem, N, us(cond), us(piqp), f"{piqp / cond:.2f}",
                         "DAQP condensed" if cond < piqp else "PIQP"])
    table(["problem", "N", "DAQP condensed CPU (us)", "PIQP CPU (us)", "PIQP / condensed", "faster"], rows,
          "4. Crossover: condensed DAQP against sparse PIQP (median CPU per solve)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs (a smoke test)")
    parser.add_argument("--sections", default="1,2,3", help="comma-separated sections to run (4 follows 1)")
    parser.add_argument("--horizons", default=",".join(map(str, HORIZONS)))
    args = parser.parse_args()
    sections = {int(s) for s in args.sections.split(",")}
    horizons = tuple(int(h) for h in args.horizons.split(","))
    n_steps, repeats, reps = (20, 1, 50) if args.quick else (100, 2, 2000)

    from threadpoolctl import threadpool_info, threadpool_limits

    from contractive_mpc import DiscreteModel, Quadcopter
    from contractive_mpc.scenarios import climb_forward_land

    with threadpool_limits(limits=1, user_api="blas"):
        print_machine_section(
            "- BLAS threads: " + ", ".join(f"{i['internal_api']} {i['num_threads']}" for i in threadpool_info()
                                           if i["user_api"] == "blas"),
            "- " + ", ".join(f"{p} {version(p)}" for p in ("daqp", "piqp")))
        sc, model = climb_forward_land(0), DiscreteModel(Quadcopter())
        results = {}
        if 1 in sections:
            results = section_per_solve(model, sc, horizons, n_steps, repeats)
            section_crossover(results, horizons)
        if 2 in sections:
            section_routes(model, sc, horizons, reps)
        if 3 in sections:
            section_per_step(model, sc, tuple(N for N in STEP_HORIZONS if N in horizons) or (horizons[0],),
                             n_steps if not args.quick else 20, repeats)
        if load_line():
            print("\n" + load_line().replace("at start", "at the end"))


if __name__ == "__main__":
    main()
