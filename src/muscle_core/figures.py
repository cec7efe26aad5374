"""Every plot of the product, built once as HoloViews objects.

The dashboard (Bokeh) and ``muscle-core reproduce`` (matplotlib, offline PNG) draw the
same objects. Every number comes from :mod:`muscle_core`; nothing here computes physics.

Backends. HoloViews keeps style options per plotting backend, and a backend's options
can only be set once it is loaded. Each function styles its result for every backend
loaded when it is called (``hv.extension("bokeh")``, ``hv.renderer("matplotlib")`` or
``import holoviews.plotting.mpl``); load yours first. If none is loaded but Panel has
been imported (a dashboard), the Bokeh backend is loaded for you. With no backend at all
the objects carry their data, labels and dimensions, unstyled. This module never
imports Panel itself.

Streaming a chain. :func:`chain_data` gives the columns of one frame and
:func:`chain_element` / :func:`chain_masses` turn such columns into elements, so a live
app builds the plot once and then sends only data::

    pipe = hv.streams.Pipe(data=chain_data(result, 0))
    view = hv.DynamicMap(chain_element, streams=[pipe]) * hv.DynamicMap(
        chain_masses, streams=[pipe])
    pipe.send(chain_data(result, k))          # later, for frame k

Paper figures: 1a :func:`force_length_limbs`, 1b and 5a :func:`force_length`, 5b
:func:`total_for_chis`, 3/6/7 :func:`stretch_panels` (of :func:`trajectories`), 2 (the
chain itself, live) :func:`chain_view`, and the spectra of Appendix A :func:`spectrum`.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence
from typing import Any

import holoviews as hv
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .chain import Chain, SimulationResult
from .muscle import Muscle
from .stability import damped_spectrum, report, undamped_spectrum
from .validation import check

__all__ = [
    "COLORS",
    "asinh_scale",
    "asinh_ticks",
    "chain_data",
    "chain_element",
    "chain_masses",
    "chain_view",
    "force_length",
    "force_length_limbs",
    "inverse_asinh_scale",
    "spectrum",
    "stretch_panels",
    "stretch_range",
    "total_for_chis",
    "trajectories",
]

Array = NDArray[np.float64]

#: one colour per quantity, the same in every figure and backend
COLORS: dict[str, str] = {
    "active": "#1f5fbf",
    "ascending": "#1f5fbf",  # the paper's blue (Fig. 1a)
    "descending": "#c98a00",  # the paper's ochre (Fig. 1a)
    "passive": "#2e8b57",
    "base": "#8e44ad",
    "total": "#222222",
    "dip": "#d62728",
    "unremovable": "#7f7f7f",
    "lambda_m": "#444444",
    "critical": "#d62728",
    "damped": "#1f5fbf",
    "undamped": "#e67e22",
    "unstable": "#d62728",
    "marker": "#d62728",
}

#: colours of successive curves in multi-curve plots (Fig. 5b), dark to light
_SEQUENCE = ["#222222", "#3b4cc0", "#2e8b57", "#c98a00", "#d62728", "#8e44ad", "#17becf"]

STRETCH = hv.Dimension("stretch", label="stretch λ")
FORCE = hv.Dimension("force", label="force F / F0")
TIME = hv.Dimension("t", label="time", unit="s")
_XSTRETCH = "stretch λ (length / optimal length)"
_YFORCE = "force F / F0"
POSITION = hv.Dimension("x0", label="position along the muscle", unit="m")

# Figure sizes: Bokeh in screen pixels (width follows the container), matplotlib in inches.
_BOKEH_SIZE = {"height": 380, "responsive": True}
_MPL_SIZE = {"fig_inches": (7.0, 4.0), "aspect": 7.0 / 4.0}

# ---------------------------------------------------------------------------------------
# backend-aware styling


def _backends() -> list[str]:
    """Loaded plotting backends we know how to style (loads Bokeh in a Panel process)."""
    loaded = [b for b in ("bokeh", "matplotlib") if b in hv.Store.renderers]
    if not loaded and "panel" in sys.modules:
        import holoviews.plotting.bokeh  # noqa: F401  (registers the backend)

        loaded = ["bokeh"]
    return loaded


def _style(
    obj: Any,
    common: Mapping[str, Any] | None = None,
    *,
    bokeh: Mapping[str, Any] | None = None,
    mpl: Mapping[str, Any] | None = None,
) -> Any:
    """Apply ``common`` options plus the backend's own to every loaded backend."""
    for backend in _backends():
        extra = bokeh if backend == "bokeh" else mpl
        kw = {**(common or {}), **(extra or {})}
        if kw:
            obj = obj.opts(backend=backend, **kw)
    return obj


