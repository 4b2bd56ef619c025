"""Running untrusted Python code apart from the grader: course-agnostic.

Nothing in this subpackage knows about the course, its exercises or its answer key: it runs a
given program (the harness, a file the caller names) on a given file, in a separate limited
process, and hands back what that program sent on its channel and what it printed. It can be
reused for any other autograder.

* :mod:`~contractive_mpc.grader.isolation.sandbox`: the separate process, its private folder,
  limits, output capture, token channel, another uid when the grader is root;
* :mod:`~contractive_mpc.grader.isolation.bwrap`: the child's own view of the machine (mount,
  PID and network namespaces made by bubblewrap: only the interpreter, its packages and its
  private copy in sight);
* :mod:`~contractive_mpc.grader.isolation.launcher`: the tiny program that unshares the
  network namespace and drops privileges before it executes the harness;
* :mod:`~contractive_mpc.grader.isolation.scrub`: what a sandbox uid left behind is removed;
* :mod:`~contractive_mpc.grader.isolation.safe_io`: output folders and files written without
  following symbolic links;
* :mod:`~contractive_mpc.grader.isolation.cmdline`: the grader's own arguments kept out of
  ``/proc/<pid>/cmdline``.

Imports go one way: the engine, the instructor tools and the student-side checks may import
from here; nothing here imports from the rest of the grader except its errors
(:mod:`contractive_mpc.grader.errors`).
"""

#: Set to ``"1"`` in the environment of a process run in the sandbox (read by the package to
#: stay on the VM and by the public checks to do nothing; see :mod:`contractive_mpc.codegen`).
SANDBOX_ENV = "CONTRACTIVE_MPC_GRADER_SANDBOX"
