"""Machine facts printed at the top of every benchmark (imported by the bench_*.py scripts)."""

from __future__ import annotations

import os
import platform
from importlib import metadata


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


def load_line() -> str:
    """The load average at the time of the call, as a bullet line ('' where the OS has none)."""
    if not hasattr(os, "getloadavg"):
        return ""
    return "- load average at start (1, 5, 15 min): " + ", ".join(f"{v:.2f}" for v in os.getloadavg())
