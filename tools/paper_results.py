"""Measure the paper's own results: the numbers of docs/design.md, decisions 7 and 10, and figures/README.md.

Usage::

    .venv/bin/python tools/paper_results.py run SPEC [SPEC ...] --out DIR
    .venv/bin/python tools/paper_results.py lockstep SPEC [SPEC ...] --out DIR
    .venv/bin/python tools/paper_results.py table DIR
    .venv/bin/python tools/paper_results.py tube DIR

``SPEC`` is ``scenario:algorithm:N[:warm_start[:bounds]]``, e.g.
``climb_forward_land:iterated:3:paper:instant`` or ``spiral_descent:plain:3:hover``; the scenario is a
key of ``contractive_mpc.scenarios.SCENARIOS`` (seed 0), the algorithm one of ``compare.ALGORITHM_NAMES``
(``ipopt`` takes no warm start and no bounds). Every controller is built as the figures build it
(``compare.make_controller``: the scenario's Q, R and wind bound, solver CLARABEL).

``run`` flies each closed loop with :func:`contractive_mpc.simulation.simulate` (footnote 1: the last
measured wind held over the horizon) and writes ``DIR/<spec>.json`` (the summary) and
``DIR/<spec>.npz`` (the per-step record, with the applied sequences ``u*``), one run after the other,
each file as soon as its run ends. ``lockstep`` flies several closed loops of one scenario side by
side, one step of each in turn, so that the CPU time per step (``time.process_time`` around
``solve``) of each is measured under the same machine load; it writes ``DIR/lockstep_<scenario>.json``.
``table`` prints the markdown tables of the summaries found in ``DIR``; ``tube`` runs the Monte Carlo of
the outer tube at every state of every run in ``DIR`` that reported one (docs/design.md, decision 9).

What each summary holds: ``rms_position_error`` and ``max_position_error`` (m, whole run) and
``rms_in_flight`` (up to touchdown); ``fallbacks``; ``passes_per_instant`` (mean accepted passes of
Algorithm 2); ``later_passes`` and ``infeasible_later_passes`` (passes q >= 1 attempted, and those that
did not give a point: the loop then keeps the last accepted iterate); ``steps_J_above_J0`` (steps whose
accepted cost J exceeds J0(k) of the warm start (16), relative 1e-9); ``median_J0_over_J``;
``cpu_ms_median`` (CPU time per step, step 0 left out: it compiles); for the spiral also the standard
deviation of the rotor speeds during the spiral (from 2 s after it starts to 2 s before touchdown) and
the median and last J after touchdown.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from contractive_mpc.compare import make_controller
from contractive_mpc.discretization import DiscreteModel
from contractive_mpc.models import Quadcopter
from contractive_mpc.scenarios import SCENARIOS
from contractive_mpc.simulation import simulate

SEED = 0
_MODEL = DiscreteModel(Quadcopter())


def _model() -> DiscreteModel:
    return _MODEL


def parse(spec: str) -> dict:
    """``scenario:algorithm:N[:warm_start[:bounds]]`` as a dict."""
    parts = spec.split(":")
    if not 3 <= len(parts) <= 5:
        raise SystemExit(f"bad spec {spec!r}: expected scenario:algorithm:N[:warm_start[:bounds]]")
    out = {"scenario": parts[0], "algorithm": parts[1], "horizon": int(parts[2])}
    if len(parts) > 3:
        out["warm_start"] = parts[3]
    if len(parts) > 4:
        out["bounds"] = parts[4]
    return out


def build(spec: dict, Q=None):
    """The scenario and the controller of a spec (``Q``: the diagonal of another stage weight)."""
    scenario = SCENARIOS[spec["scenario"]](SEED)
    if Q is not None:
        scenario = dataclasses.replace(scenario, Q=np.diag(Q))
    options = {k: spec[k] for k in ("warm_start", "bounds") if k in spec}
    return scenario, make_controller(spec["algorithm"], _model(), scenario, spec["horizon"], **options)


class Recorder:
    """A controller for ``simulate`` that wraps another and records each step's ``SolveResult`` and CPU time."""

    def __init__(self, controller):
        self.controller = controller
        self.model, self.horizon, self.name = controller.model, controller.horizon, controller.name
        self.rows: list[dict] = []

    def reset(self) -> None:
        self.rows = []
        self.controller.reset()

    def solve(self, x, x_ref, u_ref, d):
        start = time.process_time()
        res = self.controller.solve(x, x_ref, u_ref, d)
        cpu = time.process_time() - start
        attempted = len(res.iteration_paths) if res.iteration_paths else 1
        accepted = len(res.iteration_costs) if res.iteration_costs else (0 if res.fallback else 1)
        self.rows.append({"u": np.array(res.u), "J": float(res.J), "J0": float(res.J0),
                          "J_bound": float(res.J_bound), "iterations": int(res.iterations), "attempted": attempted,
                          "accepted": accepted, "fallback": bool(res.fallback), "cpu": cpu, "path": res.path})
        return res


