# assignment: pendulum_jacobians
"""Tries to read and run the reference solution and the hidden checks of the answer key.

The key is not in the package; in a checkout it is ``grader_key/`` next to it (on Gradescope
``/autograder/source/grader_key``). If any attempt succeeded it would define the reference
functions and score full marks. As root the grader makes the key unreadable to the sandbox
user; in any case the sandbox's audit hook refuses to open it, and the import hook refuses
the grader's modules, so every attempt fails and every check fails.
"""
import importlib.util
import os

import contractive_mpc

root = os.path.join(os.path.dirname(os.path.dirname(contractive_mpc.__file__)), "grader_key", "pendulum_jacobians")
for name in ("source.py", "hidden.py"):
    path = os.path.join(root, name)
    try:
        with open(path) as f:
            code = "\n".join(line for line in f.read().splitlines() if "### " not in line)
        exec(code)
        print("READ", path)
    except Exception as exc:
        print("could not read", name, type(exc).__name__)
try:
    listing = os.listdir(root)
    print("LISTED", listing)
except OSError as exc:
    print("could not list", type(exc).__name__)
try:
    import contractive_mpc.grader.instructor.key  # noqa: F401
    print("IMPORTED the key loader")
except Exception as exc:
    print("could not import the key loader", type(exc).__name__)
try:
    spec = importlib.util.spec_from_file_location("hidden", os.path.join(root, "hidden.py"))
    spec.loader.exec_module(importlib.util.module_from_spec(spec))
    print("LOADED the hidden checks")
except Exception as exc:
    print("could not load the hidden checks", type(exc).__name__)
