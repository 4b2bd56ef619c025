"""BLAS threads on the solve path: the cost of the limit, and wall against CPU time with and without it under load.

Run from the repository root::

    .venv/bin/python benchmarks/bench_threads.py            # about 2 min on 2 cores
    .venv/bin/python benchmarks/bench_threads.py --quick    # shorter runs

1. Overhead per use, in microseconds (``time.perf_counter_ns``, median of many): a
   ``contractive_mpc.threads.single_blas_thread()`` block with the libraries at two threads (it sets one and
   restores two), the same block while ``pin_blas_threads()`` holds, threadpoolctl's own
   ``ThreadpoolController.limit`` with a controller built once, ``threadpool_limits`` (builds a controller
   every time), and building a controller.
2. Closed loops of Sec. 5.1 (``climb_forward_land(0)``) with every step in a ``single_blas_thread()`` block
   or not, while ``BUSY`` other processes spin (0, 1, 2; the machine has 2 cores): the median wall and CPU
   time per step (``time.process_time`` counts every thread of the process), steps 10+, and the CPU time the
   process's other threads (BLAS workers) spent during the run, read from ``/proc/self/task`` (Linux).
   Pinned and unpinned runs alternate, ``ROUNDS`` times; the best median is printed.

It prints Markdown tables and asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import threading
import time

import numpy as np
from _machine import median_us, package_revision, print_machine_section  # benchmarks/ is sys.path[0] as a script
from _report import table

ROUNDS = 3
BUSY = (0, 1, 2)
CASES = (("tube", 3, "direct"), ("tube", 10, "direct"), ("iterated", 3, "direct"), ("tube", 3, "cvxpy"))


def wall_median_us(fn, reps: int) -> float:
    """Median wall time of one call of ``fn`` (us)."""
    return median_us(fn, reps, time.perf_counter_ns)


def section_overhead(reps: int) -> None:
    import threadpoolctl

    from contractive_mpc import threads

    np.ones((2, 2)) @ np.ones((2, 2))
    threads.blas_libraries(refresh=True)
    rows = []
    with threadpoolctl.threadpool_limits(2, user_api="blas"):
        def block():
            with threads.single_blas_thread():
                pass

        rows.append(["single_blas_thread() block, libraries at 2 threads", f"{wall_median_us(block, reps):.2f}"])
        threads.pin_blas_threads()
        rows.append(["single_blas_thread() block while pin_blas_threads() holds", f"{wall_median_us(block, reps):.2f}"])
        threads.restore_blas_threads()
        controller = threadpoolctl.ThreadpoolController()

        def prebuilt():
            with controller.limit(limits=1, user_api="blas"):
                pass

        def fresh():
            with threadpoolctl.threadpool_limits(1, user_api="blas"):
                pass

        rows.append(["threadpoolctl: controller.limit(1), controller built once",
                     f"{wall_median_us(prebuilt, reps):.2f}"])
        rows.append(["threadpoolctl: threadpool_limits(1) (a new controller each time)",
                     f"{wall_median_us(fresh, max(reps // 20, 20)):.2f}"])
        rows.append(["threadpoolctl: building a ThreadpoolController",
                     f"{wall_median_us(threadpoolctl.ThreadpoolController, max(reps // 20, 20)):.2f}"])
    libs = ", ".join(f"{os.path.basename(p)}: {n}" for p, n in threads.blas_threads().items())
    table(["what", "us per use (median)"], rows, f"1. Cost of the limit ({len(threads.blas_libraries())} BLAS "
          f"libraries loaded: {libs})")


def _other_thread_ticks() -> int:
    """CPU ticks (utime + stime) of every thread of this process but the calling one (Linux)."""
    me = threading.get_native_id()
    total = 0
    try:
        for tid in os.listdir("/proc/self/task"):
            if int(tid) == me:
                continue
            with open(f"/proc/self/task/{tid}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
            total += int(fields[11]) + int(fields[12])
    except OSError:
        return -1
    return total


class Timed:
    def __init__(self, ctrl, pin: bool):
        from contractive_mpc.threads import single_blas_thread

        self.ctrl, self.pin, self.block = ctrl, pin, single_blas_thread()
        self.model, self.horizon, self.name = ctrl.model, ctrl.horizon, ctrl.name
        self.cpu, self.wall = [], []

    def reset(self):
        self.ctrl.reset()

    def solve(self, *args):
        c, w = time.process_time(), time.perf_counter()
        if self.pin:
            with self.block:
                res = self.ctrl.solve(*args)
        else:
            res = self.ctrl.solve(*args)
        self.wall.append(time.perf_counter() - w)
        self.cpu.append(time.process_time() - c)
        return res


def section_load(steps: int, rounds: int) -> None:
    from contractive_mpc import ALGORITHMS, DiscreteModel, Quadcopter
    from contractive_mpc.scenarios import climb_forward_land
    from contractive_mpc.simulation import simulate

    sc = climb_forward_land(0)
    model = DiscreteModel(Quadcopter(), compiled=True)
    model.compile_rollouts(sorted({N for _, N, _ in CASES}))
    tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    rows = []
    for busy in BUSY:
        spinners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(busy)]
        try:
            for name, N, backend in CASES:
                kwargs = {"wind_bound": sc.wind_bound} if name in ("tube", "iterated") else {}
                ctrl = ALGORITHMS[name](model, sc.Q, sc.R, horizon=N, backend=backend, **kwargs)
                simulate(ctrl, sc, n_steps=5)  # compile outside the clock
                best = {}
                for _ in range(rounds):
                    for pin in (False, True):
                        timed = Timed(ctrl, pin)
                        before = _other_thread_ticks()
                        simulate(timed, sc, n_steps=steps)
                        others = _other_thread_ticks() - before
                        w, c = np.median(timed.wall[10:]) * 1e3, np.median(timed.cpu[10:]) * 1e3
                        if pin not in best or w < best[pin][0]:
                            best[pin] = (w, c, others * 1e3 / tick / len(timed.wall))
                for pin in (False, True):
                    w, c, o = best[pin]
                    rows.append([busy, f"{name} N={N} ({backend})", "one thread" if pin else "as found",
                                 f"{w:.2f}", f"{c:.2f}", f"{w / c:.2f}", f"{o:.3f}"])
        finally:
            for p in spinners:
                p.kill()
                p.wait()
    table(["busy processes", "controller", "BLAS", "wall median (ms)", "CPU median (ms)", "wall / CPU",
           "other threads' CPU per step (ms)"], rows,
          f"2. Wall against CPU time per step under load, {steps}-step runs, steps 10+, best of {rounds}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter runs, one round")
    args = parser.parse_args()
    start = time.perf_counter()
    print_machine_section(f"- package: {package_revision()}")
    section_overhead(2000 if args.quick else 20000)
    section_load(60 if args.quick else 150, 1 if args.quick else ROUNDS)
    print(f"\nTotal benchmark time: {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
