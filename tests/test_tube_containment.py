"""Monte Carlo of the outer tube (20): every true trajectory lies inside the tube a solve reports.

docs/design.md, decision 9. The tube of a :class:`~contractive_mpc.algorithms.result.SolveResult`
(``tube_lower``, ``tube_upper``) claims to contain the nonlinear trajectory from ``x_k`` under the
applied sequence ``u*_k`` for *every* wind with ``|d_j| <= wind_bound`` at every stage. The states,
sequences and tubes are those of the paper's controller (iterated robust NMPC, N = 3, the figures'
runs) in closed loop on both maneuvers:

- Sec. 5.1, ``climb_forward_land`` (1 N gusts; the estimate handed to the controller is the last
  measured wind, footnote 1);
- Sec. 5.2, ``spiral_descent``, flown in calm air as in the paper (docs/design.md, decision 8), with the
  robust design bound of 1 N as the admissible set: the tube the controller reports there is the one
  for that set, and calm air is one of its members. (Its estimate is 0, so the box is centred.)

At each of 20 states spread over the whole maneuver: all 2^(3N) = 512 corner sequences of the box
(each wind component at +-1 N at each stage, where the linear part of the deviation is largest)
and 100 uniform draws, 12 240 draws per maneuver, each pushed through the nonlinear map
(``model.rollout``, batched with CasADi's ``map``; checked equal to ``model.rollout`` bit for bit).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from contractive_mpc import figures
from contractive_mpc.discretization import DiscreteModel
from contractive_mpc.models import Quadcopter
from contractive_mpc.scenarios import SCENARIOS

N_STATES = 20
N_UNIFORM = 100
MANEUVERS = ("climb_forward_land", "spiral_descent")
ROTATION = slice(6, 12)  # phi, theta, psi, p, q, r of (43)

MODEL = DiscreteModel(Quadcopter())


def _winds(bound: float, N: int, rng: np.random.Generator) -> np.ndarray:
    """Every corner sequence of the box, then uniform draws; shape (draws, N, 3)."""
    corners = bound * np.array(list(itertools.product((-1.0, 1.0), repeat=3 * N))).reshape(-1, N, 3)
    return np.concatenate([corners, rng.uniform(-bound, bound, size=(N_UNIFORM, N, 3))])


def _rollouts(x0: np.ndarray, u: np.ndarray, winds: np.ndarray) -> np.ndarray:
    """``model.rollout(x0, u, w)`` for every ``w`` at once, shape (draws, N + 1, nx)."""
    M, N = winds.shape[0], u.shape[0]
    step = MODEL._step.map(M)  # the same CasADi function as model.step, evaluated column by column
    out = np.empty((M, N + 1, MODEL.nx))
    out[:, 0] = x0
    for i in range(N):
        out[:, i + 1] = step(out[:, i].T, np.repeat(u[i][:, None], M, axis=1), winds[:, i].T).full().T
    return out


@pytest.fixture(scope="module", params=MANEUVERS)
def monte_carlo(request):
    """Per maneuver: the true trajectories of every draw at 20 closed-loop states and their tubes."""
    name = request.param
    run = figures.closed_loop(name, fast=False)
    plans = figures.applied_sequences(name, fast=False)
    bound = SCENARIOS[name](figures.SEED).wind_bound  # 1 N for both (the design bound for the spiral)
    K, N = run.n_steps, run.horizon
    rng = np.random.default_rng(20240610)
    states = np.linspace(1, K - 1, N_STATES).astype(int)  # from the first move to the ground
    trajectories, lower, upper = [], [], []
    for k in states:
        winds = _winds(bound, N, rng)
        trajectories.append(_rollouts(run.x[k], plans[k], winds))
        lower.append(run.tube_lower[k])
        upper.append(run.tube_upper[k])
    return {"name": name, "run": run, "plans": plans, "states": states, "bound": bound,
            "x": np.array(trajectories), "lower": np.array(lower)[:, None], "upper": np.array(upper)[:, None]}


def test_the_batched_rollout_is_model_rollout(monte_carlo):
    run, plans, k = monte_carlo["run"], monte_carlo["plans"], int(monte_carlo["states"][7])
    winds = _winds(monte_carlo["bound"], run.horizon, np.random.default_rng(1))[::37]
    batched = _rollouts(run.x[k], plans[k], winds)
    for w, x in zip(winds, batched, strict=True):
        np.testing.assert_array_equal(x, MODEL.rollout(run.x[k], plans[k], w))


def test_every_draw_lies_inside_the_reported_tube(monte_carlo):
    x, lower, upper = monte_carlo["x"], monte_carlo["lower"], monte_carlo["upper"]
    assert x.shape[:2] == (N_STATES, 2 ** (3 * monte_carlo["run"].horizon) + N_UNIFORM)
    assert np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))
    outside = ~np.all((x >= lower) & (x <= upper), axis=(2, 3))
    excess = np.maximum(x - upper, lower - x).max()
    print(f"{monte_carlo['name']}: {outside.size - outside.sum()} of {outside.size} draws inside, "
          f"largest excess {excess:.3g}")
    # Measured at every state of both runs (204 288 and 332 288 draws, `tools/paper_results.py tube`): none
    # outside, no tolerance needed.
    assert not outside.any(), f"{outside.sum()} draws outside, by up to {excess:.3g}"


def test_the_rotation_states_get_width_zero_and_the_wind_does_not_reach_them(monte_carlo):
    # The wind is a force at the centre of gravity (docs/design.md, decision 4): under fixed inputs
    # the attitude rows of (45) do not depend on it, so their exact tube is a single trajectory.
    x, lower, upper = monte_carlo["x"], monte_carlo["lower"], monte_carlo["upper"]
    assert np.all(lower[..., ROTATION] == upper[..., ROTATION])
    assert np.all(x[..., ROTATION] == lower[..., ROTATION])


def test_the_tube_is_tight(monte_carlo):
    # Tightness: for each draw the worst ratio |x_true - centre| / half-width over the states and
    # stages of non-zero width. At stage 1 the deviation is B_d (d - d^) plus a second-order
    # remainder, so a corner wind reaches |B_d| rho: the width up to the remainder bound (measured
    # 1 - 1.6e-7). Uniform draws reach a median worst ratio of 0.74 (Sec. 5.1) and 0.80 (Sec. 5.2)
    # over every state of the runs; a tube inflated by 1.5 would fall below 0.55.
    x, lower, upper = monte_carlo["x"], monte_carlo["lower"], monte_carlo["upper"]
    centre, width = (lower + upper) / 2, (upper - lower) / 2
    moving = width > 0
    ratio = np.where(moving, np.abs(x - centre) / np.where(moving, width, 1.0), 0.0)
    worst = ratio.max(axis=(2, 3))  # (states, draws)
    corners = 2 ** (3 * monte_carlo["run"].horizon)
    median_uniform = float(np.median(worst[:, corners:]))
    stage1 = float(ratio[:, :, 1].max())
    print(f"{monte_carlo['name']}: stage-1 worst ratio {stage1:.8f}, median worst ratio of the uniform "
          f"draws {median_uniform:.3f}")
    assert 1.0 - 1e-4 <= stage1 <= 1.0
    assert 0.6 <= median_uniform <= 0.95
