"""Where one step of the iterated controller spends its CPU time (issues 12 and 19), part by part.

Run from the repository root::

    .venv/bin/python benchmarks/bench_step_parts.py            # N = 3 and 10, both bounds readings, about 1 min
    .venv/bin/python benchmarks/bench_step_parts.py --quick    # 100 steps, N = 3 only
    .venv/bin/python benchmarks/bench_step_parts.py --cvxpy    # the same on the cvxpy path

The iterated controller (Algorithm 2 around problem (22), the package's defaults otherwise: the fast route of
``algorithms/fast.py``; rollout Jacobians and the fast route's functions compiled beforehand, BLAS pinned to
one thread) flies Sec. 5.1 (``climb_forward_land(0)``, 350 steps after a 20-step warm-up and ``reset()``).
Methods of the package are wrapped with a CPU-time counter (``time.process_time``); a wrapped method called
inside another is counted in both, so the rows overlap (``solve_pass`` holds the fast pass's solve, which
holds the cone solve). Printed: CPU per step, calls per step and CPU per call of each part, the step's total,
and one pass on the fast route without its cone solve: the linearization, the bounds and ``solve_pass``
of a pass, less the cone solves, per pass. The counters inflate these rows; issue 19's target (<= 100 us a
pass at N = 3 without the cone solve) is read from the last table instead: every pass of the loop replayed
without counters, by the route that settled it (a pass the box QP settled has no cone solve). ``--cvxpy`` measures
the cvxpy path instead (``CONTRACTIVE_MPC_FAST_ROUTE=0``). The wrappers themselves cost about 1 us a call. The
script asserts nothing.
"""

from __future__ import annotations

import argparse
import collections
import time

from _machine import package_revision, print_machine_section  # benchmarks/ is sys.path[0] when run as a script
from _report import table


def parts():
    """``(label, owner, attribute name)`` of the wrapped parts, outermost first."""
    from contractive_mpc import IteratedRobustNMPC
    from contractive_mpc.algorithms import base, fast, tube
    from contractive_mpc.algorithms.backends import screening
    from contractive_mpc.fastpath import conefunction, conesolve, fastpass, passdata, tubefunction

    return [
        ("step (IteratedRobustNMPC.solve)", IteratedRobustNMPC, "solve"),
        ("check_inputs", base.ConvexController, "check_inputs"),
        ("linearize (rollout Jacobians)", base.ConvexController, "linearize"),
        ("bounds_at (J0, J0^Delta)", tube.TubeRobustNMPC, "bounds_at"),
        ("  fast route: pass data (terminal weight, pass function)", fast.FastRoute, "data"),
        ("    pass function call", passdata.PassFunction, "__call__"),
        ("pass: solve_pass", base.ConvexController, "solve_pass"),
        ("  fast pass: the box QP, cone checks, cone solve", fastpass.FastPass, "solve"),
        ("    cone solve on the condensed inputs (sequential QP)", conesolve, "solve"),
        ("      cone function call (per iterate)", conefunction.ConeFunction, "__call__"),
        ("  cvxpy path: screened solve (QP, checks, Clarabel)", screening.Screened, "solve"),
        ("conclude (result, applied tube, cvxpy objects)", base.ConvexController, "conclude"),
        ("  write the cvxpy objects (only when read: none in a closed loop)", fast.FastRoute, "flush"),
        ("  step_fields (the applied tube, decision 9)", tube.TubeRobustNMPC, "step_fields"),
        ("    tube function call (prediction and tube (20), one call)", tubefunction.TubeFunction, "__call__"),
    ]


def measure(N: int, bounds: str, n_steps: int, fast: bool = True):
    """CPU seconds and calls per part over one closed loop, and the number of steps."""
    from contractive_mpc import DiscreteModel, IteratedRobustNMPC, Quadcopter
    from contractive_mpc.scenarios import climb_forward_land
    from contractive_mpc.simulation import simulate

    cpu, calls = collections.Counter(), collections.Counter()
    wrapped = []
    for label, cls, name in parts():
        original = cls.__dict__[name] if isinstance(cls, type) else getattr(cls, name)

        def counted(*args, _f=original, _label=label, **kwargs):
            start = time.process_time()
            try:
                return _f(*args, **kwargs)
            finally:
                cpu[_label] += time.process_time() - start
                calls[_label] += 1

        setattr(cls, name, counted)
        wrapped.append((cls, name, original))
    try:
        import os

        from contractive_mpc.algorithms.fast import ROUTE_ENV

        os.environ[ROUTE_ENV] = "1" if fast else "0"
        sc = climb_forward_land(0)
        model = DiscreteModel(Quadcopter(), compiled=True)
        ctrl = IteratedRobustNMPC(model, sc.Q, sc.R, horizon=N, wind_bound=sc.wind_bound, bounds=bounds)
        simulate(ctrl, sc, n_steps=20)  # first solves, terminal weights of the first headings
        ctrl.reset()
        cpu.clear()
        calls.clear()
        simulate(ctrl, sc, n_steps=n_steps)
    finally:
        for cls, name, original in wrapped:
            setattr(cls, name, original)
    return cpu, calls