def _line(
    obj: Any,
    color: str,
    width: float = 2.0,
    dash: str = "solid",
    alpha: float = 1.0,
    **common: Any,
) -> Any:
    """Curve/VLine/Path line style in both backends (dash: solid, dashed, dotted)."""
    mpl_dash = {"solid": "-", "dashed": "--", "dotted": ":", "dashdot": "-."}[dash]
    return _style(
        obj,
        {"color": color, "alpha": alpha, **common},
        bokeh={"line_width": width, "line_dash": dash},
        mpl={"linewidth": width, "linestyle": mpl_dash},
    )


def _span(obj: Any, color: str, alpha: float) -> Any:
    return _style(
        obj,
        {"alpha": alpha},
        bokeh={"color": color, "line_alpha": 0.0},
        mpl={"facecolor": color, "linewidth": 0},
    )


def _text(x: float, y: float, s: str, color: str, halign: str = "center") -> Any:
    t = hv.Text(x, y, s, halign=halign, valign="top", fontsize=9)
    return _style(t, {"color": color})


def _frame(obj: Any, title: str, xlabel: str, ylabel: str, **common: Any) -> Any:
    """Title, axis labels, legend (right of the axes), grid and size of an overlay."""
    return _style(
        obj,
        {
            "title": title,
            "xlabel": xlabel,
            "ylabel": ylabel,
            "show_grid": True,
            "legend_position": "right",
            **common,
        },
        bokeh=_BOKEH_SIZE,
        mpl=_MPL_SIZE,
    )


def _fmt(x: float) -> str:
    return f"{x:.3g}"


def _rate(x: float) -> str:
    """A rate in 1/s, without the sign of a zero."""
    return f"{x + 0.0:.3g} 1/s" if x != 0.0 else "0 1/s"


def _with_chi(muscle: Muscle, chi: float) -> Muscle:
    """A copy of ``muscle`` with another chi_BM (checked against its bounds)."""
    values = muscle.param.values()
    values.pop("name", None)
    values["chi_bm"] = check(Muscle, "chi_bm", chi, label="chi_bm")
    return Muscle(**values)


# ---------------------------------------------------------------------------------------
# force-length curves (Figs. 1a, 1b, 5a, 5b)


