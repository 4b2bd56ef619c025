"""Timing benchmarks of the four algorithms on the Sec. 5.1 maneuver (climb, forward, land).

Run from the repository root::

    PYTHONPATH=. .venv/bin/python benchmarks/bench_algorithms.py            # every table, < 4 min on 2 cores
    PYTHONPATH=. .venv/bin/python benchmarks/bench_algorithms.py --horizons 3,5,10,20   # section 4 without N = 50
    PYTHONPATH=. .venv/bin/python benchmarks/bench_algorithms.py --profile plain   # cProfile of one run

Memory: the first compilation of the tube problem (tube, iterated) at N = 50 peaks at about 1.4 GB
since J^Delta is one vector expression (16.5 GB before); section 4 skips those cases when less than
``BIG_COMPILE_GB`` is available.

Backends: sections 1 and 4 time every algorithm with both ways of reaching Clarabel, the
package's default ``backend="direct"`` (``backends.direct``: data updated in place) and
``backend="cvxpy"`` (``Problem.solve`` every step), in the same run. The targets are judged
on both.

The script prints tables and a PASS/FAIL next to each target; it asserts nothing, because
wall times depend on the machine. Sections:

1. per control step (linearize + solve, N = 3): median and p90 of ``SimulationResult.solve_time``
   over a full run, step 0 (compilation) excluded;
2. first solve (cvxpy compilation) of a freshly built controller, in a fresh process and in a
   warm one, with the one-off costs (CasADi functions of the model, the remainder bound of the
   tube, which ``tube.py`` caches per model) reported separately from construction;
3. wall time of a 350-step closed-loop run;
4. growth of the per-step time with the horizon N;
5. the parametrized problem against rebuilding a constant cvxpy problem at every step, in the
   same closed-loop run, with the largest difference of the two input sequences.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import pstats
import subprocess
import sys
import time

import numpy as np
from _machine import available_gb, package_revision, print_machine_section  # benchmarks/ is sys.path[0] as a script
from _report import table, verdict

RUN_STEPS = 350  # section 3
HORIZONS = (3, 5, 10, 20, 50)  # section 4
HORIZON_STEPS = 60  # section 4: the same short run for every N, so the ratios compare like with like
HORIZON_REPEATS = 3  # section 4: best (lowest) median of this many runs, against other load on the machine
STEP_TARGET_MS = {"plain": 2.5, "contractive": 3.5, "tube": 5.0, "iterated": 10.0}  # section 1
FIRST_SOLVE_TARGET_S = 0.5  # section 2
RUN_TARGET_S = 5.0  # section 3
GROWTH_TARGET = 4.0  # section 4: time(N = 50) / time(N = 10)
# Section 4: cvxpy's first compilation of the tube problem (tube, iterated) at N = 50 peaks at about 1.4 GB of
# resident memory (measured, cvxpy 1.9.3); the case is skipped when less than this is available.
BIG_COMPILE_GB = 4.0
BACKENDS = ("direct", "cvxpy")  # sections 1 and 4


# ---------------------------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------------------------


def machine_info() -> None:
    threads = {k: os.environ[k] for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
               if k in os.environ}
    print_machine_section(f"- thread variables: {threads or 'unset'}", f"- package: {package_revision()}")


def setup():
    """The Sec. 5.1 scenario and a model whose CasADi functions are already built."""
    from contractive_mpc import DiscreteModel, Quadcopter
    from contractive_mpc.scenarios import climb_forward_land

    sc = climb_forward_land(0)
    return sc, DiscreteModel(Quadcopter())


def make_controller(name: str, model, sc, horizon: int = 3, backend: str = "auto"):
    from contractive_mpc import ALGORITHMS

    kwargs = {"wind_bound": sc.wind_bound} if name in ("tube", "iterated") else {}
    return ALGORITHMS[name](model, sc.Q, sc.R, horizon=horizon, backend=backend, **kwargs)


def step0_inputs(sc, N: int):
    """What :func:`simulate` hands the controller at k = 0."""
    x_ref, u_ref = sc.reference(sc.Ts * np.arange(N + 1))
    return sc.x0.copy(), x_ref, u_ref[:N], np.zeros((N, 3))


def step_stats(res) -> tuple[float, float, str]:
    """Median and p90 (ms) of the per-step time, step 0 excluded, and "non-optimal / fallback" step counts."""
    t = np.asarray(res.solve_time[1:]) * 1e3
    return (float(np.median(t)), float(np.percentile(t, 90)),
            f"{int(np.sum(res.status != 'optimal'))} / {int(np.sum(res.fallback))}")


def run_note(res, n_expected: int) -> str:
    if res.error:
        return f"stopped: {res.error}"
    if len(res.solve_time) != n_expected:
        return f"only {len(res.solve_time)} steps"
    return ""


# ---------------------------------------------------------------------------------------------
# 1. Per-step time at N = 3
# ---------------------------------------------------------------------------------------------


def section_step_time(sc, model, names) -> None:
    from contractive_mpc.simulation import simulate

    rows = []
    for name in names:
        medians = {}
        for backend in BACKENDS:
            ctrl = make_controller(name, model, sc, backend=backend)
            res = simulate(ctrl, sc)
            med, p90, bad = step_stats(res)
            medians[backend] = med
            target, note = STEP_TARGET_MS[name], run_note(res, sc.n_steps)
            ratio = f"{medians[backend] / medians['direct']:.2f}"
            rows.append([name, backend, len(res.solve_time) - 1, f"{med:.2f}", f"{p90:.2f}",
                         f"{np.mean(res.iterations[1:]):.2f}", bad, ratio, f"<= {target:g}",
                         verdict(med <= target) + (f" ({note})" if note else "")])
    table(["algorithm", "backend", "steps", "median (ms)", "p90 (ms)", "accepted passes/step",
           "non-optimal / fallback", "median / direct", "target (ms)", "median"],
          rows, f"1. Time per control step, N = 3, full Sec. 5.1 run ({sc.n_steps} steps, step 0 excluded)")


# ---------------------------------------------------------------------------------------------
# 2. First solve (compilation)
# ---------------------------------------------------------------------------------------------


def first_solve_child(name: str) -> dict:
    """Everything a fresh process pays before and at its first step; run as a subprocess."""
    t = time.perf_counter()
    import contractive_mpc  # noqa: F401
    from contractive_mpc.algorithms.tube import envelope_remainder_bound
    from contractive_mpc.linearization import linearize, linearize_rollout

    out = {"import": time.perf_counter() - t}
    sc, model = setup()
    x, x_ref, u_ref, d = step0_inputs(sc, 3)
    t = time.perf_counter()
    linearize(model, x_ref[:2], u_ref[:1], d[:1])  # builds the CasADi functions of the model
    linearize_rollout(model, x, u_ref, d)
    out["model"] = time.perf_counter() - t
    t = time.perf_counter()
    if name in ("tube", "iterated"):
        envelope_remainder_bound(model, sc.wind_bound)
    out["remainder"] = time.perf_counter() - t
    out.update(first_solve_in_process(name, sc, model))
    return out


def first_solve_in_process(name: str, sc, model) -> dict:
    """Construct a fresh controller (fresh cvxpy problem), then time its first and second solves."""
    x, x_ref, u_ref, d = step0_inputs(sc, 3)
    t = time.perf_counter()
    ctrl = make_controller(name, model, sc)
    out = {"construct": time.perf_counter() - t}
    t = time.perf_counter()
    r1 = ctrl.solve(x, x_ref, u_ref, d)
    out["first"] = time.perf_counter() - t
    t = time.perf_counter()
    r2 = ctrl.solve(x, x_ref, u_ref, d)
    out["second"] = time.perf_counter() - t
    out["status"] = f"{r1.status}/{r2.status}"
    return out


def section_first_solve(sc, model, names) -> None:
    rows = []
    for name in names:
        proc = subprocess.run([sys.executable, os.path.abspath(__file__), "--first-solve-child", name],
                              capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            rows.append([name, "fresh process", "-", "-", "-", "-", "-", "-", "-",
                         f"FAIL (child: {proc.stderr.strip().splitlines()[-1:]})"])
            continue
        c = json.loads(proc.stdout.strip().splitlines()[-1])
        rows.append([name, "fresh process", f"{c['import']:.2f}", f"{c['model']:.2f}", f"{c['remainder']:.2f}",
                     f"{c['construct']:.3f}", f"{c['first']:.3f}", f"{c['second'] * 1e3:.1f}", c["status"],
                     verdict(c["first"] <= FIRST_SOLVE_TARGET_S)])
    for name in names:
        w = first_solve_in_process(name, sc, model)
        rows.append([name, "warm process", "-", "-", "cached", f"{w['construct']:.3f}", f"{w['first']:.3f}",
                     f"{w['second'] * 1e3:.1f}", w["status"], verdict(w["first"] <= FIRST_SOLVE_TARGET_S)])
    table(["algorithm", "where", "import (s)", "model CasADi (s)", "remainder bound (s)", "construct (s)",
           "first solve (s)", "second solve (ms)", "status", f"first <= {FIRST_SOLVE_TARGET_S:g} s"], rows,
          "2. First solve (compilation) of a fresh controller, N = 3, step 0 of Sec. 5.1")
    print("\nimport, model CasADi (the lazily built RK4 Jacobian functions, once per DiscreteModel) and the remainder"
          "\nbound (tube.py's lru_cache, once per model and wind bound) are one-off costs, reported apart from"
          "\nconstruction (cvxpy problem + terminal weight) and first solve (canonicalization + DPP compile + solve)."
          "\n'warm process': the same in this process, after section 1, with the model and the bound cached.")


# ---------------------------------------------------------------------------------------------
# 3. 350-step runs
# ---------------------------------------------------------------------------------------------


def section_runs(sc, model, names) -> None:
    from contractive_mpc.simulation import simulate

    rows = []
    for name in names:
        ctrl = make_controller(name, model, sc)
        t = time.perf_counter()
        res = simulate(ctrl, sc, n_steps=RUN_STEPS)
        wall = time.perf_counter() - t
        note = run_note(res, RUN_STEPS)
        rows.append([name, f"{wall:.2f}", f"{np.sum(res.solve_time):.2f}", f"<= {RUN_TARGET_S:g}",
                     verdict(wall <= RUN_TARGET_S and not note) + (f" ({note})" if note else "")])
    table(["algorithm", "wall (s)", "sum of solve_time (s)", "target (s)", "wall"], rows,
          f"3. Wall time of simulate(ctrl, sc, n_steps={RUN_STEPS}), N = 3 (controller built beforehand)")


# ---------------------------------------------------------------------------------------------
# 4. Growth with the horizon
# ---------------------------------------------------------------------------------------------


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far (MB; Linux reports ru_maxrss in kB)."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def section_horizon(sc, model, names, horizons) -> None:
    from contractive_mpc.simulation import simulate

    # Round 0 builds and compiles every controller; the later rounds re-run all of them in turn (simulate()
    # resets the warm start, the compiled problem is kept), so that a burst of other load on the machine
    # spoils one round of a case rather than all of its repeats.
    ctrls, medians, first, passes, rss = {}, {}, {}, {}, {}
    cases = [(name, backend) for name in names for backend in BACKENDS]
    for rep in range(HORIZON_REPEATS):
        for case in cases:
            for N in horizons:
                if rep == 0:
                    if case[0] in ("tube", "iterated") and N >= 50 and available_gb() < BIG_COMPILE_GB:
                        print(f"  {case} N = {N}: skipped, {available_gb():.1f} GB available < {BIG_COMPILE_GB:g} GB"
                              " (its compilation peaks at about 1.4 GB)")
                        continue
                    ctrls[case, N] = make_controller(*case[:1], model, sc, horizon=N, backend=case[1])
                if (case, N) not in ctrls:
                    continue
                res = simulate(ctrls[case, N], sc, n_steps=HORIZON_STEPS)
                note = run_note(res, HORIZON_STEPS)
                if note:
                    print(f"  {case} N = {N}: {note}")
                if rep == 0:
                    first[case, N], rss[case, N] = float(res.solve_time[0]), peak_rss_mb()
                    passes[case, N] = float(np.mean(res.iterations[1:]))
                medians.setdefault((case, N), []).append(float(np.median(res.solve_time[1:])) * 1e3)
    med = {key: min(v) for key, v in medians.items()}
    rows = []
    for case in cases:
        if (case, 10) in med and (case, 50) in med:
            ratio = med[case, 50] / med[case, 10]
            tail = [f"{ratio:.2f}", verdict(ratio <= GROWTH_TARGET)]
        else:
            tail = ["n/a", "n/a (no N = 10 or N = 50 result)"]
        rows.append([*case, *(f"{med[case, N]:.2f}" if (case, N) in med else "skipped" for N in horizons), *tail])
    table(["algorithm", "backend", *(f"N={N} (ms)" for N in horizons), "N=50 / N=10", f"ratio <= {GROWTH_TARGET:g}"],
          rows, f"4. Median time per step against the horizon, best of {HORIZON_REPEATS} runs of {HORIZON_STEPS}"
          " steps of Sec. 5.1 (step 0 excluded)")
    # A straight line t(N) = f + a N through N = 10 and N = 50: t(50) / t(10) <= 4 holds exactly when
    # f >= 10 a / 3, i.e. when the fixed part is at least 25 % of t(10). Less overhead, a larger ratio.
    rows = []
    for case in cases:
        if (case, 10) in med and (case, 50) in med:
            slope = (med[case, 50] - med[case, 10]) / 40
            fixed = med[case, 10] - 10 * slope
            rows.append([*case, f"{1e3 * slope:.0f}", f"{fixed:.2f}", f"{fixed / med[case, 10]:.0%}"])
    table(["algorithm", "backend", "per stage (us)", "fixed (ms)", "fixed share at N=10"], rows,
          "4a. The same medians as a line t(N) = fixed + N * per stage through N = 10 and N = 50 (a ratio <= 4 needs"
          " a fixed share >= 25 % at N = 10)")

    def cells(values, name, fmt):
        return [fmt.format(values[name, N]) if (name, N) in values else "skipped" for N in horizons]

    rows = [[f"{case[0]} ({case[1]}): step 0 (s)", *cells(first, case, "{:.3f}")] for case in cases]
    rows += [[f"{case[0]} ({case[1]}): accepted passes/step", *cells(passes, case, "{:.2f}")]
             for case in cases if case[0] == "iterated"]
    rows += [[f"{case[0]} ({case[1]}): peak RSS after first run (MB)", *cells(rss, case, "{:.0f}")]
             for case in cases]
    table(["algorithm", *(f"N={N}" for N in horizons)], rows,
          "4b. First run against the horizon, for information: step 0 (first solve, includes compilation),"
          " passes, memory")
    print("\nPeak RSS is the process-wide high-water mark (getrusage), in the order the cases ran: a jump marks the"
          "\ncompilation that caused it.")


# ---------------------------------------------------------------------------------------------
# 5. Parametrized problem against rebuilding it at every step
# ---------------------------------------------------------------------------------------------


def rebuild_step(ctrl, x, u0, x_ref, u_ref, d, contractive: bool):
    """Problem (14) (or (17)) built afresh with numeric constants, no Parameters; returns (status, u)."""
    import cvxpy as cp

    from contractive_mpc.cost import weight_factor
    from contractive_mpc.linearization import linearize_rollout

    N, nx, nu = ctrl.horizon, ctrl.model.nx, ctrl.model.nu
    lin = linearize_rollout(ctrl.model, x, u0, d)
    L_Q, L_R, L_P = weight_factor(ctrl.Q), weight_factor(ctrl.R), weight_factor(ctrl.P)
    dx, du = cp.Variable((N + 1, nx)), cp.Variable((N, nu))
    J = (cp.sum_squares((dx[:N] + (lin.x[:N] - x_ref[:N])) @ L_Q.T) + cp.sum_squares((du + (lin.u - u_ref)) @ L_R.T)
         + cp.sum_squares(L_P @ dx[N] + L_P @ (lin.x[N] - x_ref[N])))
    cons = [dx[0] == 0]
    cons += [dx[i + 1] == lin.A[i] @ dx[i] + lin.B_u[i] @ du[i] + lin.residual[i] for i in range(N)]
    cons += [du >= ctrl.u_lower - lin.u, du <= ctrl.u_upper - lin.u]
    if contractive:
        cons.append(J <= ctrl.nominal_cost(lin, x_ref, u_ref))  # (15), J0 of the warm start
    prob = cp.Problem(cp.Minimize(J), cons)
    prob.solve(solver=ctrl.solver, **ctrl.solver_options)
    return str(prob.status), (lin.u + du.value if du.value is not None else None)


class RebuildComparison:
    """A controller for :func:`simulate` that runs the package's controller and, at the same
    instant and from the same warm start, the rebuilt problem; the package's result drives the loop."""

    def __init__(self, ctrl, contractive: bool):
        self.ctrl, self.contractive = ctrl, contractive
        self.model, self.horizon, self.name = ctrl.model, ctrl.horizon, ctrl.name
        self.param_time, self.rebuild_time, self.diff, self.rebuild_status = [], [], [], []

    def reset(self) -> None:
        self.ctrl.reset()

    def solve(self, x, x_ref, u_ref, d):
        u0 = self.ctrl.warm_start(np.asarray(u_ref, dtype=float))  # before solve() moves the warm start on
        res = self.ctrl.solve(x, x_ref, u_ref, d)
        t = time.perf_counter()
        status, u = rebuild_step(self.ctrl, x, u0, x_ref, u_ref, d, self.contractive)  # uses ctrl.P of this step
        self.rebuild_time.append(time.perf_counter() - t)
        self.param_time.append(res.solve_time)
        self.rebuild_status.append(status)
        ok = u is not None and status == "optimal" and res.status == "optimal"
        self.diff.append(float(np.max(np.abs(u - res.u))) if ok else np.nan)
        return res


