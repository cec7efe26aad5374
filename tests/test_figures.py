"""The shared figure definitions carry the right data, and both renderers draw them.

Every expected value here is computed independently of muscle_core: the sfu curves from
their published constants (reference/curves.json, copied below), the base material from
the paper's eq. force_neohookean, slopes by finite differences, spectra by dense numpy
eigenvalues of the linearised chain, lengths from the physics (fixed total length).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from muscle_core import Chain, Muscle, damped_spectrum, simulate, undamped_spectrum
from muscle_core import figures as fig
from muscle_core.figures.spec import Line, Rects, Region, Scatter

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


# ---- helpers to read the figures: the spec says which columns each glyph draws ---------


def glyphs(data, kind):
    return [g for g in fig.spec_of(data).glyphs if isinstance(g, kind)]


def curve(data, prefix):
    """(x, y) columns of the one line whose legend label starts with ``prefix``."""
    g = fig.spec_of(data).labelled(prefix)
    cols = data.layers[g.source]
    return np.asarray(cols[g.x], float), np.asarray(cols[g.y], float)


def spans(data):
    """(left, right) of every shaded interval: the rows of every Rects glyph."""
    out = []
    for g in glyphs(data, Rects):
        cols = data.layers[g.source]
        lo, hi = np.asarray(cols[g.left]).tolist(), np.asarray(cols[g.right]).tolist()
        out += list(zip(lo, hi, strict=True))
    return sorted(out)


def vertical_at(cols, x="stretch"):
    """x of a vertical marker line (a two-point layer), or None if it has no rows."""
    xs = set(np.asarray(cols[x], float).tolist())
    assert len(xs) <= 1
    return xs.pop() if xs else None


# ---- force-length (Figs. 1b, 5a) --------------------------------------------------------


@pytest.mark.parametrize(("chi", "activation"), [(0.0, 1.0), (0.0015, 1.0), (5e-4, 0.6)])
def test_force_length_curves_equal_independent_evaluation(chi, activation):
    data = fig.force_length_data(Muscle(chi_bm=chi, activation=activation))
    lam, total = curve(data, "total")
    assert lam.min() == pytest.approx(0.4) and lam.max() == pytest.approx(1.75)
    np.testing.assert_allclose(total, f_total(lam, chi, activation), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        curve(data, "active")[1], (1 - chi) * activation * f_active(lam), atol=1e-12
    )
    np.testing.assert_allclose(curve(data, "passive")[1], (1 - chi) * f_passive(lam), atol=1e-12)
    np.testing.assert_allclose(curve(data, "base")[1], chi * f_base(lam), atol=1e-12)


@pytest.mark.parametrize("chi", [0.0, 5e-4, 0.0015])
def test_dip_spans_match_brute_force_scan(chi):
    data = fig.force_length_data(Muscle(chi_bm=chi), lambda_m=1.15)
    expected = []
    for a, b in negative_slope_intervals(chi):
        if a < 1.0:  # unremovable part, drawn separately
            expected.append((a, min(b, 1.0)))
        if b > 1.0 + 2e-4:
            expected.append((max(a, 1.0), b))
    got = spans(data)
    assert len(got) == len(expected), (got, expected)
    for (ga, gb), (ea, eb) in zip(got, sorted(expected), strict=True):
        assert ga == pytest.approx(ea, abs=2e-4) and gb == pytest.approx(eb, abs=2e-4)
    # the sfu dip of the paper ("around 1 < l < 1.35") and its unremovable part below 1
    if chi == 0.0:
        assert any(a == pytest.approx(0.977, abs=1e-3) and b == 1.0 for a, b in got)
        assert any(a == 1.0 and b == pytest.approx(1.3405, abs=1e-3) for a, b in got)


def test_unremovable_part_is_shown_distinctly():
    data = fig.force_length_data(Muscle(chi_bm=0.0015))
    # with chi_BM = 0.0015 nothing is left on l >= 1 (paper, Fig. 5a) ...
    assert data.layers["dip"]["x0"].size == 0
    assert all(b <= 1.0 for _a, b in spans(data))
    # ... and what is left below l = 1 is labelled as unremovable
    assert any("unremovable" in t for t in data.layers["notes"]["text"])
    below = data.layers["unremovable"]
    # the 0.977-1 part of the sfu dip (and the edge artefact at 0.40), all below l = 1
    assert below["x1"].max() == pytest.approx(1.0, abs=1e-9)
    assert (below["x0"] < 1.0).all()


def test_notes_stand_beside_their_bands_and_clear_of_the_lambda_m_marker():
    """Issue 10 item 8: the unremovable note beside its grey band, no line across a note."""
    data = fig.force_length_data(Muscle(), lambda_m=1.15)
    notes = data.layers["notes"]
    ((lo, _hi),) = [iv for iv in spans(data) if iv[1] <= 1.0 and iv[1] - iv[0] > 5e-3]
    k = next(i for i, t in enumerate(notes["text"]) if t.startswith("unremovable"))
    # right-aligned just left of the band, within 0.05 of stretch
    assert notes["align"][k] == "right" and lo - 0.05 < notes["x"][k] < lo
    # the lambda_M line ends below every note (text hangs down from its y)
    marker_top = float(np.max(data.layers["lambda_m"]["force"]))
    assert not any("λ_M" in t for t in notes["text"])  # its own layer: lambda_note
    assert marker_top < min(notes["y"]) - 0.05 * data.ylim[1]


def test_lambda_m_and_critical_chi_are_marked():
    data = fig.force_length_data(Muscle(), lambda_m=1.15)
    assert vertical_at(data.layers["lambda_m"]) == 1.15
    assert vertical_at(fig.force_length_data(Muscle()).layers["lambda_m"]) is None
    point = data.layers["critical"]
    x_star = float(point["stretch"][0])
    # just below chi_crit the only dip left on l >= 1 surrounds the binding stretch
    left = [
        iv
        for iv in negative_slope_intervals(critical_chi_bisection() * 0.995, 1.0, 1.75, 2e-5)
        if iv[1] > 1.001
    ]
    assert len(left) == 1 and left[0][0] < x_star < left[0][1]
    assert float(point["force"][0]) == pytest.approx(f_total(x_star, 0.0), rel=1e-9)


def test_critical_chi_in_title_matches_bisection():
    title = fig.force_length_data(Muscle()).title
    shown = float(title.split("critical χ_BM = ")[1].split()[0])
    assert shown == pytest.approx(critical_chi_bisection(), rel=2e-3)


# ---- Fig. 1a ------------------------------------------------------------------------------


def test_limbs_split_at_optimal_length():
    data = fig.force_length_limbs(Muscle())
    la, asc = curve(data, "active, ascending")
    ld, desc = curve(data, "active, descending")
    assert la.max() <= 1.0 and ld.min() >= 1.0
    np.testing.assert_allclose(asc, f_active(la), atol=1e-12)
    np.testing.assert_allclose(desc, f_active(ld), atol=1e-12)
    lp, pas = curve(data, "passive")
    np.testing.assert_allclose(pas, f_passive(lp), atol=1e-12)
    assert spans(data) == [(0.4, 1.0), (1.0, 1.75)]


# ---- Fig. 5b ------------------------------------------------------------------------------


def test_total_for_chis_curves_and_dip_labels():
    chis = [0.0, 5e-4, 1e-3, 0.0015]
    data = fig.total_for_chis(Muscle(), chis)
    lines = [g for g in glyphs(data, Line) if g.label]
    assert len(lines) == len(chis)
    for chi, g in zip(chis, lines, strict=True):
        lam = np.asarray(data.layers[g.source][g.x])
        np.testing.assert_allclose(data.layers[g.source][g.y], f_total(lam, chi), atol=1e-12)
        dipped = any(b > 1.001 for _a, b in negative_slope_intervals(chi, 1.0, 1.75, 2e-5))
        assert g.label.endswith("no dip on λ ≥ 1") != dipped, g.label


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


def spectrum_points(data):
    return {g.label.split()[0]: data.layers[g.source] for g in glyphs(data, Scatter)}


@pytest.mark.parametrize("lambda_m", [0.85, 1.15, 1.45])
def test_spectrum_points_are_the_eigenvalues(lambda_m):
    n = 17
    mu = Muscle()
    data = fig.spectrum_data(Chain(mu, lambda_m=lambda_m, segments=n))
    pts = spectrum_points(data)
    assert set(pts) == {"undamped", "damped"}
    for name, p in pts.items():
        assert len(p["x"]) == 2 * (n - 1)
        # plotted coordinates are the transform of the stored values ...
        z_axes = fig.inverse_asinh_scale(p["x"]) + 1j * fig.inverse_asinh_scale(p["y"])
        z = p["re"] + 1j * p["im"]
        np.testing.assert_allclose(z_axes, z, rtol=1e-9, atol=1e-9)
        # ... which are the dense eigenvalues of the linearised chain
        match(z, dense_eigenvalues(mu, lambda_m, n, damped=name == "damped"), rtol=1e-4)
    # the unstable half-plane Re > 0 is shaded, to the edge of the plot however zoomed
    (region,) = glyphs(data, Region)
    assert region.left == 0.0 and region.right is None
    assert data.xlim[1] > fig.asinh_scale(np.abs(pts["damped"]["re"]).max())


def test_a_large_spectrum_keeps_every_point_the_screen_can_show():
    """At N = 1000 the spectrum is thinned to screen cells; every eigenvalue lies within a
    cell of a drawn one, and the largest real part is drawn exactly."""
    chain = Chain(Muscle(), lambda_m=1.15, segments=1000)
    data = fig.spectrum_data(chain)
    span = data.xlim[1] - data.xlim[0]
    cell = span / 420
    for name, z in (("damped", damped_spectrum(chain)), ("undamped", undamped_spectrum(chain))):
        drawn = spectrum_points(data)[name]
        assert len(drawn["x"]) < z.size // 4  # thinned
        x, y = fig.asinh_scale(z.real), fig.asinh_scale(z.imag)
        dist = np.hypot(x[:, None] - drawn["x"][None, :], y[:, None] - drawn["y"][None, :])
        assert dist.min(axis=1).max() <= 1.5 * cell
        assert drawn["re"].max() == z.real.max()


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


@pytest.mark.parametrize("segments", [3, 17, 1000])
def test_the_spectrums_vertical_ticks_leave_room_for_their_labels(segments):
    # the frame is shorter than it is wide (some 115 px at 1366 x 768): ticks closer than
    # a tenth of the vertical range put "1" on "0" and "-1" (a new user's trial)
    data = fig.spectrum_data(Chain(Muscle(), lambda_m=1.15, segments=segments))
    (low, high), ticks = data.ylim, [pos for pos, _ in data.yticks]
    assert min(np.diff(ticks)) >= fig.spectrum.YTICK_GAP * (high - low)
    assert "0" in dict((label, pos) for pos, label in data.yticks)
    assert "1" in dict((label, pos) for pos, label in data.xticks)  # the wider axis keeps it


# ---- trajectories and panels ------------------------------------------------------------


@pytest.fixture(scope="module")
def split_run():
    return simulate(Chain(Muscle(), lambda_m=1.15))


def lines_of(data):
    """Every (t, stretch) line of the NaN-separated colour-bin curves."""
    out = []
    for name in fig.TRAJECTORY_LAYERS:
        if not name.startswith("bin"):
            continue
        t = np.asarray(data.layers[name]["t"], float)
        y = np.asarray(data.layers[name]["stretch"], float)
        breaks = np.flatnonzero(np.isnan(t))
        for seg_t, seg_y in zip(np.split(t, breaks), np.split(y, breaks), strict=True):
            keep = ~np.isnan(seg_t)
            if keep.any():
                out.append((seg_t[keep], seg_y[keep]))
    return out


def test_trajectories_hold_every_segment_and_the_marker(split_run):
    data = fig.trajectory_data(split_run, time=2.5)
    lines = lines_of(data)
    assert len(lines) == split_run.stretch.shape[1]
    got = sorted(tuple(y) for _t, y in lines)
    want = sorted(tuple(split_run.stretch[:, i]) for i in range(split_run.stretch.shape[1]))
    np.testing.assert_array_equal(np.array(got), np.array(want))
    for t, _y in lines:
        np.testing.assert_array_equal(t, split_run.t)
    assert vertical_at(data.layers["marker"], "t") == 2.5
    assert vertical_at(fig.trajectory_data(split_run).layers["marker"], "t") is None
    assert data.layers["envelope"]["t"].size == 0  # every line drawn: no band needed


def test_trajectories_at_n_1000_draw_representative_lines_and_the_envelope():
    res = simulate(Chain(Muscle(), lambda_m=1.15, segments=1000, t_end=0.05, frames=6))
    data = fig.trajectory_data(res, time=0.01)
    assert tuple(data.layers) == fig.TRAJECTORY_LAYERS  # the same layers whatever N
    lines = lines_of(data)
    assert len(lines) == fig.TRAJECTORY_MAX_LINES
    # each drawn line is one segment's stretch, the lowest and highest starts among them
    by_start = np.argsort(res.stretch[0], kind="stable")
    drawn = {tuple(y) for _t, y in lines}
    assert tuple(res.stretch[:, by_start[0]]) in drawn
    assert tuple(res.stretch[:, by_start[-1]]) in drawn
    assert drawn <= {tuple(res.stretch[:, i]) for i in range(1000)}
    # the band holds every segment at every time
    env = data.layers["envelope"]
    np.testing.assert_array_equal(env["t"], res.t)
    np.testing.assert_array_equal(env["lo"], res.stretch.min(axis=1))
    np.testing.assert_array_equal(env["hi"], res.stretch.max(axis=1))
    assert f"{fig.TRAJECTORY_MAX_LINES} of 1000 lines" in data.title


def test_stretch_panels_one_per_run(split_run):
    runs = {"first": split_run, "second": split_run}
    grid = fig.stretch_panels(runs)
    assert isinstance(grid, fig.PlotGrid) and len(grid.panels) == 2
    assert [p.title for p in grid.panels] == ["first", "second"]
    for panel in grid.panels:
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
        data = fig.chain_frame(split_run, frame)
        seg = data.layers["segments"]
        x0, x1 = seg["left"], seg["right"]
        widths = x1 - x0
        assert widths.sum() == pytest.approx(length, rel=1e-12)
        assert x0[0] == 0.0 and x1[-1] == pytest.approx(length, rel=1e-12)
        np.testing.assert_allclose(x0[1:], x1[:-1])  # segments touch: masses between them
        np.testing.assert_allclose(seg["stretch"], widths / l_s, rtol=1e-12)
        np.testing.assert_allclose(seg["stretch"], split_run.stretch[frame])
        clims.add(data.clim)
    assert len(clims) == 1  # one fixed colour range for the whole run
    (lo, hi) = clims.pop()
    assert lo < split_run.stretch.min() and hi > split_run.stretch.max()


def test_chain_frame_masses_sit_between_segments(split_run):
    data = fig.chain_frame(split_run, -1)
    assert data.extra["time"] == split_run.t[-1]
    seg, masses = data.layers["segments"], data.layers["masses"]
    assert len(seg["left"]) == 17 and len(masses["x"]) == 16
    np.testing.assert_allclose(masses["x"], seg["right"][:-1])
    assert f"t = {split_run.t[-1]:.3g} s" in data.title
    with pytest.raises(ValueError, match="frame must be"):
        fig.chain_frame(split_run, split_run.t.size)


# ---- the stability map --------------------------------------------------------------


@pytest.fixture(scope="module")
def smap():
    from muscle_core.sweep import stability_map

    return stability_map()


def test_map_image_is_the_growth_rate_at_each_grid_point(smap):
    data = fig.map_data(smap, 1.15, 5e-4)
    g = data.layers["growth"]
    image = np.asarray(g["image"][0])
    rows, cols = image.shape
    for lam, chi in ((1.15, 0.0), (0.85, 0.001), (1.3, 0.0025), (1.65, 0.0005)):
        j = int(np.argmin(abs(smap.lambda_m - lam)))
        i = int(np.argmin(abs(smap.chi_bm - chi)))
        # the cell that a renderer draws at (lambda_m[j], chi_bm[i]): row 0 at the bottom
        col = int((smap.lambda_m[j] - g["x"][0]) / g["dw"][0] * cols)
        row = int((smap.chi_bm[i] - g["y"][0]) / g["dh"][0] * rows)
        assert fig.inverse_asinh_scale(image[row, col], fig.MAP_SCALE) == pytest.approx(
            smap.growth_rate[i, j], rel=1e-9, abs=1e-12
        )
    cur = data.layers["current"]
    assert (float(cur["lambda_m"][0]), float(cur["chi_bm"][0])) == (1.15, 5e-4)


def test_map_dip_edge_is_where_the_independent_total_curve_stops_falling(smap):
    data = fig.map_data(smap)
    edge = data.layers["neutral"]
    lam, chi = np.asarray(edge["lambda_m"]), np.asarray(edge["chi_bm"])
    keep = np.isfinite(lam) & (lam > 1.0)
    h = 1e-6
    for at in (1.05, 1.15, 1.25, 1.32):
        star = float(np.interp(at, lam[keep], chi[keep]))
        slope = [
            (f_total(at + h, c) - f_total(at - h, c)) / (2 * h) for c in (star * 0.98, star * 1.02)
        ]
        assert slope[0] < 0 < slope[1]
    (crit,) = set(np.asarray(data.layers["critical"]["chi_bm"]).tolist())
    assert crit == pytest.approx(critical_chi_bisection(), rel=2e-3)


# ---- one definition, two renderers ------------------------------------------------------


def test_every_kind_has_a_fixed_structure_drawn_verbatim(split_run, smap):
    """The spec of a kind never depends on the data; Bokeh's sources hold the columns."""
    from muscle_core.figures.bokeh import draw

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
        assert fig.spec_of(a) is fig.spec_of(b) and tuple(a.layers) == tuple(b.layers)
        drawn = draw(b)
        for name, source in drawn.sources.items():
            for col, values in b.layers[name].items():
                got = source.data[col]
                if col == "text" or (len(values) and isinstance(values[0], str)):
                    assert list(got) == list(values), name
                elif col != "image":
                    np.testing.assert_array_equal(got, np.asarray(values, float), err_msg=name)
    with pytest.raises(ValueError, match=r"data\.kind must be one of"):
        fig.spec_of(fig.PlotData("pie", {}, "", (0, 1), (0, 1)))


