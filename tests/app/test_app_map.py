"""The stability map view: its colours are the linear growth rate, a click sets the sliders.

Expected values come from muscle_core.stability.report on freshly built chains (the
closed-form damped spectrum of one chain at a time), not from the vectorised sweep that
the map is made of, and not from the dashboard.
"""

import numpy as np
import pytest
from manual_executor import ManualExecutor
from muscle_dashboard import runner

from muscle_core import Chain, Muscle, figures
from muscle_core.stability import report


def _layer(dash, name):
    (cds,) = dash.map_view.figure.layer_sources(name)
    return cds.data


def _image(dash):
    """(lambda centres, chi centres, growth rate (chi, lambda)) as the browser gets them."""
    g = _layer(dash, "growth")
    img = np.asarray(g["image"][0], float)
    rows, cols = img.shape
    lam = g["x"][0] + (np.arange(cols) + 0.5) * g["dw"][0] / cols
    chi = g["y"][0] + (np.arange(rows) + 0.5) * g["dh"][0] / rows
    return lam, chi, figures.inverse_asinh_scale(img, figures.MAP_SCALE)


def _growth(lam, chi, **kw):
    return report(Chain(Muscle(chi_bm=chi), lambda_m=lam, **kw)).growth_rate_predicted


@pytest.mark.parametrize(
    ("lam", "chi", "sign"),
    [
        (1.15, 0.0, 1),  # on the dip: grows
        (0.85, 0.0, -1),  # ascending limb: decays
        (1.15, 0.0015, -1),  # the paper's stabilised case
        (0.99, 0.003, 1),  # the dip below 1: no chi_BM helps
        (1.70, 0.0015, 1),  # F_A < 0 in the published fit: negative damping
        (1.45, 0.0, -1),
    ],
)
def test_map_cells_are_the_linear_growth_rate(dashboard, lam, chi, sign):
    lams, chis, growth = _image(dashboard)
    j, i = int(np.argmin(abs(lams - lam))), int(np.argmin(abs(chis - chi)))
    assert lams[j] == pytest.approx(lam, abs=1e-9) and chis[i] == pytest.approx(chi, abs=1e-12)
    expected = _growth(lam, chi)
    assert growth[i, j] == pytest.approx(expected, rel=1e-9, abs=1e-12)
    assert np.sign(expected) == sign


def test_negative_damping_is_marked_where_the_active_curve_is_negative(dashboard):
    rect = _layer(dashboard, "negative_damping")
    drawn = sorted(zip(rect["x0"], rect["x1"], strict=True))
    # brute force: where dF/de < 0 on a fine grid (a F_A < 0 in the published sfu fit)
    mu = Muscle()
    x = np.linspace(0.4, 1.75, 135_001)
    neg = mu.damping(x) < 0
    edges = np.flatnonzero(np.diff(neg.astype(int)))
    starts = [x[0]] * bool(neg[0]) + [x[k + 1] for k in edges if not neg[k]]
    ends = [x[k] for k in edges if neg[k]] + [x[-1]] * bool(neg[-1])
    assert len(drawn) == len(starts) == 2  # near 0.40-0.43 and 1.69-1.72
    for (lo, hi), a, b in zip(drawn, starts, ends, strict=True):
        assert lo == pytest.approx(max(a, 0.395), abs=2e-5) and hi == pytest.approx(b, abs=2e-5)
        mid = 0.5 * (lo + hi)
        # the curve rises there, yet the damped spectrum grows
        assert mu.stiffness(mid) > 0 and _growth(mid, 0.0) > 0


def test_the_dip_edge_line_separates_growth_from_decay(dashboard):
    line = _layer(dashboard, "neutral")
    lam, chi = np.asarray(line["lambda_m"], float), np.asarray(line["chi_bm"], float)
    keep = np.isfinite(lam) & (lam > 1.0)
    for at in (1.05, 1.124, 1.2, 1.3):
        star = float(np.interp(at, lam[keep], chi[keep]))
        assert star > 0
        assert _growth(at, star * 0.97) > 0 > _growth(at, star * 1.03)
    # the dashed line is the critical chi_BM
    crit = np.asarray(_layer(dashboard, "critical")["chi_bm"], float)
    np.testing.assert_allclose(crit, Muscle().critical_chi().chi, rtol=1e-12)