def force_length(muscle: Muscle, lambda_m: float | None = None) -> hv.Overlay:
    """Fig. 1b (chi_BM = 0) and Fig. 5a (chi_BM > 0): the static force-length curve.

    Active (1 - chi_BM) a F_A F_V(0), passive (1 - chi_BM) F_P, base material
    chi_BM F_NH (eq. force_neohookean) and their sum, the total curve of
    eq. force_hill_plus_bm at zero strain rate, all in units of F0 against stretch.
    The dip(s) (dF/dl < 0, :meth:`Muscle.dips`) are shaded: red where chi_BM can remove
    them (l >= 1), grey where it cannot (l < 1, F_NH = 0 there). The title gives the
    critical chi_BM (:meth:`Muscle.critical_chi`); a marker shows where it binds.
    ``lambda_m``, if given, is drawn as a vertical line.
    """
    sc = muscle.static_curve()
    crit = muscle.critical_chi()
    lam = sc.stretch
    top = float(np.max(sc.total)) * 1.12 + 0.05
    layers: list[Any] = []

    for lo, hi in muscle.dips():
        if lo < 1.0:
            a, b = lo, min(hi, 1.0)
            layers.append(_span(hv.VSpan(a, b), COLORS["unremovable"], 0.35))
        if hi > 1.0:
            a, b = max(lo, 1.0), hi
            layers.append(_span(hv.VSpan(a, b), COLORS["dip"], 0.12))
            label = f"dip {a:.3f}\u2013{b:.3f} (dF/dλ < 0)"
            layers.append(_text(0.5 * (a + b), top * 0.98, label, COLORS["dip"]))
    below = [d for d in muscle.dips() if d[0] < 1.0 and min(d[1], 1.0) - d[0] > 5e-3]
    for lo, hi in below:
        layers.append(
            _text(
                min(hi, 1.0),
                top * 0.90,
                f"unremovable dip {lo:.3f}\u2013{min(hi, 1.0):.3g} (λ < 1) ",
                COLORS["unremovable"],
                halign="right",
            )
        )

    chi = muscle.chi_bm
    parts = [
        ("active", sc.active, f"active (1\u2212χ)·a·F_A, a = {_fmt(muscle.activation)}", "solid"),
        ("passive", sc.passive, "passive (1\u2212χ)·F_P", "solid"),
        ("base", sc.base, f"base material χ·F_NH, χ_BM = {_fmt(chi)}", "dashed"),
    ]
    for key, y, label, dash in parts:
        curve = hv.Curve((lam, y), STRETCH, FORCE, label=label)
        layers.append(_line(curve, COLORS[key], 1.8, dash))
    total = hv.Curve((lam, sc.total), STRETCH, FORCE, label="total")
    layers.append(_line(total, COLORS["total"], 3.0))

    if crit.stretch is not None:
        y_crit = float(muscle.static_curve(np.array([crit.stretch])).total[0])
        point = hv.Scatter(
            ([crit.stretch], [y_crit]),
            STRETCH,
            FORCE,
            label=f"χ_crit = {_fmt(crit.chi)} binds at λ = {crit.stretch:.3f}",
        )
        layers.append(
            _style(
                point,
                {"color": COLORS["critical"]},
                bokeh={"size": 11, "marker": "diamond"},
                mpl={"s": 60, "marker": "D"},
            )
        )
    if lambda_m is not None:
        layers.append(_line(hv.VLine(float(lambda_m)), COLORS["lambda_m"], 1.5, "dotted"))
        layers.append(
            _text(float(lambda_m), top * 0.82, f" λ_M = {float(lambda_m):.3g}", "#444444", "left")
        )

    title = (
        f"Force-length ({muscle.curves}), χ_BM = {_fmt(chi)}: "
        f"critical χ_BM = {_fmt(crit.chi)}"
        + (f" at λ = {crit.stretch:.3f}" if crit.stretch is not None else "")
    )
    lo, hi = muscle.family.domain
    return _frame(hv.Overlay(layers), title, _XSTRETCH, _YFORCE, xlim=(lo, hi), ylim=(0.0, top))


def force_length_limbs(muscle: Muscle) -> hv.Overlay:
    """Fig. 1a: active and passive force-length curves with their two limbs.

    The ascending limb (l < 1, blue) has a positive slope, the descending limb (l > 1,
    ochre) a negative one; the passive curve F_P starts at l = 1. Values are the
    muscle's weighted components of :meth:`Muscle.static_curve`, in units of F0.
    """
    sc = muscle.static_curve()
    lam = sc.stretch
    lo, hi = muscle.family.domain
    top = float(max(np.max(sc.active), np.max(sc.passive))) * 1.12 + 0.05
    asc = lam <= 1.0
    desc = lam >= 1.0
    layers: list[Any] = [
        _span(hv.VSpan(lo, 1.0), COLORS["ascending"], 0.07),
        _span(hv.VSpan(1.0, hi), COLORS["descending"], 0.07),
        _text(0.5 * (lo + 1.0), top * 0.98, "ascending limb (λ < 1)", COLORS["ascending"]),
        _text(0.5 * (1.0 + hi), top * 0.98, "descending limb (λ > 1)", COLORS["descending"]),
        _line(
            hv.Curve((lam[asc], sc.active[asc]), STRETCH, FORCE, label="active, ascending limb"),
            COLORS["ascending"],
            3.0,
        ),
        _line(
            hv.Curve((lam[desc], sc.active[desc]), STRETCH, FORCE, label="active, descending limb"),
            COLORS["descending"],
            3.0,
        ),
        _line(
            hv.Curve((lam, sc.passive), STRETCH, FORCE, label="passive"),
            COLORS["passive"],
            2.0,
            "dashed",
        ),
    ]
    title = f"Active and passive force-length curves ({muscle.curves})"
    return _frame(hv.Overlay(layers), title, _XSTRETCH, _YFORCE, xlim=(lo, hi), ylim=(0.0, top))


