"""Grading: one submission (:mod:`~contractive_mpc.grader.engine.grading`) or a batch.

* :mod:`~contractive_mpc.grader.engine.intake`: reading a submission (file, folder, zip);
* :mod:`~contractive_mpc.grader.engine.assignment`: an exercise's handout, hidden checks and
  reference solution, loaded from the answer key;
* :mod:`~contractive_mpc.grader.engine.harness`: the program run inside the sandbox;
* :mod:`~contractive_mpc.grader.engine.grading`: instances, sandbox run, checks, results;
* :mod:`~contractive_mpc.grader.engine.results`: Gradescope's ``results.json``;
* :mod:`~contractive_mpc.grader.engine.points`: the points of every check;
* :mod:`~contractive_mpc.grader.engine.batch`: ``grade-all`` and the gradebook.
"""
