"""A frame player made of Bokeh widgets: play/pause, a frame slider, loop mode, speed,
and the split in slow motion.

The browser runs the clock (a ``CustomJS`` timer, Bokeh's supported way to run code in
the page): every ``TICK_MS`` it works out which frame the wall clock has reached at the
chosen speed and moves the frame slider there; the server answers the slider's change
(``on_change``, on the session's event loop) with that frame. A new frame is asked for
only while fewer than two are on their way, so a slow link or a large chain
shows fewer frames a second, never a slower muscle: "1x (real time)" is real time.
The wall time per frame comes from the server (the slider's ``tags``), which sets it from
the speed. A Panel Player cost 5 ms more server CPU per page open, and its watchers ran
on Panel's thread pool.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from bokeh.models import (
    Button,
    Column,
    CustomJS,
    Div,
    InlineStyleSheet,
    RadioButtonGroup,
    Row,
    Select,
    Slider,
)

from .held import held

__all__ = ["LOOP_POLICIES", "SLOW_MOTION", "SPEEDS", "FramePlayer", "frame_ms"]

_X = "\u00d7"  # the multiplication sign
#: label -> playback speed (multiple of muscle time)
SPEEDS = {
    f"¼{_X} (slow motion)": 0.25,
    f"½{_X}": 0.5,
    f"1{_X} (real time)": 1.0,
    f"2{_X}": 2.0,
    f"4{_X}": 4.0,
}
REAL_TIME = f"1{_X} (real time)"
SLOW_MOTION = f"¼{_X} (slow motion)"
LOOP_POLICIES = ("once", "loop", "reflect")
#: the browser's clock ticks at most this often (40 a second). A tick is a timeout set
#: after the last one ran, so it comes later than this on a busy page: at 40 ms, 19.0-20.3
#: frames a second were shown (benchmarks/browser.py, software rendering)
TICK_MS = 25
#: frames asked for and not yet shown, at most: two, so that the next frame's request
#: crosses the last one's answer (one would wait a round trip per frame), and no more
#: (a queue of stale frames would lag the clock)
IN_FLIGHT = 2
#: a frame the server has not answered within this long is given up (a lost message)
ANSWER_MS = 1000
#: the slow-motion split starts this long (muscle time, s) before the run splits
SLOW_LEAD_S = 0.75

# The browser's clock, one per player (window.__muscle_players, by the play button's id).
# The frame shown follows the wall clock (real time is real time: frames are skipped, not
# slowed, when the page or the server lags), and a new frame is asked for only once the
# server has shown all but IN_FLIGHT - 1 of those asked for (the readout carries the
# frame number shown): stale frames are never queued. ``slider.tags[0]``: wall
# milliseconds per frame at the chosen speed.
_PLAYER = """
const players = (window.__muscle_players ??= new Map());
let p = players.get(button.id);
if (p === undefined) {
  p = {timer: null, pos: 0, dir: 1, last: 0, pending: []};
  p.stop = () => {
    clearTimeout(p.timer);
    p.timer = null;
    button.label = "▶ Play";
  };
  // frames asked for and not shown yet ([frame, when]); the readout says which is shown
  p.answered = (now) => {
    const m = /data-frame="([0-9]+)"/.exec(String(readout.text));
    const k = m ? p.pending.findIndex(([f]) => f === Number(m[1])) : -1;
    if (k >= 0) p.pending.splice(0, k + 1);
    p.pending = p.pending.filter(([, at]) => now - at < answer_ms);
    return p.pending.length < in_flight;
  };
  p.tick = () => {
    const now = performance.now();
    const policy = ["once", "loop", "reflect"][loop.active];
    const lo = slider.start, hi = slider.end;
    p.pos += p.dir * (now - p.last) / Math.max(slider.tags[0], 1);
    p.last = now;
    let done = false;
    if (p.pos > hi) {
      if (policy === "loop") p.pos = lo + (p.pos - hi);
      else if (policy === "reflect") { p.dir = -1; p.pos = Math.max(lo, 2 * hi - p.pos); }
      else { p.pos = hi; done = true; }
    } else if (p.pos < lo) {
      p.dir = 1;
      p.pos = Math.min(hi, 2 * lo - p.pos);
    }
    const frame = Math.round(p.pos);
    if (frame !== slider.value && p.answered(now)) {
      p.pending.push([frame, now]);
      slider.value = frame;
    }
    if (done) p.stop();
    else p.timer = setTimeout(p.tick, tick_ms);
  };
  p.start = (from) => {
    clearTimeout(p.timer);
    p.pos = from;
    p.dir = 1;
    p.last = performance.now();
    p.pending = [];
    button.label = "‖ Pause";
    p.timer = setTimeout(p.tick, tick_ms);
  };
  players.set(button.id, p);
}
"""
# The play button: pause if playing, else play on from the frame shown (from the start
# if at the end).
_PLAY = (
    _PLAYER
    + """
if (p.timer !== null) p.stop();
else p.start(slider.value >= slider.end && loop.active === 0 ? slider.start : slider.value);
"""
)
# The slow-motion split: from a little before the split, at the slowest speed, once (not
# for a run that does not split: its first tag is then -1).
_SLOW = (
    "if (slow.tags[0] < 0) return;\n"
    + _PLAYER
    + """
