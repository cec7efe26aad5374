"""The views (a)-(f), each a separate object that shows PlotData made by muscle_core.figures.

A view owns its live figure (:class:`~.live.LiveFigure`) and widgets and knows how to
show a new request's outcome; ``view.models()`` is its own block of Bokeh models
(heading, plot, explanation, widgets), and where the blocks go is :mod:`.layout`'s
business. A run arrives once per request; the player then moves through the run's
stored frames, and a frame changes only the chain's bars, its title, the readout and the
trajectory marker.
"""

from __future__ import annotations

import html
import math
from collections.abc import Callable
from typing import Any

from bokeh.events import Tap
from bokeh.models import Button, Column, CustomJSHover, Div, HoverTool, Row
from panel.models import HTML as PanelHTML

from muscle_core import figures
from muscle_core.figures import PlotData
from muscle_core.results import SimulationResult

from .live import COLORBAR_BORDER, LiveFigure
from .player import FramePlayer

__all__ = [
    "BusyIndicator",
    "ChainView",
    "FigureView",
    "MapView",
    "Messages",
    "StatusView",
    "TrajectoryView",
    "explain",
]


def explain(text: str) -> Div:
    """A paragraph of explanation under a view (HTML, :mod:`.text`)."""
    return Div(
        text=text,
        css_classes=["explain"],
        sizing_mode="stretch_width",
        styles={"font-size": "1.05em", "line-height": "1.45"},
    )


class FigureView:
    """A live figure with its heading and explanation: (a) force-length, (b) spectrum."""

    def __init__(
        self,
        initial: PlotData,
        text: str,
        header: str | None = None,
        *,
        title_chars: int | None = None,
        title_lines: int = 1,
        colorbar_border: int = COLORBAR_BORDER,
        **params: Any,
    ):
        self.figure = LiveFigure(
            initial,
            header,
            title_chars=title_chars,
            title_lines=title_lines,
            colorbar_border=colorbar_border,
        )
        self.text = text
        self._params = params

    def update(self, data: PlotData | None) -> None:
        """Show ``data`` (None: keep what is on screen)."""
        if data is not None:
            self.figure.show(data)

    @property
    def current(self) -> PlotData:
        return self.figure.data

    def models(self) -> Column:
        return self.figure.block(explain(self.text), **self._params)


class TrajectoryView(FigureView):
    """(f) Fig. 3 style trajectories; ``mark(t)`` moves the current-frame marker."""

    def __init__(
        self, data: PlotData, text: str, time: float | None = None, header: str | None = None
    ) -> None:
        super().__init__(figures.with_time(data, time), text, header)
        self.base = data

    def update(self, data: PlotData | None, time: float | None = None) -> None:
        """A new run's trajectories (without marker), marked at ``time``."""
        if data is not None:
            self.base = data
            self.figure.show(figures.with_time(data, time))

    def mark(self, time: float) -> None:
        if self.figure.data.layers["marker"]["t"][:1].tolist() != [time]:
            self.figure.show(figures.with_time(self.base, time))


class MapView(FigureView):
    """(e) The stability map; a click on it calls ``on_pick(lambda_m, chi_bm)``."""

    def __init__(
        self,
        initial: PlotData,
        text: str,
        on_pick: Callable[[float, float], None],
        key: Any = None,
        current: tuple[float, float] | None = None,
        header: str | None = None,
    ) -> None:
        self.base = initial
        self.key = key
        shown = initial if current is None else figures.with_current(initial, *current)
        super().__init__(shown, text, header)
        self._on_pick = on_pick
        # Bokeh's own event: runs on the session's event loop, under its document lock
        self.figure.figure.on_event(Tap, self._tapped)
        self.hover = self._hover_tool()
        self._hover_rows(initial)

    def _hover_tool(self) -> HoverTool:
        """A tooltip over the image: lambda_M, chi_BM, the growth rate (the image holds its
        asinh scale; figures.inverse_asinh_scale in the browser), and, for a kinked F_V,
        the one-sided bounds (columns ``lower``, ``upper`` of the growth layer)."""
        drawn = self.figure.drawn
        image = [r for g, r in zip(drawn.spec.glyphs, drawn.renderers, strict=True)
                 if getattr(g, "source", None) == "growth"]  # fmt: skip
        rate = CustomJSHover(
            code="const s = 2 * scale * Math.sinh(value * Math.LN10);"
            " return s.toPrecision(3) + ' 1/s'",
            args={"scale": figures.MAP_SCALE},
        )
        tool = HoverTool(renderers=image, formatters={"@image": rate, "@lower": "printf",
                         "@upper": "printf"})  # fmt: skip
        self.figure.figure.add_tools(tool)
        return tool

    def _hover_rows(self, data: PlotData) -> None:
        rows = [("λ_M", "$x{0.000}"), ("χ_BM", "$y{0.00000}"), ("growth rate", "@image{custom}")]
        if "lower" in data.layers["growth"]:
            rows.append(("one-sided bounds", "@lower{%.3g} to @upper{%.3g} 1/s"))
        if rows != self.hover.tooltips:
            self.hover.tooltips = rows

    def _tapped(self, event: Tap) -> None:
        self.click(event.x, event.y)

    def click(self, x: float | None, y: float | None) -> None:
        """A click at (x, y) in data units (None: outside the plot; nothing happens)."""
        if x is None or y is None or not (math.isfinite(x) and math.isfinite(y)):
            return
        self._on_pick(float(x), float(y))

    def set_map(self, data: PlotData, key: Any) -> None:
        """A new map (other muscle settings or N); keeps the current marker."""
        self.base, self.key = data, key
        current = self.figure.data.layers["current"]
        lam, chi = current["lambda_m"], current["chi_bm"]
        if len(lam):
            data = figures.with_current(data, float(lam[0]), float(chi[0]))
        self._hover_rows(data)
        self.figure.show(data)

    def mark(self, lambda_m: float, chi_bm: float) -> None:
        self.figure.show(figures.with_current(self.base, lambda_m, chi_bm))


