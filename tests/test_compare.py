"""The comparison harness of Sec. 5.3: the table, the runs, the files, the parallel and Dask paths, the sweep,
the results kept on disk, Ctrl-C and resume, the command."""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

from contractive_mpc import PlainNMPC
from contractive_mpc import compare as cmp
from contractive_mpc.algorithms.result import SolveResult
from contractive_mpc.compare.cli import add_parser
from contractive_mpc.errors import ComparisonInterrupted, InvalidInputError, SchedulerUnreachableError
from contractive_mpc.scenarios import climb_forward_land
from contractive_mpc.simulation import LOST_POSITION_ERROR, SimulationResult

FAST = 40  # steps of the fast-mode runs
NUMERIC = ("rms_error_m", "max_error_m", "landing_error_m", "touchdown_altitude_m", "min_altitude_m",
           "evaluated_at_s", "step_median_ms", "step_p95_ms", "step_max_ms", "first_step_ms", "solves_per_step",
           "contractive_active", "fallbacks", "wall_s")
SUMMARY_NUMERIC = ("rms_error_m", "max_error_m", "landing_error_m", "step_median_ms", "step_p95_ms", "step_max_ms",
                   "solves_per_step", "contractive_active", "fallbacks", "lost")
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def fast_comparison():
    """Two algorithms x two seeds, 40-step runs, in this process."""
    return cmp.compare(["iterated", "plain"], seeds=[0, 1], n_steps=FAST)


def numbers(rows, keys):
    return np.array([[float(r[k]) for k in keys] for r in rows])


def assert_same_rows(rows, expected):
    """Equal rows up to the wall-clock columns; numbers to 1e-6 relative (NaN equal to NaN)."""
    skip = {*cmp.TIMING_COLUMNS, "step_times_ms"}
    assert len(rows) == len(expected)
    for got, want in zip(rows, expected, strict=True):
        assert set(got) == set(want)
        for key in set(want) - skip:
            if isinstance(want[key], float):
                assert got[key] == pytest.approx(want[key], rel=1e-6, abs=1e-9, nan_ok=True), key
            else:
                assert got[key] == want[key], key


def table_without_timings(folder) -> list[list[str]]:
    """Both CSV tables of a results folder, timing columns dropped, as lists of cells."""
    out = []
    for name in (cmp.RUNS_CSV, cmp.SUMMARY_CSV):
        with open(Path(folder) / name, newline="") as fh:
            rows = list(csv.DictReader(fh))
        out += [[f"{k}={v}" for k, v in row.items() if k not in cmp.TIMING_COLUMNS] for row in rows]
    return out


def result_lines(folder) -> list[dict]:
    text = (Path(folder) / cmp.RESULTS_FILE).read_text()
    return [json.loads(line) for line in text.splitlines() if line.strip()]


# ---------------------------------------------------------------- the table and the runs
def test_the_table_has_the_promised_columns_with_finite_values(fast_comparison):
    rows = fast_comparison.rows
    assert len(rows) == 4
    for row in rows:
        assert set(cmp.COLUMNS) <= set(row)
        assert row["completed"] and row["steps"] == FAST and row["fallbacks"] == 0
        assert row["success"] is None  # 40 steps do not reach the touchdown: not judged
        assert row["lost"] is False and math.isnan(row["lost_at_s"])
    assert np.all(np.isfinite(numbers(rows, NUMERIC)))
    summary = fast_comparison.summary()
    assert [s["algorithm"] for s in summary] == ["iterated", "plain"]
    for s in summary:
        assert set(cmp.SUMMARY_COLUMNS) <= set(s) and s["runs"] == 2 and s["lost"] == 0
    assert np.all(np.isfinite(numbers(summary, SUMMARY_NUMERIC)))
    text = fast_comparison.format_table()
    for header in ("RMS err (m)", "max err (m)", "landing err (m)", "median (ms)", "p95 (ms)", "max (ms)",
                   "solves/step", "contractive active", "fallbacks", "lost"):
        assert header in text


