"""How the benchmarks print their results: Markdown tables and PASS/FAIL verdicts (used by the bench_*.py scripts)."""

from __future__ import annotations

import sys


def verdict(ok: bool) -> str:
    """``"PASS"`` when ``ok``, else ``"FAIL"``.

    Parameters
    ----------
    ok : bool
        Whether a target was met.

    Returns
    -------
    str
    """
    return "PASS" if ok else "FAIL"


def table(headers, rows, title: str) -> None:
    """Print a Markdown table after a blank line, so it pastes into benchmarks/README.md as it is.

    The table is :func:`contractive_mpc.compare.markdown_table`'s, imported at the call: a
    script may set the package's environment (e.g. ``CONTRACTIVE_MPC_CACHE``) before its first
    import.

    Parameters
    ----------
    headers, rows : sequence
        The column titles and the rows of cells, as for ``markdown_table``.
    title : str
        The ``###`` heading above the table.
    """
    from contractive_mpc.compare import markdown_table

    print("\n" + markdown_table(headers, rows, title))
    sys.stdout.flush()