def test_a_click_sets_both_sliders_and_redraws(dashboard):
    dashboard.chain.lambda_m = 0.85
    before = dashboard.scheduler.latest
    dashboard.map_view.click(1.2031, 0.000523)
    assert dashboard.scheduler.latest == before + 1  # one request for both settings
    # rounded to the sliders' steps (0.005 and 1e-5)
    assert dashboard.chain.lambda_m == pytest.approx(1.205)
    assert dashboard.muscle.chi_bm == pytest.approx(0.00052)
    assert dashboard.controls.lambda_m.value == pytest.approx(1.205)
    assert dashboard.controls.chi_bm.value == pytest.approx(0.00052)
    assert dashboard.current.snapshot.lambda_m == pytest.approx(1.205)
    current = _layer(dashboard, "current")
    assert float(current["lambda_m"][0]) == pytest.approx(1.205)
    assert float(current["chi_bm"][0]) == pytest.approx(0.00052)
    # the status shows the new linear verdict
    rate = _growth(1.205, 0.00052)
    assert rate > 0 and f"max Re ω = {rate:.3g} 1/s" in dashboard.status.object
    # an empty click (no coordinates) changes nothing
    dashboard.map_view.click(None, None)
    assert dashboard.scheduler.latest == before + 1


def test_a_click_outside_the_ranges_is_clipped(dashboard):
    dashboard.map_view.click(2.5, -0.01)
    assert dashboard.chain.lambda_m == Chain.param.lambda_m.bounds[1]
    assert dashboard.muscle.chi_bm == 0.0
    # nothing refused (lambda_M = 1.8 itself is a run beyond the server's budget: the
    # negative-damping strip of the sfu fit)
    assert "Not applied" not in dashboard.messages.object


def test_the_map_is_recomputed_only_when_its_settings_change(dashboard):
    image = _layer(dashboard, "growth")["image"][0]
    dashboard.chain.lambda_m = 1.3
    dashboard.muscle.chi_bm = 0.001
    dashboard.chain.seed = 5
    assert _layer(dashboard, "growth")["image"][0] is image  # not even re-sent
    dashboard.chain.segments = 40
    lams, chis, growth = _image(dashboard)
    assert _layer(dashboard, "growth")["image"][0] is not image
    j, i = int(np.argmin(abs(lams - 1.15))), 0
    assert growth[i, j] == pytest.approx(_growth(1.15, 0.0, segments=40), rel=1e-9)
    assert "N = 40" in dashboard.map_view.figure.data.title
    dashboard.muscle.kappa_ratio = 0.5  # critical chi ~0.008: the chi axis grows to show it
    _lams, chis, _growth_rates = _image(dashboard)
    crit = Muscle(kappa_ratio=0.5).critical_chi().chi
    assert chis[-1] > crit > 0.003


def test_a_failing_map_says_so_and_the_page_keeps_working(dashboard, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("map exploded")

    dashboard.map_view  # noqa: B018 (its tab opened: the map is built)
    monkeypatch.setattr(runner, "stability_map", broken)
    runner.MAPS.clear()
    dashboard.chain.segments = 30
    assert dashboard.messages.visible and "map exploded" in dashboard.messages.object
    assert dashboard.current.snapshot.chain[1] == ("segments", 30)
    assert dashboard.current.error is None
    monkeypatch.undo()
    dashboard.chain.lambda_m = 1.2  # the next request tries the map again
    assert "N = 30" in dashboard.map_view.figure.data.title


def test_the_newest_map_wins_off_the_event_loop(document):
    import panel as pn
    from muscle_dashboard.dashboard import Dashboard

    runner.MAPS.clear()
    pool = ManualExecutor()
    dash = Dashboard(executor=pool)
    pn.Column(*dash.main()).get_root(document)
    view = dash.map_view  # its tab opened: the map of these settings is built
    dash.chain.segments = 20
    assert dash.map_loading
    dash.chain.segments = 25
    pool.finish(runner.compute_map)  # the N = 20 map: stale, never shown
    assert "N = 17" in view.figure.data.title
    pool.finish(runner.compute_map)
    assert "N = 25" in view.figure.data.title
    assert not dash.map_loading


def test_the_map_tab_follows_only_while_shown(dashboard):
    """Left for the Live tab, the map's marker and the trajectories wait (no update sent
    per answer or frame); shown again, they show the settings on screen."""
    dashboard.tabs.active = 1  # built when first shown
    mapped = dashboard.map_view.figure.layer_sources("current")[0]
    (marker,) = dashboard.trajectories.figure.layer_sources("marker")
    assert list(mapped.data["lambda_m"]) == [dashboard.chain.lambda_m]
    dashboard.tabs.active = 0
    before_run = dashboard.trajectories.base
    shown_t = list(marker.data["t"])
    dashboard.chain.lambda_m = 1.3
    dashboard._on_frame(0.5)
    assert dashboard.current.snapshot.lambda_m == 1.3  # the Live tab shows the new run
    assert list(mapped.data["lambda_m"]) != [1.3]
    assert dashboard.trajectories.base is before_run and list(marker.data["t"]) == shown_t
    dashboard.tabs.active = 1
    assert list(mapped.data["lambda_m"]) == [1.3]
    assert dashboard.trajectories.base is not before_run
    assert list(marker.data["t"])[:1] == [dashboard.chain_view.time]
    dashboard._on_frame(0.25)  # shown: the marker follows the player again
    assert list(marker.data["t"])[:1] == [0.25]