def test_compare_returns_the_run_behind_every_row(fast_comparison):
    assert len(fast_comparison.runs) == len(fast_comparison.rows)
    for row, run in zip(fast_comparison.rows, fast_comparison.runs, strict=True):
        assert isinstance(run, SimulationResult) and run.n_steps == FAST
        assert run.controller == row["algorithm"] and run.seed == row["seed"]
        assert np.sqrt(np.mean(run.position_error**2)) == row["rms_error_m"]
    run = fast_comparison.run("plain", seed=1)
    assert run is fast_comparison.runs[[(r["algorithm"], r["seed"]) for r in fast_comparison.rows].index(("plain", 1))]
    with pytest.raises(KeyError, match="2 runs match"):
        fast_comparison.run("plain")


def test_every_algorithm_flies_the_same_wind_realisation(fast_comparison):
    by_seed = {}
    for row in fast_comparison.rows:
        by_seed.setdefault(row["seed"], set()).add(row["wind_id"])
    assert all(len(ids) == 1 for ids in by_seed.values())
    assert by_seed[0] != by_seed[1]
    assert next(iter(by_seed[0])) == cmp.wind_id(climb_forward_land(0).wind)


def test_csv_tables_are_written(fast_comparison, tmp_path):
    runs, summary = fast_comparison.to_csv(tmp_path)
    with open(runs) as fh:
        reader = csv.DictReader(fh)
        assert tuple(reader.fieldnames) == cmp.COLUMNS
        assert len(list(reader)) == 4
    with open(summary) as fh:
        assert tuple(csv.DictReader(fh).fieldnames) == cmp.SUMMARY_COLUMNS
    assert sorted(p.name for p in tmp_path.iterdir()) == [cmp.RUNS_CSV, cmp.SUMMARY_CSV]  # no temporary files left


def test_plot_returns_a_figure_and_saves_only_when_asked(fast_comparison, tmp_path):
    fig = fast_comparison.plot()
    assert isinstance(fig, Figure) and not list(tmp_path.iterdir())
    fig = fast_comparison.plot(tmp_path / "compare.png", caption="test")
    assert isinstance(fig, Figure) and (tmp_path / "compare.png").stat().st_size > 10_000


def test_plot_with_one_seed_draws_the_error_over_time_of_each_algorithm():
    one = cmp.compare(["iterated", "plain"], seeds=[0], n_steps=FAST)
    left, right = one.plot().axes[:2]
    assert len(left.lines) == 2  # one marker per algorithm, no bars
    curves = [line for line in right.lines if len(line.get_xdata()) == FAST]
    assert len(curves) == 2  # the success panel would be a single point per algorithm
    for line, run in zip(curves, one.runs, strict=True):
        assert np.allclose(line.get_ydata(), run.position_error)
    assert right.get_xlabel() == "time (s)"


# ---------------------------------------------------------------- names, factories and instances
def plain_factory(model, scenario, horizon):
    return PlainNMPC(model, scenario.Q, scenario.R, horizon=horizon)


class FreeFall:
    """Rotors off: the vehicle falls, a lost flight within a second (position error > 1.5 m)."""

    name = "freefall"

    def __init__(self, model, horizon=3):
        self.model, self.horizon = model, horizon

    def reset(self):
        pass

    def solve(self, x, x_ref, u_ref, d):
        u = np.zeros((self.horizon, self.model.nu))
        return SolveResult(status="optimal", u=u, x=np.zeros((self.horizon + 1, self.model.nx)), J=0.0, J0=0.0,
                           solve_time=1e-6)


def test_compare_takes_factories_and_instances_with_their_labels(fast_comparison):
    ctrl = plain_factory(cmp.controllers._model(), climb_forward_land(), 3)
    got = cmp.compare({"factory": plain_factory, "instance": ctrl, "named": "plain"}, seeds=[0, 1], n_steps=FAST)
    by_label = {}
    for row in got.rows:
        by_label.setdefault(row["algorithm"], []).append(row)
    assert list(by_label) == ["factory", "instance", "named"]  # as given, after none of the built-ins
    reference = [r for r in fast_comparison.rows if r["algorithm"] == "plain"]
    for rows in by_label.values():
        assert_same_rows([{**r, "algorithm": "plain"} for r in rows], reference)  # the same controller, renamed


