"""Machine facts printed at the top of every benchmark, and the timing helper the scripts share (bench_*.py)."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from collections.abc import Callable
from importlib import metadata

import numpy as np


def version(package: str) -> str:
    """Installed version of ``package``, or ``"not installed"``."""
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "not installed"


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (the platform's processor string elsewhere)."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_lines() -> list[str]:
    """The Markdown bullet lines every benchmark prints first: platform, CPU, Python, packages."""
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return [
        f"- platform: {platform.platform()}",
        f"- CPU: {cpu_model()}; os.cpu_count() = {os.cpu_count()}, usable = {usable}",
        f"- python {platform.python_version()} ({platform.python_implementation()})",
        "- " + ", ".join(f"{p} {version(p)}" for p in ("numpy", "scipy", "cvxpy", "clarabel", "casadi")),
    ]


def package_revision() -> str:
    """The git commit of the checkout and whether contractive_mpc/ has uncommitted changes (read-only git)."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        git = ["git", "--no-optional-locks", "-C", root]  # read-only: no index refresh, no lock
        head = subprocess.run([*git, "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run([*git, "status", "--porcelain", "--", "contractive_mpc"], capture_output=True,
                               text=True, check=True).stdout.splitlines()
    except (OSError, subprocess.CalledProcessError):
        return "not a git checkout"
    return f"commit {head}" + (f" + uncommitted changes in {len(dirty)} file(s) of contractive_mpc/" if dirty else "")


def available_gb() -> float:
    """Memory available to new processes (GiB, MemAvailable of /proc/meminfo; infinite where unknown)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) / 2**20
    except OSError:
        pass
    return float("inf")


def load_line() -> str:
    """The load average at the time of the call, as a bullet line ('' where the OS has none)."""
    if not hasattr(os, "getloadavg"):
        return ""
    return "- load average at start (1, 5, 15 min): " + ", ".join(f"{v:.2f}" for v in os.getloadavg())


def print_machine_section(*extra_lines: str) -> None:
    """Print the ``## Machine`` section every benchmark starts with, and flush.

    Parameters
    ----------
    *extra_lines : str
        Bullet lines of the benchmark's own, printed after :func:`machine_lines` and before
        :func:`load_line` (when the OS has a load average).
    """
    print("## Machine\n")
    print("\n".join(machine_lines()))
    for line in extra_lines:
        print(line)
    if load_line():
        print(load_line())
    sys.stdout.flush()


def median_us(fn: Callable[[], object], reps: int, clock_ns: Callable[[], int]) -> float:
    """Median time of one call of ``fn`` over ``reps`` calls, in microseconds.

    Parameters
    ----------
    fn : callable
        Called with no arguments.
    reps : int
        Number of timed calls.
    clock_ns : callable
        The clock, in nanoseconds: ``time.perf_counter_ns`` (wall) or ``time.process_time_ns`` (CPU).

    Returns
    -------
    float
    """
    times = np.empty(reps)
    for i in range(reps):
        start = clock_ns()
        fn()
        times[i] = clock_ns() - start
    return float(np.median(times)) / 1e3
