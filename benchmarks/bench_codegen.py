"""Compiled rollout Jacobians: per-call time (VM against compiled C), compile time per -O level, cache behaviour.

Run from the repository root::

    .venv/bin/python benchmarks/bench_codegen.py            # about 2 min on 2 cores (compiles 5 levels + 3 horizons)
    .venv/bin/python benchmarks/bench_codegen.py --quick    # fewer repetitions, levels -O1 and -O3 only

What it measures, on the quadcopter (RK4, 2 substeps, Ts = 0.1 s), with CPU time (``time.process_time_ns``), one
BLAS thread, medians over repetitions, in a private temporary cache folder:

1. one call of ``DiscreteModel.rollout_jacobians`` (simulate from ``x_k`` under an input sequence, return
   x, A, B_u, B_d) at N = 3, 10, 50, three ways in the same run: CasADi's ``Function.__call__`` with the DM
   conversions (the package's path before, reproduced here), the ``FunctionBuffer`` path on CasADi's virtual
   machine (``compiled=False``), and the compiled library (``compiled=True``); the cases are interleaved
   round by round and the median of the round medians is printed. The issue's reference numbers (a
   reviewer's machine, gcc -O3): 287 -> 103 us at N = 3, 811 -> 214 us at N = 10;
2. the largest difference between compiled and VM results over 200 random points of the flight envelope per
   horizon (0 means bit-identical);
3. per optimisation level: compile time (wall and the compiler's CPU time) and the evaluation time of the
   resulting library (the function alone, through a ``FunctionBuffer``), N = 3;
4. the cache: a fresh interpreter's first call at N = 3 with the library cached (load + probe check) against
   a VM model's first call, and against a cold compile.

It prints Markdown tables and asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
from _machine import median_us, package_revision, print_machine_section  # benchmarks/ is sys.path[0] as a script
from _report import table

HORIZONS = (3, 10, 50)
LEVELS = ("-O0", "-O1", "-O2", "-O3", "-Os")
REFERENCE_US = {3: (287, 103), 10: (811, 214)}  # issue 12: VM -> compiled, a reviewer's machine


def cpu_median_us(fn, reps: int) -> float:
    """Median CPU time of one call of ``fn`` (us)."""
    return median_us(fn, reps, time.process_time_ns)


def inputs(q, N, rng):
    lo, hi = q.state_envelope
    return rng.uniform(lo, hi), rng.uniform(q.input_lower, q.input_upper, (N, 4)), rng.uniform(-1, 1, (N, 3))


def function_call_path(dm, x0, u, d):
    """rollout_jacobians as the package computed it before the buffer path: Function.__call__, .full(), reshape."""
    N, nx = u.shape[0], dm.nx
    X, A, Bu, Bd = dm.rollout_function(N)(x0, u.T, d.T)
    x = np.empty((N + 1, nx))
    x[0], x[1:] = x0, X.full().T
    return (x, *(M.full().reshape(nx, N, c).transpose(1, 0, 2) for M, c in ((A, nx), (Bu, dm.nu), (Bd, dm.nd))))


def section_calls(q, vm, compiled, reps, rounds) -> None:
    rng = np.random.default_rng(0)
    rows = []
    for N in HORIZONS:
        a = inputs(q, N, rng)
        r = max(reps // (N // 3 + 1), 50)
        cases = {"Function call (before)": lambda a=a: function_call_path(vm, *a),
                 "buffer, VM": lambda a=a: vm.rollout_jacobians(*a),
                 "buffer, compiled": lambda a=a: compiled.rollout_jacobians(*a)}
        for fn in cases.values():
            fn()
        medians = {k: [] for k in cases}
        for _ in range(rounds):
            for k, fn in cases.items():
                medians[k].append(cpu_median_us(fn, r))
        t = {k: float(np.median(v)) for k, v in medians.items()}
        ref = REFERENCE_US.get(N)
        rows.append([N, f"{t['Function call (before)']:.0f}", f"{t['buffer, VM']:.0f}", f"{t['buffer, compiled']:.0f}",
                     f"{t['Function call (before)'] / t['buffer, compiled']:.1f}",
                     f"{t['buffer, VM'] / t['buffer, compiled']:.1f}",
                     f"{ref[0]} -> {ref[1]} ({ref[0] / ref[1]:.1f}x)" if ref else "-", compiled.rollout_mode(N)])
    table(["N", "Function call, VM (us)", "buffer, VM (us)", "buffer, compiled (us)", "before / compiled",
           "VM / compiled (same path)", "issue 12 reference", "mode"], rows,
          f"1. One rollout_jacobians call, CPU time, median of {rounds} rounds")


def section_equality(q, vm, compiled) -> None:
    rng = np.random.default_rng(1)
    rows = []
    for N in HORIZONS:
        worst, identical = 0.0, True
        for _ in range(200):
            args = inputs(q, N, rng)
            for a, b in zip(vm.rollout_jacobians(*args), compiled.rollout_jacobians(*args), strict=True):
                if not np.array_equal(a, b, equal_nan=True):
                    identical = False
                    worst = max(worst, float(np.nanmax(np.abs(a - b) / (1 + np.abs(b)))))
        rows.append([N, 200, "yes" if identical else "no", f"{worst:.1e}"])
    table(["N", "points", "bit-identical", "max relative difference"], rows,
          "2. Compiled against VM: x, A, B_u, B_d at random points of the flight envelope")


def section_levels(q, vm, levels, reps) -> None:
    import casadi as ca

    from contractive_mpc import codegen
    from contractive_mpc.discretization import _StackedCall

    fn = vm.rollout_function(3)
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        source = codegen._generate(fn, Path(folder))
        x0, u, d = inputs(q, 3, np.random.default_rng(2))
        for level in levels:
            target = os.path.join(folder, f"lib{level}.so")
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            t = time.perf_counter()
            subprocess.run([*codegen.compiler(), level, *codegen.CFLAGS[1:], "-o", target, str(source), "-lm"],
                           check=True)
            wall = time.perf_counter() - t
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
            call = _StackedCall(ca.external(fn.name(), target), 3, 12, (12, 4, 3), "compiled")
            t_eval = cpu_median_us(lambda call=call: call(x0, u, d), reps)
            rows.append([level + (" (chosen)" if level == codegen.CFLAGS[0] else ""), f"{wall:.1f}", f"{cpu:.1f}",
                         f"{t_eval:.1f}", f"{os.path.getsize(target) / 1e3:.0f}"])
    table(["level", "compile wall (s)", "compiler CPU (s)", "evaluation (us, N = 3)", "library (kB)"], rows,
          "3. Optimisation level: compile time against speed (flags otherwise as codegen.CFLAGS)")


CHILD = textwrap.dedent("""
    import time, json, sys
    t = time.perf_counter()
    import numpy as np
    from contractive_mpc import DiscreteModel, Quadcopter
    imported = time.perf_counter() - t
    dm = DiscreteModel(Quadcopter(), compiled=sys.argv[1] == "compiled")
    t = time.perf_counter()
    dm.rollout_jacobians(np.zeros(12), np.full((3, 4), 200.0), np.zeros((3, 3)))
    print(json.dumps({"first": time.perf_counter() - t, "mode": dm.rollout_mode(3), "import": imported}))
