"""Issue 12's speed targets in one run: the four algorithms against the package's CasADi + IPOPT baseline.

Run from the repository root::

    .venv/bin/python benchmarks/bench_speed.py              # every table, about 3 min on 2 cores
    .venv/bin/python benchmarks/bench_speed.py --quick      # one round, shorter runs: a smoke test
    .venv/bin/python benchmarks/bench_speed.py --compiled false   # rollout Jacobians on CasADi's VM

Everything is measured in this one process, on the Sec. 5.1 maneuver (``climb_forward_land(0)``), with the
rollout Jacobians compiled ahead (``DiscreteModel.compile_rollouts``; the first run of a horizon compiles
for a few seconds, later runs load the cache) and every BLAS library pinned to one thread
(``contractive_mpc.threads.pin_blas_threads``):

A. CPU time (``time.process_time``) and wall time of every control step, at N = 3 and N = 10, for the IPOPT
   baseline (``contractive_mpc/baselines/ipopt.py``) and the four algorithms: full 350-step runs (35 s of
   flight), the first ``WARMUP`` steps excluded (terminal weights of new headings, first solves), the median
   per run, the lowest median of ``ROUNDS`` runs taken in turn (round-robin, so that a burst of other load
   spoils one round of a case, not all of them). The ratio is IPOPT's median over the algorithm's.
B. The per-stage cost of the single-solve algorithms (plain, contractive, tube): the slope of the median CPU
   time per step against N, least squares over ``SLOPE_HORIZONS``.
C. The 35 s maneuver flown by the iterated controller (controller built and compiled beforehand): the wall
   time of ``simulate``.

The last column of table A counts ``SolveResult.path`` (how a step was solved, e.g. "qp" or "socp") when the
result carries it, read with ``getattr``: "n/a" before that field exists. The script prints Markdown tables
with PASS/FAIL next to each target of the issue; it asserts nothing.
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
RUN_STEPS = 350  # 35 s of Sec. 5.1 (touchdown at 35 s)
WARMUP = 10  # steps excluded at the start of every run
ROUNDS = 3
SLOPE_HORIZONS = (10, 20, 30, 50)  # table B
SLOPE_STEPS = 60
# Issue 12: minimum speed-up over IPOPT (CPU per step, same N), per-stage cost, maneuver wall time.
SPEEDUP_TARGETS = {(3, "iterated"): 5.0, (3, "tube"): 8.0, (3, "plain"): 15.0, (10, "iterated"): 5.0}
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
        path = getattr(res, "path", None)
        self.paths.append(path if path is None or isinstance(path, str) else "+".join(map(str, path)))
        self.passes.append(int(getattr(res, "iterations", 1)))
        return res


def make(name: str, model, sc, N: int):
    from contractive_mpc import ALGORITHMS as CLASSES
    from contractive_mpc.baselines.ipopt import IpoptNMPC

    if name == "ipopt":
        return IpoptNMPC(model, sc.Q, sc.R, horizon=N)
    kwargs = {"wind_bound": sc.wind_bound} if name in ("tube", "iterated") else {}
    return CLASSES[name](model, sc.Q, sc.R, horizon=N, **kwargs)


def run(timed: Timed, sc, n_steps: int) -> dict:
    from contractive_mpc.simulation import simulate

    res = simulate(timed, sc, n_steps=n_steps)
    cpu, wall = np.asarray(timed.cpu[WARMUP:]) * 1e3, np.asarray(timed.wall[WARMUP:]) * 1e3
    return {"cpu": float(np.median(cpu)), "wall": float(np.median(wall)), "passes": float(np.mean(timed.passes)),
            "paths": collections.Counter(timed.paths[WARMUP:]), "steps": len(timed.cpu),
            "bad": int(np.sum(res.status != "optimal")) + int(np.sum(res.fallback)), "error": res.error}


def path_share(counter: collections.Counter) -> str:
    if not counter or set(counter) == {None}:
        return "n/a"
    total = sum(counter.values())
    return ", ".join(f"{k} {v / total:.0%}" for k, v in counter.most_common())


def section_targets(model, sc, horizons, rounds, steps) -> dict:
    cases = [(N, name) for N in horizons for name in ("ipopt", *ALGORITHMS)]
    timed = {case: Timed(make(case[1], model, sc, case[0])) for case in cases}
    best: dict = {}
    for _ in range(rounds):
        for case in cases:
            out = run(timed[case], sc, steps)
            if case not in best or out["cpu"] < best[case]["cpu"]:
                best[case] = out
    rows = []
    for N, name in cases:
        b, ipopt = best[N, name], best[N, "ipopt"]
        ratio = ipopt["cpu"] / b["cpu"]
        target = SPEEDUP_TARGETS.get((N, name))
        note = f" ({b['error']})" if b["error"] else ""
        rows.append([name, N, f"{b['cpu']:.2f}", f"{b['wall']:.2f}", f"{b['wall'] / b['cpu']:.2f}",
                     f"{b['passes']:.2f}", b["bad"], f"{ratio:.2f}" if name != "ipopt" else "1.00",
                     f">= {target:g}" if target else "-",
                     (verdict(ratio >= target) if target else "-") + note, path_share(b["paths"])])
    table(["algorithm", "N", "CPU median (ms)", "wall median (ms)", "wall / CPU", "passes/step",
           "non-optimal + fallback", "IPOPT CPU / CPU", "target", "result", "path"], rows,
          f"A. CPU time per control step against IPOPT, Sec. 5.1, {steps}-step runs, steps {WARMUP}+ "
          f"(best median of {rounds} rounds)")
    return best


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
        modes = model.compile_rollouts(sorted({*HORIZONS, *SLOPE_HORIZONS}))
        print(f"- rollout Jacobians: {modes} (ready in {time.perf_counter() - t:.1f} s)")
    else:
        print(f"- rollout Jacobians: DiscreteModel(compiled={args.compiled!r})")
    np.ones((2, 2)) @ np.ones((2, 2))
    if not args.no_pin:
        pin_blas_threads(1)
    print(f"- BLAS threads: {sorted(set(blas_threads().values()))} ({'pinned' if not args.no_pin else 'as found'})")
    sys.stdout.flush()

    section_targets(model, sc, HORIZONS, rounds, steps)
    section_slope(model, sc, SLOPE_HORIZONS, rounds, slope_steps)
    section_maneuver(model, sc, rounds, steps)
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg()) if hasattr(os, "getloadavg") else "n/a"
    print(f"\nTotal benchmark time: {time.perf_counter() - start:.0f} s; load average at the end: {load}")


if __name__ == "__main__":
    main()
