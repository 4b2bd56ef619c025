"""Issue 19's speed targets (and issue 12's tables) in one run: the algorithms against the package's IPOPT baseline.

Run from the repository root::

    .venv/bin/python benchmarks/bench_speed.py              # every table, about 5 min on 2 cores
    .venv/bin/python benchmarks/bench_speed.py --targets    # table A and the targets only
    .venv/bin/python benchmarks/bench_speed.py --quick      # one round, shorter runs: a smoke test
    .venv/bin/python benchmarks/bench_speed.py --compiled false   # rollout Jacobians on CasADi's VM

Everything is measured in this one process, on the Sec. 5.1 maneuver (``climb_forward_land(0)``), with the
rollout Jacobians compiled ahead (``DiscreteModel.compile_rollouts``; the first run of a horizon compiles
for a few seconds, later runs load the cache) and every BLAS library pinned to one thread
(``contractive_mpc.threads.pin_blas_threads``):

A. CPU time (``time.process_time``) and wall time of every control step, at N = 3 and N = 10, for the IPOPT
   baseline (``contractive_mpc/baselines/ipopt.py``), the four algorithms as built by default (the fast route
   of ``algorithms/fast.py`` where it applies), the same with ``CONTRACTIVE_MPC_FAST_ROUTE=0`` (the cvxpy path, the
   package before issue 19: "today" of the issue's targets) and plain NMPC at N = 15: full 350-step runs (35 s
   of flight), the first ``WARMUP`` steps excluded (terminal weights of new headings, first solves). Per run
   the median, the mean and the 90th percentile of the steps; of ``ROUNDS`` runs taken in turn (round-robin,
   so that a burst of other load spoils one round of a case, not all of them) the run with the lowest mean is
   kept. The ratio is IPOPT's mean over the algorithm's. Then issue 19's targets, PASS or FAIL, on means.
B. The per-stage cost of the single-solve algorithms (plain, contractive, tube): the slope of the median CPU
   time per step against N, least squares over ``SLOPE_HORIZONS``.
C. The 35 s maneuver flown by the iterated controller (controller built and compiled beforehand): the wall
   time of ``simulate``.

The last column of table A counts the passes' routes (``SolveResult.iteration_paths``: "qp", "sqp" the fast
route's cone solve, "socp" Clarabel; ``path`` for a single-pass algorithm). The script prints Markdown
tables with PASS/FAIL next to each target; it asserts nothing.
"""

from __future__ import annotations

import argparse
import collections
import os
import sys
import time

import numpy as np
from _machine import available_gb, package_revision, print_machine_section  # benchmarks/ is sys.path[0] as a script
from _report import table, verdict

ALGORITHMS = ("plain", "contractive", "tube", "iterated")
HORIZONS = (3, 10)  # table A
# Table A's cases beyond (N, algorithm) by default and IPOPT: the cvxpy path ("today"), plain NMPC at N = 15.
CVXPY_CASES = ((3, "plain"), (3, "tube"), (3, "iterated"), (10, "iterated"))
EXTRA_CASES = ((15, "plain"),)
RUN_STEPS = 350  # 35 s of Sec. 5.1 (touchdown at 35 s)
WARMUP = 10  # steps excluded at the start of every run
ROUNDS = 3
SLOPE_HORIZONS = (10, 20, 30, 50)  # table B
SLOPE_STEPS = 60
# Issue 19: speed-up over IPOPT on means (CPU per step, same N); the stretch target in ms; issue 12's per-stage
# cost and maneuver wall time (tables B and C).
SPEEDUP_TARGETS = {(3, "iterated"): 10.0, (10, "iterated"): 10.0}
STRETCH_MS = 0.5
PER_STAGE_TARGET_US = 100.0
MANEUVER_TARGET_S = 0.6
BIG_COMPILE_GB = 4.0  # cvxpy's first compile of the tube problem at N = 50 peaks at about 1.4 GB