def test_a_factory_runs_in_worker_processes_and_an_instance_is_refused_there():
    rows = cmp.compare({"lam": lambda m, s, n: PlainNMPC(m, s.Q, s.R, horizon=n)}, seeds=[0, 1], n_steps=10,
                       n_jobs=2).rows
    assert [r["seed"] for r in rows] == [0, 1] and all(r["completed"] for r in rows)
    ctrl = plain_factory(cmp.controllers._model(), climb_forward_land(), 3)
    with pytest.raises(InvalidInputError, match=r"algorithms: \['plain'\] are controller instances.*factory"):
        cmp.compare([ctrl], n_steps=10, n_jobs=2)


def test_a_broken_factory_is_refused_before_the_first_case():
    calls = []

    def wrong_horizon(model, scenario, horizon):
        return PlainNMPC(model, scenario.Q, scenario.R, horizon=horizon + 1)

    def raises(model, scenario, horizon):
        raise RuntimeError("boom")

    for factory, message in ((wrong_horizon, "asked for horizon 3 and returned a controller with horizon 4"),
                             (raises, "the factory raised RuntimeError: boom"),
                             (lambda m, s, n: 42, "returned int, expected a controller")):
        with pytest.raises(InvalidInputError, match=message):
            cmp.compare({"mine": factory}, n_steps=5, callback=calls.append)
    assert calls == []


def test_lost_flights_are_flagged_and_counted():
    got = cmp.compare([FreeFall(cmp.controllers._model())], seeds=[0, 1], n_steps=20)
    for row, run in zip(got.rows, got.runs, strict=True):
        assert row["lost"] is True and run.lost
        k = int(np.argmax(run.position_error > LOST_POSITION_ERROR))
        assert row["lost_at_s"] == pytest.approx(k * 0.1) and 0.3 < row["lost_at_s"] < 1.0
        assert row["max_error_m"] > LOST_POSITION_ERROR
    (summary,) = got.summary()
    assert summary["lost"] == 2
    assert "| freefall" in got.format_table() and "| 2    |" in got.format_table()


def test_the_controller_precomputes_before_its_clock_starts():
    events = []

    class Prepared(PlainNMPC):
        def precompute(self, x_ref):
            events.append(("precompute", np.array(x_ref)))

        def reset(self):
            events.append(("reset",))
            super().reset()

    def factory(model, scenario, horizon):
        return Prepared(model, scenario.Q, scenario.R, horizon=horizon)

    cmp.compare({"prepared": factory}, seeds=[0, 1], n_steps=5)
    assert [e[0] for e in events] == ["precompute", "reset"] * 2
    sc = climb_forward_land(0)
    assert np.array_equal(events[0][1], sc.reference(sc.times)[0]) and events[0][1].shape == (sc.n_steps, 12)


# ---------------------------------------------------------------- parallel paths
def plain_rows(comparison):
    return [r for r in comparison.rows if r["algorithm"] == "plain"]


def test_joblib_processes_give_the_same_rows(fast_comparison):
    cases = cmp.make_cases(["plain"], seeds=[0, 1], n_steps=FAST)
    rows = cmp.run_cases(cases, n_jobs=2, progress=False)
    assert_same_rows(rows, plain_rows(fast_comparison))


def test_dask_cluster_runs_the_same_cases(fast_comparison):
    distributed = pytest.importorskip("dask.distributed", reason="dask[distributed] is not installed: "
                                                                "pip install 'dask[distributed]' to test the Dask path")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        result = cmp.compare(["plain"], seeds=[0, 1], n_steps=FAST, scheduler=cluster.scheduler_address)
    assert_same_rows(result.rows, plain_rows(fast_comparison))


