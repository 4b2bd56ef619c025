"""The autograder of the homework: build, sandbox, checks, Gradescope results, instructor tools.

Usage
-----
Always ``python -I`` (the working folder is then not on ``sys.path``)::

    python -I -m contractive_mpc.grader grade hw.ipynb [--assignment NAME] --out results.json
    python -I -m contractive_mpc.grader grade-all submissions/ --out grades/ [--workers 4 | --scheduler tcp://...:8786]
    python -I -m contractive_mpc.grader validate | build-homework | points | release | gradescope
    python -I -m contractive_mpc.grader new-exercise | remove-exercise

(:func:`contractive_mpc.grader.cli.add_parsers` registers ``grade`` and ``grade-all`` on the
package's main command line too.) From Python: :func:`grade_submission`, :func:`grade_all`.
The instructor's steps, each a command that the tests run: ``docs/instructor.md``.

Two audiences, two distributions
--------------------------------
The package (what students install: the wheel, the sdist) holds the handouts, the public
checks and the grader. The **answer key** (reference solutions, hidden checks, hidden seeds)
is ``grader_key/`` in the instructor's repository, outside the package, loaded by path
(:mod:`~contractive_mpc.grader.instructor.key`); :mod:`~contractive_mpc.grader.instructor.release` builds the
students' distributions and scans them for it, :mod:`~contractive_mpc.grader.instructor.gradescope`
ships one exercise's key inside the Gradescope bundle.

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

The course's list is :data:`contractive_mpc.grader.homework.handouts.NAMES`. Points have one source,
the ``points`` of each check (public checks in the handout, hidden ones in the key; see
:mod:`~contractive_mpc.grader.engine.points`): an exercise's points are their sum, which the homework
README's table (generated), the results and the tests read. Every part of an exercise has
its own checks, which gives partial credit; every check has a message that names the
failing instance, the expected and the received values, and a hint.

One source per exercise
-----------------------
``grader_key/<name>/source.py`` holds the prompts, the code and the solutions between
solution markers (format in :mod:`~contractive_mpc.grader.instructor.source_format`). The build replaces every
solution block by ``raise NotImplementedError(...)`` to make the committed student notebook,
and drops the markers to make the reference solution, which the grader executes in its own
process. ``validate`` (:mod:`~contractive_mpc.grader.instructor.validate`) checks that every reference
scores full marks, every template zero, and nothing built is stale; a test checks that every
hidden check fails on at least one plausible wrong answer kept in ``tests/grader_cases``.

Where things live
-----------------
By audience (imports go one way, from the command line down to the isolation layer):
:mod:`~contractive_mpc.grader.homework` (what students' notebooks import),
:mod:`~contractive_mpc.grader.engine` (grading), :mod:`~contractive_mpc.grader.instructor`
(key, build, validate, release, Gradescope bundle) and :mod:`~contractive_mpc.grader.isolation`
(the sandbox: course-agnostic, imports nothing of the course).

* ``grader/homework/handouts/<name>.py`` (public): the helpers handed out (its ``__all__``), the
  instance generator, the driver ``run_call`` that calls a student's function and turns
  its return value into plain data, and the public checks. ``handouts/public_expected.py``
  (generated) stores the public instances, the reference answers on them and the points.
* ``grader_key/<name>/`` (instructor only): ``source.py`` with the solutions, and
  ``hidden.py`` with the grader-side seed, the hidden instance kinds and the hidden checks.

How a submission is graded (:mod:`~contractive_mpc.grader.engine.grading`)
--------------------------------------------------------------------
1. Reading (:mod:`~contractive_mpc.grader.engine.intake`): a file, a folder holding one, or a
   ``.zip``; symbolic links and anything that is not a regular file are refused (also inside
   archives). The exercise comes from the notebook's metadata; a notebook of another
   exercise scores 0 with a message. The code cells are parsed here (deep JSON is a clear
   message, never a traceback).
2. Instances: the public ones, and hidden ones drawn from the exercise's secret seed and
   the SHA-256 of the submission (changing the file changes the hidden instances).
3. Expected answers: the reference solution, through the same driver, in this process.
4. The submission runs in a separate process (:mod:`~contractive_mpc.grader.isolation.sandbox`,
   :mod:`~contractive_mpc.grader.isolation.launcher`, :mod:`~contractive_mpc.grader.engine.harness`):
   ``python -I`` in a fresh folder holding only a private copy of the submission; wall-time,
   address-space, CPU, file and process limits; output captured with a size cap; as root, a
   fresh unprivileged uid (never root: the grader refuses instead) in a network namespace of its
   own; where bubblewrap can, its own mount and PID namespaces that show it only the
   interpreter, its packages and its copy (:mod:`~contractive_mpc.grader.isolation.bwrap`).
   Inside, the import guard, the guard's views in ``sys.modules`` and an audit hook keep the
   package's solving modules, its files and the key closed, and no program can be started.
   The answers come back as JSON lines tagged with a per-run token over a dedicated pipe;
   printed text is never read as results, nothing is unpickled, and answers sent before a
   time-out or a crash keep their points. Afterwards every process and every file of that uid in the world-writable
   folders is removed (:mod:`~contractive_mpc.grader.isolation.scrub`).
5. The checks compare answers with the reference's in the grader's process, with the
   tolerances stated in each handout (numbers element-wise ``atol + rtol |expected|``).
6. ``results.json`` follows Gradescope's format. It is always written, by the grader, after
   the sandbox is gone, through :mod:`~contractive_mpc.grader.isolation.safe_io` (no symbolic link is
   followed, folders the grader made ``0700``, files ``0600``, atomic rename). Anything that
   goes wrong with one submission gives it 0 with a message, and a batch goes on.
   ``extra_data["review"]`` flags, for the instructor, code that reaches past the guard
   (:mod:`~contractive_mpc.grader.instructor.review`).

Why a submission cannot raise its own score
-------------------------------------------
The score is computed in the grader's process from data alone. Writing a ``results.json``,
printing fake results, exiting early, monkeypatching numpy or cvxpy, or patching the
checker, all happen inside the child and at most change the answers it sends, which are
then compared with reference answers on instances it could not know in advance. An infinite
loop or a memory bomb hits the limits and fails the calls that had not answered.

What the import guard cannot stop
---------------------------------
Code that walks every object of the process (``object.__subclasses__``, ``gc``, a function's
``__globals__``) or uses ``ctypes`` reaches the package's own implementation, which computes
some answers. It is flagged for review, and the instructor guide says what to do (hidden
checks on properties the package's functions do not give).

Validating the checks
---------------------
``grade_submission(..., trusted=True)`` runs the instructor's own files (references,
templates, the wrong answers of ``tests/grader_cases/wrong_answers.py``) in the grader's
process, in milliseconds, with the same instances and checks as the sandbox (a test checks
that both give the same scores). Never use it for student work.

Limitations
-----------
POSIX only (``resource``, process groups, uids), Linux for the network namespace and the
``/proc`` checks. Without root there is no other uid: the key is protected by the audit hook
only, a submission can kill the grader or leave a process behind, and the network is open;
grade students' work as root or in a container. The memory limit is on address space, of
which numpy, cvxpy and casadi take about 0.5 GiB at import; the default is 2 GiB. A grading
costs about 2 s, most of it the child's imports (3-4 s for the cvxpy exercise).
"""

from __future__ import annotations

__all__ = ["grade_all", "grade_submission", "grade_to_file"]


def __getattr__(name: str):
    # Imported lazily: this package is also imported inside the sandbox (for the handouts),
    # where the grading modules must not be loaded.
    if name in ("grade_submission", "grade_to_file"):
        from .engine import grading

        return getattr(grading, name)
    if name == "grade_all":
        from .engine.batch import grade_all

        return grade_all
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