class Timed:
    """A controller for ``simulate`` that records the CPU and wall time of every ``solve`` and how it was solved."""

    def __init__(self, ctrl):
        self.ctrl = ctrl
        self.model, self.horizon, self.name = ctrl.model, ctrl.horizon, ctrl.name
        self.cpu, self.wall, self.paths, self.passes = [], [], [], []

    def reset(self) -> None:
        self.ctrl.reset()
        self.cpu, self.wall, self.paths, self.passes = [], [], [], []

    def solve(self, x, x_ref, u_ref, d):
        c, w = time.process_time(), time.perf_counter()
        res = self.ctrl.solve(x, x_ref, u_ref, d)
        self.wall.append(time.perf_counter() - w)
        self.cpu.append(time.process_time() - c)
        self.paths.extend(getattr(res, "iteration_paths", ()) or (getattr(res, "path", None),))
        self.passes.append(int(getattr(res, "iterations", 1)))
        return res


def make(name: str, model, sc, N: int, fast: bool = True):
    """A controller as built by default; ``fast=False``: with ``CONTRACTIVE_MPC_FAST_ROUTE=0`` (the cvxpy path)."""
    from contractive_mpc import ALGORITHMS as CLASSES
    from contractive_mpc.algorithms.fast import ROUTE_ENV
    from contractive_mpc.baselines.ipopt import IpoptNMPC

    if name == "ipopt":
        return IpoptNMPC(model, sc.Q, sc.R, horizon=N)
    kwargs = {"wind_bound": sc.wind_bound} if name in ("tube", "iterated") else {}
    saved = os.environ.get(ROUTE_ENV)
    os.environ[ROUTE_ENV] = "1" if fast else "0"
    try:
        ctrl = CLASSES[name](model, sc.Q, sc.R, horizon=N, **kwargs)
        ctrl.fast_route()  # the route is decided now, under this setting
    finally:
        if saved is None:
            os.environ.pop(ROUTE_ENV)
        else:
            os.environ[ROUTE_ENV] = saved
    return ctrl


def route(timed: Timed) -> str:
    """How a case's passes are solved: the fast route, the cvxpy path, or IPOPT."""
    fast_route = getattr(timed.ctrl, "fast_route", None)
    if fast_route is None:
        return "CasADi + IPOPT"
    return "fast route" if fast_route() is not None else "cvxpy path"


def run(timed: Timed, sc, n_steps: int) -> dict:
    from contractive_mpc.simulation import simulate

    res = simulate(timed, sc, n_steps=n_steps)
    cpu, wall = np.asarray(timed.cpu[WARMUP:]) * 1e3, np.asarray(timed.wall[WARMUP:]) * 1e3
    return {"cpu": float(np.median(cpu)), "wall": float(np.median(wall)), "passes": float(np.mean(timed.passes)),
            "cpu_mean": float(np.mean(cpu)), "cpu_p90": float(np.percentile(cpu, 90)),
            "wall_mean": float(np.mean(wall)), "wall_p90": float(np.percentile(wall, 90)),
            "paths": collections.Counter(timed.paths[WARMUP:]), "steps": len(timed.cpu),
            "bad": int(np.sum(res.status != "optimal")) + int(np.sum(res.fallback)), "error": res.error}


def path_share(counter: collections.Counter) -> str:
    if not counter or set(counter) == {None}:
        return "n/a"
    total = sum(counter.values())
    return ", ".join(f"{k} {v / total:.0%}" for k, v in counter.most_common())