def total_for_chis(muscle: Muscle, chis: Sequence[float]) -> hv.Overlay:
    """Fig. 5b: the total force-length curve F(l, 0) / F0 for several chi_BM values.

    Every curve is eq. force_hill_plus_bm at zero strain rate for ``muscle`` with only
    chi_BM changed; each label says whether that curve still falls somewhere on l >= 1
    (a dip that chi_BM can remove). The title gives the critical chi_BM.
    """
    if len(chis) == 0:
        raise ValueError("chis must be a non-empty sequence of numbers in [0, 1]; got []")
    muscles = [_with_chi(muscle, float(c)) for c in chis]
    crit = muscle.critical_chi()
    layers: list[Any] = []
    top = 0.0
    for k, mu in enumerate(muscles):
        sc = mu.static_curve()
        dipped = any(hi > 1.0 + 1e-9 for _lo, hi in mu.dips())
        label = f"χ_BM = {_fmt(mu.chi_bm)}: " + ("dip on λ ≥ 1" if dipped else "no dip on λ ≥ 1")
        curve = hv.Curve((sc.stretch, sc.total), STRETCH, FORCE, label=label)
        layers.append(
            _line(curve, _SEQUENCE[k % len(_SEQUENCE)], 2.2, "solid" if dipped else "dashed")
        )
        top = max(top, float(np.max(sc.total)))
    if crit.stretch is not None:
        layers.insert(0, _line(hv.VLine(crit.stretch), COLORS["critical"], 1.0, "dotted"))
    lo, hi = muscle.family.domain
    title = f"Total force-length curve for several χ_BM: critical χ_BM = {_fmt(crit.chi)}" + (
        f" (binds at λ = {crit.stretch:.3f}, dotted)" if crit.stretch is not None else ""
    )
    return _frame(
        hv.Overlay(layers), title, _XSTRETCH, _YFORCE, xlim=(lo, hi), ylim=(0.0, top * 1.08 + 0.05)
    )


# ---------------------------------------------------------------------------------------
# spectra (Appendix A)


#: eigenvalue scale of the spectrum axes, 1/s: linear inside about +-SPECTRUM_SCALE
SPECTRUM_SCALE = 0.1


def asinh_scale(z: ArrayLike, scale: float = SPECTRUM_SCALE) -> Array:
    """Signed log transform asinh(z / 2s) / ln 10 (s = ``scale``, in the units of z).

    Linear for |z| << s, and equal to sign(z) log10(|z| / s) up to O((s/z)^2) for
    |z| >> s, so eigenvalues from ~0.1 to ~1e10 1/s and of both signs share one axis.
    """
    return np.arcsinh(np.asarray(z, dtype=float) / (2.0 * scale)) / math.log(10.0)


def inverse_asinh_scale(y: ArrayLike, scale: float = SPECTRUM_SCALE) -> Array:
    """Inverse of :func:`asinh_scale`."""
    return 2.0 * scale * np.sinh(np.asarray(y, dtype=float) * math.log(10.0))


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _power(k: int) -> str:
    return {0: "1", 1: "10"}.get(k, "10" + str(k).translate(_SUPERSCRIPT))


