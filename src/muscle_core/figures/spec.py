"""What a figure is: its data (:class:`PlotData`) and how each layer is drawn (:class:`FigureSpec`).

A figure is defined once, as plain data plus a declarative spec, and drawn by either
renderer: :mod:`muscle_core.figures.bokeh` (the dashboard) or
:mod:`muscle_core.figures.mpl` (``muscle-core reproduce`` and the PNG downloads).

* :class:`PlotData` holds the numbers: for each *data layer*, numpy columns (or lists of
  str for text); the title, axis limits, fixed ticks and colour range.
* :class:`FigureSpec` holds the drawing: an ordered tuple of glyphs (:class:`Line`,
  :class:`Scatter`, :class:`Rects`, :class:`Band`, :class:`Text`, :class:`Image`), each
  reading named columns of one data layer (several glyphs may read one layer: they
  share one data source), plus axes, legend, colour bar, tools and sizes.

The spec of a live figure never depends on the data (legend labels, styles and the
set of layers are fixed per kind; numbers go into titles and text layers), so a live
figure is drawn once and afterwards only its data sources change. A data layer with
nothing to show has zero rows.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "SPECS",
    "Axis",
    "Band",
    "ColorBar",
    "Columns",
    "FigureSpec",
    "Glyph",
    "Image",
    "Line",
    "PlotData",
    "PlotGrid",
    "Rects",
    "Region",
    "Rule",
    "Scatter",
    "Text",
    "label_of",
    "spec_of",
]

Columns = dict[str, Any]
#: a glyph coordinate: a column name of its data layer, or a constant (data units)
Coord = str | float


# ---------------------------------------------------------------------------- glyphs


@dataclass(frozen=True)
class Line:
    """A polyline through (x, y); NaN rows break it into several lines."""

    source: str
    x: str
    y: str
    color: str
    width: float = 2.0
    dash: str = "solid"  # solid, dashed, dotted, dashdot
    alpha: float = 1.0
    label: str | None = None


@dataclass(frozen=True)
class Scatter:
    """Markers at (x, y). ``size``: Bokeh screen pixels (diameter); ``hover``: (label,
    column, format) rows of a tooltip."""

    source: str
    x: str
    y: Coord
    color: str
    size: float = 8.0
    marker: str = "circle"  # circle, square, diamond
    alpha: float = 1.0
    line_color: str | None = None
    line_width: float = 1.0
    label: str | None = None
    hover: tuple[tuple[str, str, str], ...] = ()


@dataclass(frozen=True)
class Rects:
    """Axis-aligned rectangles [left, right] x [bottom, top]; filled with ``fill`` or,
    if ``color_by`` names a column, by that column through the figure's colour bar."""

    source: str
    left: Coord
    right: Coord
    bottom: Coord
    top: Coord
    fill: str = "#888888"
    fill_alpha: float = 1.0
    line_color: str | None = None
    line_width: float = 1.0
    line_dash: str = "solid"
    line_alpha: float = 1.0
    color_by: str | None = None
    label: str | None = None
    hover: tuple[tuple[str, str, str], ...] = ()


@dataclass(frozen=True)
class Band:
    """The area between lo(x) and hi(x)."""

    source: str
    x: str
    lo: str
    hi: str
    color: str
    alpha: float = 0.2
    label: str | None = None


@dataclass(frozen=True)
class Text:
    """One note per row at (x, y), data units; ``size`` in points. ``color`` and
    ``align`` (left, center, right) are constants, or names of columns of the layer
    that give each row its own."""

    source: str
    x: str
    y: str
    text: str
    color: str
    align: str = "center"
    baseline: str = "top"  # top, middle, bottom
    size: float = 9.0


@dataclass(frozen=True)
class Rule:
    """A line across the whole plot at ``at`` (data units): horizontal
    (``dimension="width"``) or vertical (``"height"``). Static: no data layer."""

    at: float
    dimension: str
    color: str
    width: float = 1.0
    dash: str = "solid"
    alpha: float = 1.0
    source: None = None


@dataclass(frozen=True)
class Region:
    """A shaded box [left, right] x [bottom, top] in data units; None runs to the edge of
    the plot, however it is zoomed. Static: no data layer."""

    fill: str
    alpha: float = 0.1
    left: float | None = None
    right: float | None = None
    bottom: float | None = None
    top: float | None = None
    label: str | None = None
    source: None = None