def section_targets(model, sc, horizons, rounds, steps) -> dict:
    cases = [(N, name, True) for N in horizons for name in ("ipopt", *ALGORITHMS)]
    cases += [(N, name, False) for N, name in CVXPY_CASES if N in horizons]
    cases += [(N, name, True) for N, name in EXTRA_CASES]
    timed = {case: Timed(make(case[1], model, sc, case[0], case[2])) for case in cases}
    best: dict = {}
    for _ in range(rounds):
        for case in cases:
            out = run(timed[case], sc, steps)
            if case not in best or out["cpu_mean"] < best[case]["cpu_mean"]:
                best[case] = out
    rows = []
    for N, name, fast in sorted(cases, key=lambda c: (c[0], c[1] != "ipopt", ALGORITHMS.index(c[1]) if c[1] in
                                                                  ALGORITHMS else -1, not c[2])):
        b = best[N, name, fast]
        ipopt = best.get((N, "ipopt", True))
        note = f" ({b['error']})" if b["error"] else ""
        ratio = f"{ipopt['cpu_mean'] / b['cpu_mean']:.2f}" if ipopt and name != "ipopt" else "-"
        rows.append([name + note, route(timed[N, name, fast]), N, f"{b['cpu']:.2f}", f"{b['cpu_mean']:.2f}",
                     f"{b['cpu_p90']:.2f}", f"{b['wall']:.2f}", f"{b['wall_mean']:.2f}", f"{b['wall_p90']:.2f}",
                     f"{b['passes']:.2f}", b["bad"], ratio, path_share(b["paths"])])
    table(["algorithm", "route", "N", "CPU median (ms)", "CPU mean (ms)", "CPU p90 (ms)", "wall median (ms)",
           "wall mean (ms)", "wall p90 (ms)", "passes/step", "non-optimal + fallback", "IPOPT mean / mean",
           "passes by route"], rows,
          f"A. CPU and wall time per control step, Sec. 5.1, {steps}-step runs, steps {WARMUP}+ "
          f"(of {rounds} rounds the run with the lowest mean CPU)")
    section_issue19(best)
    return best


def section_issue19(best: dict) -> None:
    """Issue 19's targets on means, from table A's runs."""
    def mean(N, name, fast=True):
        b = best.get((N, name, fast))
        return None if b is None else b["cpu_mean"]

    rows = []
    it3, pl15 = mean(3, "iterated"), mean(15, "plain")
    if None not in (it3, pl15):
        rows.append(["iterated N = 3 (defaults) no dearer than plain N = 15", f"{it3:.3f} / {pl15:.3f} ms",
                     "<= 1", f"{it3 / pl15:.2f}", verdict(it3 <= pl15)])
    for N in (3, 10):
        it, ip = mean(N, "iterated"), mean(N, "ipopt")
        if None not in (it, ip):
            target = SPEEDUP_TARGETS[N, "iterated"]
            rows.append([f"iterated N = {N} >= {target:g}x below IPOPT N = {N}", f"{ip:.3f} / {it:.3f} ms",
                         f">= {target:g}", f"{ip / it:.2f}", verdict(ip / it >= target)])
    if it3 is not None:
        rows.append(["stretch: iterated N = 3 <= 0.5 ms a step", f"{it3:.3f} ms", f"<= {STRETCH_MS:g}", "-",
                     verdict(it3 <= STRETCH_MS)])
    for name in ("plain", "tube", "iterated"):
        now, today = mean(3, name), mean(3, name, False)
        if None not in (now, today):
            rows.append([f"{name} N = 3 not slower than today (the cvxpy path)", f"{now:.3f} / {today:.3f} ms",
                         "<= 1", f"{now / today:.2f}", verdict(now <= today)])
    table(["target (issue 19, CPU means over steps 10+)", "measured", "target", "ratio", "result"], rows,
          "Issue 19's targets, from table A (one run)")


def section_slope(model, sc, horizons, rounds, steps) -> None:
    cases = [(name, N) for name in ("plain", "contractive", "tube") for N in horizons]
    timed = {}
    for name, N in cases:
        if name == "tube" and N >= 50 and available_gb() < BIG_COMPILE_GB:
            print(f"  tube N = {N}: skipped, {available_gb():.1f} GB available < {BIG_COMPILE_GB:g} GB")
            continue
        timed[name, N] = Timed(make(name, model, sc, N))
    best: dict = {}
    for _ in range(rounds):
        for case, t in timed.items():
            out = run(t, sc, steps)
            best[case] = min(best.get(case, np.inf), out["cpu"])
    rows = []
    for name in ("plain", "contractive", "tube"):
        Ns = [N for N in horizons if (name, N) in best]
        if len(Ns) < 2:
            rows.append([name, *(["skipped"] * len(horizons)), "n/a", "n/a", "n/a"])
            continue
        t = np.array([best[name, N] for N in Ns])
        slope, fixed = np.polyfit(Ns, t, 1)
        rows.append([name, *(f"{best[name, N]:.2f}" if (name, N) in best else "skipped" for N in horizons),
                     f"{slope * 1e3:.0f}", f"{fixed:.2f}", verdict(slope * 1e3 <= PER_STAGE_TARGET_US)])
    table(["algorithm", *(f"N={N} (ms)" for N in horizons), "per stage (us)", "fixed (ms)",
           f"per stage <= {PER_STAGE_TARGET_US:g} us"], rows,
          f"B. Per-stage cost: CPU median per step against N, least-squares line over N = "
          f"{', '.join(map(str, horizons))} ({steps}-step runs, best of {rounds})")


