"""The views (a)-(e): each shows objects made by muscle_core.figures, nothing else.

A run arrives once per request and is drawn through :class:`~.live.LiveFigure` (data
sources updated in place). The player then moves through the run's stored frames; a
frame only changes the chain's bars and the trajectory marker, so those two are
patched directly in the live Bokeh models (a few columns and one number per frame)
instead of going through a HoloViews update (4x the server time per frame).
"""

from __future__ import annotations

import math
from typing import Any

import holoviews as hv
import panel as pn
import param

from muscle_core import figures
from muscle_core.chain import SimulationResult

from .live import LiveFigure, subplots

__all__ = ["ChainView", "FigureView", "TrajectoryView", "explain"]

_PLOT = {"sizing_mode": "stretch_width", "min_height": 380}


def explain(text: str, **params: Any) -> pn.pane.LaTeX:
    """A KaTeX paragraph beside a view."""
    return pn.pane.LaTeX(
        text,
        renderer="katex",
        sizing_mode="stretch_width",
        styles={"font-size": "1.05em", "line-height": "1.45"},
        **params,
    )


class FigureView(pn.viewable.Viewer):
    """A live figure with its explanation."""

    def __init__(self, initial: Any, text: str, **params: Any) -> None:
        super().__init__(**params)
        self.figure = LiveFigure(initial, **_PLOT)
        self.text = explain(text)

    def update(self, obj: Any) -> None:
        """Show ``obj`` (None: keep what is on screen)."""
        if obj is not None:
            self.figure.show(obj)

    @property
    def current(self) -> Any:
        return self.figure.current

    def __panel__(self) -> pn.viewable.Viewable:
        return pn.Column(self.figure.pane, self.text, sizing_mode="stretch_width")


class TrajectoryView(FigureView):
    """(d) Fig. 3 style trajectories; ``mark(t)`` moves the current-frame marker."""

    def mark(self, time: float) -> None:
        for sub in subplots(self.figure, hv.VLine):
            span = sub.handles.get("glyph")
            if span is not None and span.location != time:
                span.location = time


#: playback speed (multiple of muscle time) -> label
_X = "\u00d7"  # the multiplication sign
SPEEDS = {f"¼{_X}": 0.25, f"½{_X}": 0.5, f"1{_X} (real time)": 1.0, f"2{_X}": 2.0, f"4{_X}": 4.0}
_MIN_INTERVAL_MS = 70  # slower ticks than this would flood the websocket at N = 1000


class ChainView(pn.viewable.Viewer):
    """(c) The chain itself, with a player over the run's frames."""

    frame = param.Integer(default=0, bounds=(0, None), doc="Frame shown.")

    def __init__(self, result: SimulationResult, **params: Any) -> None:
        super().__init__(**params)
        self.result = result
        self.figure = LiveFigure(self._element(0), **{**_PLOT, "min_height": 260})
        n = result.t.size
        self.player = pn.widgets.Player(
            label="Frame",
            start=0,
            end=n - 1,
            value=0,
            loop_policy="loop",
            show_loop_controls=True,
            show_value=False,
            sizing_mode="stretch_width",
            min_width=360,
            height=90,
            scale_buttons=1.2,
            visible_loop_options=["once", "loop", "reflect"],
        )
        self.speed = pn.widgets.Select(
            label="Speed",
            options=SPEEDS,
            value=1.0,
            width=170,
            description="Playback speed, as a multiple of muscle time.",
        )
        self.readout = pn.pane.HTML("", css_classes=["time-readout"], styles={"font-size": "1.3em"})
        self.player.param.watch(self._on_player, "value")
        self.speed.param.watch(self._retime, "value")
        self._retime()
        self._show_readout()

    def _element(self, frame: int) -> Any:
        data = figures.chain_data(self.result, frame)
        return figures.chain_element(data) * figures.chain_masses(data)

    def _retime(self, *_: Any) -> None:
        """Interval and step so that playback runs at ``speed`` times muscle time."""
        t = self.result.t
        dt = float(t[-1] - t[0]) / max(t.size - 1, 1)
        interval = 1e3 * dt / float(self.speed.value) if dt > 0 else 100.0
        step = max(1, math.ceil(_MIN_INTERVAL_MS / interval)) if interval > 0 else 1
        self.player.param.update(interval=max(round(interval * step), 1), step=step)

    def _on_player(self, event: Any) -> None:
        self.frame = int(event.new)
        self.show_frame(self.frame)

    def set_run(self, result: SimulationResult) -> None:
        """A new run: redraw through HoloViews, keep the player where it was."""
        self.result = result
        n = result.t.size
        frame = min(self.player.value, n - 1)
        self.figure.show(self._element(frame))
        if self.player.value != frame:
            self.player.value = frame
        self.player.end = n - 1
        self.frame = frame
        self._retime()
        self._show_readout()

    def show_frame(self, frame: int) -> None:
        """Patch the bars' data source for one frame (no HoloViews update)."""
        frame = max(0, min(int(frame), self.result.t.size - 1))
        data = figures.chain_data(self.result, frame)
        parts = {hv.Rectangles: figures.chain_element(data), hv.Points: figures.chain_masses(data)}
        for kind, element in parts.items():
            for sub in subplots(self.figure, kind):
                cds = sub.handles.get("cds")
                if cds is None:
                    continue
                # what HoloViews' own update computes for this glyph: its data, then
                # the style mappings (e.g. the colour column from the stretch)
                style = sub.style[sub.cyclic_index]
                new, _, style = sub.get_data(element, sub.current_ranges, style)
                sub._apply_transforms(element, new, sub.current_ranges, style)
                cds.data = dict(new)
        title = hv.Store.lookup_options("bokeh", parts[hv.Rectangles], "plot").kwargs.get("title")
        if title:
            for fig in self.figure.bokeh_figures():
                if fig.title is not None and fig.title.text != title:
                    fig.title.text = title
        self._show_readout(frame)

    def _show_readout(self, frame: int | None = None) -> None:
        frame = self.player.value if frame is None else frame
        t = self.result.t
        frame = min(frame, t.size - 1)
        self.readout.object = (
            f'<span data-frame="{frame}">t = <b>{t[frame]:.2f} s</b> of {t[-1]:.3g} s'
            f" &nbsp;·&nbsp; frame {frame + 1} of {t.size}</span>"
        )

    @property
    def time(self) -> float:
        return float(self.result.t[min(self.player.value, self.result.t.size - 1)])

    def __panel__(self) -> pn.viewable.Viewable:
        return pn.Column(
            self.figure.pane,
            pn.Row(self.player, pn.Column(self.speed, self.readout), sizing_mode="stretch_width"),
            sizing_mode="stretch_width",
        )
