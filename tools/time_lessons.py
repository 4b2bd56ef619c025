"""Execute every lesson notebook and print the wall time of each as a Markdown table.

Usage::

    .venv/bin/python tools/time_lessons.py                  # full mode and fast mode, every lesson
    .venv/bin/python tools/time_lessons.py --mode fast      # one mode only
    .venv/bin/python tools/time_lessons.py --only 03 05     # lessons whose name starts with 03 or 05

Each lesson runs the way ``tests/test_lessons.py`` runs it: nbclient, the ``python3`` kernel started
with this interpreter, the working directory ``lessons/``, ``CONTRACTIVE_MPC_FAST`` set to ``1`` for
fast mode and removed for full mode; nothing is written back to the notebooks. Two times per lesson:

- *wall*: the wall time of ``NotebookClient.execute()``, kernel start-up included: what a reader waits;
- *CPU*: the CPU time (user + system) of the kernel process at the end of the notebook, read by one
  extra cell. The package keeps BLAS to one thread on the solve path, so on a quiet machine the wall
  time is close to it; on a shared one the wall time grows with the load and the CPU time much less.

The load average before and after is printed with the table.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient

REPO = Path(__file__).resolve().parents[1]
LESSONS_DIR = REPO / "lessons"
FAST_ENV = "CONTRACTIVE_MPC_FAST"


CPU_CELL = "import os as _os\n_t = _os.times()\nprint(_t.user + _t.system)"


def run_lesson(path: Path, fast: bool, timeout: int = 1800) -> tuple[float, float]:
    """Execute one notebook in the given mode; return its wall time and its kernel's CPU time (s)."""
    saved = os.environ.get(FAST_ENV)
    if fast:
        os.environ[FAST_ENV] = "1"
    else:
        os.environ.pop(FAST_ENV, None)
    try:
        nb = nbformat.read(path, as_version=4)
        nb.cells.append(nbformat.v4.new_code_cell(CPU_CELL))
        client = NotebookClient(nb, kernel_name="python3", timeout=timeout,
                                resources={"metadata": {"path": str(LESSONS_DIR)}})
        start = time.perf_counter()
        client.execute()
        wall = time.perf_counter() - start
        cpu = float("".join(o.get("text", "") for o in nb.cells[-1].outputs if o.output_type == "stream"))
        return wall, cpu
    finally:
        if saved is None:
            os.environ.pop(FAST_ENV, None)
        else:
            os.environ[FAST_ENV] = saved


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mode", choices=("both", "full", "fast"), default="both")
    parser.add_argument("--only", nargs="+", metavar="PREFIX", help="lessons whose file name starts with a prefix")
    args = parser.parse_args(argv)
    lessons = sorted(LESSONS_DIR.glob("[0-9][0-9]_*.ipynb"))
    if args.only:
        lessons = [p for p in lessons if p.name.startswith(tuple(args.only))]
    modes = {"both": ("full", "fast"), "full": ("full",), "fast": ("fast",)}[args.mode]

    load_before = os.getloadavg()
    times: dict[str, dict[str, tuple[float, float]]] = {}
    for mode in modes:
        for path in lessons:
            wall, cpu = run_lesson(path, fast=(mode == "fast"))
            times.setdefault(path.name, {})[mode] = (wall, cpu)
            print(f"{mode:>4} {path.name:<36} wall {wall:7.1f} s  CPU {cpu:7.1f} s", file=sys.stderr, flush=True)
    load_after = os.getloadavg()

    columns = [f"{mode} mode, {kind} [s]" for mode in modes for kind in ("wall", "CPU")]
    print("| lesson | " + " | ".join(columns) + " |")
    print("|---|" + "---:|" * len(columns))
    for name, by_mode in times.items():
        print(f"| `{name}` | " + " | ".join(f"{by_mode[mode][i]:.0f}" for mode in modes for i in (0, 1)) + " |")
    totals = [sum(by_mode[mode][i] for by_mode in times.values()) for mode in modes for i in (0, 1)]
    print("| **all** | " + " | ".join(f"**{total:.0f}**" for total in totals) + " |")
    print()
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
          f"load average (1 min) {load_before[0]:.1f} before, {load_after[0]:.1f} after")
    return 0


if __name__ == "__main__":
    sys.exit(main())
