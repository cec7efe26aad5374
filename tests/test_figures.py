"""The shared HoloViews figures carry the right data.

Every expected value here is computed independently of muscle_core: the sfu curves from
their published constants (reference/curves.json, copied below), the base material from
the paper's eq. force_neohookean, slopes by finite differences, spectra by dense numpy
eigenvalues of the linearised chain, lengths from the physics (fixed total length).
"""

from __future__ import annotations

import math

import holoviews as hv
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from muscle_core import Chain, Muscle, simulate
from muscle_core import figures as fig

# ---- independent curves: sfu constants (sfu-nml/flexodeal), F_NH as printed -------------

SFU_ACTIVE = [
    (0.642587074375392, 1.290128342448810, 0.629168420414746),
    (0.325979591577056, 5.308969899884336, -4.520101562237307),
    (0.328204247867325, 6.744187042136006, 1.689155892259429),
    (0.015388902741327, 19.823676877725276, -7.386155292116579),
    (0.139240359517525, 8.038287396059996, 2.543022326676525),
    (0.001801867529599, 32.237736486095052, -6.454098315528945),
    (0.012560837549867, 23.117614057963024, -2.643346778503341),
]


def f_active(lam):
    lam = np.asarray(lam, float)
    s = sum(a * np.sin(b * lam + c) for a, b, c in SFU_ACTIVE)
    return np.where((lam >= 0.4) & (lam <= 1.75), s, 0.0)


def f_passive(lam):
    lam = np.asarray(lam, float)
    return np.piecewise(
        lam,
        [
            lam <= 1,
            (lam > 1) & (lam <= 1.25),
            (lam > 1.25) & (lam <= 1.5),
            (lam > 1.5) & (lam <= 1.65),
            lam > 1.65,
        ],
        [
            0.0,
            lambda x: 2.353844827629192 * (x - 1) ** 2,
            lambda x: (
                3.436356700507747 * (x - 1.25) ** 2
                + 1.176922413814596 * (x - 1.25)
                + 0.1471153017268245
            ),
            lambda x: (
                0.4274082856676522 * (x - 1.5) ** 2
                + 2.8951007640684696 * (x - 1.5)
                + 0.6561181989622077
            ),
            lambda x: 3.023323249768765 * (x - 1.65) + 1.1,
        ],
    )


def f_base(lam, kappa_ratio=5.0, nu=0.499):
    """Paper eq. force_neohookean / F0, printed Lamé form."""
    lam = np.asarray(lam, float)
    l_lam = nu / ((1 - nu) * (1 - 2 * nu))
    l_mu = 1 / (2 * (1 + nu))
    with np.errstate(divide="ignore", invalid="ignore"):
        v = kappa_ratio * (l_mu * lam + (l_lam * np.log(lam) - l_mu) / lam)
    return np.where(lam >= 1, v, 0.0)


def f_total(lam, chi, activation=1.0):
    """F(l, 0) / F0 with F_V(0) = 1 (sfu)."""
    return (1 - chi) * (activation * f_active(lam) + f_passive(lam)) + chi * f_base(lam)


def negative_slope_intervals(chi, lo=0.4, hi=1.75, h=1e-4):
    """Brute force: sign scan of the finite-difference slope of the independent total."""
    x = np.arange(lo, hi + h / 2, h)
    slope = np.diff(f_total(x, chi)) / h
    mid = 0.5 * (x[1:] + x[:-1])
    neg = slope < 0
    out, start = [], None
    for xi, n in zip(mid, neg, strict=True):
        if n and start is None:
            start = xi
        if not n and start is not None:
            out.append((start, xi))
            start = None
    if start is not None:
        out.append((start, hi))
    return out


def critical_chi_bisection(tol=1e-8):
    """Smallest chi_BM with no negative finite-difference slope on l >= 1."""

    def dips_above_one(chi):
        return [iv for iv in negative_slope_intervals(chi, 1.0, 1.75, 2e-5) if iv[1] > 1.0 + 1e-3]

    lo, hi = 0.0, 0.01
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if dips_above_one(mid) else (lo, mid)
    return hi


# ---- helpers to read the plot objects -------------------------------------------------


def layers(overlay, kind):
    return [el for el in overlay.values() if isinstance(el, kind)]