class StatusView:
    """(d) The verdict (HTML made by :mod:`.status`) between its heading and its
    explanation, all in one HTML model.

    Panel's ``HTML`` model, not Bokeh's ``Div``: the status changes with every answer,
    and BokehJS re-renders a Div whose text changes and then lays out the whole page
    again (``MarkupView`` -> ``LayoutDOMView.rerender`` -> ``compute_layout`` from the
    root), where Panel's model sets its content's ``innerHTML`` and nothing else
    (panel.js ``HTMLView.set_html``). The text goes HTML-escaped, as Panel's HTML pane
    sends it (the view decodes it)."""

    def __init__(self, html_text: str, header: str = "", text: str = "", width: int = 480):
        self.header = (
            f'<div class="view-title" style="font-size:1.3em;font-weight:600">{header}</div>'
            if header
            else ""
        )
        self.footer = (
            f'<div class="explain" style="line-height:1.45;margin-top:0.8em">{text}</div>'
            if text
            else ""
        )
        self._html = html_text
        self.div = PanelHTML(
            text=html.escape(self._compose()),
            css_classes=["status-panel"],
            width=width,
            styles={"font-size": "1.05em"},
            # Panel gives the content the model's width; the column is narrower on a
            # laptop (--side-width: 369 px at 1366): the content follows the column, so
            # the table wraps instead of running past the window's edge
            stylesheets=[":host > div { width: 100% !important; }"],
            run_scripts=False,
        )

    def _compose(self) -> str:
        return self.header + self._html + self.footer

    @property
    def object(self) -> str:
        """The status HTML shown (without heading and explanation)."""
        return self._html

    def show(self, html_text: str) -> None:
        self._html = html_text
        self.div.text = html.escape(self._compose())

    def models(self) -> PanelHTML:
        return self.div


class BusyIndicator:
    """A session's "Computing…" line, shown while an answer is slow.

    Panel's ``HTML`` model, its text set or emptied, not a Div's ``visible``: BokehJS lays
    out the whole page again and repaints every plot when a Div is shown or hidden
    (``LayoutDOMView`` -> ``invalidate_layout`` from the root): 101 ms of the page's
    script a toggle in ``benchmarks/browser_answer.py --control segments``, more than
    the rest of the answer; Panel's model sets its content's ``innerHTML`` only (see
    :class:`StatusView`; docs/upstream-bokehjs-visible-relayout.md)."""

    def __init__(self, text: str = "⏳ Computing…", css_class: str = "busy"):
        self._text = html.escape(f'<span class="{css_class}">{html.escape(text)}</span>')
        self.div = PanelHTML(
            text="",
            # "loader": the class by which benchmarks/load/harness.py knows an indicator
            css_classes=["busy-indicator", "loader", css_class],
            styles={"font-size": "1.2em", "color": "#b26a00", "font-weight": "600"},
            # no vertical margin: empty, it takes no room above the stage (a Widget's 5 px
            # above and below moved the stage down 10 px)
            margin=(0, 5, 0, 5),
            run_scripts=False,
        )

    @property
    def visible(self) -> bool:
        return bool(self.div.text)

    @visible.setter
    def visible(self, on: bool) -> None:
        text = self._text if on else ""
        if self.div.text != text:  # Bokeh sends a change even when the value is the same
            self.div.text = text

    def models(self) -> PanelHTML:
        return self.div