def section_rebuild(sc, model, names) -> None:
    from contractive_mpc.simulation import simulate

    rows = []
    for name in names:
        cmp_ = RebuildComparison(make_controller(name, model, sc), contractive=name == "contractive")
        res = simulate(cmp_, sc)
        note = run_note(res, sc.n_steps)
        p = np.median(cmp_.param_time[1:]) * 1e3
        r = np.median(cmp_.rebuild_time[1:]) * 1e3
        diff = np.asarray(cmp_.diff)
        n_bad = int(np.sum(np.isnan(diff)))
        rows.append([name, len(cmp_.param_time) - 1, f"{p:.2f}", f"{r:.2f}", f"{r / p:.1f}",
                     f"{np.nanmax(diff):.1e}", f"{np.nanmax(np.abs(res.u)):.0f}", n_bad + (1 if note else 0)])
    table(["algorithm", "steps", "parametrized median (ms)", "rebuild median (ms)", "rebuild / parametrized",
           "max abs(u_param - u_rebuild) (rad/s)", "max abs(u) (rad/s)", "steps not compared"], rows,
          f"5. Parametrized problem against a constant problem rebuilt every step, N = 3, same {sc.n_steps}-step run")
    print("\nBoth times cover linearize + build/update + solve; the rebuild is solved with the controller's solver and"
          "\noptions, from the same warm start, linearization, P and bounds; the package's solution drives the loop.")