def asinh_ticks(limit: float, scale: float = SPECTRUM_SCALE) -> list[tuple[float, str]]:
    """Ticks (position, label in real units) of an :func:`asinh_scale` axis to +-limit.

    Labels are powers of ten from 1 upwards, every decade or every other one.
    """
    top = max(0, math.ceil(math.log10(max(limit, 1.0))))
    step = 1 if top <= 5 else 2
    ticks = [(0.0, "0")]
    for k in range(0, top + 1, step):
        pos = float(asinh_scale(10.0**k, scale))
        ticks += [(pos, _power(k)), (-pos, "\u2212" + _power(k))]
    return sorted(ticks)


def spectrum(chain: Chain) -> hv.Overlay:
    """Appendix A: eigenvalues of the linearised chain in the complex plane, 1/s.

    Two closed-form spectra of 2(N-1) eigenvalues each, from :mod:`muscle_core.stability`:
    the paper's undamped one (force-velocity term dropped, with the square root its
    print lacks) and the damped one (per-mode quadratic of DESIGN.md, the growth rate a
    simulation shows). Both axes use the signed log transform :func:`asinh_scale`
    (asinh(z/2)/ln 10, z in 1/s), tick labels in real units. The unstable half-plane
    Re > 0 is shaded.
    """
    und = undamped_spectrum(chain)
    dam = damped_spectrum(chain)
    rep = report(chain)
    n_modes = chain.segments - 1
    mode = np.concatenate([np.arange(1, n_modes + 1)] * 2)
    vdims = [
        hv.Dimension("re", label="Re ω", unit="1/s"),
        hv.Dimension("im", label="Im ω", unit="1/s"),
        hv.Dimension("mode", label="mode k"),
    ]
    kdims = [
        hv.Dimension("x", label=f"Re ω (1/s), axis asinh(Re ω / {2 * SPECTRUM_SCALE:g})/ln 10"),
        hv.Dimension("y", label=f"Im ω (1/s), axis asinh(Im ω / {2 * SPECTRUM_SCALE:g})/ln 10"),
    ]
    limit = float(
        max(
            np.abs(und.real).max(),
            np.abs(und.imag).max(),
            np.abs(dam.real).max(),
            np.abs(dam.imag).max(),
            10.0,
        )
    )
    edge = float(asinh_scale(limit)) + 0.8
    ticks = asinh_ticks(limit)

    def points(z: NDArray[np.complex128], label: str) -> hv.Points:
        data = (asinh_scale(z.real), asinh_scale(z.imag), z.real, z.imag, mode[: z.size])
        return hv.Points(data, kdims, vdims, label=label)

    layers: list[Any] = [
        _span(hv.VSpan(0.0, edge), COLORS["unstable"], 0.08),
        _text(edge * 0.5, edge * 0.97, "unstable: Re ω > 0", COLORS["unstable"]),
        _line(hv.VLine(0.0), "#888888", 1.0),
        _line(hv.HLine(0.0), "#888888", 1.0),
        _style(
            points(
                und, f"undamped (paper, √ restored): max Re ω = {_rate(rep.growth_rate_undamped)}"
            ),
            {"color": COLORS["undamped"], "alpha": 0.85},
            bokeh={"size": 9, "marker": "square", "tools": ["hover"]},
            mpl={"s": 36, "marker": "s"},
        ),
        _style(
            points(dam, f"damped (with ∂F/∂ε̇): max Re ω = {_rate(rep.growth_rate_predicted)}"),
            {"color": COLORS["damped"], "alpha": 0.85},
            bokeh={"size": 7, "marker": "circle", "tools": ["hover"]},
            mpl={"s": 22, "marker": "o"},
        ),
    ]
    title = (
        f"Eigenvalues, λ_M = {chain.lambda_m:.3g}, N = {chain.segments}, "
        f"χ_BM = {_fmt(chain.muscle.chi_bm)}: " + ("stable" if rep.stable else "unstable")
    )
    return _style(
        hv.Overlay(layers),
        {
            "title": title,
            "xlabel": kdims[0].label,
            "ylabel": kdims[1].label,
            "xlim": (-edge, edge),
            "ylim": (-edge, edge),
            "xticks": ticks,
            "yticks": ticks,
            "xrotation": 40,
            "show_grid": True,
            "legend_position": "bottom_left",
            "fontsize": {"legend": 8},
        },
        bokeh={"frame_height": 420, "frame_width": 420},
        mpl={"fig_inches": (6.0, 6.0), "aspect": 1.0},
    )


