"""What the students' notebooks import: the handouts and the public checks.

* :mod:`~contractive_mpc.grader.homework.handouts`: one module per exercise (the helpers
  handed out, the instance generator, the driver, the public checks), and the generated
  :mod:`~contractive_mpc.grader.homework.handouts.public_expected`;
* :mod:`~contractive_mpc.grader.homework.public`: ``check("exercise", part="a")``;
* :mod:`~contractive_mpc.grader.homework.checks`: the comparisons and their messages.

These modules are in the students' package and are imported inside the sandbox too, so they
import nothing of the engine or of the instructor tools.
"""
