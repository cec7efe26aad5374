"""A live figure: a Bokeh plot of muscle_core.figures, updated in place.

The plot is drawn once by :func:`muscle_core.figures.bokeh.draw` from the first
:class:`~muscle_core.figures.PlotData`; :meth:`LiveFigure.show` hands a later PlotData of
the same kind to :meth:`~muscle_core.figures.bokeh.BokehFigure.update`, which sends only
the columns that changed (``ColumnDataSource.data.update``) and the title, ranges, ticks
and colour range if they changed. Those are Bokeh's public model APIs. A column equal
to the one on screen counts as unchanged (:func:`reuse_shown`): a request's PlotData is
made afresh, and most of its small columns are the same as the last request's.

Why plain Bokeh and not HoloViews: a HoloViews pane of the same five figures cost 4x the
server CPU per page open and needed private handles to update in place
(benchmarks/classroom.py, README).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from bokeh.core.property.validation import validate
from bokeh.models import Column, Div, GlyphRenderer

from muscle_core.figures import PlotData
from muscle_core.figures.bokeh import BokehFigure
from muscle_core.figures.spec import Text, spec_of

__all__ = ["LiveFigure", "heading"]


def heading(text: str) -> Div:
    """A view's heading (a Bokeh Div: part of the view's own layout, no Panel card; styled
    inline, since a page's stylesheet does not reach inside Bokeh's components)."""
    return Div(
        text=text,
        css_classes=["view-title"],
        sizing_mode="stretch_width",
        styles={"font-size": "1.3em", "font-weight": "600"},
    )


#: columns longer than this are taken as changed without comparing them (a new run's
#: trajectories: comparing would only add to sending them)
COMPARE_UP_TO = 4096


def _same(new: Any, shown: Any) -> bool:
    """Whether column ``new`` holds what column ``shown`` holds (then it is not sent)."""
    if new is shown:
        return True
    if isinstance(new, np.ndarray) and isinstance(shown, np.ndarray):
        if new.shape != shown.shape or new.dtype != shown.dtype or new.size > COMPARE_UP_TO:
            return False
        # bit for bit (a NaN equals itself; 0.0 and -0.0 differ, and are sent): a
        # byte comparison is some 50 times faster than np.array_equal at this size
        return new.dtype.kind in "fiub" and new.tobytes() == shown.tobytes()
    if isinstance(new, list) and isinstance(shown, list) and len(new) == len(shown):
        return all(
            type(a) is str and type(b) is str and a == b for a, b in zip(new, shown, strict=True)
        )
    return False


def reuse_shown(data: PlotData, shown: PlotData) -> PlotData:
    """``data`` with every column equal to the one on screen replaced by that one.

    The figure sends only the columns that are not the ones it shows (by identity:
    ``BokehFigure.update``); a figure's new PlotData is made afresh for each request
    (the force-length notes, the spectrum's mode numbers, a marker's fixed end), and
    this keeps what did not change off the wire."""
    layers = {}
    for name, cols in data.layers.items():
        old = shown.layers.get(name)
        if old is None or cols is old:
            layers[name] = cols
            continue
        layers[name] = {k: old[k] if k in old and _same(v, old[k]) else v for k, v in cols.items()}
    return dataclasses.replace(data, layers=layers)


def wrap_title(title: str, chars: int) -> str:
    """``title`` with each line longer than ``chars`` broken after commas."""
    out = []
    for line in title.split("\n"):
        parts = line.split(", ")
        current = parts[0]
        for part in parts[1:]:
            if len(current) + 2 + len(part) > chars:
                out.append(current + ",")
                current = part
            else:
                current += ", " + part
        out.append(current)
    return "\n".join(out)


#: the right border of a plot with a colour bar (px). BokehJS sizes the border to the bar's
#: tick labels, which change with the colour range (the chain's frame measured 826 and 835
#: px wide): each change lays the page out again and paints every plot twice. A border
#: wider than the widest seen (125 px at 1920 px) keeps the frame.
COLORBAR_BORDER = 140

#: rows of a layer drawn as text (the force-length notes: the dips' and lambda_M's), at
#: least. In the served page, BokehJS 3.9's Text glyph failed when the notes' row count
#: changed ("RangeError: Offset is outside the bounds of the DataView" in
#: TextView.after_visuals, at chi_BM 0 -> 0.001 -> 0.0002: notes 3 -> 2 -> 3); a layer
#: padded with empty rows to a fixed length does not (docs/upstream-bokeh-text-rows.md).
TEXT_ROWS = 4


def _pad(cols: dict[str, Any], rows: int) -> dict[str, Any]:
    """``cols`` with empty rows (NaN positions, empty texts) up to ``rows``."""
    n = len(next(iter(cols.values())))
    if n >= rows:
        return cols
    out: dict[str, Any] = {}
    for k, v in cols.items():
        if isinstance(v, np.ndarray):
            out[k] = np.concatenate([v, np.full(rows - n, np.nan)])
        else:  # empty texts; a valid colour or alignment (the first row's) for the rest
            fill = v[0] if v and k != "text" else {"align": "left", "color": "#000000"}.get(k, "")
            out[k] = list(v) + [fill] * (rows - n)
    return out


class LiveFigure:
    """One live figure of one session. ``data`` is what is on screen.

    A ``header`` is the view's heading (a Div, constant); the figure's title, which
    changes with the settings, is the plot's own (drawn on its canvas). A Div whose text
    changes makes BokehJS lay out the whole page again (``MarkupView`` re-renders and
    ``LayoutDOMView.invalidate_layout`` recomputes from the root): with the titles in the
    headings, lambda_M typed took 194 against 123 ms and chi_BM 221 against 170 ms end to
    end (benchmarks/browser.py, medians of 5 and 3 in one run). For the same reason a
    plot's frame keeps its size: a title never loses lines (it is padded to the most it
    has had, at least ``title_lines``) and a colour bar's border is fixed
    (:data:`COLORBAR_BORDER`).
    """

    def __init__(
        self,
        data: PlotData,
        header: str | None = None,
        *,
        title_chars: int | None = None,
        title_lines: int = 1,
        colorbar_border: int = COLORBAR_BORDER,
    ) -> None:
        self.header = header
        #: a plot's title does not wrap: in a narrow column its lines are broken after a
        #: comma to at most this many characters (None: as muscle_core wrote them)
        self.title_chars = title_chars
        self._title_lines = title_lines
        self._text_rows = {g.source: TEXT_ROWS for g in spec_of(data).glyphs if isinstance(g, Text)}
        self._data = data
        self.drawn = BokehFigure(self._titled(data))
        if self.drawn.mapper is not None:
            self.drawn.figure.min_border_right = colorbar_border
        self.heading = heading(header) if header is not None else None

    def _titled(self, data: PlotData) -> PlotData:
        """``data`` as drawn: its title broken and padded, its text layers padded."""
        title = data.title
        if self.title_chars is not None:
            title = wrap_title(title, self.title_chars)
        lines = title.count("\n") + 1
        self._title_lines = max(self._title_lines, lines)
        # a title shorter than before keeps its lines (empty ones): the frame keeps its height
        title += "\n " * (self._title_lines - lines)
        layers = data.layers
        if self._text_rows:
            layers = dict(layers)
            for name, rows in self._text_rows.items():
                cols = layers.get(name)
                if cols:
                    rows = self._text_rows[name] = max(rows, len(next(iter(cols.values()))))
                    layers[name] = _pad(cols, rows)
        if title == data.title and layers is data.layers:
            return data
        return dataclasses.replace(data, title=title, layers=layers)

    @property
    def data(self) -> PlotData:
        """What is on screen, as muscle_core made it (the drawing's padding left out:
        downloads and views read this)."""
        return self._data

    @property
    def figure(self) -> Any:
        """The Bokeh plot."""
        return self.drawn.figure

    def block(self, *below: Any, **params: Any) -> Column:
        """The plot with its heading above and ``below`` (Bokeh models) under it."""
        parts = ([self.heading] if self.heading is not None else []) + [self.figure, *below]
        return Column(*parts, **{"sizing_mode": "stretch_width", **params})

    def show(self, data: PlotData) -> None:
        """Put ``data`` (same kind and layers) on screen; unchanged columns are not sent."""
        self._data = data
        shown = self.drawn.data
        # muscle_core's columns, ranges and ticks are of the types the models declare:
        # Bokeh's check of each value set (a third of an update's Python time) is skipped
        # (bokeh.core.property.validation, the documented switch for update callbacks; in
        # Bokeh 3.9 it is process-wide, and this is the event loop's thread)
        with validate(False):
            self.drawn.update(reuse_shown(self._titled(data), shown))

    # ---- for tests and benchmarks ---------------------------------------------------
    def bokeh_figures(self) -> list[Any]:
        return [self.drawn.figure]

    def glyph_renderers(self) -> list[Any]:
        return [r for r in self.drawn.figure.renderers if isinstance(r, GlyphRenderer)]

    def layer_sources(self, layer: str) -> list[Any]:
        """The data source of data layer ``layer``."""
        return [self.drawn.sources[layer]] if layer in self.drawn.sources else []