def test_every_figure_draws_in_both_renderers(split_run, smap, tmp_path):
    from PIL import Image

    from muscle_core.figures import mpl
    from muscle_core.figures.bokeh import draw, draw_grid

    objs = {
        "1a": fig.force_length_limbs(Muscle()),
        "1b": fig.force_length_data(Muscle(), 1.15),
        "5b": fig.total_for_chis(Muscle(), [0.0, 1e-3]),
        "spectrum": fig.spectrum_data(Chain(Muscle(), lambda_m=1.15)),
        "trajectories": fig.trajectory_data(split_run, 1.0),
        "panels": fig.stretch_panels({"a": split_run, "b": split_run}),
        "chain": fig.chain_frame(split_run, 3),
        "map": fig.map_data(smap, 1.15, 0.0),
    }
    for name, obj in objs.items():
        if isinstance(obj, fig.PlotGrid):
            assert len(draw_grid(obj).children) == 2
        else:
            assert draw(obj).figure.title.text == obj.title
        path = mpl.save_png(obj, tmp_path / f"{name}.png")
        img = np.asarray(Image.open(path).convert("RGB"))
        assert img.shape[0] > 100 and img.shape[1] > 300, name
        # not blank: a drawn figure has many distinct colours
        assert len(np.unique(img.reshape(-1, 3), axis=0)) > 20, name


