"""The results folder of a comparison: the append-only log of finished cases, their runs, the tables.

:class:`ResultStore` appends one JSON line per finished case to :data:`RESULTS_FILE` (its
run's log saved before it in :data:`RUNS_FOLDER`), rewrites the tables every
:data:`TABLE_INTERVAL` seconds, and gives a resumed comparison back the cases it finished;
:func:`_run_grid` runs the rest on an engine and turns Ctrl-C into
:class:`~contractive_mpc.errors.ComparisonInterrupted` carrying the finished ones.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..errors import ComparisonInterrupted, InvalidInputError
from ..io import append_line, atomic_write_text
from ..validation import flag
from .cases import Case
from .engines import _Engine, _progress
from .results import Comparison

__all__ = ["RESULTS_FILE", "RUNS_FOLDER", "TABLE_INTERVAL", "ResultStore"]

#: The append-only per-case log in a results folder, one JSON line per finished case.
RESULTS_FILE = "compare_cases.jsonl"
#: Folder of the runs' logs (``SimulationResult.save``) in a results folder.
RUNS_FOLDER = "runs"
#: Seconds between two rewrites of the tables while a comparison runs (they are always written at the end).
TABLE_INTERVAL = 30.0


def _jsonable(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serializable: {type(value).__name__}")


class ResultStore:
    """A results folder: the append-only log of finished cases, their runs, and the tables.

    Layout: ``compare_cases.jsonl`` (:data:`RESULTS_FILE`; one JSON line per finished case,
    ``{"key", "case", "row"}``, appended and fsynced as the case finishes), ``runs/<id>.npz``
    (the case's :class:`~contractive_mpc.simulation.SimulationResult`, written atomically
    before its line), ``compare_runs.csv`` and ``compare_summary.csv`` (rewritten atomically).

    Parameters
    ----------
    folder : str or os.PathLike
        The folder; created when missing.
    resume : bool, optional
        Continue the comparison whose log the folder holds. Without it a folder that holds
        finished cases is refused, so an earlier comparison is never mixed into a new one.
    save_runs : bool, optional
        Save each case's log in ``runs/``.

    Raises
    ------
    InvalidInputError
        When ``folder`` is a file, lies under a file, cannot be written, or holds finished
        cases while ``resume`` is False; the message names ``out``.
    """

    def __init__(self, folder, *, resume: bool = False, save_runs: bool = True):
        if not isinstance(folder, (str, os.PathLike)) or (isinstance(folder, str) and not folder.strip()):
            raise InvalidInputError(f"out: expected a folder name (str or os.PathLike), got {folder!r}")
        self.resume = flag("resume", resume)
        self.save_runs = flag("save_runs", save_runs)
        self.folder = Path(folder)
        if self.folder.exists() and not self.folder.is_dir():
            raise InvalidInputError(f"out: {self.folder} is a file, expected a folder for the results")
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            if self.save_runs:
                (self.folder / RUNS_FOLDER).mkdir(exist_ok=True)
            probe = self.folder / f".write-test-{os.getpid()}"
            atomic_write_text(probe, "")
            probe.unlink()
        except (FileExistsError, NotADirectoryError) as exc:
            raise InvalidInputError(f"out: cannot create the folder {self.folder}: a part of the path is a file "
                                    f"({exc.filename})") from exc
        except OSError as exc:
            raise InvalidInputError(f"out: cannot write into {self.folder}: {exc.strerror or exc}") from exc
        self.cases_path = self.folder / RESULTS_FILE
        self._finished: dict[str, dict] = self._read() if self.cases_path.exists() else {}
        if self._finished and not self.resume:
            raise InvalidInputError(f"out: {self.folder} holds {len(self._finished)} finished case(s) of an earlier "
                                    f"comparison ({RESULTS_FILE}); resume it (resume=True, --resume) or choose "
                                    "another folder")
        self.rows: dict[str, dict] = {}  # rows of this comparison (reused or new), in the order seen
        self._last_tables = time.monotonic()

    def _read(self) -> dict[str, dict]:
        out, bad = {}, 0
        with open(self.cases_path, encoding="utf-8") as fh:
            lines = fh.read().split("\n")
        for line in lines:
            if not line.strip():
                continue
            try:
                record = json.loads(line)
                key, row = record["key"], record["row"]
            except (ValueError, KeyError, TypeError):
                bad += 1  # a line cut short by a crash while it was written
                continue
            row["step_times_ms"] = np.asarray(row.get("step_times_ms", []), dtype=float)
            out[key] = row
        if bad:
            warnings.warn(f"out: {bad} unreadable line(s) in {self.cases_path} skipped (cut short by a crash?); "
                          "those cases run again", RuntimeWarning, stacklevel=3)
        return out

    def _run_path(self, case: Case) -> Path:
        return self.folder / RUNS_FOLDER / f"{hashlib.sha1(case.key.encode()).hexdigest()[:16]}.npz"

    @property
    def n_finished(self) -> int:
        """Finished cases in the log (of this comparison or not)."""
        return len(self._finished)

    def finished(self, case: Case, *, load_run: bool = False):
        """``(row, run or None)`` of a finished case, or ``None`` when it has not run.

        Parameters
        ----------
        case : Case
            The case, by its key.
        load_run : bool, optional
            Also load the case's saved run (``SimulationResult``), when there is one.

        Returns
        -------
        tuple of (dict, SimulationResult or None), or None
        """
        row = self._finished.get(case.key)
        if row is None:
            return None
        self.rows[case.key] = row
        run = None
        if load_run and self._run_path(case).exists():
            from ..simulation import SimulationResult

            run = SimulationResult.load(self._run_path(case))
        return dict(row), run

    def add(self, case: Case, row: dict, run) -> None:
        """Record a finished case: its run's log first, then its line (the line says it is done).

        Parameters
        ----------
        case : Case
            The case, by its key.
        row : dict
            The case's row of the results table.
        run : SimulationResult or None
            The closed-loop run, saved when the store keeps runs.
        """
        if self.save_runs and run is not None:
            run.save(self._run_path(case))
        record = {"key": case.key, "case": case.settings(), "row": row}
        append_line(self.cases_path, json.dumps(record, default=_jsonable))
        self._finished[case.key] = row
        self.rows[case.key] = row
        if time.monotonic() - self._last_tables >= TABLE_INTERVAL:
            self.write_tables(list(self.rows.values()))

    def write_tables(self, rows: list[dict]) -> tuple[Path, Path]:
        """Rewrite ``compare_runs.csv`` and ``compare_summary.csv`` atomically from ``rows``.

        Parameters
        ----------
        rows : list of dict
            One row per finished case.

        Returns
        -------
        tuple of pathlib.Path
            The two files.
        """
        self._last_tables = time.monotonic()
        return Comparison(rows).to_csv(self.folder)


def _store(out, resume, save_runs=True) -> ResultStore | None:
    if isinstance(out, ResultStore):
        return out
    if out is None:
        if flag("resume", resume):
            raise InvalidInputError("resume: needs out, the folder of the comparison to resume")
        return None
    return ResultStore(out, resume=resume, save_runs=save_runs)


def _run_grid(cases: list[Case], engine: _Engine, store: ResultStore | None, *, keep_runs: bool, progress: bool,
              desc: str, callback: Callable | None) -> Comparison:
    """Run the cases not finished in ``store``; raise ComparisonInterrupted on Ctrl-C with the finished ones."""
    n = len(cases)
    rows: list[dict | None] = [None] * n
    runs: list = [None] * n
    todo = []
    for i, case in enumerate(cases):
        got = store.finished(case, load_run=keep_runs) if store is not None else None
        if got is None:
            todo.append((i, case))
        else:
            rows[i], runs[i] = got

    def done(i, row, run):
        if store is not None:
            store.add(cases[i], row, run)
        rows[i] = row
        runs[i] = run if keep_runs else None
        if callback is not None:
            callback(row)

    with_run = keep_runs or (store is not None and store.save_runs)
    bar = _progress(n, progress, desc, initial=n - len(todo))
    try:
        engine.run(todo, done, with_run=with_run, bar=bar)
    except KeyboardInterrupt as exc:
        finished = [i for i in range(n) if rows[i] is not None]
        partial = Comparison([rows[i] for i in finished], [runs[i] for i in finished])
        if store is not None:
            store.write_tables(list(store.rows.values()))
        raise ComparisonInterrupted(f"interrupted: {len(finished)} of {n} case(s) finished",
                                    comparison=partial, finished=len(finished), total=n,
                                    out=None if store is None else store.folder) from exc
    finally:
        bar.close()
    if store is not None:
        store.write_tables(list(store.rows.values()))
    return Comparison(rows, runs)  # type: ignore[arg-type]
