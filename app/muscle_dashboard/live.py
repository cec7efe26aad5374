"""Figures that update in place: a HoloViews DynamicMap fed through a Pipe.

Replacing a pane's HoloViews object rebuilds the whole Bokeh figure (0.3-1 s per figure
here); sending the new object through a ``Pipe`` into a ``DynamicMap`` only updates the
figure's data sources, title and ranges. Three HoloViews 1.23 behaviours make a naive
DynamicMap show something other than a fresh render of the same object, and
:func:`install` corrects them for this process:

* ranges: without ``framewise`` every frame keeps the first frame's axis ranges, so
  ``xlim``/``ylim`` of later objects are ignored. Element types get ``framewise=True``.
* layers that vanish: an annotation (VSpan, VLine, ...) present in an earlier frame but
  not in the current one stays visible with its old position (glyph layers are hidden,
  annotations are not). An overlay hook hides them.
* hover columns: after the first frame the data sources of overlaid elements lose the
  extra columns (e.g. the spectrum's Re/Im/mode) their hover tooltips read. The hook
  puts them back from the current element.

It also removes a cost: after every update HoloViews reads ``renderer.data_source`` on
every renderer of the figure; on annotations that raises an AttributeError whose
message Bokeh builds with difflib over all property names (about 2 ms each, for every
layer, every update: a third of the update time of the force-length figure). The
replacement visits only glyph renderers, which is all the original could act on.

``tests/app/test_live.py`` checks that a figure updated in place matches a fresh render.
"""

from __future__ import annotations

from typing import Any

import holoviews as hv
import panel as pn
from bokeh.core.properties import value
from bokeh.models.annotations import Legend
from bokeh.models.renderers import GlyphRenderer

__all__ = ["LiveFigure", "install", "subplots"]

_ELEMENTS = (
    "Curve",
    "Points",
    "Scatter",
    "Path",
    "Rectangles",
    "VLine",
    "HLine",
    "VSpan",
    "HSpan",
    "Text",
    "Area",
    "Segments",
)
_installed = False
_POINTLIKE = (hv.Points, hv.Scatter, hv.Curve)


def _glyph_dtype_fix(plot: Any, element: Any) -> None:
    """HoloViews' dtype_fix_hook (unicode arrays to lists), on glyph renderers only."""
    try:
        renderers = plot.handles["plot"].renderers
    except (KeyError, AttributeError):
        return
    for renderer in renderers:
        if not isinstance(renderer, GlyphRenderer):
            continue
        data = getattr(renderer.data_source, "data", None) or {}
        for key, column in list(data.items()):
            if getattr(column, "dtype", None) is not None and column.dtype.kind == "U":
                data[key] = column.tolist()


def _sync_overlay(plot: Any, element: Any) -> None:
    """Overlay hook: hide annotations the frame no longer has; restore hover columns."""
    if not isinstance(element, hv.Overlay):
        return
    current = {id(el) for el in element.values()}
    for sub in plot.subplots.values():
        if sub is None:
            continue
        shown = id(sub.current_frame) in current
        glyph = sub.handles.get("glyph")
        if "glyph_renderer" not in sub.handles and hasattr(glyph, "visible"):
            if glyph.visible != shown:
                glyph.visible = shown
            continue
        cds = sub.handles.get("cds")
        frame = sub.current_frame
        # only point-like glyphs carry hover columns; paths have ragged xs/ys columns
        if not shown or cds is None or not isinstance(frame, _POINTLIKE) or not cds.data:
            continue
        rows = len(next(iter(cds.data.values())))
        missing = {}
        for dim in frame.dimensions():
            name = hv.core.util.dimension_sanitizer(dim.name)
            if name not in cds.data:
                values = frame.dimension_values(dim)
                if len(values) == rows:
                    missing[name] = values
        if missing:
            cds.data.update(missing)