def curve_by_label(overlay, prefix):
    hits = [c for c in layers(overlay, hv.Curve) if c.label.startswith(prefix)]
    assert len(hits) == 1, [c.label for c in layers(overlay, hv.Curve)]
    return hits[0]


def spans(overlay):
    """(left, right) of every shaded interval: VSpans and the rows of Rectangles layers."""
    out = [tuple(float(v) for v in s.data) for s in layers(overlay, hv.VSpan)]
    for r in layers(overlay, hv.Rectangles):
        lo, hi = r.dimension_values(0).tolist(), r.dimension_values(2).tolist()
        out += list(zip(lo, hi, strict=True))
    return sorted(out)


def layer(overlay, names, name):
    """The element of layer ``name`` (the builders draw one element per layer, in order)."""
    return dict(zip(names, overlay.values(), strict=True))[name]


def vertical_at(curve):
    """x of a vertical marker line (a two-point Curve), or None if it is empty."""
    xs = set(curve.dimension_values(0).tolist())
    assert len(xs) <= 1
    return xs.pop() if xs else None


# ---- force-length (Figs. 1b, 5a) --------------------------------------------------------


@pytest.mark.parametrize(("chi", "activation"), [(0.0, 1.0), (0.0015, 1.0), (5e-4, 0.6)])
def test_force_length_curves_equal_independent_evaluation(chi, activation):
    ov = fig.force_length(Muscle(chi_bm=chi, activation=activation))
    total = curve_by_label(ov, "total")
    lam = total.dimension_values(0)
    assert lam.min() == pytest.approx(0.4) and lam.max() == pytest.approx(1.75)
    np.testing.assert_allclose(
        total.dimension_values(1), f_total(lam, chi, activation), rtol=1e-12, atol=1e-12
    )
    np.testing.assert_allclose(
        curve_by_label(ov, "active").dimension_values(1),
        (1 - chi) * activation * f_active(lam),
        atol=1e-12,
    )
    np.testing.assert_allclose(
        curve_by_label(ov, "passive").dimension_values(1), (1 - chi) * f_passive(lam), atol=1e-12
    )
    np.testing.assert_allclose(
        curve_by_label(ov, "base").dimension_values(1), chi * f_base(lam), atol=1e-12
    )


@pytest.mark.parametrize("chi", [0.0, 5e-4, 0.0015])
def test_dip_spans_match_brute_force_scan(chi):
    ov = fig.force_length(Muscle(chi_bm=chi), lambda_m=1.15)
    expected = []
    for a, b in negative_slope_intervals(chi):
        if a < 1.0:  # unremovable part, drawn separately
            expected.append((a, min(b, 1.0)))
        if b > 1.0 + 2e-4:
            expected.append((max(a, 1.0), b))
    got = spans(ov)
    assert len(got) == len(expected), (got, expected)
    for (ga, gb), (ea, eb) in zip(got, sorted(expected), strict=True):
        assert ga == pytest.approx(ea, abs=2e-4) and gb == pytest.approx(eb, abs=2e-4)
    # the sfu dip of the paper ("around 1 < l < 1.35") and its unremovable part below 1
    if chi == 0.0:
        assert any(a == pytest.approx(0.977, abs=1e-3) and b == 1.0 for a, b in got)
        assert any(a == 1.0 and b == pytest.approx(1.3405, abs=1e-3) for a, b in got)


def test_unremovable_part_is_shown_distinctly():
    ov = fig.force_length(Muscle(chi_bm=0.0015))
    # with chi_BM = 0.0015 nothing is left on l >= 1 (paper, Fig. 5a) ...
    assert len(layer(ov, fig.FORCE_LENGTH_LAYERS, "dip")) == 0
    assert all(b <= 1.0 for _a, b in spans(ov))
    # ... and what is left below l = 1 is labelled as unremovable
    texts = [t for lab in layers(ov, hv.Labels) for t in lab.dimension_values("text")]
    assert any("unremovable" in t for t in texts)
    below = layer(ov, fig.FORCE_LENGTH_LAYERS, "unremovable")
    # the 0.977-1 part of the sfu dip (and the edge artefact at 0.40), all below l = 1
    assert below.dimension_values(2).max() == pytest.approx(1.0, abs=1e-9)
    assert (below.dimension_values(0) < 1.0).all()