def replay(N: int, bounds: str, n_steps: int, repeats: int = 5) -> dict[str, list[float]]:
    """CPU seconds of every pass of one closed loop, replayed without counters, by the route that settled it.

    The loop is flown once with the controller's ``linearize`` and ``solve_pass`` recording their
    arguments; each pass is then run again ``repeats`` times (``linearize``, ``bounds_at``,
    ``solve_pass`` with the recorded bounds, so the same problem is solved) and its lowest CPU
    time kept. A pass settled by the box QP (``"qp"``) is a pass without a cone solve.
    """
    from contractive_mpc import DiscreteModel, IteratedRobustNMPC, Quadcopter
    from contractive_mpc.scenarios import climb_forward_land
    from contractive_mpc.simulation import simulate

    sc = climb_forward_land(0)
    model = DiscreteModel(Quadcopter(), compiled=True)
    ctrl = IteratedRobustNMPC(model, sc.Q, sc.R, horizon=N, wind_bound=sc.wind_bound, bounds=bounds)
    simulate(ctrl, sc, n_steps=20)
    ctrl.reset()
    recorded, pending = [], []
    linearize, solve_pass = ctrl.linearize, ctrl.solve_pass

    def recording_linearize(x, u, d):
        pending.append((x, u, d))
        return linearize(x, u, d)

    def recording_solve_pass(lin, x_ref, u_ref, pass_bounds):
        outcome = solve_pass(lin, x_ref, u_ref, pass_bounds)
        recorded.append((*pending[-1], x_ref, u_ref, pass_bounds, outcome.path))
        return outcome

    ctrl.linearize, ctrl.solve_pass = recording_linearize, recording_solve_pass
    try:
        simulate(ctrl, sc, n_steps=n_steps)
    finally:
        del ctrl.linearize, ctrl.solve_pass
    by_path: dict[str, list[float]] = collections.defaultdict(list)
    for x, u, d, x_ref, u_ref, pass_bounds, path in recorded:
        best = float("inf")
        for _ in range(repeats):
            t = time.process_time()
            lin = ctrl.linearize(x, u, d)
            ctrl.bounds_at(lin, x_ref, u_ref)
            ctrl.solve_pass(lin, x_ref, u_ref, pass_bounds)
            best = min(best, time.process_time() - t)
        by_path[path].append(best)
    return by_path


def per_pass(cpu, calls) -> tuple[float, float]:
    """CPU of one pass without its cone solve (us), and passes per step: linearize, bounds and solve_pass of a pass."""
    passes = calls["pass: solve_pass"]
    if not passes:
        return float("nan"), 0.0
    linearize = cpu["linearize (rollout Jacobians)"] / max(calls["linearize (rollout Jacobians)"], 1)
    bounds = cpu["bounds_at (J0, J0^Delta)"] / passes  # the first pass's, and the later passes' (previous_pass)
    solve = (cpu["pass: solve_pass"] - cpu["    cone solve on the condensed inputs (sequential QP)"]) / passes
    return (linearize + bounds + solve) * 1e6, passes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="100 steps, N = 3 only")
    parser.add_argument("--cvxpy", action="store_true", help="the cvxpy path (CONTRACTIVE_MPC_FAST_ROUTE=0)")
    args = parser.parse_args()

    from contractive_mpc.threads import pin_blas_threads

    start = time.perf_counter()
    print_machine_section(f"- package: {package_revision()}")
    pin_blas_threads(1)
    n_steps = 100 if args.quick else 350
    for N in (3,) if args.quick else (3, 10):
        for bounds in ("previous_pass", "instant"):
            cpu, calls = measure(N, bounds, n_steps, fast=not args.cvxpy)
            rows = [[label, f"{cpu[label] / n_steps * 1e3:.3f}", f"{calls[label] / n_steps:.2f}",
                     f"{cpu[label] / calls[label] * 1e6:.0f}" if calls[label] else "-"]
                    for label, _, _ in parts() if calls[label]]
            us, passes = per_pass(cpu, calls)
            rows.append(["one pass without its cone solve (linearize + bounds + solve_pass - cone solve)",
                         f"{us * passes / n_steps / 1e3:.3f}", f"{passes / n_steps:.2f}", f"{us:.0f}"])
            route = "the cvxpy path" if args.cvxpy else "the fast route"
            table(["part", "CPU per step (ms)", "calls per step", "CPU per call (us)"], rows,
                  f"One iterated step on {route}, N = {N}, bounds={bounds!r}, Sec. 5.1, {n_steps} steps")
    if not args.cvxpy:
        import numpy as np

        rows = []
        for N in (3,) if args.quick else (3, 10):
            by_path = replay(N, "previous_pass", n_steps)
            for path, times in sorted(by_path.items()):
                us = np.asarray(times) * 1e6
                rows.append([str(N), path, str(us.size), f"{np.median(us):.0f}", f"{us.mean():.0f}",
                             f"{np.percentile(us, 90):.0f}"])
            qp = np.mean(by_path["qp"]) * 1e6 if by_path["qp"] else float("nan")
            verdict = "PASS" if qp <= 100.0 else "FAIL"
            rows.append([str(N), "target: a pass without its cone solve (the qp passes' mean) <= 100 us", "", "",
                         f"{qp:.0f}", verdict if N == 3 else "-"])
        table(["N", "route of the pass", "passes", "CPU median (us)", "CPU mean (us)", "CPU p90 (us)"], rows,
              f"Every pass of the {n_steps}-step loop (bounds='previous_pass') replayed without counters "
              "(linearize + bounds_at + solve_pass, the lowest of 5 runs each)")
    print(f"\nTotal benchmark time: {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