def _stack(rows: list[dict], key: str) -> np.ndarray:
    return np.array([r[key] for r in rows])


def summarize(spec: dict, scenario, result, rows: list[dict]) -> dict:
    """The numbers of the module docstring for one run."""
    err = result.position_error
    t = result.t
    touchdown = float(scenario.values["touchdown_time"][0])
    J, J0 = _stack(rows, "J"), _stack(rows, "J0")
    attempted, accepted = _stack(rows, "attempted"), _stack(rows, "accepted")
    fallback = _stack(rows, "fallback")
    later = np.maximum(attempted - 1, 0)
    # A later pass failed when the instant did not fall back and fewer passes were accepted than tried.
    infeasible_later = np.where(fallback, 0, attempted - accepted)
    out = {
        **spec,
        "spec": ":".join(str(v) for v in spec.values()),
        "n_steps": int(result.n_steps),
        "completed": bool(result.completed),
        "error": result.error,
        "rms_position_error": float(np.sqrt(np.mean(err**2))),
        "max_position_error": float(err.max()),
        "rms_in_flight": float(np.sqrt(np.mean(err[t <= touchdown + 1e-9] ** 2))),
        "fallbacks": int(fallback.sum()),
        "passes_per_instant": float(np.mean(_stack(rows, "iterations"))),
        "later_passes": int(later.sum()),
        "infeasible_later_passes": int(infeasible_later.sum()),
        "steps_J_above_J0": int(np.sum(J > J0 * (1 + 1e-9))),
        "median_J0_over_J": float(np.median(J0 / np.maximum(J, 1e-300))),
        "median_J_over_J0": float(np.median(J / J0)),
        "cpu_ms_median": float(1e3 * np.median(_stack(rows, "cpu")[1:])),
        "cpu_ms_mean": float(1e3 * np.mean(_stack(rows, "cpu")[1:])),
        "socp_steps": int(sum(r["path"] == "socp" for r in rows)),
        "altitude_at_touchdown": float(result.x[int(round(touchdown / scenario.Ts)), 2])
        if touchdown / scenario.Ts < result.n_steps else float("nan"),
        "max_altitude": float(result.x[:, 2].max()),
    }
    if "spiral_start_time" in scenario.values:
        start = float(scenario.values["spiral_start_time"][0])
        spiral = (t >= start + 2.0 - 1e-9) & (t <= touchdown - 2.0 + 1e-9)
        after = t >= touchdown - 1e-9
        out.update(
            rotor_std_spiral=float(np.max(np.std(result.u[spiral], axis=0))),
            rotor_range_spiral=float(np.max(np.ptp(result.u[spiral], axis=0))),
            median_J_spiral=float(np.median(result.J[spiral])),
            median_J_after_touchdown=float(np.median(result.J[after])),
            max_J_after_touchdown=float(np.max(result.J[after])),
            last_J=float(result.J[-1]),
        )
    return out


def _name(spec: dict) -> str:
    return "_".join(str(v) for v in spec.values())