def test_lambda_m_and_critical_chi_are_marked():
    ov = fig.force_length(Muscle(), lambda_m=1.15)
    assert vertical_at(layer(ov, fig.FORCE_LENGTH_LAYERS, "lambda_m")) == 1.15
    assert (
        vertical_at(layer(fig.force_length(Muscle()), fig.FORCE_LENGTH_LAYERS, "lambda_m")) is None
    )
    (point,) = layers(ov, hv.Scatter)
    x_star = float(point.dimension_values(0)[0])
    # just below chi_crit the only dip left on l >= 1 surrounds the binding stretch
    left = [
        iv
        for iv in negative_slope_intervals(critical_chi_bisection() * 0.995, 1.0, 1.75, 2e-5)
        if iv[1] > 1.001
    ]
    assert len(left) == 1 and left[0][0] < x_star < left[0][1]
    assert float(point.dimension_values(1)[0]) == pytest.approx(f_total(x_star, 0.0), rel=1e-9)


def test_critical_chi_in_title_matches_bisection(mpl_backend):
    ov = fig.force_length(Muscle())
    title = hv.Store.lookup_options("matplotlib", ov, "plot").kwargs["title"]
    shown = float(title.split("critical χ_BM = ")[1].split()[0])
    assert shown == pytest.approx(critical_chi_bisection(), rel=2e-3)


# ---- Fig. 1a ------------------------------------------------------------------------------


def test_limbs_split_at_optimal_length():
    ov = fig.force_length_limbs(Muscle())
    asc = curve_by_label(ov, "active, ascending")
    desc = curve_by_label(ov, "active, descending")
    la, ld = asc.dimension_values(0), desc.dimension_values(0)
    assert la.max() <= 1.0 and ld.min() >= 1.0
    np.testing.assert_allclose(asc.dimension_values(1), f_active(la), atol=1e-12)
    np.testing.assert_allclose(desc.dimension_values(1), f_active(ld), atol=1e-12)
    pas = curve_by_label(ov, "passive")
    np.testing.assert_allclose(
        pas.dimension_values(1), f_passive(pas.dimension_values(0)), atol=1e-12
    )
    assert spans(ov) == [(0.4, 1.0), (1.0, 1.75)]


# ---- Fig. 5b ------------------------------------------------------------------------------


def test_total_for_chis_curves_and_dip_labels():
    chis = [0.0, 5e-4, 1e-3, 0.0015]
    ov = fig.total_for_chis(Muscle(), chis)
    curves = layers(ov, hv.Curve)
    assert len(curves) == len(chis)
    for chi, c in zip(chis, curves, strict=True):
        lam = c.dimension_values(0)
        np.testing.assert_allclose(c.dimension_values(1), f_total(lam, chi), atol=1e-12)
        dipped = any(b > 1.001 for _a, b in negative_slope_intervals(chi, 1.0, 1.75, 2e-5))
        assert c.label.endswith("no dip on λ ≥ 1") != dipped, c.label


def test_total_for_chis_refuses_bad_chi():
    with pytest.raises(ValueError, match=r"chi_bm must be a number in \[0, 1\]; got 2"):
        fig.total_for_chis(Muscle(), [0.0, 2.0])
    with pytest.raises(ValueError, match="chis"):
        fig.total_for_chis(Muscle(), [])


# ---- spectrum -----------------------------------------------------------------------------


def dense_eigenvalues(muscle, lambda_m, n, damped):
    """Eigenvalues of the linearised chain's first-order system, by numpy."""
    h = 1e-7
    k = (muscle.force(lambda_m + h, 0.0) - muscle.force(lambda_m - h, 0.0)) / (2 * h)
    # F_V is piecewise at e = 0; the model's slope there is the one of e >= 0
    c = (muscle.force(lambda_m, h) - muscle.force(lambda_m, 0.0)) / h / muscle.eps0
    csa = muscle.f0 / muscle.sigma0
    m_i = muscle.density * csa * muscle.length / (n - 1)
    l_s = muscle.length / n
    d = -2 * np.eye(n - 1) + np.eye(n - 1, k=1) + np.eye(n - 1, k=-1)
    a = np.zeros((2 * (n - 1), 2 * (n - 1)))
    a[: n - 1, n - 1 :] = np.eye(n - 1)
    a[n - 1 :, : n - 1] = float(k) / (m_i * l_s) * d
    if damped:
        a[n - 1 :, n - 1 :] = float(c) / (m_i * l_s) * d
    return np.linalg.eigvals(a)