@dataclass(frozen=True)
class Image:
    """A colour-mapped raster: ``image`` (one 2-D array, row 0 at the bottom), lower-left
    corner (x, y) and size (dw, dh), each a one-row column; colours from the colour bar."""

    source: str
    image: str = "image"
    x: str = "x"
    y: str = "y"
    dw: str = "dw"
    dh: str = "dh"


Glyph = Line | Scatter | Rects | Band | Text | Image | Rule | Region


def label_of(g: Glyph) -> str | None:
    """The legend label of a glyph (text and images have none)."""
    return getattr(g, "label", None)


@dataclass(frozen=True)
class Axis:
    label: str
    visible: bool = True
    #: tick label rotation, degrees
    rotation: float = 0.0
    #: printf-style format of automatic tick labels (e.g. "%.4f"), None: the renderer's
    format: str | None = None


@dataclass(frozen=True)
class ColorBar:
    """The colour scale of :class:`Image` and colour-mapped :class:`Rects` glyphs; its
    range is ``PlotData.clim``; ticks from ``PlotData.extra["cticks"]`` if given."""

    palette: tuple[str, ...]
    label: str | None = None


@dataclass(frozen=True)
class FigureSpec:
    """How one figure is drawn (bottom glyph first).

    legend : "right", "bottom", "bottom_left" (inside the axes) or None.
    tools : Bokeh tools ("pan", "wheel_zoom", "box_zoom", "reset", "save", "tap";
        a glyph with ``hover`` rows adds a hover tool for itself).
    height : Bokeh height, screen pixels (the width follows the page), or
    frame : a fixed (width, height) of the Bokeh plotting area instead.
    inches : matplotlib figure size; ``aspect``: matplotlib axes box aspect (h / w) or None.
    moving : layers that change on their own (a marker): Bokeh draws their glyphs on the
        plot's overlay canvas, above the others, so that a change of them alone repaints
        them only, not the whole plot.
    """

    glyphs: tuple[Glyph, ...]
    x: Axis
    y: Axis
    legend: str | None = "right"
    legend_cols: int = 1
    legend_size: float = 9.0
    colorbar: ColorBar | None = None
    tools: tuple[str, ...] = ("pan", "wheel_zoom", "reset", "save")
    height: int | None = 380
    frame: tuple[int, int] | None = None
    inches: tuple[float, float] = (7.0, 4.0)
    aspect: float | None = None
    grid: bool = True
    moving: tuple[str, ...] = ()

    def sources(self) -> list[str]:
        """The data layers read, in the order of their first glyph."""
        return list(dict.fromkeys(g.source for g in self.glyphs if g.source is not None))

    def labelled(self, prefix: str) -> Glyph:
        """The one glyph whose legend label starts with ``prefix``."""
        hits = [g for g in self.glyphs if (label_of(g) or "").startswith(prefix) and label_of(g)]
        if len(hits) != 1:
            raise LookupError(f"{len(hits)} glyphs are labelled {prefix!r}...")
        return hits[0]


# ------------------------------------------------------------------------------ data


@dataclass(frozen=True)
class PlotData:
    """What one figure shows, as plain columns.

    kind : which spec draws it (a key of :data:`SPECS`), unless ``spec`` is given.
    layers : data layer name -> column name -> values (1-D float arrays; lists of str
        for text). The names are fixed per kind; a layer with nothing to show has
        empty columns.
    title, xlim, ylim : the figure's title and axis limits (data units).
    xticks, yticks : fixed ticks as (position, label) pairs, or None for automatic.
    clim : the colour range of the colour bar, or None.
    spec : the figure's own spec (static figures whose legend depends on the data).
    """

    kind: str
    layers: Mapping[str, Columns]
    title: str
    xlim: tuple[float, float]
    ylim: tuple[float, float]
    xticks: tuple[tuple[float, str], ...] | None = None
    yticks: tuple[tuple[float, str], ...] | None = None
    clim: tuple[float, float] | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)
    spec: FigureSpec | None = None

    def with_layers(self, *, title: str | None = None, **layers: Columns) -> PlotData:
        """A copy with some layers' columns (and optionally the title) replaced."""
        unknown = sorted(set(layers) - set(self.layers))
        if unknown:
            raise ValueError(
                f"layers must be among {', '.join(self.layers)} for a {self.kind} figure; "
                f"got {', '.join(unknown)}"
            )
        return dataclasses.replace(
            self,
            layers={**self.layers, **layers},
            title=self.title if title is None else title,
        )