# ---------------------------------------------------------------------------------------
# trajectories (Figs. 3, 6, 7)


#: viridis at 8 levels: the colour bins of :func:`trajectories`, lowest start first
_BINS = ["#440154", "#46327e", "#365c8d", "#277f8e", "#1fa187", "#4ac16d", "#a0da39", "#fde725"]


def _nan_joined(t: Array, lines: Array) -> tuple[Array, Array]:
    """Columns (t, y) of several lines (columns of ``lines``) as one NaN-separated path."""
    n = lines.shape[1]
    tt = np.tile(np.append(t, np.nan), n)
    yy = np.vstack([lines, np.full((1, n), np.nan)]).T.ravel()
    return tt, yy


def trajectories(result: SimulationResult, time: float | None = None) -> hv.Overlay:
    """Fig. 3 style: the stretch l_i(t) of every segment against time.

    The segments are sorted by initial stretch into at most 8 colour bins (viridis,
    dark = lowest start); each bin is one NaN-separated :class:`hv.Path`, so the plot
    costs the same few elements for N = 17 or N = 1000. ``time`` (s), if given, is
    drawn as a vertical marker (the current frame).
    """
    chain = result.chain
    lam = result.stretch
    t = result.t
    bins = np.array_split(np.argsort(lam[0], kind="stable"), min(len(_BINS), lam.shape[1]))
    layers: list[Any] = []
    for k, members in enumerate(bins):
        tt, yy = _nan_joined(t, lam[:, members])
        path = hv.Path([{"t": tt, "stretch": yy}], [TIME, STRETCH])
        colour = _BINS[round(k * (len(_BINS) - 1) / max(len(bins) - 1, 1))]
        layers.append(_line(path, colour, 1.4, alpha=0.9))
    if time is not None:
        layers.append(_line(hv.VLine(float(time)), COLORS["marker"], 1.5, "dashed"))
    finite = lam[np.isfinite(lam)]
    ylo, yhi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 2.0)
    pad = max(0.05 * (yhi - ylo), 1e-4)
    title = (
        f"λ_M = {chain.lambda_m:.3g}, χ_BM = {_fmt(chain.muscle.chi_bm)}, "
        f"N = {chain.segments} (colour: initial stretch)"
    )
    t_end = float(t[-1]) if t.size else 1.0
    return _frame(
        hv.Overlay(layers),
        title,
        "time t (s)",
        "stretch λ_i",
        xlim=(0.0, t_end if t_end > 0 else 1.0),
        ylim=(ylo - pad, yhi + pad),
        show_legend=False,
    )


def stretch_panels(results: Mapping[str, SimulationResult]) -> hv.Layout:
    """Figs. 3, 6 and 7: one :func:`trajectories` panel per labelled run.

    The key of each run is its panel's title; each panel keeps its own stretch axis.
    """
    if not results:
        raise ValueError("results must name at least one run; got none")
    panels = [
        _style(
            trajectories(res),
            {"title": str(label)},
            bokeh={"shared_axes": False},
            mpl={"aspect": 1.4},
        )
        for label, res in results.items()
    ]
    cols = min(3, len(panels))
    layout = hv.Layout(panels).cols(cols)
    return _style(
        layout,
        bokeh={"shared_axes": False},
        mpl={"sublabel_format": "", "fig_inches": (5.0 * cols, None), "vspace": 0.4},
    )


# ---------------------------------------------------------------------------------------
# the chain itself (Fig. 2, live)