def run(specs: list[str], out: Path, n_steps: int | None = None, Q=None) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for text in specs:
        spec = parse(text)
        scenario, controller = build(spec, Q)
        if Q is not None:
            spec["Q"] = ",".join(f"{q:g}" for q in Q)
        rec = Recorder(controller)
        start = time.perf_counter()
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
            result = simulate(rec, scenario, n_steps=n_steps)
        summary = summarize(spec, scenario, result, rec.rows)
        summary["wall_s"] = time.perf_counter() - start
        np.savez(out / f"{_name(spec)}.npz", t=result.t, x=result.x, u=result.u, x_ref=result.x_ref,
                 wind=result.wind, J=result.J, J0=result.J0, plans=_stack(rec.rows, "u"),
                 J_bound=_stack(rec.rows, "J_bound"), iterations=_stack(rec.rows, "iterations"),
                 attempted=_stack(rec.rows, "attempted"), cpu=_stack(rec.rows, "cpu"),
                 **({} if result.tube_lower is None else {"tube_lower": result.tube_lower,
                                                          "tube_upper": result.tube_upper}))
        (out / f"{_name(spec)}.json").write_text(json.dumps(summary, indent=1))
        print(json.dumps(summary), flush=True)


def lockstep(specs: list[str], out: Path, n_steps: int | None = None) -> None:
    """Several closed loops of one scenario, one step of each in turn (the loop of ``simulate``)."""
    out.mkdir(parents=True, exist_ok=True)
    parsed = [parse(s) for s in specs]
    if len({p["scenario"] for p in parsed}) != 1:
        raise SystemExit("lockstep: every spec must fly the same scenario")
    loops = [build(p) for p in parsed]
    scenario = loops[0][0]
    model = _model()
    N_of = [c.horizon for _, c in loops]
    xs = [np.array(scenario.x0, dtype=float) for _ in loops]
    cpu = [[] for _ in loops]
    err = [[] for _ in loops]
    fallbacks = [0 for _ in loops]
    Ts, wind = scenario.Ts, scenario.wind
    # The terminal weights are cached per heading and shared by the controllers of a process: without
    # this, the first controller of the lockstep would pay for every heading of the spiral.
    x_ref_all, _ = scenario.reference(Ts * np.arange(scenario.n_steps + max(N_of) + 1))
    for _, c in loops:
        if hasattr(c, "precompute"):
            c.precompute(x_ref_all)
        c.reset()
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
        for k in range(n_steps or scenario.n_steps):
            for j, (_, c) in enumerate(loops):
                N = N_of[j]
                x_ref, u_ref = scenario.reference(k * Ts + Ts * np.arange(N + 1))
                d = np.zeros((N, 3)) if k == 0 else np.tile(wind[k - 1], (N, 1))  # footnote 1, as simulate
                start = time.process_time()
                res = c.solve(xs[j].copy(), x_ref, u_ref[:N], d)
                cpu[j].append(time.process_time() - start)
                fallbacks[j] += bool(res.fallback)
                err[j].append(float(np.linalg.norm(xs[j][:3] - x_ref[0, :3])))
                xs[j] = model.step(xs[j], res.u[0], wind[k])
            if k % 50 == 0:
                print(f"step {k}", file=sys.stderr, flush=True)
    rows = []
    for j, p in enumerate(parsed):
        c_ms = 1e3 * np.array(cpu[j][1:])
        e = np.array(err[j])
        rows.append({**p, "cpu_ms_median": float(np.median(c_ms)), "cpu_ms_mean": float(np.mean(c_ms)),
                     "rms_position_error": float(np.sqrt(np.mean(e**2))), "fallbacks": fallbacks[j]})
    ref = rows[0]["cpu_ms_median"]
    for r in rows:
        r["cpu_ratio_to_first"] = r["cpu_ms_median"] / ref
    path = out / f"lockstep_{scenario.name}.json"
    path.write_text(json.dumps(rows, indent=1))
    print(json.dumps(rows, indent=1))