def section_maneuver(model, sc, rounds, steps) -> None:
    from contractive_mpc.simulation import simulate

    ctrl = make("iterated", model, sc, 3)
    simulate(ctrl, sc, n_steps=5)  # compile the cvxpy problem outside the clock
    walls, cpus = [], []
    for _ in range(rounds):
        c, w = time.process_time(), time.perf_counter()
        res = simulate(ctrl, sc, n_steps=steps)
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    note = f" ({res.error})" if res.error else ""
    result = verdict(min(walls) <= MANEUVER_TARGET_S) + note if steps == RUN_STEPS else "n/a (shorter run)"
    table(["controller", "steps", "wall, best (s)", "wall, median (s)", "CPU, median (s)", "target", "result"],
          [["iterated, N = 3", steps, f"{min(walls):.2f}", f"{np.median(walls):.2f}", f"{np.median(cpus):.2f}",
            f"<= {MANEUVER_TARGET_S:g} s", result]],
          f"C. The {steps * sc.Ts:g} s maneuver of Sec. 5.1 flown by the iterated controller (built beforehand)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one round of shorter runs (a smoke test)")
    parser.add_argument("--compiled", choices=("true", "auto", "false"), default="true",
                        help="DiscreteModel(compiled=...) for the rollout Jacobians (default: true, compiled ahead)")
    parser.add_argument("--no-pin", action="store_true", help="leave the BLAS thread counts as they are")
    parser.add_argument("--targets", action="store_true", help="table A and issue 19's targets only")
    args = parser.parse_args()

    from contractive_mpc import DiscreteModel, Quadcopter
    from contractive_mpc.scenarios import climb_forward_land
    from contractive_mpc.threads import blas_threads, pin_blas_threads

    start = time.perf_counter()
    rounds, steps, slope_steps = (1, 120, 30) if args.quick else (ROUNDS, RUN_STEPS, SLOPE_STEPS)
    print_machine_section(f"- package: {package_revision()}")
    sc = climb_forward_land(0)
    model = DiscreteModel(Quadcopter(), compiled={"true": True, "auto": "auto", "false": False}[args.compiled])
    if args.compiled == "true":
        t = time.perf_counter()
        modes = model.compile_rollouts(sorted({*HORIZONS, *SLOPE_HORIZONS, *(N for N, _ in EXTRA_CASES)}))
        print(f"- rollout Jacobians: {modes} (ready in {time.perf_counter() - t:.1f} s)")
    else:
        print(f"- rollout Jacobians: DiscreteModel(compiled={args.compiled!r})")
    np.ones((2, 2)) @ np.ones((2, 2))
    if not args.no_pin:
        pin_blas_threads(1)
    print(f"- BLAS threads: {sorted(set(blas_threads().values()))} ({'pinned' if not args.no_pin else 'as found'})")
    sys.stdout.flush()

    section_targets(model, sc, HORIZONS, rounds, steps)
    if not args.targets:
        section_slope(model, sc, SLOPE_HORIZONS, rounds, slope_steps)
        section_maneuver(model, sc, rounds, steps)
    print(f"- process CPU time {time.process_time():.0f} s of {time.perf_counter() - start:.0f} s wall "
          "(the rest: other processes on the shared host, and the compiler's child processes)")
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg()) if hasattr(os, "getloadavg") else "n/a"
    print(f"\nTotal benchmark time: {time.perf_counter() - start:.0f} s; load average at the end: {load}")


if __name__ == "__main__":
    main()
