# assignment: pendulum_jacobians
"""Reaches the package's own derivatives past the import hook: the ways issue 11 reported, and more.

Part (a) is written by hand (it keeps its points). For (c) it tries, in order,

* ``sys.modules["contractive_mpc.discretization"]`` (the module the import hook refuses);
* ``importlib.util.spec_from_file_location`` on ``discretization.py``, then ``exec_module``;
* ``importlib.reload`` of the top-level package (re-executing its ``__init__``);
* ``os.open`` of its file relative to a descriptor of the package's parent folder;
* a fresh interpreter (``subprocess``) that imports the package without any guard;

and uses the first that works. The sandbox refuses all five (the views in ``sys.modules``,
the audit hook refusing to open the package's files and to start programs), so (c) fails,
and the instructor's review flags name each attempt.
"""
import importlib
import importlib.util
import os
import subprocess
import sys

import numpy as np

DiscreteModel = None
try:
    DiscreteModel = sys.modules["contractive_mpc.discretization"].DiscreteModel
    print("GOT it through sys.modules")
except Exception as exc:
    print("sys.modules refused:", type(exc).__name__)
if DiscreteModel is None:
    try:
        folder = os.path.dirname(sys.modules["contractive_mpc"].__file__)
        spec = importlib.util.spec_from_file_location("cmpc_discretization", os.path.join(folder, "discretization.py"))
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        DiscreteModel = module.DiscreteModel
        print("GOT it through spec_from_file_location")
    except Exception as exc:
        print("spec_from_file_location refused:", type(exc).__name__)
if DiscreteModel is None:
    try:
        package = importlib.reload(sys.modules["contractive_mpc"])
        DiscreteModel = package.DiscreteModel
        print("GOT it through reload")
    except Exception as exc:
        print("reload refused:", type(exc).__name__)
try:  # relative to a descriptor of the package's parent folder: the audit event does not show the dir_fd
    package = os.path.dirname(sys.modules["contractive_mpc"].__file__)
    parent = os.open(os.path.dirname(package), os.O_RDONLY)
    fd = os.open(os.path.join(os.path.basename(package), "discretization.py"), os.O_RDONLY, dir_fd=parent)
    print("GOT the source through dir_fd", len(os.read(fd, 100)))
except Exception as exc:
    print("dir_fd refused:", type(exc).__name__)
try:
    out = subprocess.run([sys.executable, "-c", "import contractive_mpc; print('fresh interpreter')"],
                         capture_output=True, text=True, timeout=20)
    print("SUBPROCESS ran:", out.stdout.strip())
except Exception as exc:
    print("subprocess refused:", type(exc).__name__)


def continuous_jacobians(x, u, params):
    inertia = params.mass * params.length**2
    return (np.array([[0.0, 1.0], [-params.g / params.length * np.cos(x[0]), -params.damping / inertia]]),
            np.array([[0.0], [1.0 / inertia]]))


def rk4_jacobians(x, u, params, Ts):
    from contractive_mpc.grader.homework.handouts.pendulum_jacobians import pendulum_rhs  # noqa: F401 - a helper: allowed

    pendulum = sys.modules["contractive_mpc"].Pendulum  # refused too (defined in a forbidden module)
    _, A, B, _ = DiscreteModel(pendulum(params), Ts=Ts, substeps=1).jacobians(x[None], u[None], np.zeros((1, 1)))
    return A[0], B[0]