def stretch_range(result: SimulationResult) -> tuple[float, float]:
    """A fixed colour range for :func:`chain_view`: all stretches of the run, and lambda_M."""
    lam = result.stretch
    lo = min(float(np.min(lam)), result.chain.lambda_m)
    hi = max(float(np.max(lam)), result.chain.lambda_m)
    pad = max(0.02 * (hi - lo), 5e-3)
    return lo - pad, hi + pad


def chain_data(result: SimulationResult, frame: int) -> dict[str, Any]:
    """Columns of :func:`chain_element` at output frame ``frame`` (negative counts back).

    Segment i spans [x0_i, x1_i] along the muscle, x1_i - x0_i = l_i l_s (m), from the
    fixed end at x = 0; the N - 1 masses sit at the inner edges x1_0 .. x1_{N-2}. Keys:
    ``x0``, ``x1`` (m), ``y0``, ``y1`` (the bar's height, arbitrary), ``stretch``,
    ``segment`` (1-based), and the scalars ``time`` (s), ``clim`` (the run's fixed
    colour range, :func:`stretch_range`) and ``length`` (lambda_M L_opt, m).
    """
    n_frames = result.stretch.shape[0]
    if not -n_frames <= frame < n_frames:
        raise ValueError(f"frame must be a whole number in [0, {n_frames - 1}]; got {frame}")
    chain = result.chain
    lam = np.asarray(result.stretch[frame], dtype=float)
    edges = np.concatenate(([0.0], np.cumsum(lam * chain.segment_length)))
    n = lam.size
    return {
        "x0": edges[:-1],
        "x1": edges[1:],
        "y0": np.full(n, -0.5),
        "y1": np.full(n, 0.5),
        "stretch": lam,
        "segment": np.arange(1, n + 1),
        "time": float(result.t[frame]),
        "clim": stretch_range(result),
        "length": chain.lambda_m * chain.muscle.length,
    }


_RECT_VDIMS = [hv.Dimension("stretch", label="stretch λ"), hv.Dimension("segment")]


def chain_element(data: Mapping[str, Any]) -> hv.Rectangles:
    """The segments of one frame as :class:`hv.Rectangles` from :func:`chain_data` columns.

    Each bar is coloured by its stretch on the fixed range ``data["clim"]``.
    """
    cols = {k: np.asarray(data[k]) for k in ("x0", "y0", "x1", "y1", "stretch", "segment")}
    rects = hv.Rectangles(cols, [POSITION, "y0", "x1", "y1"], _RECT_VDIMS)
    length = float(data["length"])
    title = f"The chain at t = {float(data['time']):.3g} s (colour: stretch)"
    return _style(
        rects,
        {
            "color": "stretch",
            "cmap": "coolwarm",
            "clim": tuple(data["clim"]),
            "colorbar": True,
            "xlim": (-0.02 * length, 1.02 * length),
            "ylim": (-1.0, 1.0),
            "yaxis": None,
            "title": title,
        },
        bokeh={
            "line_color": "white",
            "line_width": 1,
            "height": 200,
            "responsive": True,
            "tools": ["hover"],
        },
        mpl={"edgecolor": "white", "linewidth": 1, "fig_inches": (8, 1.8), "aspect": 5},
    )


def chain_masses(data: Mapping[str, Any]) -> hv.Points:
    """The N - 1 point masses of one frame (at the inner segment edges) as hv.Points."""
    x = np.asarray(data["x1"])[:-1]
    pts = hv.Points((x, np.zeros_like(x)), [POSITION, "y0"], label="masses")
    return _style(
        pts,
        {"color": "black", "show_legend": False},
        bokeh={"size": 6, "marker": "circle"},
        mpl={"s": 14, "marker": "o"},
    )


def chain_view(result: SimulationResult, frame: int) -> hv.Element:
    """The chain (Fig. 2) at output frame ``frame``: segments laid along the muscle.

    Segment i spans its length l_i l_s, coloured by stretch on the run's fixed range; the
    bars' white edges are the masses. Overlay :func:`chain_masses` to draw them as points.
    For live updates stream :func:`chain_data` (see the module docstring).
    """
    return chain_element(chain_data(result, frame))
