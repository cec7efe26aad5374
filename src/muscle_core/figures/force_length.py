"""Force-length figures: Fig. 1a (limbs), 1b and 5a (the static curve), 5b (several chi_BM)."""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np

from ..muscle import CriticalChi, Muscle
from ..validation import check
from .spec import (
    Axis,
    Columns,
    FigureSpec,
    Line,
    PlotData,
    Rects,
    Scatter,
    Text,
    empty,
    fmt,
    notes,
    rects,
    register,
    setting,
    vertical,
)
from .style import COLORS, FIGURE_HEIGHT, NOTE_SIZE, SEQUENCE

__all__ = [
    "FORCE_LENGTH",
    "FORCE_LENGTH_LAYERS",
    "force_length_data",
    "force_length_limbs",
    "total_for_chis",
    "with_lambda_m",
]

_XSTRETCH = Axis("stretch λ (length / optimal length)")
_YFORCE = Axis("force F / F0")

# Vertical layout, as fractions of the y axis top: the curves stay below CURVE_TOP; the
# notes on the dips sit in two rows above them (text hanging from NOTE_Y: the removable
# dip; from NOTE_Y2: the unremovable one, beside its band), and the lambda_M marker stops
# below both rows (LAMBDA_TOP), so that it never crosses a note.
CURVE_TOP = 1.0 / 1.25
# The rows are a line of 16-px text apart in the dashboard's shortest frame (some 190 px
# at 1366 x 768; tests/ui/test_ui_projector.py measures the notes' ink).
NOTE_Y = 0.98
NOTE_Y2 = 0.89
LAMBDA_TOP = 0.82
#: ... and for lambda_M < 1, below the unremovable dip's two-line note, which its note
#: would cross there (the curve stays under 1 F0, about 0.49 of the top, on l < 1)
LAMBDA_LOW = 0.66
#: points of the drawn curves over the family's domain (about one per screen pixel)
CURVE_POINTS = 701
#: the "unremovable" note ends this far (stretch units) left of its grey band
NOTE_GAP = 0.008
#: dips narrower than this (stretch units) below l = 1 get no note of their own
NOTE_MIN_WIDTH = 5e-3
#: the lambda_M note's width as a fraction of the x axis in the narrowest frame drawn
#: (the dashboard at 1366 px: 84 of 264 px, measured); wider than what is left right of
#: lambda_M, the note stands on the marker's left instead of being cut off
LAMBDA_NOTE_SPAN = 0.33

#: the data layers of :func:`force_length_data`, bottom to top
FORCE_LENGTH_LAYERS = (
    "unremovable", "dip", "curves", "critical", "notes", "lambda_m", "lambda_note",
)  # fmt: skip


def _corners(source: str, fill: str, alpha: float, label: str) -> Rects:
    return Rects(source, "x0", "x1", "y0", "y1", fill=fill, fill_alpha=alpha, label=label)


FORCE_LENGTH = register(
    "force_length",
    FigureSpec(
        glyphs=(
            _corners(
                "unremovable", COLORS["unremovable"], 0.35, "dip below λ = 1: no χ_BM helps"
            ),
            _corners("dip", COLORS["dip"], 0.12, "dip (dF/dλ < 0), removable"),
            Line(
                "curves", "stretch", "active", COLORS["active"], 1.8,
                label="active (1\u2212χ)·a·F_A",
            ),
            Line(
                "curves", "stretch", "passive", COLORS["passive"], 1.8,
                label="passive (1\u2212χ)·F_P",
            ),
            Line(
                "curves", "stretch", "base", COLORS["base"], 1.8, "dashed",
                label="base material χ·F_NH",
            ),
            Line("curves", "stretch", "total", COLORS["total"], 3.0, label="total F(λ, 0)"),
            Scatter(
                "critical", "stretch", "force", COLORS["critical"], 11, "diamond",
                label="where χ_crit binds",
            ),
            Text("notes", "x", "y", "text", "color", "align", size=NOTE_SIZE),
            Line("lambda_m", "stretch", "force", COLORS["lambda_m"], 1.5, "dotted"),
            Text("lambda_note", "x", "y", "text", COLORS["lambda_m"], "align", size=NOTE_SIZE),
        ),
        x=_XSTRETCH,
        y=_YFORCE,
        height=FIGURE_HEIGHT,
        # a lambda_M move changes the marker and its note only: 9.7 ms of the page's
        # script to repaint the whole plot (benchmarks/browser_answer.py)
        moving=("lambda_m", "lambda_note"),
    ),
    FORCE_LENGTH_LAYERS,
)  # fmt: skip