const [from, frame_ms] = slow.tags;
speed.value = slow_label;
slider.tags = [frame_ms];
loop.active = 0;
slider.value = from;
p.start(from);
"""
)


#: the slow-motion button greyed out, as Bokeh shows a disabled button (and announced as
#: disabled by the page's script: layout._FIT_PAGE finds it by this name)
GREYED = ".bk-btn { opacity: 0.55; cursor: not-allowed; }"
SLOW_MOTION_NAME = "slow-motion"


class FramePlayer:
    """Play, pause, scrub and loop over ``frames`` frames; ``on_frame(frame)`` on a change.

    ``value``/``end`` read and set the frame slider (a change from the server also
    calls ``on_frame``, as Bokeh calls ``on_change`` callbacks for both).
    """

    def __init__(self, frames: int, on_frame: Callable[[int], None], readout: Div) -> None:
        self.slider = Slider(
            start=0,
            end=max(frames - 1, 1),
            value=0,
            step=1,
            title=None,
            show_value=False,
            tags=[100.0],
            sizing_mode="stretch_width",
            css_classes=["player-frame"],
        )
        self.play = Button(label="▶ Play", width=86, css_classes=["player-play"])
        self.loop = RadioButtonGroup(
            labels=list(LOOP_POLICIES), active=1, width=200, css_classes=["player-loop"]
        )
        self.speed = Select(
            options=list(SPEEDS),
            value=REAL_TIME,
            width=140,
            css_classes=["speed"],
        )
        # always on the page, greyed out for a run that does not split: a button that
        # appears or goes makes BokehJS lay out the whole page again and paint every plot
        # a second time (chi_BM typed, splits <-> stable). Greyed out by its own
        # stylesheet's text, not by Bokeh's ``disabled`` or a CSS class: a change of
        # either makes BokehJS lay out the whole page (17 and 70 ms of the page's script
        # per chi_BM answer that crossed the split, in Chromium).
        self.greyed = InlineStyleSheet(css=GREYED)
        self.slow = Button(
            label="Slow-motion split",
            name=SLOW_MOTION_NAME,
            width=170,
            tags=[-1, 100.0],
            css_classes=["player-slow"],
            stylesheets=[self.greyed],
        )
        self.readout = readout
        common = {
            "slider": self.slider,
            "loop": self.loop,
            "button": self.play,
            "readout": readout,
            "tick_ms": TICK_MS,
            "answer_ms": ANSWER_MS,
            "in_flight": IN_FLIGHT,
        }
        self.play.js_on_event("button_click", CustomJS(args=common, code=_PLAY))
        self.slow.js_on_event(
            "button_click",
            CustomJS(
                args={**common, "slow": self.slow, "speed": self.speed, "slow_label": SLOW_MOTION},
                code=_SLOW,
            ),
        )
        self._on_frame = on_frame
        self.slider.on_change("value", self._changed)

    def _changed(self, _attr: str, _old: Any, new: Any) -> None:
        # one message to the browser for the frame (bars, heading, readout, marker), not
        # one per changed property: a third of the frame's cost at N = 17
        with held(self.slider.document):
            self._on_frame(int(new))

    @property
    def value(self) -> int:
        return int(self.slider.value)

    @value.setter
    def value(self, frame: int) -> None:
        self.slider.value = int(frame)

    @property
    def end(self) -> int:
        return int(self.slider.end)

    @end.setter
    def end(self, last: int) -> None:
        self.slider.end = max(int(last), 1)

    @property
    def speed_factor(self) -> float:
        return SPEEDS[self.speed.value]

    def retime(self, times: Any, split_at: float | None = None) -> None:
        """Wall milliseconds per frame, so that playback runs at the speed times muscle
        time (``times``: the frames' times, s; evenly spaced); with ``split_at`` (the
        muscle time the run splits, s), the slow-motion button starts a little before it."""
        self.slider.tags = [frame_ms(times, self.speed_factor)]
        if split_at is None:
            self.slow.tags = [-1, self.slow.tags[1]]
            self.greyed.css = GREYED
            return
        start = int(np.searchsorted(times, split_at - SLOW_LEAD_S))
        self.slow.tags = [min(start, len(times) - 1), frame_ms(times, SPEEDS[SLOW_MOTION])]
        self.greyed.css = ""

    @property
    def slow_motion_on(self) -> bool:
        """Whether the slow-motion button plays (the run splits) or is greyed out."""
        return self.slow.tags[0] >= 0

    @property
    def frame_ms(self) -> float:
        return float(self.slider.tags[0])

    def models(self) -> Column:
        # the buttons wrap onto a second line in a narrow window
        return Column(
            Row(self.play, self.slow, self.loop, self.speed, styles={"flex-wrap": "wrap"}),
            Row(self.slider, self.readout, sizing_mode="stretch_width"),
            sizing_mode="stretch_width",
        )


def frame_ms(times: Any, speed: float) -> float:
    """Wall milliseconds per frame at ``speed`` times muscle time (``times``: s)."""
    dt = float(times[-1] - times[0]) / max(len(times) - 1, 1)
    return 1e3 * dt / speed if dt > 0 else 100.0
