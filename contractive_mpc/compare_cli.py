"""Deprecated alias of :mod:`contractive_mpc.compare.cli` (the ``compare`` command moved there).

Importing it warns (``DeprecationWarning``) and gives the same :func:`add_parser`; it will be
removed in a later release. Import ``contractive_mpc.compare.cli`` instead.
"""

from __future__ import annotations

import warnings

from .compare.cli import FAST_STEPS, add_parser

warnings.warn("contractive_mpc.compare_cli is deprecated; import contractive_mpc.compare.cli instead",
              DeprecationWarning, stacklevel=2)

__all__ = ["FAST_STEPS", "add_parser"]