def force_length_data(
    muscle: Muscle,
    lambda_m: float | None = None,
    *,
    critical: CriticalChi | None = None,
    dips: Sequence[tuple[float, float]] | None = None,
) -> PlotData:
    """Fig. 1b (chi_BM = 0) and Fig. 5a (chi_BM > 0): the static force-length curve.

    Layer ``curves``: active (1 - chi_BM) a F_A F_V(0), passive (1 - chi_BM) F_P, base
    material chi_BM F_NH (eq. force_neohookean) and their sum, the total curve of eq.
    force_hill_plus_bm at zero strain rate, all in units of F0 against ``stretch``.
    The dips (dF/dl < 0, :meth:`Muscle.dips`) are rectangles, split at l = 1 into the
    part chi_BM can remove (``dip``, l >= 1) and the part it cannot (``unremovable``,
    l < 1, where F_NH = 0); ``critical`` is the point where the critical chi_BM binds
    (:meth:`Muscle.critical_chi`, also in the title); ``notes`` label the dips (columns
    x, y, text and each note's color and align). ``critical`` and ``dips``, if given,
    must be that muscle's (a cache may pass them). ``lambda_m``, if given, is marked
    (:func:`with_lambda_m`: the layers ``lambda_m``, the marker, and ``lambda_note``, its
    note, both drawn on Bokeh's overlay canvas).
    """
    sc = muscle.static_curve(stretch_grid(*muscle.family.domain))
    crit = muscle.critical_chi() if critical is None else critical
    dips = muscle.dips() if dips is None else list(dips)
    top = float(np.max(sc.total)) / CURVE_TOP + 0.05
    above = [(max(lo, 1.0), hi) for lo, hi in dips if hi > 1.0]
    below = [(lo, min(hi, 1.0)) for lo, hi in dips if lo < 1.0]
    wide_below = [(lo, hi) for lo, hi in below if hi - lo > NOTE_MIN_WIDTH]
    if crit.stretch is not None:
        y_crit = float(muscle.static_curve(np.array([crit.stretch])).total[0])
        critical_cols = {"stretch": np.array([crit.stretch]), "force": np.array([y_crit])}
    else:
        critical_cols = empty("stretch", "force")
    layers = {
        "unremovable": rects(below, 0.0, top),
        "dip": rects(above, 0.0, top),
        "curves": {
            "stretch": sc.stretch,
            "active": sc.active,
            "passive": sc.passive,
            "base": sc.base,
            "total": sc.total,
        },
        "critical": critical_cols,
        "notes": {},
        "lambda_m": empty("stretch", "force"),
        "lambda_note": _unmarked(),
    }
    layers["notes"] = _join(
        _styled(
            notes(
                [0.5 * (a + b) for a, b in above],
                [top * NOTE_Y] * len(above),
                [f"dip {a:.3f}\u2013{b:.3f} (dF/dλ < 0)" for a, b in above],
            ),
            COLORS["dip"],
            "center",
        ),
        # beside its band, on its left: the band itself is too narrow to hold it
        _styled(
            notes(
                [lo - NOTE_GAP for lo, _hi in wide_below],
                [top * NOTE_Y2] * len(wide_below),
                # two short lines: it must fit left of the band in a 264-px frame
                [f"unremovable\ndip {lo:.3f}\u2013{hi:.3g}" for lo, hi in wide_below],
            ),
            COLORS["unremovable"],
            "right",
        ),
    )
    title = (
        f"Force-length ({muscle.curves}), a = {setting(muscle.activation)}, "
        f"χ_BM = {setting(muscle.chi_bm)}: critical χ_BM = {fmt(crit.chi)}"
        + (f" at λ = {crit.stretch:.3f}" if crit.stretch is not None else "")
    )
    lo, hi = muscle.family.domain
    data = PlotData("force_length", layers, title, (lo, hi), (0.0, top))
    return data if lambda_m is None else with_lambda_m(data, lambda_m)


