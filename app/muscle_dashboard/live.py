"""Figures drawn once by HoloViews, then updated by replacing their data sources' columns.

Each live view is a :class:`StreamedFigure`: its first :class:`~muscle_core.figures.PlotData`
is drawn by :func:`muscle_core.figures.plot` (a HoloViews overlay with one element per
layer) into a Panel pane. A later PlotData of the same kind has the same layers, so the
figure's structure is already on screen: :meth:`StreamedFigure.show` writes the new
columns into the ``ColumnDataSource`` of each layer's glyph and sets the title, axis
ranges, ticks and colour range. Layers whose columns are the same objects as the ones
shown are skipped (a lambda_M move re-sends only the force-length marker, not the curves).

Why not HoloViews' own update path (a DynamicMap fed by a Pipe)? It re-derives ranges,
styles, legends and every glyph's data for every layer on every update, which cost
0.2-0.5 s per slider move here (benchmarks/app_update.py), and in HoloViews 1.23 needed
several corrections (framewise ranges, annotations left behind, hover columns dropped,
a new glyph for every new legend label). Streaming columns keeps every guarantee of a
fresh render (``tests/app/test_app_live.py`` compares the two) at a fraction of the cost.

Which column of the PlotData feeds which column of a data source is read, once per
rendered plot, from the element HoloViews drew: a source column of the same name, the
corners of hv.Rectangles (left, bottom, right, top = its four key dimensions) or a
style mapped to a column (e.g. ``color="stretch"`` makes a source column ``color``).
Anything else is refused with an error naming the layer and column.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any

import holoviews as hv
import panel as pn
import param
from bokeh.core.property.vectorization import Field
from bokeh.models import ColorMapper
from bokeh.models.renderers import GlyphRenderer

from muscle_core import figures
from muscle_core.figures import PlotData

__all__ = ["StreamedFigure", "install"]

_installed = False
_CORNER_NAMES = ("left", "bottom", "right", "top")


def install() -> None:
    """Load the Bokeh backend; readable text on a projector (idempotent)."""
    global _installed
    if _installed:
        return
    hv.extension("bokeh", logo=False)
    # fontscale: axis labels, ticks, titles and legends readable on a projector
    hv.opts.defaults(hv.opts.Overlay(fontscale=1.15, fontsize={"title": 11}), backend="bokeh")
    _installed = True


class _Route:
    """One layer of one rendered plot: its data source and where each column comes from."""

    __slots__ = ("cds", "layer", "mappers", "sources")

    def __init__(self, layer: str, cds: Any, sources: dict[str, str], mappers: list[Any]):
        self.layer = layer
        self.cds = cds
        self.sources = sources
        self.mappers = mappers

    def columns(self, data: PlotData) -> dict[str, Any]:
        cols = data.layers[self.layer]
        return {name: cols[src] for name, src in self.sources.items()}


def _column_sources(layer: str, element: Any, cds: Any, glyph: Any, columns: Sequence[str]):
    """CDS column -> PlotData column of one layer (see the module docstring)."""
    names = set(cds.data)
    for prop in glyph.properties_with_values(include_defaults=False).values():
        if isinstance(prop, Field):
            names.add(prop.field)
    aliases: dict[str, str] = {}
    if isinstance(element, hv.Rectangles):
        aliases.update(zip(_CORNER_NAMES, (d.name for d in element.kdims), strict=True))
    style = hv.Store.lookup_options("bokeh", element, "style").kwargs
    for key, value in style.items():
        if isinstance(value, str) and value in columns:
            aliases[key] = value
    sources = {}
    for name in sorted(names):
        src = name if name in columns else aliases.get(name)
        if src is None or src not in columns:
            raise ValueError(
                f"layer {layer!r}: data source column {name!r} has no PlotData column "
                f"(columns: {', '.join(columns)})"
            )
        sources[name] = src
    return sources


def _mappers(glyph: Any, sub: Any) -> list[Any]:
    found = [m for m in [sub.handles.get("color_mapper")] if isinstance(m, ColorMapper)]
    for prop in glyph.properties_with_values(include_defaults=False).values():
        transform = getattr(prop, "transform", None)
        if isinstance(transform, ColorMapper) and transform not in found:
            found.append(transform)
    return found


class _StreamedPane(pn.pane.HoloViews):
    """A HoloViews pane that refreshes its object (silently) before a new rendering."""

    def _get_model(self, doc: Any, root: Any = None, parent: Any = None, comm: Any = None):
        hook: Callable[[], None] | None = getattr(self, "_before_render", None)
        if hook is not None and root is not None:
            hook()
        return super()._get_model(doc, root, parent, comm)


class StreamedFigure:
    """One live figure. ``show(data)`` puts a new PlotData (same kind, same layers) on screen.

    ``streams``: HoloViews linked streams (e.g. a Tap) whose source is this figure.
    ``data`` is what is on screen. A rendering made after some updates (a new browser
    tab of the same session, a re-rendered layout) draws the current data, not the first.
    """

    def __init__(self, data: PlotData, *, streams: Sequence[Any] = (), **pane_params: Any) -> None:
        install()
        self.data = data
        self._streams = list(streams)
        self._element_data = data
        self.element = self._build(data)
        # linked_axes=False: Panel would otherwise share the ranges of figures whose axes
        # have the same dimension (stretch is x here and y in the trajectories)
        self.pane = _StreamedPane(self.element, linked_axes=False, **pane_params)
        self.pane._before_render = self._refresh_element  # type: ignore[attr-defined]
        # per rendered plot: (plot, routes, the data it shows)
        self._plots: dict[int, tuple[Any, list[_Route], PlotData]] = {}

    def _build(self, data: PlotData) -> Any:
        element = figures.plot(data)
        for stream in self._streams:
            stream.source = element
        return element

    def _refresh_element(self) -> None:
        if self._element_data is not self.data:
            self._element_data = self.data
            self.element = self._build(self.data)
            with param.discard_events(self.pane):
                self.pane.object = self.element

    # ---- updates ---------------------------------------------------------------------
    def show(self, data: PlotData) -> None:
        if data.kind != self.data.kind or tuple(data.layers) != tuple(self.data.layers):
            raise ValueError(
                f"data must be a {self.data.kind} PlotData with layers "
                f"{', '.join(self.data.layers)}; got a {data.kind} one"
            )
        self.data = data
        for plot, routes, shown in self._rendered():
            self._apply(plot, routes, shown, data)

    def _rendered(self) -> Iterator[tuple[Any, list[_Route], PlotData]]:
        live = {}
        for plot, _pane in list(self.pane._plots.values()):
            key = id(plot)
            entry = self._plots.get(key)
            if entry is None or entry[0] is not plot:
                entry = (plot, self._routes(plot), self._element_data)
            live[key] = entry
        self._plots = live
        yield from list(live.values())

    def _routes(self, plot: Any) -> list[_Route]:
        drawn = self._element_data
        keys = list(self.element.keys())
        if len(keys) != len(drawn.layers):
            raise ValueError(
                f"{drawn.kind}: the element has {len(keys)} layers, the data {len(drawn.layers)}"
            )
        routes = []
        for key, layer in zip(keys, drawn.layers, strict=True):
            sub = plot.subplots[key]
            cds, glyph = sub.handles["cds"], sub.handles["glyph"]
            columns = list(drawn.layers[layer])
            sources = _column_sources(layer, sub.current_frame, cds, glyph, columns)
            routes.append(_Route(layer, cds, sources, _mappers(glyph, sub)))
        return routes

    def _apply(self, plot: Any, routes: list[_Route], shown: PlotData, data: PlotData) -> None:
        for route in routes:
            if data.layers[route.layer] is not shown.layers[route.layer]:
                route.cds.data = route.columns(data)
            if data.clim is not None and data.clim != shown.clim:
                for mapper in route.mappers:
                    mapper.update(low=data.clim[0], high=data.clim[1])
        fig = plot.state
        if fig.title is not None and fig.title.text != data.title:
            fig.title.text = data.title
        for rng, lim in ((fig.x_range, data.xlim), (fig.y_range, data.ylim)):
            start, end = float(lim[0]), float(lim[1])
            if (rng.start, rng.end) != (start, end):
                rng.update(start=start, end=end, reset_start=start, reset_end=end)
        for axes, ticks, old in (
            (fig.xaxis, data.xticks, shown.xticks),
            (fig.yaxis, data.yticks, shown.yticks),
        ):
            if ticks is None or ticks == old:
                continue
            for axis in axes:
                axis.ticker.ticks = [float(p) for p, _ in ticks]
                axis.major_label_overrides = {float(p): str(s) for p, s in ticks}
        self._plots[id(plot)] = (plot, routes, data)

    def bokeh_figures(self) -> list[Any]:
        """The live Bokeh figures (one per rendered document), for tests and benchmarks."""
        return [plot.state for plot, _ in self.pane._plots.values()]

    def glyph_renderers(self) -> list[Any]:
        return [
            r for f in self.bokeh_figures() for r in f.renderers if isinstance(r, GlyphRenderer)
        ]

    def layer_sources(self, layer: str) -> list[Any]:
        """The data source of ``layer`` in every rendering (for tests)."""
        out = []
        for _plot, routes, _shown in self._rendered():
            out += [r.cds for r in routes if r.layer == layer]
        return out