def test_figures_package_imports_no_plotting_library():
    """The definitions are data: importing them loads neither Bokeh, matplotlib, HoloViews
    nor Panel (the CLI stays light); the Bokeh renderer does not load Panel either."""
    import subprocess
    import sys

    code = (
        "import sys\nimport muscle_core.figures\n"
        "print([m for m in ('bokeh', 'matplotlib', 'holoviews', 'panel') if m in sys.modules])\n"
        "import muscle_core.figures.bokeh\nprint('panel' in sys.modules)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True
    )
    assert out.stdout.split("\n")[:2] == ["[]", "False"]


def test_the_lambda_m_note_stands_on_the_side_with_room():
    # at lambda_M = 1.75 (the sfu domain's end) a note to the right of the marker was
    # drawn wholly outside the frame; near the end it stands on the marker's left
    lo, hi = Muscle().family.domain
    for lam, side in ((lo, "left"), (1.15, "left"), (hi - 0.2, "right"), (hi, "right")):
        note = fig.force_length_data(Muscle(), lambda_m=lam).layers["lambda_note"]
        assert "λ_M" in note["text"][0] and len(note["text"]) == 1
        assert note["align"][0] == side and note["x"][0] == lam


def test_titles_show_the_settings_as_set():
    """lambda_M's slider steps by 0.005 and chi_BM's by 1e-5: a title or note showed
    lambda_M = 1.155 as 1.16 (three significant figures) before."""
    mu = Muscle(chi_bm=0.00123, activation=0.875)
    chain = Chain(mu, lambda_m=1.155, segments=5)
    spectrum = fig.spectrum_data(chain)
    assert spectrum.title.startswith("λ_M = 1.155, N = 5, χ_BM = 0.00123:")
    fl = fig.with_lambda_m(fig.force_length_data(mu), 1.155)
    assert "a = 0.875, χ_BM = 0.00123:" in fl.title
    assert [t.strip() for t in fl.layers["lambda_note"]["text"]] == ["λ_M = 1.155"]
    run = simulate(Chain(mu, lambda_m=1.155, segments=5, t_end=0.05))
    assert fig.trajectory_data(run).title.startswith("λ_M = 1.155, χ_BM = 0.00123, N = 5")
    # a value typed with more figures stays whole; float noise does not show
    typed = fig.spectrum_data(Chain(Muscle(chi_bm=0.1 + 0.2), lambda_m=1.1234567, segments=5))
    assert typed.title.startswith("λ_M = 1.1234567, N = 5, χ_BM = 0.3:")