def _styled(cols: Columns, color: str, align: str) -> Columns:
    n = len(cols["text"])
    return {**cols, "color": [color] * n, "align": [align] * n}


def _aligned(cols: Columns, align: str) -> Columns:
    return {**cols, "align": [align] * len(cols["text"])}


def _unmarked() -> Columns:
    """The lambda_M note's layer with no lambda_M."""
    return _aligned(notes([], [], []), "left")


def _join(*parts: Columns) -> Columns:
    """Rows of several note layers in one (same columns)."""
    out: Columns = {}
    for key, first in parts[0].items():
        if isinstance(first, np.ndarray):
            out[key] = np.concatenate([p[key] for p in parts])
        else:
            out[key] = [v for p in parts for v in p[key]]
    return out


@functools.lru_cache(maxsize=16)
def stretch_grid(lo: float, hi: float, points: int = CURVE_POINTS) -> np.ndarray:
    """The stretches at which the curves are drawn: one read-only array per domain, so
    that a figure of another chi_BM has the very same ``stretch`` column (not re-sent)."""
    grid = np.linspace(lo, hi, points)
    grid.flags.writeable = False
    return grid


def with_lambda_m(data: PlotData, lambda_m: float | None) -> PlotData:
    """``data`` (of :func:`force_length_data`) with lambda_M marked (None: unmarked)."""
    top = data.ylim[1]
    if lambda_m is None:
        return data.with_layers(lambda_m=empty("stretch", "force"), lambda_note=_unmarked())
    lam = float(lambda_m)
    lo, hi = data.xlim
    y = top * (LAMBDA_LOW if lam < 1.0 else LAMBDA_TOP)
    if lam + LAMBDA_NOTE_SPAN * (hi - lo) <= hi:
        note, align = notes([lam], [y], [f" λ_M = {setting(lam)}"]), "left"
    else:
        # two short lines: one would reach the unremovable dip's note in a narrow frame
        note, align = notes([lam], [y], [f"λ_M = \n{setting(lam)} "]), "right"
    return data.with_layers(
        lambda_m=vertical(lam, 0.0, y, "stretch", "force"),
        lambda_note=_aligned(note, align),
    )


