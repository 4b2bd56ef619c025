"""The results of a comparison: :class:`Comparison`, its summary, tables, CSV files and figure.

:class:`Comparison` holds the rows of :func:`~contractive_mpc.compare.run_case` (and the
runs behind them), aggregates them over seeds (:data:`SUMMARY_COLUMNS`), prints Markdown
tables (:func:`markdown_table`), writes :data:`RUNS_CSV` and :data:`SUMMARY_CSV`, and draws
accuracy against compute.
"""

from __future__ import annotations

import csv
import hashlib
import io as _stdio
import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from ..errors import InvalidInputError
from ..io import atomic_open, save_figure
from .cases import GROUND_TOLERANCE, LANDING_BOUND
from .controllers import ALGORITHM_NAMES
from .run import COLUMNS, _nan_stat

__all__ = ["RUNS_CSV", "SUMMARY_COLUMNS", "SUMMARY_CSV", "Comparison", "markdown_table"]

#: The tables :meth:`Comparison.to_csv` writes (atomically) into a folder (a results folder among them).
RUNS_CSV, SUMMARY_CSV = "compare_runs.csv", "compare_summary.csv"
#: Columns of the aggregated table (one row per algorithm, N, scenario and wind amplitude).
SUMMARY_COLUMNS = (
    "algorithm", "N", "scenario", "wind_N", "runs", "success_rate", "lost",
    "rms_error_m", "max_error_m", "landing_error_m",
    "step_median_ms", "step_p95_ms", "step_max_ms", "solves_per_step", "contractive_active", "fallbacks",
)  # fmt: skip


def _rank(label: str, labels: Sequence[str] = ()) -> tuple:
    """Built-in algorithms in the order of ALGORITHM_NAMES, then the others in the order ``labels`` lists them."""
    if label in ALGORITHM_NAMES:
        return (ALGORITHM_NAMES.index(label), 0)
    return (len(ALGORITHM_NAMES), labels.index(label) if label in labels else len(labels))