#: A message's heading. A refusal of a typed value stays until dismissed; the others
#: are about a run (RUN_HEADINGS) and go when a newer run is shown.
NOT_APPLIED = "Not applied:"
RUN_FAILED = "Run failed:"
RUN_STOPPED = "Run stopped:"
NOT_COMPUTED = "Could not compute:"
RUN_HEADINGS = (RUN_FAILED, RUN_STOPPED, NOT_COMPUTED)


class Messages:
    """Refusals and failures, above the views, until dismissed."""

    def __init__(self) -> None:
        self.div = Div(
            text="",
            css_classes=["messages"],
            sizing_mode="stretch_width",
            styles={
                "font-size": "1.1em",
                "background": "#fff3cd",
                "border": "1px solid #ffe69c",
                "border-radius": "6px",
                "padding": "0.5em 0.8em",
            },
        )
        self.dismiss = Button(label="Dismiss", button_type="light", width=110)
        self.dismiss.on_event("button_click", self.clear)
        self.row = Row(self.div, self.dismiss, visible=False, sizing_mode="stretch_width")
        self.heading = ""

    @property
    def visible(self) -> bool:
        return bool(self.row.visible)

    @property
    def object(self) -> str:
        return self.div.text

    def show(self, lines: list[str], heading: str = NOT_APPLIED) -> None:
        if not lines:
            return
        body = "<br>".join(html.escape(line) for line in lines)
        self.div.text = f"<b>{heading}</b> {body}"
        self.heading = heading
        self.row.visible = True

    def clear(self, *_: Any) -> None:
        self.row.visible = False
        self.div.text = ""
        self.heading = ""

    def clear_about_runs(self) -> None:
        """Clear a message about an earlier run (RUN_HEADINGS), as a newer one is shown;
        a refusal of a typed value stays until dismissed."""
        if self.visible and self.heading in RUN_HEADINGS:
            self.clear()

    def models(self) -> Row:
        return self.row


class ChainView:
    """(c) The chain itself, with a player over the run's frames (:mod:`.player`)."""

    def __init__(
        self,
        result: SimulationResult,
        header: str | None = None,
        text: str = "",
        split_at: float | None = None,
    ):
        self.result = result
        self.text = text
        self._clim = figures.stretch_range(result)
        self._numbers = figures.segment_numbers(result.stretch.shape[1])
        self.frame = 0
        self.on_frame: list[Callable[[float], None]] = []
        self.figure = LiveFigure(self._frame(0), header)
        self.readout = Div(text="", css_classes=["time-readout"], styles={"font-size": "1.1em"})
        self.player = FramePlayer(result.t.size, self.show_frame, self.readout)
        self.split_at = split_at
        self.player.speed.on_change("value", lambda _a, _o, _n: self._retime())
        self._retime()
        self._show_readout()

    def _retime(self) -> None:
        self.player.retime(self.result.t, self.split_at)

    def _frame(self, frame: int) -> PlotData:
        return figures.chain_frame(self.result, frame, clim=self._clim, segments=self._numbers)

    def set_run(self, result: SimulationResult, split_at: float | None = None) -> None:
        """A new run: its frame at the player's position (kept if the run is as long);
        ``split_at``: when it splits (s), for the slow-motion button."""
        self.result = result
        self.split_at = split_at
        self._clim = figures.stretch_range(result)
        n_seg = result.stretch.shape[1]
        if self._numbers.size != n_seg:
            self._numbers = figures.segment_numbers(n_seg)
        n = result.t.size
        frame = min(self.player.value, n - 1)
        self._retime()
        if self.player.value != frame:
            self.player.value = frame  # shows that frame (the slider's callback)
        else:
            self.show_frame(frame)
        self.player.end = n - 1

    def show_frame(self, frame: int) -> None:
        """Stream one frame's bars, masses and title; tell the frame's listeners."""
        frame = max(0, min(int(frame), self.result.t.size - 1))
        self.frame = frame
        self.figure.show(self._frame(frame))
        self._show_readout(frame)
        for listener in self.on_frame:
            listener(self.time)

    def _show_readout(self, frame: int | None = None) -> None:
        frame = self.frame if frame is None else frame
        t = self.result.t
        frame = min(frame, t.size - 1)
        self.readout.text = (
            f'<span data-frame="{frame}">t = <b>{t[frame]:.2f} s</b> of {t[-1]:.3g} s'
            f" &nbsp;·&nbsp; frame {frame + 1} of {t.size}</span>"
        )

    @property
    def time(self) -> float:
        return float(self.result.t[min(self.frame, self.result.t.size - 1)])

    def models(self) -> Column:
        return self.figure.block(self.player.models(), *([explain(self.text)] if self.text else []))