def match(got, expected, rtol):
    cost = np.abs(got[:, None] - expected[None, :]) / (np.abs(expected[None, :]) + 1e-9)
    rows, cols = linear_sum_assignment(cost)
    assert cost[rows, cols].max() < rtol, cost[rows, cols].max()


@pytest.mark.parametrize("lambda_m", [0.85, 1.15, 1.45])
def test_spectrum_points_are_the_eigenvalues(lambda_m):
    n = 17
    mu = Muscle()
    ov = fig.spectrum(Chain(mu, lambda_m=lambda_m, segments=n))
    pts = {p.label.split()[0]: p for p in layers(ov, hv.Points)}
    assert set(pts) == {"undamped", "damped"}
    for name, p in pts.items():
        assert len(p) == 2 * (n - 1)
        # plotted coordinates are the transform of the stored values ...
        z_axes = fig.inverse_asinh_scale(p.dimension_values(0)) + 1j * fig.inverse_asinh_scale(
            p.dimension_values(1)
        )
        z = p.dimension_values("re") + 1j * p.dimension_values("im")
        np.testing.assert_allclose(z_axes, z, rtol=1e-9, atol=1e-9)
        # ... which are the dense eigenvalues of the linearised chain
        match(z, dense_eigenvalues(mu, lambda_m, n, damped=name == "damped"), rtol=1e-4)
    # the unstable half-plane Re > 0 is shaded
    ((x0, x1),) = spans(ov)
    assert x0 == 0.0 and x1 > fig.asinh_scale(np.abs(pts["damped"].dimension_values("re")).max())


def test_asinh_scale_is_a_signed_log10():
    s = fig.SPECTRUM_SCALE
    for z in (1e3, 1e6, 1e9):
        assert fig.asinh_scale(z) == pytest.approx(math.log10(z / s), abs=1e-6)
        assert fig.asinh_scale(-z) == pytest.approx(-math.log10(z / s), abs=1e-6)
    assert fig.asinh_scale(1e-4) == pytest.approx(1e-4 / (2 * s * math.log(10)), rel=1e-6)
    ticks = dict((label, pos) for pos, label in fig.asinh_ticks(1e7))
    assert ticks["0"] == 0.0
    assert ticks["10⁴"] == pytest.approx(math.log10(1e4 / s), abs=1e-6)
    assert ticks["\u221210⁴"] == pytest.approx(-math.log10(1e4 / s), abs=1e-6)


# ---- trajectories and panels ------------------------------------------------------------


@pytest.fixture(scope="module")
def split_run():
    return simulate(Chain(Muscle(), lambda_m=1.15))


def lines_of(overlay):
    """Every (t, stretch) line of the NaN-separated colour-bin curves."""
    out = []
    for name in fig.TRAJECTORY_LAYERS[:-1]:
        curve = layer(overlay, fig.TRAJECTORY_LAYERS, name)
        t, y = curve.dimension_values(0), curve.dimension_values(1)
        breaks = np.flatnonzero(np.isnan(t))
        for seg_t, seg_y in zip(np.split(t, breaks), np.split(y, breaks), strict=True):
            keep = ~np.isnan(seg_t)
            if keep.any():
                out.append((seg_t[keep], seg_y[keep]))
    return out


def test_trajectories_hold_every_segment_and_the_marker(split_run):
    ov = fig.trajectories(split_run, time=2.5)
    lines = lines_of(ov)
    assert len(lines) == split_run.stretch.shape[1]
    got = sorted(tuple(y) for _t, y in lines)
    want = sorted(tuple(split_run.stretch[:, i]) for i in range(split_run.stretch.shape[1]))
    np.testing.assert_array_equal(np.array(got), np.array(want))
    for t, _y in lines:
        np.testing.assert_array_equal(t, split_run.t)
    assert vertical_at(layer(ov, fig.TRAJECTORY_LAYERS, "marker")) == 2.5
    assert vertical_at(layer(fig.trajectories(split_run), fig.TRAJECTORY_LAYERS, "marker")) is None