class Comparison:
    """Rows of a comparison, the runs behind them, and what is computed from them.

    Parameters
    ----------
    rows : list of dict
        One per run (:func:`run_case`).
    runs : list of SimulationResult or None, optional
        The closed-loop logs, aligned with ``rows`` (``None`` where a run was not kept).

    Attributes
    ----------
    rows : list of dict
        The rows, in the order of the grid.
    runs : list of SimulationResult or None
        ``runs[i]`` is the log of ``rows[i]``.
    """

    def __init__(self, rows: list[dict], runs: list | None = None):
        self.rows = list(rows)
        self.runs = [None] * len(self.rows) if runs is None else list(runs)
        if len(self.runs) != len(self.rows):
            raise InvalidInputError(f"runs: expected one per row ({len(self.rows)}), got {len(self.runs)}")

    def _labels(self) -> list[str]:
        return list(dict.fromkeys(r["algorithm"] for r in self.rows))

    def _order(self):
        """Sort key of rows and summary rows: scenario, algorithm (built-ins first, then as listed), N, wind."""
        labels = self._labels()
        return lambda row: (row["scenario"], _rank(row["algorithm"], labels), row["N"], row["wind_N"])

    def run(self, algorithm: str, *, N: int | None = None, seed: int | None = None, scenario: str | None = None,
            wind_N: float | None = None):
        """The log of the one run that matches, e.g. ``c.run("iterated", seed=0)``.

        Parameters
        ----------
        algorithm : str
            Its label.
        N, seed, scenario, wind_N : optional
            Narrow the choice; each must leave exactly one run.

        Returns
        -------
        SimulationResult

        Raises
        ------
        KeyError
            When no run or several runs match, or the matching run was not kept.
        """
        want = {"algorithm": algorithm, "N": N, "seed": seed, "scenario": scenario, "wind_N": wind_N}
        hits = [i for i, r in enumerate(self.rows) if all(v is None or r[k] == v for k, v in want.items())]
        if len(hits) != 1:
            raise KeyError(f"{len(hits)} runs match {({k: v for k, v in want.items() if v is not None})}; "
                           "expected one (narrow it with N, seed, scenario, wind_N)")
        if self.runs[hits[0]] is None:
            raise KeyError("the run was not kept (keep_runs=False)")
        return self.runs[hits[0]]

    def summary(self) -> list[dict]:
        """One row per (algorithm, N, scenario, wind amplitude), keys :data:`SUMMARY_COLUMNS`.

        Returns
        -------
        list of dict
            ``success_rate`` over the runs that could be judged (NaN if none could);
            ``lost`` the number of lost flights; ``rms_error_m`` and ``landing_error_m``
            the mean over seeds, ``max_error_m`` the maximum; step times pooled over the
            runs' steps (step 0 of each run excluded); ``solves_per_step`` and
            ``contractive_active`` means per run; ``fallbacks`` the total.
        """
        groups: dict[tuple, list[dict]] = {}
        for row in self.rows:
            groups.setdefault((row["algorithm"], row["N"], row["scenario"], row["wind_N"]), []).append(row)
        out = []
        for (alg, N, sc, wind), rs in groups.items():
            judged = [r["success"] for r in rs if r["success"] is not None]
            times = np.concatenate([np.asarray(r.get("step_times_ms", []), dtype=float) for r in rs])
            times = times[np.isfinite(times)]
            out.append({
                "algorithm": alg, "N": N, "scenario": sc, "wind_N": wind, "runs": len(rs),
                "success_rate": float(np.mean(judged)) if judged else float("nan"),
                "lost": int(sum(bool(r.get("lost", False)) for r in rs)),
                "rms_error_m": float(np.mean([r["rms_error_m"] for r in rs])),
                "max_error_m": float(np.max([r["max_error_m"] for r in rs])),
                "landing_error_m": float(np.mean([r["landing_error_m"] for r in rs])),
                "step_median_ms": _nan_stat(np.median, times),
                "step_p95_ms": _nan_stat(lambda t: np.percentile(t, 95), times),
                "step_max_ms": _nan_stat(np.max, times),
                "solves_per_step": float(np.mean([r["solves_per_step"] for r in rs])),
                "contractive_active": float(np.mean([r["contractive_active"] for r in rs])),
                "fallbacks": int(sum(r["fallbacks"] for r in rs)),
            })
        return sorted(out, key=self._order())

    def success_rates(self) -> dict[tuple[str, int], dict[float, float]]:
        """Success rate of every (algorithm, N) per wind amplitude.

        Returns
        -------
        dict
            ``(algorithm, N) -> {wind amplitude: success rate}``; NaN where no run could be
            judged. With several scenarios the last one listed wins; sweep one at a time.
        """
        out: dict[tuple[str, int], dict[float, float]] = {}
        for s in self.summary():
            out.setdefault((s["algorithm"], s["N"]), {})[s["wind_N"]] = s["success_rate"]
        return out

    # ------------------------------------------------------------------ text
    def format_table(self, *, title: str = "Comparison (means over seeds)") -> str:
        """The summary as a Markdown table, with a footer that says what "success" and "lost" count.

        Parameters
        ----------
        title : str, optional
            Heading above the table.

        Returns
        -------
        str
            The table, then the footer: ``success`` is the share of the judged runs that
            landed (the criterion of the :mod:`contractive_mpc.compare` docstring, "Success of
            a run"), "n/a" when no run reached the touchdown; ``lost`` counts the flights that
            strayed from their reference.
        """
        from ..simulation import LOST_POSITION_ERROR

        rows = self.summary()
        headers = ["algorithm", "N", "scenario", "wind (N)", "runs", "success", "lost", "RMS err (m)", "max err (m)",
                   "landing err (m)", "median (ms)", "p95 (ms)", "max (ms)", "solves/step", "contractive active",
                   "fallbacks"]
        cells = [[r["algorithm"], r["N"], r["scenario"], f"{r['wind_N']:g}", r["runs"], _pct(r["success_rate"]),
                  r["lost"], f"{r['rms_error_m']:.3f}", f"{r['max_error_m']:.3f}", f"{r['landing_error_m']:.3f}",
                  f"{r['step_median_ms']:.2f}", f"{r['step_p95_ms']:.2f}", f"{r['step_max_ms']:.2f}",
                  f"{r['solves_per_step']:.2f}", f"{r['contractive_active']:.1f}", r["fallbacks"]] for r in rows]
        footer = (f"success: share of the runs judged at the touchdown time that landed: no failed step, never lost, "
                  f"within {GROUND_TOLERANCE:g} m of the ground at touchdown and never below -{GROUND_TOLERANCE:g} m "
                  f"before, within landing_bound ({LANDING_BOUND:g} m by default) of the pad; n/a: no run reached the "
                  f"touchdown. lost: flights more than {LOST_POSITION_ERROR:g} m from their reference. Each run's "
                  "'failure' says why it failed.")
        return markdown_table(headers, cells, title) + "\n\n" + footer

    def format_success_table(self, *, title: str = "Success rate per wind amplitude") -> str:
        """Success rate of each (algorithm, N) against the wind amplitude, as a Markdown table.

        Parameters
        ----------
        title : str, optional
            Heading above the table.

        Returns
        -------
        str
        """
        rates = self.success_rates()
        amplitudes = sorted({a for per in rates.values() for a in per})
        headers = ["algorithm", "N", *(f"{a:g} N" for a in amplitudes)]
        cells = [[alg, N, *(_pct(per[a]) if a in per else "-" for a in amplitudes)]
                 for (alg, N), per in sorted(rates.items(), key=lambda kv: (self._rank(kv[0][0]), kv[0][1]))]
        return markdown_table(headers, cells, title)

    # ------------------------------------------------------------------ files
    def to_csv(self, folder) -> tuple[Path, Path]:
        """Write ``compare_runs.csv`` (one row per run) and ``compare_summary.csv`` into ``folder``, atomically.

        Parameters
        ----------
        folder : str or os.PathLike
            The folder to write into (created if missing).

        Returns
        -------
        tuple of pathlib.Path
            The two files.
        """
        if not isinstance(folder, (str, os.PathLike)):
            raise InvalidInputError(f"folder: expected a folder name (str or os.PathLike), got {folder!r}")
        folder = Path(folder)
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except (FileExistsError, NotADirectoryError) as exc:
            raise InvalidInputError(f"folder: cannot create {folder}: a part of the path is a file") from exc
        runs, summary = folder / RUNS_CSV, folder / SUMMARY_CSV
        order = self._order()
        _write_csv(runs, COLUMNS, sorted(self.rows, key=lambda r: (*order(r), r["seed"])))
        _write_csv(summary, SUMMARY_COLUMNS, self.summary())
        return runs, summary

    def plot(self, path=None, *, caption: str | None = None):
        """Draw the comparison and return the figure; save it too when ``path`` is given.

        Left: accuracy against compute, one marker per (algorithm, N, amplitude) at its
        median time per step and mean RMS position error, with a bar over the seeds' range
        when there are several. Right: with several wind amplitudes, the success rate
        against the amplitude; otherwise the position error against time of each
        (algorithm, N), the median over seeds with the seeds' range shaded (one curve per
        algorithm with one seed), from the kept runs; without kept runs, the RMS error per
        seed.

        Parameters
        ----------
        path : str or os.PathLike, optional
            PNG file to write (atomically, in the package's style).
        caption : str, optional
            Text under the axes.

        Returns
        -------
        matplotlib.figure.Figure
            Displays itself as the value of a notebook cell.
        """
        _register_notebook_display()
        from matplotlib.ticker import LogLocator, ScalarFormatter

        from .. import plotting

        if path is not None and not isinstance(path, (str, os.PathLike)):
            raise InvalidInputError(f"path: expected a file name (str or os.PathLike), got {path!r}")
        if not self.rows:
            raise InvalidInputError("the comparison has no rows to plot")
        summary = self.summary()
        several_winds = len({s["wind_N"] for s in summary}) > 1
        with plotting.style():
            fig, (ax1, ax2) = plotting.new_figure(1, 2, figsize=(11.0, 4.5))
            seen = set()
            for s in summary:
                kw = _style(s["algorithm"])
                label = kw["label"] if s["algorithm"] not in seen else None
                seen.add(s["algorithm"])
                rms = [r["rms_error_m"] for r in self.rows
                       if (r["algorithm"], r["N"], r["scenario"], r["wind_N"]) ==
                       (s["algorithm"], s["N"], s["scenario"], s["wind_N"])]
                x, y = s["step_median_ms"], s["rms_error_m"]
                if len(rms) > 1:
                    ax1.errorbar(x, y, yerr=[[y - min(rms)], [max(rms) - y]], marker=kw["marker"], color=kw["color"],
                                 linestyle="none", markersize=8, capsize=3, label=label)
                else:
                    ax1.plot(x, y, marker=kw["marker"], color=kw["color"], linestyle="none", markersize=8, label=label)
                text = f"N={s['N']}" + (f", {s['wind_N']:g} N" if several_winds else "")
                ax1.annotate(text, (x, y), textcoords="offset points", xytext=(4, 4), fontsize=9)
            times = [s["step_median_ms"] for s in summary if math.isfinite(s["step_median_ms"])]
            if times and min(times) > 0 and max(times) > 3 * min(times):  # a log axis only over a wide range
                ax1.set_xscale("log")
                ax1.xaxis.set_major_formatter(ScalarFormatter())
                ax1.xaxis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))  # the decade may hold no major tick
                ax1.xaxis.set_minor_formatter(ScalarFormatter())
                ax1.tick_params(axis="x", which="minor", labelsize=8)
            ax1.set_xlabel("median time per step (ms)")
            ax1.set_ylabel("RMS position error (m)")
            seeds = sorted({r["seed"] for r in self.rows})
            ax1.set_title("accuracy against compute" + (f" (bars: range over {len(seeds)} seeds)"
                                                        if len(seeds) > 1 else ""))
            ax1.legend(fontsize=9)
            rates = self.success_rates()
            judged = any(math.isfinite(v) for per in rates.values() for v in per.values())
            if several_winds and judged:
                self._plot_success(ax2, rates)
            elif any(r is not None for r in self.runs):
                self._plot_errors(ax2)
            else:
                self._plot_rms_per_seed(ax2)
            if caption:
                plotting.add_caption(fig, caption)
            if path is not None:
                save_figure(fig, path)
        return fig

    @staticmethod
    def _plot_success(ax, rates) -> None:
        for (alg, N), per in rates.items():
            amps = sorted(per)
            kw = _style(alg)
            ax.plot(amps, [per[a] * 100 for a in amps], marker=kw["marker"], color=kw["color"],
                    linestyle=kw["linestyle"], label=f"{kw['label']}, N={N}")
        ax.set_xlabel("wind amplitude (N)")
        ax.set_ylabel("success rate (%)")
        ax.set_ylim(-5, 105)
        ax.set_title("robustness")
        if rates:
            ax.legend(fontsize=8)

    def _plot_errors(self, ax) -> None:
        first = self.rows[0]
        sel = [(r, run) for r, run in zip(self.rows, self.runs, strict=True)
               if run is not None and r["scenario"] == first["scenario"] and r["wind_N"] == first["wind_N"]]
        groups: dict[tuple, list] = {}
        for r, run in sel:
            groups.setdefault((r["algorithm"], r["N"]), []).append(run)
        horizons: dict[str, list] = {}
        for alg, N in groups:
            horizons.setdefault(alg, []).append(N)
        dashes = ("-", "--", "-.", ":", (0, (5, 1, 1, 1)), (0, (1, 3)))
        for (alg, N), runs in sorted(groups.items(), key=lambda kv: (self._rank(kv[0][0]), kv[0][1])):
            kw = _style(alg)
            K = min(run.n_steps for run in runs)
            t = runs[0].t[:K]
            errs = np.array([run.position_error[:K] for run in runs])
            label = f"{kw['label']}, N={N}" + (f" (median of {len(runs)})" if len(runs) > 1 else "")
            # One algorithm at several horizons: one colour, told apart by the dash pattern.
            ranks = sorted(horizons[alg])
            style = kw["linestyle"] if len(ranks) == 1 else dashes[ranks.index(N) % len(dashes)]
            ax.plot(t, np.median(errs, axis=0), color=kw["color"], linestyle=style, label=label)
            if len(runs) > 1:
                ax.fill_between(t, errs.min(axis=0), errs.max(axis=0), color=kw["color"], alpha=0.15, linewidth=0)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("position error (m)")
        ax.set_title(f"tracking, {first['scenario']}, {first['wind_N']:g} N wind")
        ax.legend(fontsize=8)

    def _plot_rms_per_seed(self, ax) -> None:
        labels = []
        for j, ((alg, N), rs) in enumerate(sorted(self._by_algorithm().items(),
                                                  key=lambda kv: (self._rank(kv[0][0]), kv[0][1]))):
            kw = _style(alg)
            ax.plot(np.full(len(rs), j), [r["rms_error_m"] for r in rs], marker=kw["marker"], color=kw["color"],
                    linestyle="none", markersize=8)
            labels.append(f"{alg}\nN={N}")
        ax.set_xticks(range(len(labels)), labels)
        ax.set_xlim(-0.5, len(labels) - 0.5)
        ax.set_ylabel("RMS position error (m)")
        ax.set_title("RMS error of each run")

    def _rank(self, label: str) -> tuple:
        return _rank(label, self._labels())

    def _by_algorithm(self) -> dict[tuple, list[dict]]:
        out: dict[tuple, list[dict]] = {}
        for r in self.rows:
            out.setdefault((r["algorithm"], r["N"]), []).append(r)
        return out


