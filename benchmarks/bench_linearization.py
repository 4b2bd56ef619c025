"""Time the linearization (9)-(11) and one step of the discrete map F against central finite differences.

Run from the repository root::

    python benchmarks/bench_linearization.py            # full run (about half a minute)
    python benchmarks/bench_linearization.py --quick    # fewer repetitions, for a smoke test

For N = 3 and N = 50 it times ``linearize_rollout`` (simulate from x_k and return A, B_u, B_d along the
prediction, the controllers' per-step path) and ``linearize`` (Jacobians along a given trajectory plus its
residual), and it times one ``DiscreteModel.step``. Each is compared with central finite differences of the same
map measured in the same run: at each of the N points, A, B_u and B_d from 2 * (nx + nu + nd) = 38 calls of
``DiscreteModel.step`` (plus the N calls that produce the trajectory or the residual). The "FD / exact" column is
how many times slower the finite differences are. Targets (PASS/FAIL) are medians: N = 3 <= 0.5 ms, N = 50 <= 5 ms,
one step <= 100 us.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from _machine import cpu_model  # benchmarks/ is sys.path[0] when run as a script

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout without installing

import casadi  # noqa: E402

from contractive_mpc.discretization import DiscreteModel  # noqa: E402
from contractive_mpc.linearization import linearize, linearize_rollout  # noqa: E402
from contractive_mpc.models import Quadcopter  # noqa: E402

TARGETS_S = {"N=3": 0.5e-3, "N=50": 5e-3, "step": 100e-6}


def machine_info() -> list[str]:
    return [
        f"platform: {platform.platform()}",
        f"cpu: {cpu_model()}, {os.cpu_count()} logical CPUs",
        f"python: {platform.python_version()} ({platform.python_implementation()})",
        f"numpy: {np.__version__}, casadi: {casadi.__version__}",
    ]


def timeit(fn: Callable[[], object], reps: int, warmup: int) -> np.ndarray:
    """Per-call wall times (s) of ``reps`` calls after ``warmup`` untimed ones."""
    for _ in range(warmup):
        fn()
    times = np.empty(reps)
    for i in range(reps):
        t0 = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - t0
    return times


def fd_jacobians(dm: DiscreteModel, x: np.ndarray, u: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Central differences of F at the rows of (x, u, d): 2 * nz calls of DiscreteModel.step per point."""
    nx, nu, nz = dm.nx, dm.nu, dm.nz
    out = np.empty((len(x), nx, nz))
    for k in range(len(x)):
        z = np.concatenate([x[k], u[k], d[k]])
        for a in range(nz):
            h = 1e-6 * max(1.0, abs(z[a]))
            zp, zm = z.copy(), z.copy()
            zp[a] += h
            zm[a] -= h
            fp = dm.step(zp[:nx], zp[nx : nx + nu], zp[nx + nu :])
            fm = dm.step(zm[:nx], zm[nx : nx + nu], zm[nx + nu :])
            out[k, :, a] = (fp - fm) / (2 * h)
    return out


def fd_linearize_rollout(dm: DiscreteModel, x0, u, d) -> tuple[np.ndarray, np.ndarray]:
    x = dm.rollout(x0, u, d)
    return x, fd_jacobians(dm, x[:-1], u, d)


def fd_linearize(dm: DiscreteModel, x, u, d) -> tuple[np.ndarray, np.ndarray]:
    residual = np.array([dm.step(x[i], u[i], d[i]) - x[i + 1] for i in range(len(u))])
    return residual, fd_jacobians(dm, x[:-1], u, d)


def problem(dm: DiscreteModel, n: int, seed: int):
    """A flight-like N-step problem: some velocity and attitude, rotors near hover, wind in [-1, 1] N."""
    rng = np.random.default_rng(seed)
    quad = dm.model
    x0 = np.zeros(dm.nx)
    x0[3:6] = rng.uniform(-1, 1, 3)
    x0[6:9] = rng.uniform(-0.2, 0.2, 3)
    u = quad.hover_speed * (1 + 0.05 * rng.standard_normal((n, dm.nu)))
    d = rng.uniform(-1, 1, (n, dm.nd))
    x = dm.rollout(x0, u, d) + 1e-3 * rng.standard_normal((n + 1, dm.nx))  # not a solution: non-zero residual
    return x0, x, u, d