def test_trajectories_stay_a_few_elements_at_n_1000():
    res = simulate(Chain(Muscle(), lambda_m=1.15, segments=1000, t_end=0.05, frames=6))
    ov = fig.trajectories(res, time=0.01)
    assert len(layers(ov, hv.Curve)) == 9  # 8 colour bins and the marker, whatever N
    assert len(lines_of(ov)) == 1000


def test_stretch_panels_one_per_run(split_run):
    runs = {"first": split_run, "second": split_run}
    lay = fig.stretch_panels(runs)
    assert isinstance(lay, hv.Layout) and len(lay) == 2
    for panel in lay:
        assert len(lines_of(panel)) == 17
    with pytest.raises(ValueError, match="results"):
        fig.stretch_panels({})


# ---- the chain ----------------------------------------------------------------------------


def test_chain_view_lengths_sum_to_muscle_length(split_run):
    chain = split_run.chain
    length = chain.lambda_m * chain.muscle.length
    l_s = chain.muscle.length / chain.segments
    clims = set()
    for frame in [*range(0, split_run.t.size, 10), split_run.t.size - 1]:
        el = fig.chain_view(split_run, frame)
        assert isinstance(el, hv.Overlay)
        el = layer(el, fig.CHAIN_LAYERS, "segments")
        x0, x1 = el.dimension_values("x0"), el.dimension_values("x1")
        widths = x1 - x0
        assert widths.sum() == pytest.approx(length, rel=1e-12)
        assert x0[0] == 0.0 and x1[-1] == pytest.approx(length, rel=1e-12)
        np.testing.assert_allclose(x0[1:], x1[:-1])  # segments touch: masses between them
        np.testing.assert_allclose(el.dimension_values("stretch"), widths / l_s, rtol=1e-12)
        np.testing.assert_allclose(el.dimension_values("stretch"), split_run.stretch[frame])
        clims.add(fig.chain_frame(split_run, frame).clim)
    assert len(clims) == 1  # one fixed colour range for the whole run
    (lo, hi) = clims.pop()
    assert lo < split_run.stretch.min() and hi > split_run.stretch.max()


def test_chain_frame_masses_sit_between_segments(split_run):
    data = fig.chain_frame(split_run, -1)
    assert data.extra["time"] == split_run.t[-1]
    seg, masses = data.layers["segments"], data.layers["masses"]
    assert len(seg["x0"]) == 17 and len(masses["x0"]) == 16
    np.testing.assert_allclose(masses["x0"], seg["x1"][:-1])
    assert f"t = {split_run.t[-1]:.3g} s" in data.title
    with pytest.raises(ValueError, match="frame must be"):
        fig.chain_frame(split_run, split_run.t.size)


# ---- the stability map --------------------------------------------------------------


@pytest.fixture(scope="module")
def smap():
    from muscle_core.sweep import stability_map

    return stability_map()


def test_map_image_is_the_growth_rate_at_each_grid_point(smap):
    ov = fig.stability_map_plot(smap, 1.15, 5e-4)
    image = layer(ov, fig.MAP_LAYERS, "growth")
    assert isinstance(image, hv.Image)
    for lam, chi in ((1.15, 0.0), (0.85, 0.001), (1.3, 0.0025), (1.65, 0.0005)):
        j = int(np.argmin(abs(smap.lambda_m - lam)))
        i = int(np.argmin(abs(smap.chi_bm - chi)))
        # HoloViews samples the image by coordinates: the orientation is right
        shown = float(image[smap.lambda_m[j], smap.chi_bm[i]])
        assert fig.inverse_asinh_scale(shown, fig.MAP_SCALE) == pytest.approx(
            smap.growth_rate[i, j], rel=1e-9, abs=1e-12
        )
    (x,), (y,) = (layer(ov, fig.MAP_LAYERS, "current").dimension_values(k) for k in (0, 1))
    assert (x, y) == (1.15, 5e-4)


def test_map_dip_edge_is_where_the_independent_total_curve_stops_falling(smap):
    ov = fig.stability_map_plot(smap)
    edge = layer(ov, fig.MAP_LAYERS, "neutral")
    lam, chi = edge.dimension_values(0), edge.dimension_values(1)
    keep = np.isfinite(lam) & (lam > 1.0)
    h = 1e-6
    for at in (1.05, 1.15, 1.25, 1.32):
        star = float(np.interp(at, lam[keep], chi[keep]))
        slope = [
            (f_total(at + h, c) - f_total(at - h, c)) / (2 * h) for c in (star * 0.98, star * 1.02)
        ]
        assert slope[0] < 0 < slope[1]
    (crit,) = set(layer(ov, fig.MAP_LAYERS, "critical").dimension_values(1).tolist())
    assert crit == pytest.approx(critical_chi_bisection(), rel=2e-3)


