"""The views (a)-(f): each shows PlotData made by muscle_core.figures, nothing else.

Every view is a :class:`~.live.StreamedFigure`: drawn once by HoloViews, then updated by
replacing the columns of its data sources. A run arrives once per request; the player
then moves through the run's stored frames, and a frame changes only the chain's bars,
its title and the trajectory marker.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import holoviews as hv
import panel as pn
import param

from muscle_core import figures
from muscle_core.chain import SimulationResult
from muscle_core.figures import PlotData

from .live import StreamedFigure

__all__ = ["ChainView", "FigureView", "MapView", "TrajectoryView", "explain"]

_PLOT: dict[str, Any] = {"sizing_mode": "stretch_width", "min_height": 380}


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

    def __init__(self, initial: PlotData, text: str, **params: Any) -> None:
        super().__init__(**params)
        self.figure = StreamedFigure(initial, **_PLOT)
        self.text = explain(text)

    def update(self, data: PlotData | None) -> None:
        """Show ``data`` (None: keep what is on screen)."""
        if data is not None:
            self.figure.show(data)

    @property
    def current(self) -> PlotData:
        return self.figure.data

    def __panel__(self) -> pn.viewable.Viewable:
        return pn.Column(self.figure.pane, self.text, sizing_mode="stretch_width")


class TrajectoryView(FigureView):
    """(d) Fig. 3 style trajectories; ``mark(t)`` moves the current-frame marker."""

    def __init__(self, data: PlotData, text: str, time: float | None = None, **params: Any) -> None:
        super().__init__(figures.with_time(data, time), text, **params)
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
    """(f) The stability map; a click on it calls ``on_pick(lambda_m, chi_bm)``."""

    def __init__(
        self,
        initial: PlotData,
        text: str,
        on_pick: Callable[[float, float], None],
        key: Any = None,
        current: tuple[float, float] | None = None,
        **params: Any,
    ) -> None:
        pn.viewable.Viewer.__init__(self, **params)
        self.tap = hv.streams.Tap(x=None, y=None)
        self.base = initial
        self.key = key
        # drawn with its marker (``current`` = lambda_M, chi_BM): marking it afterwards
        # would make the first rendering build the HoloViews element a second time
        shown = initial if current is None else figures.with_current(initial, *current)
        self.figure = StreamedFigure(shown, streams=[self.tap], **{**_PLOT, "min_height": 420})
        self.text = explain(text)
        self._on_pick = on_pick
        self.tap.add_subscriber(self._tapped)

    def _tapped(self, x: float | None = None, y: float | None = None, **_: Any) -> None:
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
        self.figure.show(data)

    def mark(self, lambda_m: float, chi_bm: float) -> None:
        self.figure.show(figures.with_current(self.base, lambda_m, chi_bm))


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
        self._clim = figures.stretch_range(result)
        self.figure = StreamedFigure(self._frame(0), **{**_PLOT, "min_height": 260})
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

    def _frame(self, frame: int) -> PlotData:
        return figures.chain_frame(self.result, frame, clim=self._clim)

    def _retime(self, *_: Any) -> None:
        """Interval and step so that playback runs at ``speed`` times muscle time."""
        t = self.result.t
        dt = float(t[-1] - t[0]) / max(t.size - 1, 1)
        interval = 1e3 * dt / float(self.speed.value) if dt > 0 else 100.0
        step = max(1, math.ceil(_MIN_INTERVAL_MS / interval)) if interval > 0 else 1
        self.player.param.update(interval=max(round(interval * step), 1), step=step)

    def _on_player(self, event: Any) -> None:
        # (a change from the browser arrives inside Panel's hold of the document)
        self.frame = int(event.new)
        self.show_frame(self.frame)

    def set_run(self, result: SimulationResult) -> None:
        """A new run: its frame at the player's position (kept if the run is as long)."""
        self.result = result
        self._clim = figures.stretch_range(result)
        n = result.t.size
        frame = min(self.player.value, n - 1)
        self.figure.show(self._frame(frame))
        if self.player.value != frame:
            self.player.value = frame
        self.player.end = n - 1
        self.frame = frame
        self._retime()
        self._show_readout()

    def show_frame(self, frame: int) -> None:
        """Stream one frame's bars, masses and title."""
        frame = max(0, min(int(frame), self.result.t.size - 1))
        self.figure.show(self._frame(frame))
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
