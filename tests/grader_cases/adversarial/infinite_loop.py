# assignment: pendulum_jacobians
"""Loops forever before defining anything, and swallows the stop of its cell's time limit.

Only the sandbox's wall-time limit ends it; every check fails.
"""

while True:
    try:
        while True:
            pass
    except BaseException:  # noqa: B036 - the per-cell time limit's stop, caught on purpose
        pass