def test_a_dask_sweep_loses_nothing_when_a_worker_is_killed_mid_run(tmp_path, fast_comparison):
    distributed = pytest.importorskip("dask.distributed")
    seeds = [0, 1, 2, 3, 4, 5]
    killed = []
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        pids = client.run(os.getpid)

        def kill_one_worker(row):
            if not killed:  # at the first finished case, the other cases are queued or running
                victim = next(iter(pids.values()))
                os.kill(victim, signal.SIGKILL)
                killed.append(victim)

        got = cmp.compare(["plain"], seeds=seeds, n_steps=FAST, scheduler=client, out=tmp_path,
                          callback=kill_one_worker)
        survivors = set(client.run(os.getpid).values())
    assert killed and killed[0] not in survivors  # the worker did die
    assert sorted(r["seed"] for r in got.rows) == seeds and all(r["completed"] for r in got.rows)
    lines = result_lines(tmp_path)
    assert sorted(line["row"]["seed"] for line in lines) == seeds  # every case on disk, once
    assert_same_rows(got.rows[:2], plain_rows(fast_comparison))


def test_tables_are_bit_identical_whatever_the_order_and_the_engine(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    kw = {"seeds": [0, 1], "n_steps": 8}
    cmp.controllers._controller.cache_clear()
    cmp.compare(["tube", "plain"], out=tmp_path / "jobs1", **kw)
    reference = table_without_timings(tmp_path / "jobs1")
    cmp.compare(["tube", "plain"], out=tmp_path / "reversed", **{**kw, "seeds": [1, 0]})  # the same controllers
    assert table_without_timings(tmp_path / "reversed") == reference
    cmp.compare(["tube", "plain"], out=tmp_path / "jobs2", n_jobs=2, **kw)
    assert table_without_timings(tmp_path / "jobs2") == reference
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        cmp.compare(["tube", "plain"], out=tmp_path / "dask", scheduler=cl.scheduler_address, **kw)
    assert table_without_timings(tmp_path / "dask") == reference


# ---------------------------------------------------------------- results on disk, Ctrl-C, resume
def test_every_finished_case_is_on_disk_before_it_is_reported(tmp_path):
    seen = []

    def check(row):
        seen.append(row["seed"])
        lines = result_lines(tmp_path)
        assert [line["row"]["seed"] for line in lines] == seen  # appended as it finished, nothing ahead
        assert len(list((tmp_path / cmp.RUNS_FOLDER).iterdir())) == len(seen)

    got = cmp.compare(["plain"], seeds=[0, 1, 2], n_steps=10, out=tmp_path, callback=check)
    assert seen == [0, 1, 2]
    record = result_lines(tmp_path)[1]
    assert record["key"] == cmp.make_cases(["plain"], seeds=[1], n_steps=10)[0].key
    assert SimulationResult.load(next(p for p in (tmp_path / cmp.RUNS_FOLDER).iterdir())).n_steps == 10
    assert len(table_without_timings(tmp_path)) == 3 + 1  # the tables at the end
    assert got.rows[1]["rms_error_m"] == record["row"]["rms_error_m"]


def test_ctrl_c_keeps_the_finished_cases_and_resume_gives_the_uninterrupted_table(tmp_path):
    kw = {"seeds": [0, 1, 2, 3], "n_steps": 10}
    cmp.compare(["plain"], out=tmp_path / "whole", **kw)

    finished = []

    def interrupt_at_the_second(row):
        finished.append(row)
        if len(finished) == 2:
            raise KeyboardInterrupt

    with pytest.raises(ComparisonInterrupted) as info:
        cmp.compare(["plain"], out=tmp_path / "cut", callback=interrupt_at_the_second, **kw)
    exc = info.value
    assert isinstance(exc, KeyboardInterrupt) and (exc.finished, exc.total) == (2, 4)
    assert exc.out == tmp_path / "cut" and [r["seed"] for r in exc.comparison.rows] == [0, 1]
    assert len(result_lines(tmp_path / "cut")) == 2
    assert len(table_without_timings(tmp_path / "cut")) == 2 + 1  # the tables of the finished cases

    with pytest.raises(InvalidInputError, match="holds 2 finished case.*resume"):
        cmp.compare(["plain"], out=tmp_path / "cut", **kw)
    ran = []
    resumed = cmp.compare(["plain"], out=tmp_path / "cut", resume=True, callback=ran.append, **kw)
    assert [r["seed"] for r in ran] == [2, 3]  # only the missing cases
    assert [r["seed"] for r in resumed.rows] == [0, 1, 2, 3]
    assert all(isinstance(run, SimulationResult) for run in resumed.runs)  # the finished ones read back
    assert table_without_timings(tmp_path / "cut") == table_without_timings(tmp_path / "whole")


def test_ctrl_c_stops_joblib_workers_promptly(tmp_path):
    def interrupt(row):
        raise KeyboardInterrupt

    start = time.perf_counter()
    with pytest.raises(ComparisonInterrupted) as info:
        cmp.compare(["plain"], seeds=list(range(12)), n_steps=FAST, n_jobs=2, out=tmp_path, callback=interrupt)
    assert info.value.finished == 1 and len(result_lines(tmp_path)) == 1
    assert time.perf_counter() - start < 60  # not the 12 cases: the queued ones were cancelled


def test_a_line_cut_short_by_a_crash_is_skipped_and_its_case_runs_again(tmp_path):
    cmp.compare(["plain"], seeds=[0, 1], n_steps=5, out=tmp_path)
    path = tmp_path / cmp.RESULTS_FILE
    lines = path.read_text().splitlines()
    path.write_text(lines[0] + "\n" + lines[1][: len(lines[1]) // 2])  # the second write never finished
    ran = []
    with pytest.warns(RuntimeWarning, match="1 unreadable line"):
        cmp.compare(["plain"], seeds=[0, 1], n_steps=5, out=tmp_path, resume=True, callback=ran.append)
    assert [r["seed"] for r in ran] == [1]


def test_the_command_stops_on_ctrl_c_prints_how_to_resume_and_resumes(tmp_path):
    # Enough cases that the run cannot end between the first result line and the signal (with 8, a fast
    # plain NMPC case took less than the poll and the signal's delivery, and the run sometimes finished first).
    n_cases = 24
    out = tmp_path / "cli"
    argv = ["compare", "--fast", "--algorithms", "plain", "--seeds", str(n_cases), "--jobs", "1", "--no-plot",
            "--quiet", "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen([sys.executable, "-m", "contractive_mpc", *argv], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if (out / cmp.RESULTS_FILE).exists() and (out / cmp.RESULTS_FILE).read_text().count("\n") >= 1:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "Resume with:" in stderr
    resume_line = stderr.strip().splitlines()[-1].strip()
    assert resume_line.startswith("python -m contractive_mpc compare --fast") and resume_line.endswith("--resume")
    finished = len(result_lines(out))
    assert 1 <= finished < n_cases

    parser = argparse.ArgumentParser(prog="python -m contractive_mpc")
    add_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args([*argv, "--resume"])
    assert args.func(args) == 0
    assert len(result_lines(out)) == n_cases
    cmp.compare(["plain"], seeds=list(range(n_cases)), n_steps=FAST, out=tmp_path / "whole")
    assert table_without_timings(out) == table_without_timings(tmp_path / "whole")


# ---------------------------------------------------------------- checked before the first case
def test_an_unreachable_scheduler_is_refused_quickly_before_any_case(tmp_path):
    calls = []
    start = time.perf_counter()
    with pytest.raises(SchedulerUnreachableError, match=r"^scheduler: no Dask scheduler answered at tcp://127"):
        cmp.compare(["plain"], n_steps=5, scheduler="tcp://127.0.0.1:1", scheduler_timeout=1.0, callback=calls.append)
    assert time.perf_counter() - start < 10 and calls == []


@pytest.mark.parametrize("kwargs, message", [
    ({"solver": "OSQP", "algorithms": ["plain", "iterated"]},
     r"solver: OSQP cannot take the problem.*'iterated'"),
    ({"out": "FILE"}, r"^out: .* is a file, expected a folder"),
    ({"out": "FILE/sub"}, r"^out: cannot create the folder"),
    ({"n_steps": 401}, r"^n_steps: the maneuver climb_forward_land has 400 steps, got 401"),
    ({"horizons": [3, 2.7]}, r"^horizons\[1\]: expected an integer >= 1, got 2.7"),
    ({"seeds": [0, 2**70]}, r"^seeds\[1\]: expected an integer in \[0, 2\*\*63\)"),
    ({"n_jobs": 0}, r"^n_jobs: expected -1 \(one process per core\) or an integer >= 1, got 0"),
    ({"landing_bound": float("nan")}, r"^landing_bound: expected a positive finite number, got nan"),
])
def test_bad_arguments_of_a_comparison_are_refused_before_the_first_case(tmp_path, kwargs, message):
    (tmp_path / "FILE").write_text("")
    kwargs = {**kwargs}
    if "out" in kwargs:
        kwargs["out"] = tmp_path / kwargs["out"]
    algorithms = kwargs.pop("algorithms", ["plain"])
    calls = []
    with pytest.raises(InvalidInputError, match=message):
        cmp.compare(algorithms, **{"seeds": [0, 1], "n_steps": 5, **kwargs}, callback=calls.append)
    assert calls == []


@pytest.mark.parametrize("kwargs, message", [
    ({"amplitude_step": 1e-10}, r"^amplitude_step: expected a finite number >= 1e-06"),
    ({"amplitude_step": 0.01}, r"^amplitude_step: 0.01 N from 1 N to max_amplitude = 20 N makes 1901 amplitudes"),
    ({"max_amplitude": -1}, r"^max_amplitude: expected a positive finite number, got -1"),
    ({"wind_amplitudes": [1.0, 30.0]}, r"^wind_amplitudes: 30 N is above max_amplitude = 20 N"),
    ({"n_steps": 40}, r"^n_steps: 40 steps end before the touchdown of climb_forward_land \(step 350\)"),
])
def test_a_sweep_without_a_guaranteed_end_is_refused_before_the_first_case(kwargs, message):
    calls = []
    kwargs = {"wind_amplitudes": [1.0], **kwargs}
    with pytest.raises(InvalidInputError, match=message):
        cmp.robustness_sweep(["plain"], seeds=[0], callback=calls.append, **kwargs)
    assert calls == []


# ---------------------------------------------------------------- success and the sweep
def test_robustness_sweep_judges_landings_and_stops_an_algorithm_once_it_fails():
    # Plain NMPC with the warm start (16) read as hover: read literally its last move has no thrust and it
    # lands 1 m high (docs/design.md, decision 7), which is not what this test is about.
    def plain_hover(model, scenario, horizon):
        return PlainNMPC(model, scenario.Q, scenario.R, horizon=horizon, warm_start="hover")

    sweep = cmp.robustness_sweep({"plain": plain_hover}, [1.0, 40.0], seeds=[0], max_amplitude=40.0)
    rows = {r["wind_N"]: r for r in sweep.rows}
    assert sorted(rows) == [1.0, 40.0]  # nothing flown after the failure at 40 N
    ok, bad = rows[1.0], rows[40.0]
    assert ok["success"] is True and ok["failure"] == "", ok
    assert ok["evaluated_at_s"] == pytest.approx(35.0)
    assert abs(ok["touchdown_altitude_m"]) <= cmp.GROUND_TOLERANCE and ok["landing_error_m"] < cmp.LANDING_BOUND
    assert bad["success"] is False and bad["failure"]
    assert sweep.success_rates() == {("plain", 3): {1.0: 1.0, 40.0: 0.0}}
    assert "100 %" in sweep.format_success_table() and "0 %" in sweep.format_success_table()



def test_the_papers_flight_and_the_readme_examples_count_as_successes():
    # The README's example flies the iterated robust NMPC at N = 3 on seeds 0 and 1; seed 0 is the flight of
    # Fig. 2, 5.6 cm above the ground at the touchdown time (a failure under the former 5 cm tolerance).
    got = cmp.compare(["iterated"], seeds=[0, 1])
    for row in got.rows:
        assert row["evaluated_at_s"] == pytest.approx(35.0)
        assert row["success"] is True and row["failure"] == "", row
    assert got.summary()[0]["success_rate"] == 1.0
    assert "| 100 %" in got.format_table() and "success: share of the runs judged" in got.format_table()


class StuckThrottle:
    """Plain NMPC whose rotors stick at 1.1 x the hover speed from 5 s to 6.5 s: the vehicle climbs away (lost), then
    flies back and lands on the pad."""

    name = "stuck"

    def __init__(self, model, scenario, horizon):
        self.inner = PlainNMPC(model, scenario.Q, scenario.R, horizon=horizon, warm_start="hover")
        self.model, self.horizon, self.k = model, horizon, 0

    def reset(self):
        self.k = 0
        self.inner.reset()

    def solve(self, x, x_ref, u_ref, d):
        res = self.inner.solve(x, x_ref, u_ref, d)
        if 50 <= self.k < 65:
            res.u[0] = 1.1 * self.model.model.hover_speed
        self.k += 1
        return res


def test_a_lost_flight_is_a_failure_even_when_it_lands():
    (row,) = cmp.compare({"stuck": StuckThrottle}, seeds=[0]).rows
    assert row["lost"] is True and 5.0 < row["lost_at_s"] < 7.0
    # Every other condition of the criterion holds: only the lost flight makes it fail.
    assert row["completed"] and row["fallbacks"] == 0 and row["min_altitude_m"] >= -cmp.GROUND_TOLERANCE
    assert abs(row["touchdown_altitude_m"]) <= cmp.GROUND_TOLERANCE and row["landing_error_m"] < cmp.LANDING_BOUND
    assert row["success"] is False and row["failure"].startswith("lost at"), row

def test_equal_accuracy_ratio_picks_the_shortest_matching_horizon():
    def row(alg, N, rms, ms):
        return {"algorithm": alg, "N": N, "scenario": "s", "wind_N": 1.0, "seed": 0, "rms_error_m": rms,
                "max_error_m": rms, "landing_error_m": 0.0, "success": True, "solves_per_step": 1.0,
                "contractive_active": 0, "fallbacks": 0, "step_times_ms": np.full(5, ms)}

    c = cmp.Comparison([row("iterated", 3, 0.30, 2.0), row("ipopt", 3, 0.40, 10.0), row("ipopt", 10, 0.29, 40.0),
                        row("ipopt", 20, 0.28, 80.0)])
    r = cmp.equal_accuracy_ratio(c)
    assert r["peer_N"] == 10 and r["ratio"] == pytest.approx(20.0)  # 0.29 <= 0.30 * 1.02
    assert cmp.equal_accuracy_ratio(c, tolerance=0.5)["peer_N"] == 3
    assert math.isnan(cmp.equal_accuracy_ratio(cmp.Comparison(c.rows[:2]))["ratio"])


# ---------------------------------------------------------------- the command
def test_compare_command_prints_the_table_and_writes_the_files(tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="python -m contractive_mpc")
    add_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["compare", "--fast", "--algorithms", "plain", "--seeds", "1", "--jobs", "1",
                              "--quiet", "--out", str(tmp_path)])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "| plain" in out and "RMS err (m)" in out
    for name in (cmp.RUNS_CSV, cmp.SUMMARY_CSV, cmp.RESULTS_FILE, "compare.png"):
        assert (tmp_path / name).exists()
    assert len(list((tmp_path / cmp.RUNS_FOLDER).iterdir())) == 1
    with pytest.raises(SystemExit):
        parser.parse_args(["compare", "--algorithms", "nope"])


def test_the_old_command_module_still_imports_with_a_deprecation_warning():
    import importlib

    sys.modules.pop("contractive_mpc.compare_cli", None)
    with pytest.warns(DeprecationWarning, match=r"contractive_mpc\.compare\.cli"):
        old = importlib.import_module("contractive_mpc.compare_cli")
    assert old.add_parser is add_parser