def test_builders_draw_the_columns_verbatim_with_a_fixed_structure(split_run, smap):
    """One element per layer, its data the layer's columns; structure independent of data."""
    pairs = [
        (fig.force_length_data(Muscle(), 1.15), fig.force_length_data(Muscle(chi_bm=0.01))),
        (
            fig.spectrum_data(Chain(Muscle(), lambda_m=1.15)),
            fig.spectrum_data(Chain(Muscle(), lambda_m=0.85, segments=5)),
        ),
        (fig.trajectory_data(split_run, 1.0), fig.trajectory_data(split_run)),
        (fig.chain_frame(split_run, 0), fig.chain_frame(split_run, 50)),
        (fig.map_data(smap, 1.0, 0.0), fig.map_data(smap)),
    ]
    for a, b in pairs:
        ov_a, ov_b = fig.plot(a), fig.plot(b)
        assert len(ov_a) == len(a.layers)
        structure = [(type(e).__name__, e.group, e.label) for e in ov_a.values()]
        assert structure == [(type(e).__name__, e.group, e.label) for e in ov_b.values()]
        for (name, cols), el in zip(b.layers.items(), ov_b.values(), strict=True):
            if isinstance(el, hv.Image):
                continue  # checked by coordinates above
            for col, values in cols.items():
                dim = col
                if isinstance(el, hv.Rectangles) and col in ("x0", "y0", "x1", "y1"):
                    dim = el.kdims[("x0", "y0", "x1", "y1").index(col)].name
                got = el.dimension_values(dim)
                if col == "text":
                    assert list(got) == list(values), name
                else:
                    np.testing.assert_array_equal(got, np.asarray(values, float), err_msg=name)
    with pytest.raises(ValueError, match=r"data\.kind must be one of"):
        fig.plot(fig.PlotData("pie", {}, "", (0, 1), (0, 1)))


# ---- styling works in both backends ------------------------------------------------------


@pytest.fixture(scope="module")
def mpl_backend():
    import holoviews.plotting.mpl  # noqa: F401

    return hv.Store.renderers["matplotlib"]


def test_every_figure_styles_and_renders_in_both_backends(split_run, mpl_backend):
    import holoviews.plotting.bokeh  # noqa: F401

    objs = {
        "1a": fig.force_length_limbs(Muscle()),
        "1b": fig.force_length(Muscle(), 1.15),
        "5b": fig.total_for_chis(Muscle(), [0.0, 1e-3]),
        "spectrum": fig.spectrum(Chain(Muscle(), lambda_m=1.15)),
        "trajectories": fig.trajectories(split_run, 1.0),
        "panels": fig.stretch_panels({"a": split_run}),
        "chain": fig.chain_view(split_run, 3),
    }
    for name, obj in objs.items():
        for backend in ("bokeh", "matplotlib"):
            top = obj if not isinstance(obj, hv.Layout) else obj.values()[0]
            opts = hv.Store.lookup_options(backend, top, "plot").kwargs
            assert opts.get("title"), (name, backend)
            hv.render(obj, backend=backend)


def test_a_panel_process_gets_bokeh_styling_without_loading_it_first():
    """The dashboard imports Panel; figures then style for Bokeh by themselves."""
    import subprocess
    import sys

    code = (
        "import sys, panel, holoviews as hv\n"
        "from muscle_core import Muscle, figures\n"
        "ov = figures.force_length(Muscle())\n"
        "print(sorted(hv.Store.renderers), bool("
        "hv.Store.lookup_options('bokeh', ov, 'plot').kwargs.get('title')))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True
    )
    assert out.stdout.split() == ["['bokeh']", "True"]


def test_figures_module_does_not_import_panel():
    import subprocess
    import sys

    code = "import sys\nimport muscle_core.figures\nprint('panel' in sys.modules)\n"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True
    )
    assert out.stdout.strip() == "False"
