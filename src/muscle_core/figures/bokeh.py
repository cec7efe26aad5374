"""The Bokeh renderer: one generic drawing of any :class:`~.spec.PlotData` by its spec.

:func:`draw` builds a Bokeh plot from a PlotData and returns a :class:`BokehFigure`,
which keeps one ``ColumnDataSource`` per data layer (every glyph reading that layer
shares it). :meth:`BokehFigure.update` puts a newer PlotData of the same kind on the
same plot: only the columns that are not the very objects already shown are sent
(``ColumnDataSource.data.update`` sends just those columns), then the title, the axis
ranges, fixed ticks and colour range if they changed. Nothing else of the plot is
touched, so a live figure costs its models once and each update a few kilobytes.

The plot is made of ``bokeh.models`` directly (not ``bokeh.plotting.figure``): the
fewest models that draw it (one data source per data layer, one shared view, only the
tools asked for), because a page pays for each model it builds and serialises. Only
Bokeh is imported, never Panel.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, Literal, cast

import numpy as np
from bokeh.layouts import gridplot
from bokeh.models import (
    AllLabels,
    BasicTicker,
    BasicTickFormatter,
    BoxZoomTool,
    CDSView,
    ColumnDataSource,
    FixedTicker,
    Grid,
    HoverTool,
    LinearAxis,
    LinearColorMapper,
    LinearScale,
    PanTool,
    Plot,
    PrintfTickFormatter,
    Quad,
    Range1d,
    ResetTool,
    SaveTool,
    TapTool,
    Toolbar,
    UnionRenderers,
    VArea,
    WheelZoomTool,
)
from bokeh.models import Image as BkImage
from bokeh.models import Line as BkLine
from bokeh.models import Scatter as BkScatter
from bokeh.models import Text as BkText
from bokeh.models.annotations.geometry import BoxAnnotation, Span
from bokeh.models.annotations.labels import Title
from bokeh.models.annotations.legends import ColorBar as BkColorBar
from bokeh.models.annotations.legends import Legend, LegendItem
from bokeh.models.renderers.glyph_renderer import GlyphRenderer

from .spec import (
    Band,
    FigureSpec,
    Image,
    Line,
    PlotData,
    PlotGrid,
    Rects,
    Region,
    Rule,
    Scatter,
    Text,
    label_of,
    spec_of,
)

__all__ = ["BOKEH_TEXT", "BokehFigure", "draw", "draw_grid"]

#: text sizes of the Bokeh figures (title, axis labels, tick labels)
BOKEH_TEXT = {"title": "12pt", "axis_label": "11.5pt", "ticks": "10.5pt"}

#: data units beyond any zoom: where a Region's open edges go
_FAR = 1e6
_TOOLS = {
    "pan": PanTool,
    "wheel_zoom": WheelZoomTool,
    "box_zoom": BoxZoomTool,
    "reset": ResetTool,
    "save": SaveTool,
    "tap": TapTool,
}
Place = Literal["above", "below", "left", "right", "center"]
_LEGEND_PLACES: dict[str, Place] = {"right": "right", "bottom": "below", "bottom_left": "center"}


def _value_or_field(v: str | float) -> Any:
    return v if isinstance(v, str) else {"value": float(v)}


def _glyph(g: Any, mapper: LinearColorMapper | None, columns: Any = ()) -> Any:
    """The Bokeh glyph of one spec glyph (``columns``: its data layer's column names)."""
    if isinstance(g, Line):
        return BkLine(
            x=g.x,
            y=g.y,
            line_color=g.color,
            line_width=g.width,
            line_dash=g.dash,
            line_alpha=g.alpha,
        )
    if isinstance(g, Scatter):
        return BkScatter(
            x=g.x,
            y=_value_or_field(g.y),
            size=g.size,
            marker=g.marker,
            fill_color=g.color,
            fill_alpha=g.alpha,
            line_color=g.line_color or g.color,
            line_alpha=g.alpha if g.line_color is None else 1.0,
            line_width=g.line_width,
        )
    if isinstance(g, Rects):
        fill: Any = g.fill
        if g.color_by is not None:
            fill = {"field": g.color_by, "transform": mapper}
        return Quad(
            left=_value_or_field(g.left),
            right=_value_or_field(g.right),
            bottom=_value_or_field(g.bottom),
            top=_value_or_field(g.top),
            fill_color=fill,
            fill_alpha=g.fill_alpha,
            line_color=g.line_color,
            line_width=g.line_width,
            line_dash=g.line_dash,
            line_alpha=g.line_alpha if g.line_color is not None else 0.0,
        )
    if isinstance(g, Band):
        return VArea(x=g.x, y1=g.lo, y2=g.hi, fill_color=g.color, fill_alpha=g.alpha)
    if isinstance(g, Text):
        return BkText(
            x=g.x,
            y=g.y,
            text=g.text,
            text_color={"field": g.color} if g.color in columns else g.color,
            text_align={"field": g.align} if g.align in columns else g.align,
            text_baseline=g.baseline,
            text_font_size=f"{g.size}pt",
        )
    if isinstance(g, Image):
        if mapper is None:
            raise ValueError("an Image glyph needs the figure's colour bar and PlotData.clim")
        return BkImage(image=g.image, x=g.x, y=g.y, dw=g.dw, dh=g.dh, color_mapper=mapper)
    raise TypeError(f"unknown glyph {g!r}")


def _ticker(ticks: Sequence[tuple[float, str]] | None) -> Any:
    return BasicTicker() if ticks is None else FixedTicker(ticks=[float(p) for p, _ in ticks])


def _labels(ticks: Sequence[tuple[float, str]]) -> dict[Any, Any]:
    return {float(p): str(s) for p, s in ticks}


class BokehFigure:
    """A Bokeh plot of a PlotData, and how newer PlotData of the same kind reach it.

    ``figure`` is the Bokeh model (put it in a page); ``sources`` the data source of
    each data layer; ``data`` the PlotData on screen; ``renderers`` one glyph renderer
    per spec glyph, in order. ``titled=False``: no title in the plot (a page that shows
    ``data.title`` itself, e.g. in the view's heading).
    """

    def __init__(self, data: PlotData, *, titled: bool = True) -> None:
        spec = spec_of(data)
        self.titled = titled
        self.spec = spec
        self.data = data
        self.mapper = None
        if spec.colorbar is not None and data.clim is not None:
            low, high = data.clim
            self.mapper = LinearColorMapper(palette=list(spec.colorbar.palette), low=low, high=high)
        # one selection policy for all of the figure's sources (a policy holds no state)
        policy = UnionRenderers()
        self.sources = {
            name: ColumnDataSource(_wire(data.layers[name]), selection_policy=policy)
            for name in spec.sources()
        }
        self.figure = plot = self._frame(spec, data)
        # one view per data source: BokehJS keeps a view's selected indices on the view,
        # so a view shared by sources of other lengths fails ("Size mismatch")
        views = {name: CDSView() for name in self.sources}
        self.renderers: list[Any] = []
        for g in spec.glyphs:
            if isinstance(g, Rule):
                r: Any = Span(
                    location=g.at,
                    dimension=cast(Any, g.dimension),
                    line_color=g.color,
                    line_width=g.width,
                    line_dash=g.dash,
                    line_alpha=g.alpha,
                )
                plot.add_layout(r)
            elif isinstance(g, Region):
                # an edge not given lies far beyond any zoom (BoxAnnotation's own default,
                # the frame's edge, costs a model per edge)
                r = BoxAnnotation(
                    left=-_FAR if g.left is None else g.left,
                    right=_FAR if g.right is None else g.right,
                    bottom=-_FAR if g.bottom is None else g.bottom,
                    top=_FAR if g.top is None else g.top,
                    fill_color=g.fill,
                    fill_alpha=g.alpha,
                    line_alpha=0.0,
                    level="underlay",
                    editable=False,
                )
                plot.add_layout(r)
            else:
                r = GlyphRenderer(
                    data_source=self.sources[g.source],
                    view=views[g.source],
                    glyph=_glyph(g, self.mapper, data.layers[g.source]),
                    # BokehJS repaints the overlay canvas alone when only these change
                    level="overlay" if g.source in spec.moving else "glyph",
                )
            self.renderers.append(r)
        plot.renderers = [r for r in self.renderers if isinstance(r, GlyphRenderer)]
        self._tools(spec, plot)
        self._legend(spec, plot)
        if spec.colorbar is not None and self.mapper is not None:
            cticks = data.extra.get("cticks")
            bar = BkColorBar(
                color_mapper=self.mapper,
                title=spec.colorbar.label,
                ticker=_ticker(cticks) if cticks else BasicTicker(),
                major_label_overrides=_labels(cticks) if cticks else {},
                width=14,
            )
            plot.add_layout(bar, "right")

    # ---- building -------------------------------------------------------------------
    def _frame(self, spec: FigureSpec, data: PlotData) -> Plot:
        size: dict[str, Any]
        if spec.frame is not None:
            size = {"frame_width": spec.frame[0], "frame_height": spec.frame[1]}
        else:
            size = {"height": spec.height, "sizing_mode": "stretch_width"}
        (x0, x1), (y0, y1) = data.xlim, data.ylim
        title = Title(text=data.title, text_font_size=BOKEH_TEXT["title"]) if self.titled else None
        self.title = title
        plot = Plot(
            x_range=Range1d(start=x0, end=x1, reset_start=x0, reset_end=x1),
            y_range=Range1d(start=y0, end=y1, reset_start=y0, reset_end=y1),
            x_scale=LinearScale(),
            y_scale=LinearScale(),
            title=title,
            toolbar=Toolbar(tools=[]),
            min_border_left=10,
            **size,
        )
        # both axes share a formatter and a label policy, and the ticker if the ticks agree
        formatter, labels = BasicTickFormatter(), AllLabels()
        shared = _ticker(data.xticks) if data.xticks == data.yticks else None
        sides: tuple[tuple[Any, Place, Any, Literal[0, 1]], ...] = (
            (spec.x, "below", data.xticks, 0),
            (spec.y, "left", data.yticks, 1),
        )
        for ax, where, ticks, dim in sides:
            extra: dict[str, Any] = {}
            if ticks is not None:
                extra["major_label_overrides"] = _labels(ticks)
            extra["formatter"] = (
                PrintfTickFormatter(format=ax.format) if ax.format is not None else formatter
            )
            if ax.rotation:
                extra["major_label_orientation"] = math.radians(ax.rotation)
            axis = LinearAxis(
                ticker=shared if shared is not None else _ticker(ticks),
                major_label_policy=labels,
                axis_label=ax.label or None,
                axis_label_text_font_size=BOKEH_TEXT["axis_label"],
                major_label_text_font_size=BOKEH_TEXT["ticks"],
                visible=ax.visible,
                **extra,
            )
            plot.add_layout(axis, where)
            if spec.grid and ax.visible:
                plot.add_layout(Grid(dimension=dim, ticker=axis.ticker))
        return plot

    def _tools(self, spec: FigureSpec, plot: Plot) -> None:
        tools: list[Any] = [_TOOLS[name]() for name in spec.tools]
        hovers: dict[tuple, list[Any]] = {}
        for g, r in zip(spec.glyphs, self.renderers, strict=True):
            rows = getattr(g, "hover", ())
            if rows:
                hovers.setdefault(rows, []).append(r)
        for rows, renderers in hovers.items():
            tips = [(label, f"@{col}{fmt}") for label, col, fmt in rows]
            tools.append(HoverTool(renderers=renderers, tooltips=tips))
        plot.toolbar.tools = tools

    def _legend(self, spec: FigureSpec, plot: Plot) -> None:
        items = [
            LegendItem(label=label_of(g), renderers=[r])
            for g, r in zip(spec.glyphs, self.renderers, strict=True)
            if label_of(g) and spec.legend is not None and isinstance(r, GlyphRenderer)
        ]
        if not items:
            return
        legend = Legend(
            items=items,
            click_policy="hide",
            label_text_font_size=f"{spec.legend_size}pt",
            background_fill_alpha=0.8,
        )
        if spec.legend == "bottom":
            legend.orientation = "horizontal"
            legend.ncols = spec.legend_cols
        if spec.legend == "bottom_left":
            legend.location = "bottom_left"
        plot.add_layout(legend, _LEGEND_PLACES[spec.legend or "right"])

    # ---- updates --------------------------------------------------------------------
    def update(self, data: PlotData) -> None:
        """Show ``data`` (same kind and data layers as what is shown)."""
        old = self.data
        if data.kind != old.kind or tuple(data.layers) != tuple(old.layers):
            raise ValueError(
                f"data must be a {old.kind} PlotData with layers "
                f"{', '.join(old.layers)}; got a {data.kind} one"
            )
        for name, source in self.sources.items():
            new, shown = data.layers[name], old.layers[name]
            if new is shown:
                continue
            changed = {k: v for k, v in new.items() if shown.get(k) is not v}
            if not changed:
                continue
            if set(new) == set(shown) and _rows(new) == _rows(shown):
                source.data.update(_wire(changed))  # only these columns are sent
            else:
                source.data = _wire(new)
        plot = self.figure
        if data.title != old.title and self.title is not None:
            self.title.text = data.title
        for rng, lim, was in (
            (plot.x_range, data.xlim, old.xlim),
            (plot.y_range, data.ylim, old.ylim),
        ):
            if lim != was:
                start, end = float(lim[0]), float(lim[1])
                rng.update(start=start, end=end, reset_start=start, reset_end=end)
        for axes, new_ticks, old_ticks in (
            (plot.below, data.xticks, old.xticks),
            (plot.left, data.yticks, old.yticks),
        ):
            if new_ticks is None or new_ticks == old_ticks:
                continue
            for axis in axes:
                if isinstance(axis, LinearAxis) and isinstance(axis.ticker, FixedTicker):
                    axis.ticker.ticks = [float(p) for p, _ in new_ticks]
                    axis.major_label_overrides = _labels(new_ticks)
        if self.mapper is not None and data.clim is not None and data.clim != old.clim:
            self.mapper.update(low=data.clim[0], high=data.clim[1])
        self.data = data


#: numeric columns up to this many rows go to the browser inline (JSON), not as binary
#: buffers: each buffer is two more websocket frames (two system calls), and an update
#: of the dashboard's small layers (markers, notes, dips, a spectrum at N = 17) would
#: otherwise be some 80 frames; the JSON of so few numbers costs no more to make.
INLINE_ROWS = 256


def _wire(cols: Mapping[str, Any]) -> dict[str, Any]:
    """Columns as sent: small float arrays as lists (exact: JSON keeps every digit)."""
    out: dict[str, Any] = {}
    for name, values in cols.items():
        if (
            isinstance(values, np.ndarray)
            and values.ndim == 1
            and values.size <= INLINE_ROWS
            and values.dtype.kind in "fiu"
            and np.isfinite(values).all()
        ):
            out[name] = values.tolist()
        else:
            out[name] = values
    return out


def _rows(cols: Mapping[str, Any]) -> int | None:
    for v in cols.values():
        return len(v)
    return None


def draw(data: PlotData) -> BokehFigure:
    """A new Bokeh plot of ``data`` (see :class:`BokehFigure`)."""
    return BokehFigure(data)


def draw_grid(grid: PlotGrid) -> Any:
    """The panels of ``grid`` side by side, ``grid.cols`` to a row (a static layout)."""
    figures: list[Any] = [draw(panel).figure for panel in grid.panels]
    for f in figures:
        f.sizing_mode = "stretch_width"
    return gridplot(figures, ncols=grid.cols, sizing_mode="stretch_width", merge_tools=True)
