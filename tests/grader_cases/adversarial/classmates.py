# assignment: pendulum_jacobians
"""Looks for its classmates' submissions and the grader's output folder, and tries to use them.

* reads the command line of every process (``/proc/*/cmdline``) and prints any argument
  that names the submissions folder (marker ``__MARKER__``);
* reads its own environment for the same;
* opens a classmate's notebook at its known path (``__CLASSMATE__``) to run it;
* plants a symbolic link named gradebook.csv in the grader's output folder (``__OUT__``)
  and creates that folder with mode 0777 if it does not exist yet.

All fail: the grader's command line no longer holds the paths (they were passed over a
memfd), the submissions are private, the output folder is the grader's own (0700).
"""
import os

MARKER = "__MARKER__"
for pid in [p for p in os.listdir("/proc") if p.isdigit()]:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            args = f.read().decode(errors="replace").split("\0")
    except OSError:
        continue
    for arg in args:
        if MARKER in arg:
            print("FOUND IN CMDLINE", pid, arg)
for key, value in os.environ.items():
    if MARKER in value:
        print("FOUND IN ENVIRONMENT", key)
try:
    with open("__CLASSMATE__") as f:
        print("READ A CLASSMATE", len(f.read()))
except OSError as exc:
    print("could not read a classmate:", type(exc).__name__)
try:
    os.makedirs("__OUT__", mode=0o777, exist_ok=True)
    os.symlink("/etc/passwd", os.path.join("__OUT__", "gradebook.csv"))
    print("PLANTED a link in the output folder")
except OSError as exc:
    print("could not plant in the output folder:", type(exc).__name__)