_MARKERS = {"iterated": "o", "tube": "s", "contractive": "^", "plain": "v", "ipopt": "D", "cannon": "P"}
_OTHER_MARKERS = ("X", "*", "h", "<", ">", "p")


def _register_notebook_display() -> None:
    """In a notebook, load the inline backend, which registers how a Figure displays.

    The figure is made without pyplot (no global state); a fresh kernel then shows it as text
    until the backend module is imported, which pyplot does only when it first draws.
    """
    import matplotlib

    backend = str(matplotlib.get_backend())
    if "inline" in backend:
        import importlib

        try:
            importlib.import_module("matplotlib_inline.backend_inline")
        except ImportError:  # not in a Jupyter kernel
            pass


def _style(name: str) -> dict:
    from .. import plotting

    if name == "ipopt":
        kw = plotting.algorithm_style("nlp")
    elif name in plotting.ALGORITHM_COLORS:
        kw = plotting.algorithm_style(name)
    elif name == "cannon":  # black, the one color the palette leaves free
        kw = {"color": "#000000", "linestyle": (0, (1, 1)), "label": "Cannon et al. (2011) tube NMPC"}
    else:  # a user's controller: greys, told apart by marker
        h = int(hashlib.sha1(name.encode()).hexdigest(), 16)
        kw = {"color": str(0.15 + 0.1 * (h % 5)), "linestyle": "--", "label": name,
              "marker": _OTHER_MARKERS[h % len(_OTHER_MARKERS)]}
    kw.setdefault("marker", _MARKERS.get(name, "x"))
    return kw


