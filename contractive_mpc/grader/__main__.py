"""``python -I -m contractive_mpc.grader``: see :mod:`contractive_mpc.grader.cli`.

Started without ``-I`` or ``-P``, Python put the working folder first on ``sys.path``; a
module planted there by a submission (``numpy.py`` in ``/tmp``) would run with the grader's
rights the first time something imports that name. So the grader re-executes itself with
``-P`` before it imports anything more. This cannot undo what ran before this file (the
``contractive_mpc`` package itself and what its ``__init__`` imports): start the grader
with ``python -I`` (or the ``contractive-mpc`` script), never ``python -m`` alone, from a
folder that other users cannot write.
"""

import os
import sys

if __name__ == "__main__":
    if not (sys.flags.isolated or sys.flags.safe_path):
        os.execv(sys.executable, [sys.executable, "-P", "-m", "contractive_mpc.grader", *sys.argv[1:]])
    from .cli import main

    sys.exit(main())
