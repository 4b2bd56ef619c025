"""Claims about the figure registry and the `python -m contractive_mpc figures` command."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from contractive_mpc import __main__ as cli
from contractive_mpc import figures
from contractive_mpc.compare import EQUAL_ACCURACY_TOLERANCE
from contractive_mpc.scenarios import climb_forward_land

REPO = Path(__file__).resolve().parents[1]


def _run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "contractive_mpc", "figures", *args],
        cwd=REPO, capture_output=True, text=True, timeout=300, check=False,
    )


def test_same_seed_same_fig1_data():
    a, b = figures.fig_data("fig1_wind"), figures.fig_data("fig1_wind")
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_fig1_data_is_the_scenario_wind():
    data = figures.fig_data("fig1_wind")
    scenario = climb_forward_land(seed=0)
    np.testing.assert_array_equal(data["wind"], scenario.wind)
    np.testing.assert_array_equal(data["times"], scenario.times)
    assert data["wind"].shape == (scenario.n_steps, 3)
    assert int(data["seed"]) == 0
    assert np.abs(data["wind"]).max() <= 1.0
    assert str(data["caption"]) == scenario.caption()


def test_fig_data_unknown_name_lists_registered():
    with pytest.raises(KeyError, match="fig1_wind"):
        figures.fig_data("no_such_figure")


def test_cli_builds_fig1(tmp_path):
    out = tmp_path / "figs"
    proc = _run_cli("--out", str(out), "--only", "fig1_wind")
    assert proc.returncode == 0, proc.stderr
    png, npz = out / "fig1_wind.png", out / "data" / "fig1_wind.npz"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert str(png) in proc.stdout and str(npz) in proc.stdout  # says where each file went
    with np.load(npz, allow_pickle=False) as saved:
        expected = figures.fig_data("fig1_wind")
        assert set(saved.files) == set(expected)
        for key in expected:
            np.testing.assert_array_equal(saved[key], expected[key], err_msg=key)


def test_cli_unknown_only_name_fails_naming_it(tmp_path):
    proc = _run_cli("--out", str(tmp_path), "--only", "fig1_wind", "fig9_nonsense")
    assert proc.returncode != 0
    assert "fig9_nonsense" in proc.stderr
    assert not (tmp_path / "fig1_wind.png").exists()  # nothing is built when a name is wrong


def test_cli_reports_failed_figure_and_builds_the_others(tmp_path, monkeypatch, capsys):
    def broken(out_dir, fast):
        raise RuntimeError("deliberately broken")

    monkeypatch.setitem(figures.FIGURES, "broken_figure", broken)
    status = cli.main(["figures", "--out", str(tmp_path), "--only", "broken_figure", "fig1_wind"])
    err = capsys.readouterr().err
    assert status == 1
    assert "broken_figure" in err and "deliberately broken" in err
    assert (tmp_path / "fig1_wind.png").exists()


# ---------------------------------------------------------------- Figs. 2-5: registry and plumbing
CLOSED_LOOP_FIGURES = ("fig2_climb", "fig3_spiral", "fig4_spiral", "fig5_comparison")


def test_every_figure_of_the_paper_is_registered_in_order():
    assert list(figures.FIGURES) == ["fig1_wind", *CLOSED_LOOP_FIGURES, "sec53_cost"]
    assert [figures.PAPER_FIGURE[n] for n in figures.FIGURES] == [f"Fig. {i}" for i in range(1, 6)] + ["Sec. 5.3"]
    # fig1 needs no simulation; sec53_cost flies its own lockstep run (contractive_mpc.timing), not cached runs
    assert set(figures.FIGURE_RUNS) == set(CLOSED_LOOP_FIGURES)


def test_cli_lists_every_figure():
    proc = _run_cli("--list")
    assert proc.returncode == 0, proc.stderr
    assert [line.split("\t")[0] for line in proc.stdout.splitlines()] == ["fig1_wind", *CLOSED_LOOP_FIGURES,
                                                                          "sec53_cost"]


def test_heading_error_is_the_angle_to_the_centre():
    centre = np.array([1.0, 0.0])
    pos = np.zeros((4, 2))
    psi = np.array([0.0, np.pi / 2, np.pi, -np.pi / 4])  # centre due north of the vehicle
    np.testing.assert_allclose(figures.heading_error(pos, psi, centre), [0.0, np.pi / 2, np.pi, np.pi / 4],
                               atol=1e-12)


# ---------------------------------------------------------------- fast mode (FAST_STEPS steps)
def test_fig3_and_fig4_share_one_simulation():
    figures.clear_cache()
    assert figures.precompute(["fig3_spiral", "fig4_spiral"], fast=True) == 1
    assert figures.precompute(["fig3_spiral", "fig4_spiral"], fast=True) == 0  # cached now
    d3, d4 = figures.fig3_spiral_data(fast=True), figures.fig4_spiral_data(fast=True)
    np.testing.assert_array_equal(d3["heading_error"], d4["heading_error"])
    assert int(d3["n_steps"]) == figures.FAST_STEPS and bool(d3["fast"])


def test_same_seed_same_fig3_data_twice_without_the_cache():
    figures.clear_cache()
    a = figures.fig_data("fig3_spiral", fast=True)
    figures.clear_cache()  # simulate afresh: the equality is the run's, not the cache's
    b = figures.fig_data("fig3_spiral", fast=True)
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_closed_loop_returns_a_copy_of_the_cached_run():
    r = figures.closed_loop("spiral_descent", fast=True)
    r.x[:] = np.nan
    assert np.all(np.isfinite(figures.closed_loop("spiral_descent", fast=True).x))


def test_fig2_fast_data_shapes_and_errors_come_from_the_runs():
    d = figures.fig2_climb_data(fast=True)
    K, H = figures.FAST_STEPS, len(figures.FIG2_HORIZONS_FAST)
    assert d["x"].shape == (K + 1, 12) and d["u"].shape == (K, 4) and d["J"].shape == (K,)
    assert d["position_errors"].shape == (H, K) and tuple(d["horizons"]) == figures.FIG2_HORIZONS_FAST
    for i, N in enumerate(figures.FIG2_HORIZONS_FAST):
        r = figures.closed_loop("climb_forward_land", "iterated", N, fast=True)
        np.testing.assert_array_equal(d["position_errors"][i], r.position_error)
    assert np.all(d["J"] <= d["J0"] * (1 + 1e-6))
    assert "iterated robust NMPC" in str(d["caption"]) and climb_forward_land(0).caption() in str(d["caption"])


def test_fig5_fast_matching_horizon_follows_the_rule():
    d = figures.fig5_comparison_data(fast=True)
    horizons = [int(n) for n in d["plain_horizons"]]
    assert horizons == [figures.HORIZON, *figures.FIG5_PLAIN_HORIZONS]
    rms = dict(zip(horizons, d["plain_rms"], strict=True))
    assert float(d["match_tolerance"]) == EQUAL_ACCURACY_TOLERANCE  # compare.equal_accuracy_ratio's rule
    good = [N for N in figures.FIG5_PLAIN_HORIZONS
            if rms[N] <= float(d["iterated_rms"]) * (1 + EQUAL_ACCURACY_TOLERANCE)]
    match = int(d["matching_horizon"])
    if good:
        assert bool(d["matched"]) and match == good[0]
    else:
        assert not bool(d["matched"]) and rms[match] == min(rms[N] for N in figures.FIG5_PLAIN_HORIZONS)
        assert "closest" in str(d["caption"])
    for N in figures.FIG5_PLAIN_HORIZONS:
        assert f"N = {N}: {rms[N]:.3f} m" in str(d["caption"])  # every tried value is reported


def test_fast_builders_write_every_png_and_the_data(tmp_path):
    expected = {
        "fig2_climb": ["fig2a_position", "fig2b_rotor_speeds", "fig2c_costs", "fig2d_position_errors"],
        "fig3_spiral": ["fig3_spiral"],
        "fig4_spiral": ["fig4a_rotor_speeds", "fig4b_costs"],
        "fig5_comparison": ["fig5_comparison"],
    }
    for name, pngs in expected.items():
        paths = figures.FIGURES[name](tmp_path, True)
        assert paths == [tmp_path / f"{p}.png" for p in pngs] + [tmp_path / "data" / f"{name}.npz"]
        for png in paths[:-1]:
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        with np.load(paths[-1], allow_pickle=False) as saved:
            data = figures.fig_data(name, fast=True)
            assert set(saved.files) == set(data)
            for key in data:
                np.testing.assert_array_equal(saved[key], data[key], err_msg=f"{name}: {key}")


# ---------------------------------------------------------------- Sec. 5.3: accuracy against cost
@pytest.fixture(scope="module")
def sec53(tmp_path_factory):
    """The sec53_cost figure built in fast mode (60 steps): its files and its saved data."""
    out = tmp_path_factory.mktemp("sec53")
    paths = figures.FIGURES["sec53_cost"](out, True)
    with np.load(paths[-1], allow_pickle=False) as saved:
        data = {key: saved[key] for key in saved.files}
    return out, paths, data


def _row(data, label: str) -> int:
    return [str(s) for s in data["labels"]].index(label)


def test_sec53_builder_writes_the_png_and_every_controller(sec53):
    out, paths, data = sec53
    assert paths == [out / "sec53_cost.png", out / "data" / "sec53_cost.npz"]
    assert paths[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    fam = [str(f) for f in data["family"]]
    assert [int(N) for N, f in zip(data["horizons"], fam, strict=True) if f == "plain"] == [3, 5, 10, 15, 20]
    assert [int(q) for q, f in zip(data["max_passes"], fam, strict=True) if f == "iterated"] == [1, 2, 3]
    assert [int(N) for N, f in zip(data["horizons"], fam, strict=True) if f == "ipopt"] == [3, 10]
    assert fam.count("tube") == 1 and fam.count("cannon") == 1
    assert data["cpu_ms"].shape == (len(fam), figures.FAST_STEPS) and bool(data["fast"])
    assert np.all(data["cpu_ms"] > 0) and np.all(data["fallbacks"] == 0)
    timed = data["cpu_ms"][:, figures.SEC53_TIMED_FROM:]
    np.testing.assert_allclose(data["cpu_mean_ms"], timed.mean(axis=1))


def test_sec53_counts_are_what_each_algorithm_computes(sec53):
    # Counted, not timed. Plain NMPC (14): one rollout of N stages and one QP per step. Algorithm 2: one
    # rollout per pass (the reported tube of decision 9 comes with the fast route's one compiled call,
    # fastpath/tubefunction.py, not from another rollout), at most max_iterations passes, each a QP or a cone
    # solve. IPOPT linearizes no rollout of the model (its Jacobians are CasADi's, inside the NLP).
    _, _, d = sec53
    for i, f in enumerate(str(f) for f in d["family"]):
        routes = d["qp"][i] + d["sqp"][i] + d["socp"][i]
        if f == "plain":
            assert d["linearizations"][i] == 1 and d["stages"][i] == d["horizons"][i] and d["qp"][i] == 1
        elif f in ("iterated", "tube"):
            assert d["linearizations"][i] == pytest.approx(d["iterations"][i], abs=1e-12)
            assert d["stages"][i] == pytest.approx(d["horizons"][i] * d["linearizations"][i], abs=1e-12)
            assert 1 <= d["iterations"][i] <= d["max_passes"][i]
            assert routes == pytest.approx(d["iterations"][i], abs=1e-12)
        elif f == "ipopt":
            assert d["linearizations"][i] == 0 and routes == 0 and d["iterations"][i] >= 1
    # A second pass is always taken (J0 of the warm start (16) is far above J, the stopping rule never
    # fires at the first); measured 2.00 and 3.00 passes per step in fast mode and over 400 steps.
    for q in (2, 3):
        assert d["iterations"][_row(d, f"iterated, N = 3, {q} passes")] >= q - 0.1
    # Cannon et al.'s tube cones bind at every solve: no pass is settled by the QP (measured 0 of 4 per step).
    assert d["qp"][_row(d, "Cannon et al., N = 3")] == 0


def test_sec53_accuracy_half_of_the_claim(sec53):
    # Fast mode (60 steps) measured RMS: plain 1.026, 0.777, 0.333, 0.127 m at N = 3, 5, 10, 15; iterated N = 3
    # 1.026 (1 pass), 0.251 (2), 0.257 (3). The margins hold on the whole maneuver too (figures/README.md).
    _, _, d = sec53
    plain = [float(d["rms"][_row(d, f"plain NMPC, N = {N}")]) for N in (3, 5, 10, 15)]
    assert all(a > 1.2 * b for a, b in zip(plain, plain[1:], strict=False))   # a longer horizon helps plain NMPC
    one, three = (float(d["rms"][_row(d, f"iterated, N = 3, {q}")]) for q in ("1 pass", "3 passes"))
    # One pass of Algorithm 2 is plain NMPC's solve plus constraints that do not bind there ((15) never binds
    # at a first pass): the same accuracy; the later passes are what gains the factor.
    assert one == pytest.approx(plain[0], rel=0.05)
    assert three <= 0.35 * plain[0]
    assert int(d["matching_horizon"]) in (10, 15, 20) and plain[1] > three


def test_plot_helpers_take_a_result_or_arrays():
    from contractive_mpc import plotting

    r = figures.closed_loop("spiral_descent", fast=True)
    K = r.n_steps
    with plotting.style():
        fig = plotting.blank_figure()
        axes = [fig.add_subplot(3, 3, i + 1) for i in range(3)]
        assert len(plotting.plot_positions(axes, r)) == 3
        assert len(plotting.plot_positions(axes, r.t, r.x[:K, :3])) == 3
        ax = fig.add_subplot(3, 3, 4)
        assert len(plotting.plot_rotor_speeds(ax, r)) == 4
        assert len(plotting.plot_costs(fig.add_subplot(3, 3, 5), r.t, r.J, r.J0)) == 2
        line = plotting.plot_position_errors(fig.add_subplot(3, 3, 6), r)
        np.testing.assert_array_equal(line.get_ydata(), r.position_error)
        assert "N = 3" in line.get_label()
        ax3 = fig.add_subplot(3, 3, 7, projection="3d")
        assert len(plotting.plot_path(ax3, r, heading_every=20)) == 3  # reference, path, arrows
        assert len(plotting.plot_path(fig.add_subplot(3, 3, 8), r.x[:K, :3])) == 1
    with pytest.raises(ValueError, match="position"):
        plotting.plot_positions(axes, r.t)


# ---------------------------------------------------------------- full length (the claims need it)
@pytest.fixture(scope="module")
def full():
    """Figs. 2-4 at full length: five closed loops (four horizons of Sec. 5.1, the spiral), in parallel."""
    figures.precompute(["fig2_climb", "fig4_spiral"], fast=False)
    return {name: figures.fig_data(name, fast=False) for name in ("fig2_climb", "fig3_spiral", "fig4_spiral")}


def test_fig2_reaches_3m_and_is_on_the_ground_at_touchdown(full):
    d = full["fig2_climb"]
    k = int(round(float(d["touchdown_time"]) / float(d["Ts"])))  # t = 35 s
    h = d["x"][:, 2]
    print(f"max altitude {h.max():.3f} m, altitude at touchdown {h[k]:.4f} m")
    assert h.max() == pytest.approx(3.0, abs=0.3)  # measured 3.112 m
    # Measured 0.056 m (warm start (16) read literally, Algorithm 2 bounded by the previous pass; 0.046 m
    # with "hover" or with bounds="instant"): the landing ramp ends at t = 35 s and the vehicle settles after it.
    assert abs(h[k]) <= 0.08


@pytest.mark.parametrize("name", ["fig2_climb", "fig4_spiral"])
def test_fig2c_and_fig4b_J_never_exceeds_J0(full, name):
    d = full[name]
    # (15) with du = 0 feasible at cost J0. Measured max J / J0 = 0.021 (2c), 0.0039 (4b): the warm start
    # (16) ends in rotor speeds 0 (docs/design.md, decision 7; tests/test_paper_results.py).
    print(f"{name}: max J / J0 = {np.max(d['J'] / d['J0']):.4f}")
    assert np.all(d["J"] <= d["J0"] * (1 + 1e-6)), np.max(d["J"] - d["J0"])


def test_fig2d_rms_errors_of_the_horizons_differ_little(full):
    # Measured (seed 0, 400 steps): RMS 0.236 m (N = 3), 0.113 (5), 0.105 (10), 0.307 (20); the largest
    # difference to N = 3 is 0.130 m (N = 10). Not monotone in N: N = 20 is the worst, in the east axis
    # (weight 1 in (23), v and phi 0), and the full NLP degrades the same way (figures/README.md).
    d = full["fig2_climb"]
    assert tuple(d["horizons"]) == figures.FIG2_HORIZONS
    print(dict(zip(d["horizons"].tolist(), d["rms_position_errors"].round(3).tolist(), strict=True)))
    assert np.all(d["rms_position_errors"] < 0.6)
    assert np.max(d["rms_difference_to_N3"]) <= 0.2


def test_fig4_heading_error_to_the_spiral_centre_after_the_transient(full):
    # From 2 s after the spiral starts (t = 17 s) to touchdown (t = 55 s), windless (Sec. 5.2). Measured:
    # heading error max 1.10 deg, RMS 0.25 deg; the yaw tracks psi_ref within 1.84 deg (at t = 17.1 s, the
    # end of the turn-in). In the 1 N gusts of spiral_descent_gusts the heading error reaches 9.4 deg.
    d = full["fig4_spiral"]
    t = d["times"]
    window = (t >= d["heading_window"][0] - 1e-9) & (t <= d["heading_window"][1] + 1e-9)
    print(f"heading error max {float(d['heading_error_max_deg']):.1f} deg, "
          f"RMS {float(d['heading_error_rms_deg']):.1f} deg, yaw error max "
          f"{np.degrees(d['yaw_error'][window].max()):.2f} deg")
    assert tuple(d["heading_window"]) == (17.0, 55.0)
    assert np.degrees(d["heading_error"][window].max()) <= 3.0
    assert float(d["heading_error_rms_deg"]) <= 1.0
    assert np.degrees(d["yaw_error"][window].max()) <= 4.0
    np.testing.assert_array_equal(d["heading_error"], full["fig3_spiral"]["heading_error"])  # one run


def test_fig4_spiral_statistics_come_from_the_run(full):
    # The numbers Fig. 4's captions print (and tests/test_paper_results.py tests against Sec. 5.2) are
    # those of the logged run over the spiral window.
    d = full["fig4_spiral"]
    r = figures.closed_loop("spiral_descent", fast=False)
    lo, hi = (float(v) for v in d["spiral_window"])
    window = (r.t >= lo - 1e-9) & (r.t <= hi + 1e-9)
    np.testing.assert_array_equal(d["u"], r.u)
    np.testing.assert_allclose(d["rotor_std_spiral"], np.std(r.u[window], axis=0), rtol=1e-12)
    np.testing.assert_allclose(d["J_percentiles_spiral"], np.percentile(r.J[window], [5, 50, 95]), rtol=1e-12)
    assert float(d["J_last"]) == r.J[-1]
    assert str(d["warm_start"]) == "paper" and str(d["bounds"]) == "previous_pass"