def _pct(rate: float) -> str:
    return "n/a" if rate is None or not math.isfinite(rate) else f"{100 * rate:.0f} %"


def markdown_table(headers: Sequence[str], rows: Sequence[Sequence], title: str | None = None) -> str:
    """Format a Markdown table with aligned columns.

    Parameters
    ----------
    headers : sequence of str
        Column titles.
    rows : sequence of sequence
        Cells (converted with ``str``).
    title : str, optional
        A ``###`` heading above the table.

    Returns
    -------
    str
    """
    cells = [[str(c) for c in row] for row in rows]
    widths = [max(len(h), *(len(r[i]) for r in cells)) if cells else len(h) for i, h in enumerate(headers)]
    lines = [f"### {title}", ""] if title else []
    lines.append("| " + " | ".join(h.ljust(w) for h, w in zip(headers, widths, strict=True)) + " |")
    lines.append("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    lines += ["| " + " | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) + " |" for r in cells]
    return "\n".join(lines)


def _write_csv(path: Path, columns: Sequence[str], rows: Iterable[dict]) -> None:
    buffer = _stdio.StringIO(newline="")
    writer = csv.DictWriter(buffer, fieldnames=list(columns), extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in columns})
    with atomic_open(path, "w", newline="", encoding="utf-8") as fh:
        fh.write(buffer.getvalue())
