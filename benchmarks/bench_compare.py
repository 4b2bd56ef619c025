"""Sec. 5.3 benchmarks: the paper's algorithms against CasADi + IPOPT and Cannon et al. (2011), one process.

Run from the repository root::

    PYTHONPATH=. .venv/bin/python benchmarks/bench_compare.py            # every table, about 15 min on 2 cores
    PYTHONPATH=. .venv/bin/python benchmarks/bench_compare.py --quick    # shorter runs, a smoke test
    PYTHONPATH=. .venv/bin/python benchmarks/bench_compare.py --sections 3,4   # some sections only

Everything runs sequentially in this one process (no parallel workers), so the times of one
table were taken under the same conditions and their ratios compare like with like. The
script prints Markdown tables and a PASS/FAIL next to each target of the issue; it asserts
nothing. Sections:

1. accuracy and compute at each N on the full Sec. 5.1 maneuver (every algorithm flies the
   same wind seeds): RMS and max position error, median / p95 time per step, solves per
   step, fallbacks, and the time relative to the iterated robust NMPC at N = 3;
2. the targets: iterated N = 3 against IPOPT at N = 3 (>= 5x faster) and against IPOPT at the
   horizon IPOPT needs to match its tracking error (>= 20x faster); Cannon et al. against
   the iterated robust NMPC next to the paper's "three or four times";
3. per-step time against the horizon (3 to 50) for every algorithm, and the ratio to IPOPT
   at the same N;
4. modelling-layer overhead: wall time of one convex solve (``ctrl.optimize`` in place on the
   default direct backend, ``Problem.solve`` otherwise) against the time spent inside the
   solver and the solver's own report, and for IPOPT the step against CasADi's evaluations.

Per-step times are ``SolveResult.solve_time`` (linearization, solves, bookkeeping), step 0
(compilation) excluded.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import numpy as np
from _machine import print_machine_section  # benchmarks/ is sys.path[0] when run as a script
from _report import table, verdict

HORIZONS = (3, 5, 10, 20, 50)  # section 3
# Cannon et al.: cvxpy's compilation of the parametrized problem needs about 5 GB of memory and
# 20 s at N = 10 (growing with N), and with the LQ feedback the problem is infeasible at every
# step from N = 10 on (cannon.py docstring): timed at N <= 5 only.
SCALING_HORIZONS = {"cannon": (3, 5), "cannon K=0": (3, 5)}
ACCURACY_SEEDS = (0, 1)  # section 1
IPOPT_ACCURACY_HORIZONS = (3, 5, 10, 20, 50)
PLAIN_ACCURACY_HORIZONS = (3, 5, 10, 20)
SCALING_STEPS = 60  # section 3: the same short run for every N
TARGET_N3 = 5.0  # iterated N = 3 at least this many times faster than IPOPT at N = 3
TARGET_MATCHED = 20.0  # ... and than IPOPT at the horizon that matches its tracking error
PAPER_CANNON = "3-4"

# (label, algorithm, controller options)
VARIANTS = {
    "iterated": ("iterated", {}),
    "tube": ("tube", {}),
    "contractive": ("contractive", {}),
    "plain": ("plain", {}),
    "cannon": ("cannon", {}),
    "cannon K=0": ("cannon", {"feedback": "none"}),
    "ipopt": ("ipopt", {}),
    "ipopt +mult": ("ipopt", {"warm_start_multipliers": True}),
}


# ---------------------------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------------------------


_SOLVER_CALLS: list[float] = []  # wall time of every call into the solver (Clarabel's solve_via_data), s


def _time_solver_calls() -> None:
    """Time cvxpy's call into Clarabel itself (``CLARABEL.solve_via_data``), once per process."""
    from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import CLARABEL

    if getattr(CLARABEL.solve_via_data, "_timed", False):
        return
    original = CLARABEL.solve_via_data

    def timed(self, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return original(self, *args, **kwargs)
        finally:
            _SOLVER_CALLS.append(time.perf_counter() - t0)

    timed._timed = True
    CLARABEL.solve_via_data = timed


def instrument(ctrl) -> list:
    """Record, for every convex solve of a cvxpy controller, three times in s.

    The wall time of ``Problem.solve``, the solver's own report
    (``problem.solver_stats.solve_time``) and the wall time of cvxpy's call into the solver
    (``solve_via_data``); NaN where a solve produced none.
    """
    records: list[tuple[float, float, float]] = []
    if not hasattr(ctrl, "optimize"):
        return records
    _time_solver_calls()
    original = ctrl.optimize

    def timed():
        n = len(_SOLVER_CALLS)
        t0 = time.perf_counter()
        outcome = original()
        wall = time.perf_counter() - t0
        if getattr(ctrl, "backend", "cvxpy") == "direct":  # backends.direct: the solver driven in place
            own, call = float("nan"), outcome.solver_time
        else:
            stats = ctrl.problem.solver_stats
            own = stats.solve_time if stats is not None and stats.solve_time is not None else float("nan")
            call = _SOLVER_CALLS[-1] if len(_SOLVER_CALLS) > n else float("nan")
        records.append((wall, float(own), call))
        return outcome

    ctrl.optimize = timed
    return records


class IpoptTimes:
    """Wrap an IpoptNMPC to record, per step, (step wall, CasADi's function evaluations, NaN) in s.

    CasADi reports the wall time of its evaluations of the NLP functions (``t_wall_nlp_f``,
    ``_g``, ``_grad_f``, ``_jac_g``, ``_hess_l``); the rest of a step is IPOPT itself (KKT
    factorizations with MUMPS, line search) and the Python around it.
    """

    def __init__(self, ctrl):
        self.ctrl, self.model, self.horizon, self.name = ctrl, ctrl.model, ctrl.horizon, ctrl.name
        self.records: list[tuple[float, float, float]] = []

    def reset(self):
        self.ctrl.reset()

    def solve(self, *args):
        res = self.ctrl.solve(*args)
        stats = self.ctrl.last_stats
        evals = sum(float(v) for k, v in stats.items() if k.startswith("t_wall_nlp_"))
        self.records.append((res.solve_time, evals, float("nan")))
        return res


_CONTROLLERS: dict = {}


def controller(label: str, N: int, model):
    """The controller of a variant at horizon N and its solve records, built once per process.

    ``simulate`` resets the warm start before every run; the compiled problem is kept (the
    Cannon problem takes about 20 s to compile at N = 10 on this machine).
    """
    from contractive_mpc.compare import make_controller
    from contractive_mpc.scenarios import climb_forward_land

    if (label, N) not in _CONTROLLERS:
        algorithm, options = VARIANTS[label]
        ctrl = make_controller(algorithm, model, climb_forward_land(0), N, **options)
        if algorithm == "ipopt":
            ctrl = IpoptTimes(ctrl)
            records = ctrl.records
        else:
            records = instrument(ctrl)
        _CONTROLLERS[label, N] = (ctrl, records)
    return _CONTROLLERS[label, N]


def run(label: str, N: int, *, seed: int = 0, n_steps: int | None = None, model=None) -> dict:
    """One closed loop of a variant; per-step statistics (ms) with step 0 excluded."""
    from contractive_mpc.scenarios import climb_forward_land
    from contractive_mpc.simulation import simulate

    algorithm, _ = VARIANTS[label]
    sc = climb_forward_land(seed)  # Q, R and the 1 N wind bound are those of every seed
    ctrl, records = controller(label, N, model)
    records.clear()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = simulate(ctrl, sc, n_steps=n_steps)
    t = np.asarray(res.solve_time[1:]) * 1e3
    s = res.summary()
    rec = np.array(records[1:], dtype=float).reshape(-1, 3)  # step 0 (compilation) excluded
    return {
        "label": label, "N": N, "steps": res.n_steps, "error": res.error, "fallbacks": res.fallback_count,
        "rms": s["rms_position_error"], "max": s["max_position_error"],
        "median_ms": float(np.median(t)) if t.size else np.nan,
        "p95_ms": float(np.percentile(t, 95)) if t.size else np.nan,
        "solves": float(np.mean(res.iterations)), "records": rec,
    }


def fmt(v, digits=2) -> str:
    return "n/a" if v is None or not np.isfinite(v) else f"{v:.{digits}f}"


def note(r) -> str:
    parts = []
    if r["error"]:
        parts.append(f"stopped at step {r['steps']}")
    if r["fallbacks"]:
        parts.append(f"{r['fallbacks']} fallbacks")
    return "; ".join(parts)


# ---------------------------------------------------------------------------------------------
# Sections
# ---------------------------------------------------------------------------------------------


def section_accuracy(model, seeds, n_steps) -> dict:
    plan = [("iterated", 3), ("cannon", 3), ("cannon", 4)]
    plan += [("plain", N) for N in PLAIN_ACCURACY_HORIZONS]
    plan += [("ipopt", N) for N in IPOPT_ACCURACY_HORIZONS]
    agg = {}
    for label, N in plan:
        runs = [run(label, N, seed=s, n_steps=n_steps, model=model) for s in seeds]
        times = [r["median_ms"] for r in runs]
        agg[label, N] = {
            "rms": float(np.mean([r["rms"] for r in runs])), "max": float(np.max([r["max"] for r in runs])),
            "median_ms": float(np.median(times)), "p95_ms": float(np.median([r["p95_ms"] for r in runs])),
            "solves": float(np.mean([r["solves"] for r in runs])), "fallbacks": sum(r["fallbacks"] for r in runs),
            "note": "; ".join(n for n in (note(r) for r in runs) if n),
        }
    ref = agg["iterated", 3]
    rows = [[label, N, fmt(a["rms"], 3), fmt(a["max"], 3), fmt(a["median_ms"]), fmt(a["p95_ms"]), fmt(a["solves"]),
             a["fallbacks"], fmt(a["median_ms"] / ref["median_ms"]), a["note"]] for (label, N), a in agg.items()]
    steps = "full maneuver" if n_steps is None else f"{n_steps} steps"
    table(["algorithm", "N", "RMS err (m)", "max err (m)", "median (ms)", "p95 (ms)", "solves/step", "fallbacks",
           "time / iterated N=3", "note"], rows,
          f"1. Accuracy and compute at each N, Sec. 5.1 ({steps}, seeds {list(seeds)}, 1 N wind; means over seeds)")
    return agg


def section_targets(agg) -> None:
    ref = agg["iterated", 3]
    ip3 = agg["ipopt", 3]
    r3 = ip3["median_ms"] / ref["median_ms"]
    from contractive_mpc import compare

    tol = compare.EQUAL_ACCURACY_TOLERANCE
    match = next((N for N in IPOPT_ACCURACY_HORIZONS if agg["ipopt", N]["rms"] <= ref["rms"] * (1 + tol)), None)
    rows = [["IPOPT N=3 / iterated N=3", fmt(ip3["median_ms"]), fmt(ref["median_ms"]), fmt(r3), f">= {TARGET_N3:g}",
             verdict(r3 >= TARGET_N3)]]
    if match is None:
        best = min(IPOPT_ACCURACY_HORIZONS, key=lambda N: agg["ipopt", N]["rms"])
        rows.append([f"IPOPT at matching N: none up to N={IPOPT_ACCURACY_HORIZONS[-1]} (best RMS "
                     f"{agg['ipopt', best]['rms']:.3f} m at N={best} vs {ref['rms']:.3f} m)", "", "", "",
                     f">= {TARGET_MATCHED:g}", "n/a"])
    else:
        rm = agg["ipopt", match]["median_ms"] / ref["median_ms"]
        rows.append([f"IPOPT N={match} (first N with RMS <= {ref['rms']:.3f} m + {100 * tol:g} %) / iterated N=3",
                     fmt(agg["ipopt", match]["median_ms"]), fmt(ref["median_ms"]), fmt(rm), f">= {TARGET_MATCHED:g}",
                     verdict(rm >= TARGET_MATCHED)])
    for N in (3, 4):
        c = agg["cannon", N]
        rows.append([f"Cannon et al. N={N} / iterated N=3", fmt(c["median_ms"]), fmt(ref["median_ms"]),
                     fmt(c["median_ms"] / ref["median_ms"]), f"paper: {PAPER_CANNON}", "(reported)"])
    table(["ratio", "peer median (ms)", "iterated median (ms)", "ratio", "target", "result"], rows,
          "2. Targets: per-step time ratios from section 1 (same process, same seeds)")


def section_scaling(model, n_steps) -> dict:
    med = {}
    notes = []
    for label in VARIANTS:
        for N in HORIZONS:
            if N not in SCALING_HORIZONS.get(label, HORIZONS):
                med[label, N] = float("nan")
                continue
            r = run(label, N, n_steps=n_steps, model=model)
            med[label, N] = r["median_ms"]
            if note(r):
                notes.append(f"{label} N={N}: {note(r)}")
    rows = [[label, *(fmt(med[label, N]) for N in HORIZONS), fmt(med[label, 50] / med[label, 3])] for label in VARIANTS]
    table(["algorithm", *(f"N={N} (ms)" for N in HORIZONS), "N=50 / N=3"], rows,
          f"3. Median time per step against N ({n_steps}-step runs of Sec. 5.1, seed 0, step 0 excluded; "
          "n/a: not run)")
    rows = [[label, *(fmt(med["ipopt", N] / med[label, N]) for N in HORIZONS)] for label in VARIANTS]
    table(["algorithm", *(f"N={N}" for N in HORIZONS)], rows,
          "3b. IPOPT time / algorithm time at the same N (> 1: faster than IPOPT)")
    for n in notes:
        print(f"- {n}")
    return med


def section_overhead(model, n_steps) -> None:
    rows = []
    for label in ("plain", "contractive", "tube", "iterated", "cannon", "ipopt"):
        for N in (3, 5) if label == "cannon" else (3, 50):
            r = run(label, N, n_steps=n_steps, model=model)
            rec = r["records"]
            if rec.size == 0:
                continue
            wall = rec[:, 0] * 1e3
            if label == "ipopt":
                evals = rec[:, 1] * 1e3
                rows.append([label, N, "step", fmt(np.median(wall)), "n/a", "n/a",
                             f"CasADi evaluations {fmt(np.median(evals))} ms, IPOPT + Python "
                             f"{fmt(np.median(wall - evals))} ms", fmt(r["median_ms"])])
                continue
            own, call = rec[:, 1] * 1e3, rec[:, 2] * 1e3
            overhead = wall - call
            share = 100 * np.median(overhead / wall)
            direct = getattr(controller(label, N, model)[0], "backend", "") == "direct"
            timed = "optimize (in place)" if direct else "Problem.solve"
            rows.append([label, N, timed, fmt(np.median(wall)), fmt(np.nanmedian(own)), fmt(np.median(call)),
                         f"{fmt(np.median(overhead))} ms ({share:.0f} %)", fmt(r["median_ms"])])
    table(["algorithm", "N", "timed", "wall (ms)", "solver's own time (ms)", "solver call (ms)",
           "modelling overhead = wall - solver call", "step median (ms)"], rows,
          f"4. Modelling-layer overhead per solve: medians over the solves of {n_steps}-step runs (seed 0; Cannon "
          "at N <= 5, see section 3)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs and one seed: a smoke test")
    parser.add_argument("--sections", default="1,2,3,4", help="comma-separated sections to run (2 needs 1)")
    args = parser.parse_args()
    sections = {s.strip() for s in args.sections.split(",")}
    from contractive_mpc import DiscreteModel, Quadcopter

    start = time.perf_counter()
    print_machine_section()
    model = DiscreteModel(Quadcopter())
    seeds = ACCURACY_SEEDS[:1] if args.quick else ACCURACY_SEEDS
    if "1" in sections or "2" in sections:
        agg = section_accuracy(model, seeds, 60 if args.quick else None)
        section_targets(agg)
    if "3" in sections:
        section_scaling(model, 20 if args.quick else SCALING_STEPS)
    if "4" in sections:
        section_overhead(model, 20 if args.quick else SCALING_STEPS)
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg()) if hasattr(os, "getloadavg") else "n/a"
    print(f"\nTotal benchmark time: {time.perf_counter() - start:.0f} s; load average at the end: {load}")


if __name__ == "__main__":
    main()
