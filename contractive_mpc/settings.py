"""Package-wide switches.

Fast mode
---------
Lessons and figure builders shorten their closed-loop runs when fast mode is on, so that
the test command can execute every notebook in seconds while the main command runs them
at full length. It is the one documented switch: the environment variable
``CONTRACTIVE_MPC_FAST`` (``1``, ``true`` or ``yes`` turn it on). The test suite turns it
on for the notebooks it executes.
"""

from __future__ import annotations

import os

FAST_ENV = "CONTRACTIVE_MPC_FAST"


def fast_mode() -> bool:
    """Whether lessons and figures should use shortened runs (``CONTRACTIVE_MPC_FAST``)."""
    return os.environ.get(FAST_ENV, "").strip().lower() in {"1", "true", "yes"}


def steps(full: int, fast: int) -> int:
    """``fast`` closed-loop steps in fast mode, ``full`` otherwise.

    Parameters
    ----------
    full : int
        The length of a run at full length.
    fast : int
        The shortened length, used when :func:`fast_mode` is on.

    Returns
    -------
    int
        ``fast`` or ``full``.
    """
    return fast if fast_mode() else full