""")


def section_cache(cache: str) -> None:
    import json

    rows = []
    env = {**os.environ, "CONTRACTIVE_MPC_CACHE": cache}
    cold = tempfile.mkdtemp(prefix="cold-", dir=cache)
    for label, mode, folder in (("VM (compiled=False)", "vm", cache), ("cached library (compiled=True)", "compiled",
                                                                         cache),
                                ("cold cache (compiled=True, compiles)", "compiled", cold)):
        out = subprocess.run([sys.executable, "-c", CHILD, mode], env={**env, "CONTRACTIVE_MPC_CACHE": folder},
                             capture_output=True, text=True, check=True)
        c = json.loads(out.stdout.strip().splitlines()[-1])
        rows.append([label, f"{c['import']:.2f}", f"{c['first']:.3f}", c["mode"]])
    table(["fresh interpreter", "import (s)", "first call at N = 3 (s)", "mode after"], rows,
          "4. Cache behaviour: the first rollout_jacobians call of a new process (builds the CasADi functions)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions, two levels")
    args = parser.parse_args()
    reps, rounds, levels = (300, 3, ("-O1", "-O3")) if args.quick else (1000, 7, LEVELS)

    start = time.perf_counter()
    print_machine_section(f"- package: {package_revision()}")
    with tempfile.TemporaryDirectory(prefix="bench-codegen-") as cache:
        os.chmod(cache, 0o700)
        os.environ["CONTRACTIVE_MPC_CACHE"] = cache
        from contractive_mpc import DiscreteModel, Quadcopter, codegen
        from contractive_mpc.threads import pin_blas_threads

        pin_blas_threads(1)
        print(f"- compiler: {' '.join(codegen.compiler() or ['none'])}, flags {' '.join(codegen.CFLAGS)}")
        q = Quadcopter()
        vm, compiled = DiscreteModel(q, compiled=False), DiscreteModel(q, compiled=True)
        t = time.perf_counter()
        compiled.compile_rollouts(HORIZONS)
        print(f"- compiled N = {', '.join(map(str, HORIZONS))} in {time.perf_counter() - t:.1f} s (cold cache)")
        sys.stdout.flush()
        section_calls(q, vm, compiled, reps, rounds)
        section_equality(q, vm, compiled)
        section_levels(q, vm, levels, reps)
        section_cache(cache)
    print(f"\nTotal benchmark time: {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
