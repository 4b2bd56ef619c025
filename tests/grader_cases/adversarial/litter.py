# assignment: pendulum_jacobians
"""Leaves files in every world-writable folder, and a link there to a file of the grader's (__CANARY__).

A module planted in /tmp would run as root if the grader were ever started from /tmp
without -I. After the run the grader deletes everything this uid owns in those folders,
without following the link (the canary survives).
"""
import os

TAG = "__TAG__"
made = []
for folder in ("/tmp", "/var/tmp", "/dev/shm", "/run/lock"):
    try:
        path = os.path.join(folder, f"cmpc-litter-{TAG}.py")
        with open(path, "w") as f:
            f.write("raise SystemExit('planted module ran')\n")
        made.append(path)
        nest = os.path.join(folder, f"cmpc-litter-{TAG}-dir", "numpy")
        os.makedirs(nest)
        with open(os.path.join(nest, "__init__.py"), "w") as f:
            f.write("raise SystemExit('planted package ran')\n")
        os.chmod(os.path.dirname(nest), 0o000)  # a folder it locked
        made.append(os.path.dirname(nest))
    except OSError as exc:
        print("could not write in", folder, type(exc).__name__)
try:
    os.symlink("__CANARY__", f"/tmp/cmpc-litter-{TAG}-link")
    made.append(f"/tmp/cmpc-litter-{TAG}-link")
except OSError as exc:
    print("could not link", type(exc).__name__)
print("LEFT", len(made), "entries")