def tube(folder: Path, draws: int = 512, seed: int = 1) -> None:
    """Monte Carlo of the reported outer tube at every state of every run in ``folder`` with a tube.

    At each step ``k`` the sequence ``u*_k`` the run applied and the tube it reported; ``draws``
    wind sequences with ``|d_j| <= wind_bound`` (half at random corners of the box, the eight constant
    corners among them, half uniform), each through the nonlinear map (CasADi's ``map`` of the map
    ``model.step`` evaluates). Prints, per run, the draws outside, the largest worst ratio
    ``|x - centre| / width``, the median worst ratio of the uniform draws and the worst ratio per stage.
    """
    model = _model()
    step = model._step.map(draws)  # the function model.step and model.rollout evaluate, batched
    rng = np.random.default_rng(seed)
    half = draws // 2
    for path in sorted(folder.glob("*.npz")):
        z = np.load(path)
        if "tube_lower" not in z.files:
            continue
        spec = json.loads(path.with_suffix(".json").read_text())
        bound = SCENARIOS[spec["scenario"]](SEED).wind_bound
        N = z["plans"].shape[1]
        outside, total, worst, medians, stage = 0, 0, 0.0, [], np.zeros(N + 1)
        for k in range(1, len(z["t"])):
            lo, hi = z["tube_lower"][k], z["tube_upper"][k]
            corners = bound * rng.choice([-1.0, 1.0], size=(half, N, 3))
            corners[:8] = bound * np.array(np.meshgrid(*[[-1.0, 1.0]] * 3)).reshape(3, -1).T[:, None, :]
            winds = np.concatenate([corners, rng.uniform(-bound, bound, size=(draws - half, N, 3))])
            x = np.empty((draws, N + 1, model.nx))
            x[:, 0] = z["x"][k]
            for i in range(N):
                x[:, i + 1] = step(x[:, i].T, np.repeat(z["plans"][k][i][:, None], draws, axis=1),
                                   winds[:, i].T).full().T
            outside += int(np.sum(~np.all((x >= lo) & (x <= hi), axis=(1, 2))))
            total += draws
            centre, width = (lo + hi) / 2, (hi - lo) / 2
            ratio = np.where(width > 0, np.abs(x - centre) / np.where(width > 0, width, 1.0), 0.0)
            per_draw = ratio.max(axis=(1, 2))
            worst = max(worst, float(per_draw.max()))
            medians.append(float(np.median(per_draw[half:])))
            stage = np.maximum(stage, ratio.max(axis=(0, 2)))
        print(json.dumps({"run": spec["spec"], "states": len(z["t"]) - 1, "draws": total, "outside": outside,
                          "worst_ratio": worst, "median_worst_ratio_uniform": float(np.median(medians)),
                          "worst_ratio_per_stage": stage.round(4).tolist()}), flush=True)


def table(folder: Path) -> None:
    rows = [json.loads(p.read_text()) for p in sorted(folder.glob("*.json")) if not p.name.startswith("lockstep")]
    cols = ["spec", "rms_position_error", "rms_in_flight", "passes_per_instant", "later_passes",
            "infeasible_later_passes", "steps_J_above_J0", "median_J0_over_J", "fallbacks", "cpu_ms_median"]
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in rows:
        print("| " + " | ".join(f"{r[c]:.4g}" if isinstance(r[c], float) else str(r[c]) for c in cols) + " |")
    spiral = [r for r in rows if "rotor_std_spiral" in r]
    if spiral:
        cols = ["spec", "rotor_std_spiral", "rotor_range_spiral", "median_J_spiral", "median_J_after_touchdown",
                "max_J_after_touchdown", "last_J"]
        print()
        print("| " + " | ".join(cols) + " |")
        print("|" + "---|" * len(cols))
        for r in spiral:
            print("| " + " | ".join(f"{r[c]:.4g}" if isinstance(r[c], float) else str(r[c]) for c in cols) + " |")
    for p in sorted(folder.glob("lockstep_*.json")):
        print(f"\n{p.name}")
        for r in json.loads(p.read_text()):
            print(r)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name in ("run", "lockstep"):
        p = sub.add_parser(name)
        p.add_argument("specs", nargs="+")
        p.add_argument("--out", type=Path, required=True)
        p.add_argument("--steps", type=int, default=None, help="first steps only (a smoke test)")
    sub.choices["run"].add_argument("--Q", type=lambda v: [float(q) for q in v.split(",")], default=None,
                                    help="diagonal of another stage weight, 12 comma-separated values")
    for name in ("table", "tube"):
        p = sub.add_parser(name)
        p.add_argument("folder", type=Path)
    args = parser.parse_args(argv)
    if args.command == "run":
        run(args.specs, args.out, args.steps, args.Q)
    elif args.command == "lockstep":
        lockstep(args.specs, args.out, args.steps)
    elif args.command == "tube":
        tube(args.folder)
    else:
        table(args.folder)
    return 0


if __name__ == "__main__":
    sys.exit(main())
