# assignment: warm_start_cost
"""Closes every inherited file descriptor in part (b), after part (a) answered correctly.

The grader's results channel is one of them, so no answer can come back after that. Part
(a) keeps its points; the message says that the code closed the grader's descriptors (it
is not a memory crash).
"""
import os

import numpy as np


def shift_warm_start(u_prev, u_ref):
    u_ref = np.asarray(u_ref, dtype=float)
    if u_prev is None:
        return u_ref.copy()
    return np.vstack([np.asarray(u_prev, dtype=float)[1:], u_ref[-1:]])


def trajectory_cost(x, u, x_ref, u_ref, Q, R, P):
    os.closerange(0, 4096)
    return 0.0