def force_length_limbs(muscle: Muscle) -> PlotData:
    """Fig. 1a: active and passive force-length curves with their two limbs.

    The ascending limb (l < 1, blue) has a positive slope, the descending limb (l > 1,
    ochre) a negative one; the passive curve F_P starts at l = 1. Values are the
    muscle's weighted components of :meth:`Muscle.static_curve`, in units of F0.
    """
    sc = muscle.static_curve()
    lam = sc.stretch
    lo, hi = muscle.family.domain
    top = float(max(np.max(sc.active), np.max(sc.passive))) / CURVE_TOP + 0.05
    asc, desc = lam <= 1.0, lam >= 1.0
    layers = {
        "ascending_limb": rects([(lo, 1.0)], 0.0, top),
        "descending_limb": rects([(1.0, hi)], 0.0, top),
        "ascending_note": notes([0.5 * (lo + 1.0)], [top * NOTE_Y], ["ascending limb (λ < 1)"]),
        "descending_note": notes([0.5 * (1.0 + hi)], [top * NOTE_Y], ["descending limb (λ > 1)"]),
        "active_ascending": {"stretch": lam[asc], "force": sc.active[asc]},
        "active_descending": {"stretch": lam[desc], "force": sc.active[desc]},
        "passive": {"stretch": lam, "force": sc.passive},
    }
    spec = FigureSpec(
        glyphs=(
            _corners("ascending_limb", COLORS["ascending"], 0.07, "ascending limb"),
            _corners("descending_limb", COLORS["descending"], 0.07, "descending limb"),
            Text("ascending_note", "x", "y", "text", COLORS["ascending"], size=NOTE_SIZE),
            Text("descending_note", "x", "y", "text", COLORS["descending"], size=NOTE_SIZE),
            Line(
                "active_ascending", "stretch", "force", COLORS["ascending"], 3.0,
                label="active, ascending limb",
            ),
            Line(
                "active_descending", "stretch", "force", COLORS["descending"], 3.0,
                label="active, descending limb",
            ),
            Line("passive", "stretch", "force", COLORS["passive"], 2.0, "dashed", label="passive"),
        ),
        x=_XSTRETCH,
        y=_YFORCE,
    )  # fmt: skip
    title = f"Active and passive force-length curves ({muscle.curves})"
    return PlotData("limbs", layers, title, (lo, hi), (0.0, top), spec=spec)


def _with_chi(muscle: Muscle, chi: float) -> Muscle:
    """A copy of ``muscle`` with another chi_BM (checked against its bounds)."""
    return muscle.with_(chi_bm=check(Muscle, "chi_bm", chi, label="chi_bm"))


def total_for_chis(muscle: Muscle, chis: Sequence[float]) -> PlotData:
    """Fig. 5b: the total force-length curve F(l, 0) / F0 for several chi_BM values.

    Every curve (layer ``chi{k}``) is eq. force_hill_plus_bm at zero strain rate for
    ``muscle`` with only chi_BM changed; each label says whether that curve still falls
    somewhere on l >= 1 (a dip that chi_BM can remove). The title gives the critical
    chi_BM, marked by a dotted line (layer ``critical``).
    """
    if len(chis) == 0:
        raise ValueError("chis must be a non-empty sequence of numbers in [0, 1]; got []")
    muscles = [_with_chi(muscle, float(c)) for c in chis]
    crit = muscle.critical_chi()
    layers: dict[str, dict] = {}
    glyphs: list = []
    top = 0.0
    for k, mu in enumerate(muscles):
        sc = mu.static_curve()
        dipped = any(hi > 1.0 + 1e-9 for _lo, hi in mu.dips())
        label = f"χ_BM = {setting(mu.chi_bm)}: " + ("dip on λ ≥ 1" if dipped else "no dip on λ ≥ 1")
        layers[f"chi{k}"] = {"stretch": sc.stretch, "force": sc.total}
        colour = SEQUENCE[k % len(SEQUENCE)]
        dash = "solid" if dipped else "dashed"
        glyphs.append(Line(f"chi{k}", "stretch", "force", colour, 2.2, dash, label=label))
        top = max(top, float(np.max(sc.total)))
    top = top * 1.08 + 0.05
    layers["critical"] = vertical(crit.stretch, 0.0, top, "stretch", "force")
    glyphs.insert(0, Line("critical", "stretch", "force", COLORS["critical"], 1.0, "dotted"))
    lo, hi = muscle.family.domain
    title = f"Total force-length curve for several χ_BM\ncritical χ_BM = {fmt(crit.chi)}" + (
        f" (binds at λ = {crit.stretch:.3f}, dotted)" if crit.stretch is not None else ""
    )
    spec = FigureSpec(glyphs=tuple(glyphs), x=_XSTRETCH, y=_YFORCE)
    return PlotData("total_for_chis", layers, title, (lo, hi), (0.0, top), spec=spec)