# ---------------------------------------------------------------------------------------------
# Optional profile
# ---------------------------------------------------------------------------------------------


def profile(name: str, n_steps: int = 150, top: int = 30) -> None:
    from contractive_mpc.simulation import simulate

    sc, model = setup()
    ctrl = make_controller(name, model, sc)
    simulate(ctrl, sc, n_steps=5)  # compile outside the profile
    prof = cProfile.Profile()
    prof.enable()
    res = simulate(ctrl, sc, n_steps=n_steps)
    prof.disable()
    print(f"cProfile of simulate({name}, n_steps={n_steps}); median step {np.median(res.solve_time[1:]) * 1e3:.2f} ms"
          " without the profiler's overhead would be lower")
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("cumulative").print_stats(top)
    print(buf.getvalue())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", metavar="ALGORITHM", help="print a cProfile of one run instead of the tables")
    parser.add_argument("--horizons", default=",".join(map(str, HORIZONS)),
                        help="comma-separated horizons of section 4 (default %(default)s)")
    parser.add_argument("--first-solve-child", metavar="ALGORITHM", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.first_solve_child:
        print(json.dumps(first_solve_child(args.first_solve_child)))
        return
    if args.profile:
        profile(args.profile)
        return

    start = time.perf_counter()
    machine_info()
    sc, model = setup()
    names = list(STEP_TARGET_MS)
    section_step_time(sc, model, names)
    section_first_solve(sc, model, names)
    section_runs(sc, model, names)
    section_horizon(sc, model, names, [int(n) for n in args.horizons.split(",")])
    section_rebuild(sc, model, ["plain", "contractive"])
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg()) if hasattr(os, "getloadavg") else "n/a"
    print(f"\nTotal benchmark time: {time.perf_counter() - start:.0f} s; load average at the end: {load}")


if __name__ == "__main__":
    main()
