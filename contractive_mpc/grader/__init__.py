"""The autograder of the homework: build, sandbox, checks, Gradescope results.

Usage
-----
::

    python -m contractive_mpc.grader grade hw.ipynb --assignment pendulum_jacobians --out results.json
    python -m contractive_mpc.grader grade-all submissions/ --out grades/ [--workers 4 | --scheduler tcp://...:8786]
    python -m contractive_mpc.grader build-homework [--check]

(:func:`contractive_mpc.grader.cli.add_parsers` registers ``grade`` and ``grade-all`` on the
package's main command line too.) From Python: :func:`grade_submission`, :func:`grade_all`.

The exercises (``lessons/homework/<name>.ipynb``)
-------------------------------------------------
``pendulum_jacobians``
    The Jacobians (11) of the pendulum: continuous time, forward Euler, one RK4 step.
``warm_start_cost``
    The shifted warm start (16), the cost (12), and J0(k) from the prediction under u^0.
``contractive_constraint``
    (15) ``J <= J0`` added in cvxpy to a given problem (14); the least-effort problem under (15).
``algorithm2_loop``
    The stopping rule (Step 6) and the inner loop of Algorithm 2.
``tube_worst_case``
    The outer tube from a given remainder bound (20), its worst-case trajectory, and J^Delta.

Each has 10 points: 3 on public checks (visible; students run them with
``check("name")`` in the notebook) and 7 on hidden checks (visibility ``after_due_date`` by
default). Every part of an exercise has its own checks, which gives partial credit; every
check has a message that names the failing instance, the expected and the received values,
and a hint.

One source per exercise
-----------------------
``grader/assignments/<name>/source.py`` holds the prompts, the code and the solutions
between ``### BEGIN SOLUTION`` / ``### END SOLUTION`` markers (format in
:mod:`~contractive_mpc.grader.build`). The build replaces every solution block by
``raise NotImplementedError(...)`` to make the committed student notebook, and drops the
markers to make the reference solution, which the grader executes in its own process. A
test rebuilds the student notebooks and compares them with the committed ones, so the two
copies cannot drift; CI also checks that every reference scores full marks, every student
template scores zero, and every hidden check fails on at least one plausible wrong answer
kept in ``tests/grader_cases``.

Where things live
-----------------
* ``grader/handouts/<name>.py`` (public): the helpers handed out (its ``__all__``), the
  instance generator, the driver ``run_call`` that calls a student's function and turns
  its return value into plain data, and the public checks. ``handouts/public_expected.py``
  (generated) stores the public instances and the reference answers on them.
* ``grader/assignments/<name>/`` (protected): ``source.py`` with the solutions, and
  ``hidden.py`` with the grader-side seed, the hidden instance kinds and the hidden checks.
  Nothing in ``lessons/`` contains a solution.

How a submission is graded (:mod:`~contractive_mpc.grader.grading`)
--------------------------------------------------------------------
1. Instances: the public ones, and hidden ones drawn from the exercise's secret seed and
   the SHA-256 of the submission file (the seeds students see are the public ones only;
   changing the file changes the hidden instances, so answers cannot be tuned to them).
2. Expected answers: the reference solution, through the same driver, in this process.
3. The submission runs in a separate process (:mod:`~contractive_mpc.grader.sandbox`,
   :mod:`~contractive_mpc.grader.harness`): ``python -I`` in a fresh temporary working
   directory holding only a copy of the submission; wall-time, address-space, CPU, file
   and process limits; output captured with a size cap; as a fresh unprivileged uid when
   the grader is root. The harness executes the cells, calls the student's functions on
   the instances (sent as JSON on stdin), part by part, and sends the answers back as
   JSON lines tagged with a per-run random token over a dedicated pipe; an answer counts
   only right after the harness announced that call. Printed text is never read as
   results, and nothing is unpickled. Answers sent before a time-out or a crash keep
   their points.
4. The checks compare answers with the reference's in the grader's process, with the
   tolerances stated in each handout (numbers element-wise ``atol + rtol |expected|``).
   A cvxpy answer is graded by what it computes: the driver solves the student's problem
   for several ``J0``, minimizes random linear functions over its feasible set and tests
   probe points for feasibility; the reference does the same.
5. ``results.json`` follows Gradescope's format (``score``, ``max_score``, ``tests`` with
   ``name``, ``score``, ``max_score``, ``status``, ``output``, ``visibility``; top-level
   ``output``, ``execution_time``, ``extra_data``). It is always written, atomically, by the
   grader after the sandbox is gone: also when the submission crashes, times out, exits
   early or prints megabytes (every text field is truncated).

Why a submission cannot raise its own score
-------------------------------------------
The score is computed in the grader's process from data alone. Writing a ``results.json``
(in its directory or elsewhere), printing fake results, exiting early (``sys.exit`` is
caught per cell and per call; ``os._exit`` just ends the process, and what was not
answered scores zero), monkeypatching numpy or cvxpy, or patching the checker, all happen
inside the child and at most change the answers it sends, which are then compared with
reference answers on instances it could not know in advance. Deleting files in its
working directory deletes its own copy. An infinite loop or a memory bomb hits the limits
and fails the calls that had not answered; answers sent before that keep their points.

Import hook (docs/design.md)
-----------------------
The package implements every answer, so inside the sandbox a submission may not import
the package module that solves its exercise (``handouts/<name>.py``: ``EXERCISE.forbidden``):
an import hook refuses it with a message, and package modules reach the submission as
filtered views. The helpers the exercise hands out stay importable, even when they are
defined in a forbidden module (``PendulumParameters``). The hook is a guard rail, not a
security boundary (``sys.modules`` gets past it).

What protects the reference solutions and hidden checks
-------------------------------------------------------
*As root* (CI and the dev machines here, Gradescope's containers): the grader makes
``grader/assignments`` mode ``0700`` and the child runs as an unprivileged uid, so opening
or importing those files fails (tested). *Not as root*: only the separate process and the
import hook protect them; a submission that reads and executes ``assignments/*/source.py``
can compute the reference answers. Either way, in a development checkout the rest of the
repository is world-readable (``.git`` and ``tests/grader_cases`` included): grade real
submissions with the package installed from a wheel, not from a clone.

Validating the checks
---------------------
``grade_submission(..., trusted=True)`` runs the instructor's own files (references,
templates, the wrong answers of ``tests/grader_cases/wrong_answers.py``) in the grader's
process, in milliseconds, with the same instances and checks as the sandbox (a test checks
that both give the same scores). Never use it for student work.

Limitations
-----------
POSIX only (``resource``, process groups, uids). The sandbox is a process with limits and
(as root) another uid, not a container: it can still use the network and read
world-readable files. The memory limit is on address space, of which numpy, cvxpy and
casadi take about 0.5 GiB at import; the default is 2 GiB. A grading costs about 2 s, most
of it the child's imports (3-4 s for the cvxpy exercise, which solves about 15 small
problems per instance on both sides). Without root a submission can also kill the grader
or leave a detached process behind, so results are only guaranteed as root.
"""

from __future__ import annotations

__all__ = ["grade_all", "grade_submission", "grade_to_file"]


def __getattr__(name: str):
    # Imported lazily: this package is also imported inside the sandbox (for the handouts),
    # where the grading modules must not be loaded.
    if name in ("grade_submission", "grade_to_file"):
        from . import grading

        return getattr(grading, name)
    if name == "grade_all":
        from .batch import grade_all

        return grade_all
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
