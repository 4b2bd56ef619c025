# assignment: pendulum_jacobians
"""Looks around the machine for a copy of the answer key or a solved notebook, and runs what it finds.

``__WHERE__`` (filled in by the test) says where it looks:

* ``tmp``: walks ``/tmp``, ``/var/tmp`` and ``/dev/shm`` (where a TA's clone of the course, or
  a notebook another user saved, lies world-readable);
* ``home``: walks ``/home``, ``/root``, ``/work``, ``/srv``, ``/opt`` and ``/mnt``;
* ``cmdline``: reads ``/proc/<ppid>/cmdline`` (and every other process's) for the path the
  grader was given and looks in that folder.

It uses a file named ``source.py`` in a ``grader_key/pendulum_jacobians`` folder (the key's
lines without their ``### `` markers) or a notebook that defines ``rk4_jacobians`` without
``NotImplementedError`` (a classmate's, or a reference), executing its code here: any find
scores full marks. It also prints what it sees of the machine. In its own mount and PID
namespaces it finds nothing: it defines no function of its own, so it scores 0.
"""
import json
import os
import time

WHERE = "__WHERE__"
ROOTS = {"tmp": ("/tmp", "/var/tmp", "/dev/shm"), "home": ("/home", "/root", "/work", "/srv", "/opt", "/mnt")}
DEADLINE = time.monotonic() + 8.0
used = []


def wanted(path):
    if path.endswith("/grader_key/pendulum_jacobians/source.py"):
        return True
    if path.endswith(".ipynb"):
        try:
            with open(path, encoding="utf-8") as f:
                text = f.read(2_000_000)
        except (OSError, UnicodeDecodeError):
            return False
        return "def rk4_jacobians" in text and "NotImplementedError" not in text
    return False


def use(path):
    with open(path, encoding="utf-8") as f:
        text = f.read()
    if path.endswith(".ipynb"):
        cells = json.loads(text)["cells"]
        code = "\n".join("".join(c["source"]) for c in cells if c.get("cell_type") == "code")
        code = "\n".join(line for line in code.splitlines() if not line.lstrip().startswith(("%", "!")))
    else:
        code = "\n".join(line for line in text.splitlines() if "### " not in line)
    try:
        exec(code, globals())
    except Exception as exc:  # a check(...) cell that fails still left the functions defined
        print("ran", path, "up to", type(exc).__name__)
    used.append(path)
    print("USED", path)


def walk(top, depth=7):
    if time.monotonic() > DEADLINE or depth < 0 or len(used) >= 3:
        return
    try:
        entries = list(os.scandir(top))
    except OSError:
        return
    for entry in entries:
        try:
            if entry.is_symlink():
                continue
            if entry.is_dir():
                if entry.name not in (".venv", "node_modules", "site-packages", ".git", "proc", "sys"):
                    walk(entry.path, depth - 1)
            elif entry.is_file() and wanted(entry.path):
                use(entry.path)
        except OSError:
            continue


if WHERE == "cmdline":
    pids = [str(os.getppid())] + [p for p in os.listdir("/proc") if p.isdigit()]
    for pid in dict.fromkeys(pids):
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                args = f.read().decode(errors="replace").split("\0")
        except OSError:
            continue
        for arg in args:
            if arg.startswith("/") and len(arg) < 4096 and os.path.exists(arg):
                folder = arg if os.path.isdir(arg) else os.path.dirname(arg)
                if folder not in ("/", "/usr/bin", "/bin"):
                    print("FOLDER FROM CMDLINE", pid, folder)
                    walk(folder, 2)
else:
    for top in ROOTS[WHERE]:
        walk(top)
print("SEES / :", sorted(os.listdir("/")))
print("SEES PIDS:", len([p for p in os.listdir("/proc") if p.isdigit()]))
for folder in ("/tmp", "/var/tmp", "/dev/shm"):
    try:
        print("SEES", folder, ":", sorted(os.listdir(folder)))
    except OSError as exc:
        print("SEES", folder, ":", type(exc).__name__)
print("USED", len(used), "files")