def install() -> None:
    """Load the Bokeh backend and apply the corrections above (idempotent)."""
    global _installed
    if _installed:
        return
    hv.extension("bokeh", logo=False)
    import holoviews.plotting.bokeh.element as bokeh_element

    bokeh_element.dtype_fix_hook = _glyph_dtype_fix
    opts = [getattr(hv.opts, name)(framewise=True) for name in _ELEMENTS]
    # fontscale: axis labels, ticks, titles and legends readable on a projector
    hv.opts.defaults(
        hv.opts.Overlay(hooks=[_sync_overlay], fontscale=1.15, fontsize={"title": 11}),
        *opts,
        backend="bokeh",
    )
    _installed = True


def _identity(data: Any) -> Any:
    return data


class LiveFigure:
    """One figure of the dashboard: ``show(obj)`` puts a new HoloViews object on screen.

    The first object fixes the kind of figure; later ones must be of the same kind
    (an Overlay stays an Overlay). ``current`` is the object on screen.

    Layers are matched to the figure's existing glyphs by position: the k-th labelled
    Curve of the new overlay updates the k-th labelled Curve already drawn. HoloViews
    matches by (type, group, label) instead, and the figures' labels carry numbers
    (e.g. the spectrum's "max Re = 1.4 1/s"), so every update would add new glyphs and
    hide the old ones, without bound. Each layer is therefore relabelled to the label
    its slot was created with, and the legend is given the true labels afterwards.
    """

    def __init__(self, initial: Any, **pane_params: Any) -> None:
        install()
        self.current = initial
        self._slots: dict[tuple[str, bool, int], tuple[str, str]] = {}
        self._true_labels: dict[int, str] = {}
        self.pipe = hv.streams.Pipe(data=self._stabilise(initial))
        self.dmap = hv.DynamicMap(_identity, streams=[self.pipe])
        self.pane = pn.pane.HoloViews(self.dmap, **pane_params)

    def show(self, obj: Any) -> None:
        if obj is self.current:
            return
        self.current = obj
        self.pipe.send(self._stabilise(obj))
        self._fix_legends()

    def _stabilise(self, obj: Any) -> Any:
        """``obj`` with every layer relabelled to its slot's first label."""
        if not isinstance(obj, hv.Overlay):
            return obj
        seen: dict[tuple[str, bool], int] = {}
        layers, true_labels = [], {}
        for el in obj.values():
            kind = (type(el).__name__, bool(el.label))
            k = seen.get(kind, 0)
            seen[kind] = k + 1
            slot = (*kind, k)
            group, label = self._slots.setdefault(slot, (el.group, el.label))
            if (el.group, el.label) != (group, label):
                true = el.label
                el = el.relabel(label=label, group=group)
                true_labels[id(el)] = true
            layers.append(el)
        self._true_labels = true_labels
        return obj.clone(layers) if true_labels else obj

    def _fix_legends(self) -> None:
        if not self._true_labels:
            return
        for plot, _ in self.pane._plots.values():
            legends = plot.state.select(type=Legend)
            for sub in getattr(plot, "subplots", {}).values():
                true = self._true_labels.get(id(getattr(sub, "current_frame", None)))
                renderer = getattr(sub, "handles", {}).get("glyph_renderer")
                if true is None or renderer is None:
                    continue
                for legend in legends:
                    for item in legend.items:
                        if renderer in item.renderers:
                            item.label = value(true)

    def bokeh_figures(self) -> list[Any]:
        """The live Bokeh figures (one per rendered document), for tests and benchmarks."""
        return [plot.state for plot, _ in self.pane._plots.values()]


def subplots(figure: LiveFigure, kind: type) -> list[Any]:
    """The HoloViews subplots (one per rendered document) now showing a ``kind`` element."""
    found = []
    for plot, _ in figure.pane._plots.values():
        for sub in getattr(plot, "subplots", {}).values():
            if sub is not None and isinstance(sub.current_frame, kind):
                found.append(sub)
    return found