@dataclass(frozen=True)
class PlotGrid:
    """Several figures side by side (Figs. 3, 6 and 7), ``cols`` to a row, one title."""

    panels: tuple[PlotData, ...]
    cols: int = 3
    title: str | None = None


#: the spec of each live kind of PlotData (registered by the figure modules)
SPECS: dict[str, FigureSpec] = {}


def spec_of(data: PlotData) -> FigureSpec:
    """The spec that draws ``data``; checks that every column it reads is there."""
    spec = data.spec if data.spec is not None else SPECS.get(data.kind)
    if spec is None:
        raise ValueError(f"data.kind must be one of {', '.join(SPECS)}; got {data.kind!r}")
    for g in spec.glyphs:
        if g.source is None:
            continue
        cols = data.layers.get(g.source)
        if cols is None:
            raise ValueError(f"{data.kind}: no data layer {g.source!r} for {type(g).__name__}")
        for f in dataclasses.fields(g):
            value = getattr(g, f.name)
            if f.name in _COLUMN_FIELDS and isinstance(value, str) and value not in cols:
                raise ValueError(f"{data.kind}: layer {g.source!r} has no column {value!r}")
    return spec


_COLUMN_FIELDS = {"x", "y", "left", "right", "bottom", "top", "lo", "hi", "text", "image"}
_COLUMN_FIELDS |= {"dw", "dh", "color_by"}


# ------------------------------------------------------------------- column helpers


def empty(*names: str, text: str | None = None) -> Columns:
    cols: Columns = {n: np.zeros(0) for n in names}
    if text:
        cols[text] = []
    return cols


def rects(intervals: Sequence[tuple[float, float]], y0: float, y1: float) -> Columns:
    """Rectangle columns (x0, y0, x1, y1) spanning [y0, y1] over each (lo, hi) interval."""
    lo = np.array([a for a, _ in intervals], dtype=float)
    hi = np.array([b for _, b in intervals], dtype=float)
    return {"x0": lo, "y0": np.full(lo.size, y0), "x1": hi, "y1": np.full(lo.size, y1)}


def notes(xs: Sequence[float], ys: Sequence[float], texts: Sequence[str]) -> Columns:
    return {"x": np.asarray(xs, dtype=float), "y": np.asarray(ys, dtype=float), "text": list(texts)}


def nan_joined(t: Any, lines: Any) -> tuple[np.ndarray, np.ndarray]:
    """Columns (t, y) of several lines (the columns of ``lines``, each over ``t``) as one
    NaN-separated path: one glyph draws them all."""
    n = lines.shape[1]
    tt = np.tile(np.append(t, np.nan), n)
    yy = np.vstack([lines, np.full((1, n), np.nan)]).T.ravel()
    return tt, yy


def vertical(x: float | None, y0: float, y1: float, xname: str, yname: str) -> Columns:
    """A two-point vertical line at ``x`` (no rows if ``x`` is None)."""
    if x is None:
        return empty(xname, yname)
    return {xname: np.array([float(x)] * 2), yname: np.array([y0, y1], dtype=float)}


def check_kind(data: PlotData, kind: str, names: Sequence[str]) -> None:
    if data.kind != kind or tuple(data.layers) != tuple(names):
        raise ValueError(
            f"data must be a {kind} PlotData with layers {', '.join(names)}; "
            f"got a {data.kind} one with {', '.join(data.layers)}"
        )


def register(kind: str, spec: FigureSpec, names: Sequence[str]) -> FigureSpec:
    """Add the spec of a live kind; its glyphs read only ``names``."""
    missing = set(spec.sources()) - set(names)
    if missing:
        raise ValueError(f"{kind}: glyphs read unknown layers {sorted(missing)}")
    SPECS[kind] = spec
    return spec


def fmt(x: float) -> str:
    """A computed value in a title: three significant figures."""
    return f"{x:.3g}"


def setting(x: float) -> str:
    """A setting in a title, as the user set it: lambda_M's slider steps by 0.005, and
    ``fmt`` showed 1.155 as 1.16. Up to ten significant figures: a typed 1.1234567
    stays whole (``:g`` made it 1.12346) and float noise (0.1 + 0.2) does not show."""
    return f"{x:.10g}"


MakeSpec = Callable[[PlotData], FigureSpec]