def fmt_us(seconds: float) -> str:
    return f"{seconds * 1e6:10.1f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions (smoke test)")
    parser.add_argument("--strict", action="store_true", help="exit with status 1 if a target is missed")
    args = parser.parse_args(argv)
    scale = 0.1 if args.quick else 1.0

    print("bench_linearization: contractive_mpc quadcopter, RK4 with 2 substeps, Ts = 0.1 s")
    for line in machine_info():
        print("  " + line)

    # The finite differences and linearize() run on CasADi's VM; linearize_rollout is timed on both the VM and the
    # compiled library (DiscreteModel(compiled=True), compiled ahead: contractive_mpc/codegen.py).
    dm = DiscreteModel(Quadcopter(), Ts=0.1, substeps=2, compiled=False)
    dm_c = DiscreteModel(Quadcopter(), Ts=0.1, substeps=2, compiled=True)
    t0 = time.perf_counter()
    try:
        modes = dm_c.compile_rollouts([3, 50])
    except Exception as exc:  # no compiler, unsafe cache: the VM rows only
        modes = {}
        print(f"  compiled rows skipped: {type(exc).__name__}: {exc}")
    else:
        print(f"  rollout Jacobians compiled or loaded in {time.perf_counter() - t0:.1f} s: {modes}")
    rows = []

    for n, target_key in ((3, "N=3"), (50, "N=50")):
        x0, x, u, d = problem(dm, n, seed=n)
        t0 = time.perf_counter()
        linearize_rollout(dm, x0, u, d)
        linearize(dm, x, u, d)
        first_call = time.perf_counter() - t0
        reps = max(200, int((2000 if n == 3 else 400) * scale))
        fd_reps = max(20, int((200 if n == 3 else 30) * scale))
        args_r, args_l = (dm, x0, u, d), (dm, x, u, d)
        lr = timeit(lambda a=args_r: linearize_rollout(*a), reps, warmup=50)
        fd_lr = timeit(lambda a=args_r: fd_linearize_rollout(*a), fd_reps, warmup=2)
        li = timeit(lambda a=args_l: linearize(*a), reps, warmup=50)
        fd_li = timeit(lambda a=args_l: fd_linearize(*a), fd_reps, warmup=2)
        rows.append((f"linearize_rollout N={n} (VM)", lr, fd_lr, TARGETS_S[target_key], reps))
        if modes.get(n) == "compiled":
            lr_c = timeit(lambda a=(dm_c, x0, u, d): linearize_rollout(*a), reps, warmup=50)
            rows.append((f"linearize_rollout N={n} (compiled)", lr_c, fd_lr, TARGETS_S[target_key], reps))
        rows.append((f"linearize N={n}", li, fd_li, TARGETS_S[target_key], reps))
        print(f"  first call at N={n} (builds the mapped CasADi functions): {first_call * 1e3:.1f} ms")

    x0, x, u, d = problem(dm, 1, seed=0)
    reps = max(200, int(5000 * scale))
    st = timeit(lambda: dm.step(x0, u[0], d[0]), reps, warmup=200)
    fd_st = timeit(lambda: fd_jacobians(dm, x0[None], u, d), max(200, int(1000 * scale)), warmup=10)
    rows.append(("DiscreteModel.step (one F)", st, fd_st, TARGETS_S["step"], reps))

    # accuracy check of the baseline, so the comparison is between equal results
    _, xs, us, ds = problem(dm, 3, seed=3)
    exact = linearize(dm, xs, us, ds)
    fd = fd_jacobians(dm, xs[:-1], us, ds)
    J = np.concatenate([exact.A, exact.B_u, exact.B_d], axis=2)
    rel = np.abs(J - fd).max() / np.abs(J).max()

    header = f"{'case':<36}{'reps':>6}{'median us':>11}{'p90 us':>10}{'FD med us':>11}{'FD / exact':>11}" \
             f"{'target us':>11}  result"
    print()
    print(header)
    print("-" * len(header))
    failed = False
    for name, t, t_fd, target, reps in rows:
        med, p90, fd_med = np.median(t), np.percentile(t, 90), np.median(t_fd)
        ok = med <= target
        failed |= not ok
        print(f"{name:<36}{reps:>6}{fmt_us(med):>11}{fmt_us(p90):>10}{fmt_us(fd_med):>11}{fd_med / med:>11.1f}"
              f"{target * 1e6:>11.0f}  {'PASS' if ok else 'FAIL'}")
    print()
    print("FD / exact: median time of central finite differences (A, B_u, B_d from 38 calls of DiscreteModel.step")
    print("per point, plus the trajectory or residual) divided by the median time of the exact method. For the step")
    print("row the FD column is one finite-difference Jacobian at the same point, i.e. its cost in steps of F.")
    print(f"FD baseline agrees with the exact Jacobians to {rel:.1e} (max abs difference / max abs entry, N = 3).")
    return 1 if (failed and args.strict) else 0


if __name__ == "__main__":
    raise SystemExit(main())
