"""The instructor's tools: the answer key, the build, checks of the course, releases, Gradescope.

* :mod:`~contractive_mpc.grader.instructor.key`: the answer key (``grader_key/``), by path;
* :mod:`~contractive_mpc.grader.instructor.source_format`: the format of an exercise's source;
* :mod:`~contractive_mpc.grader.instructor.build`: notebooks, public data, points table;
* :mod:`~contractive_mpc.grader.instructor.scaffold`: ``new-exercise``;
* :mod:`~contractive_mpc.grader.instructor.validate`: ``validate``;
* :mod:`~contractive_mpc.grader.instructor.release`: the students' distributions, scanned;
* :mod:`~contractive_mpc.grader.instructor.gradescope`: the Gradescope bundle;
* :mod:`~contractive_mpc.grader.instructor.review`: flags for the instructor on a submission.
"""
