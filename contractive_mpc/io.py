"""Files written so that a reader never sees half of one: atomic writes and append-only logs.

Every output file of the package (the comparison's CSV tables, the logs of
:meth:`~contractive_mpc.simulation.SimulationResult.save`, the figures' PNGs and data) is
written to a temporary file next to its target, flushed to disk, and moved onto the target
with :func:`os.replace`, which is atomic on POSIX and Windows. A run killed while writing
leaves the previous version of the file (or none), never a truncated one. The temporary
file is removed when the write fails.

The comparison's per-case results are an append-only log instead (:func:`append_line`):
one JSON line per finished case, flushed and fsynced before the next case is reported,
so nothing finished is lost; a line cut short by a crash is recognised and skipped when
the log is read back.
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

__all__ = ["append_line", "atomic_open", "atomic_savez", "atomic_write_text", "save_figure"]


def _temporary(path: Path) -> Path:
    # Same folder (os.replace cannot cross file systems), hidden, unique per process and call.
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")


@contextmanager
def atomic_open(path, mode: str = "w", **kwargs) -> Iterator:
    """Open a temporary file that replaces ``path`` when the ``with`` block ends without error.

    Parameters
    ----------
    path : str or os.PathLike
        The target. Its folder must exist.
    mode : {"w", "wb"}, optional
        Text or binary.
    **kwargs
        Passed to :func:`open` (``newline``, ``encoding``).

    Yields
    ------
    file object
        Write to it; on success it is flushed, fsynced and moved onto ``path``.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode: expected 'w' or 'wb', got {mode!r}")
    path = Path(path)
    tmp = _temporary(path)
    try:
        with open(tmp, mode.replace("w", "x"), **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with suppress(OSError):
            tmp.unlink()
        raise


def atomic_write_text(path, text: str, *, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically and return the path."""
    with atomic_open(path, "w", encoding=encoding, newline="") as fh:
        fh.write(text)
    return Path(path)


def atomic_savez(path, *, compressed: bool = True, **arrays) -> Path:
    """``numpy.savez(_compressed)`` into ``path`` atomically (the name is used as given, no ``.npz`` added)."""
    import numpy as np

    save = np.savez_compressed if compressed else np.savez
    with atomic_open(path, "wb") as fh:
        save(fh, **arrays)
    return Path(path)


def save_figure(fig, path, *, dpi: float | None = None) -> Path:
    """Save a matplotlib figure atomically (creating the folder), its format from the suffix.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or os.PathLike
        Target file; ``.png`` unless another suffix matplotlib knows is given.
    dpi : float, optional
        Resolution; :data:`contractive_mpc.plotting.DPI` by default.

    Returns
    -------
    pathlib.Path
    """
    if dpi is None:
        from . import plotting

        dpi = plotting.DPI
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fmt = path.suffix[1:].lower() or "png"
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format=fmt, dpi=dpi)
    return path


def append_line(path, line: str) -> None:
    """Append one line (a newline is added) to ``path`` and force it to disk before returning."""
    if "\n" in line:
        raise ValueError("line: expected a single line")
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(line + "\n")
        fh.flush()
        os.fsync(fh.fileno())
