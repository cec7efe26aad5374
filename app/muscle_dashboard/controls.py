"""Control groups: Bokeh widgets made from the param parameters of Muscle and Chain.

Every control is made from its parameter: the label is the paper's symbol, the tooltip
the parameter's doc, and control and model stay linked both ways (a preset or the URL
moves the control; the control sets the model). A slider spans the classroom range;
the typed box beside it accepts the model's whole range, except for N and t_end where
the dashboard keeps runs interactive (:class:`~.urlstate.DashboardLimits`). A typed value
outside that range is refused with the same one-line message as a bad URL value
("segments must be a whole number in [3, 1000]; got 5000") and the box goes back.

Why Bokeh widgets and not Panel's: a Panel EditableFloatSlider costs 17.7 ms of server
CPU to build and serialise per page, the Bokeh slider and box it is made of 3 ms
(benchmarks/classroom_profile.py); a class opens sixty pages at once. Their callbacks
run on the session's event loop (Bokeh's ``on_change``), so a move is one request.
A control builds its Bokeh models only when it is first shown (``models()``).
While an answer is in work, a dragged slider's moves are coalesced: the newest position
waits and is applied when that answer is shown (:meth:`ModelControls.flush`), so the
plots follow the hand at the server's pace instead of every move cancelling the run
before it (a drag sends some 60 moves a second). The release (BokehJS sends
``value_throttled`` then, and only then) applies the newest position at once, superseding
an answer in work for an older one, and the dashboard writes the address then, not
during the drag.
Served, the other widget of a moved control (the box of a slider, the slider of a box)
and the controls a preset or a map click moves show the new value with its answer
(``later``, :meth:`ModelControls.refresh_stale`): the echo goes to the browser in the
answer's message, one PATCH-DOC per move instead of two, and the controls show the
settings of the views on screen, as the URL does. A slider is not sent back the value
its own hand set: arriving after the hand has moved on, the echo pulled the handle back,
and the release applied that older value (4 of 30 fast drags in Chromium before this).
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

import param
from bokeh.models import (
    Button,
    Column,
    Div,
    InlineStyleSheet,
    NumericInput,
    RadioButtonGroup,
    Select,
    Slider,
)

from muscle_core.chain import Chain
from muscle_core.muscle import Muscle
from muscle_core.paper import PRESETS

from .urlstate import URL_FIELDS, DashboardLimits, parse

__all__ = ["PRESETS", "ModelControls", "Presets"]

Refuse = Callable[[list[str]], None]

#: a typed box's text at the page's size (Bokeh leaves an <input> at the browser's 13.3 px)
INPUT_CSS = ".bk-input { font-size: inherit; }"
#: a button's label wraps (Bokeh's .bk-btn does not) rather than overflow its column
WRAP_LABEL = ".bk-btn { white-space: normal; }"
#: a drag without a move for this long has ended (s): BokehJS sends ``value_throttled``
#: only when it changes, so a release where the previous one was leaves no message
DRAG_IDLE_S = 1.0


def _bounds(p: param.Parameter) -> tuple[float, float]:
    lo, hi = p.bounds or (None, None)
    assert lo is not None and hi is not None
    return float(lo), float(hi)


def _tip(p: param.Parameter) -> str:
    return (p.doc or "").strip()


class _Control(ABC):
    """One model parameter and its widget(s), linked both ways once built. A subclass
    says how its widgets are made (``_build``) and show a value (``_show``)."""

    def __init__(self, owner: param.Parameterized, name: str, label: str, refuse: Refuse):
        self.owner, self.name, self.label = owner, name, label
        self._refuse = refuse
        self.stylesheets: list[Any] = []  # shared by the controls of a page (ModelControls)
        self._root: Any = None
        self._syncing = False
        #: does the owner show a model change later, with its answer? (ModelControls)
        self.later: Callable[[], bool] = lambda: False
        #: the model changed and the widgets have not been shown it yet (``later``)
        self.stale = False
        owner.param.watch(self._from_model, name)

    @property
    def value(self) -> Any:
        return getattr(self.owner, self.name)

    @property
    def tip(self) -> str:
        return _tip(self.owner.param[self.name])

    def models(self) -> list[Any]:
        """The Bokeh models of this control, top to bottom (built on first call)."""
        if self._root is None:
            self._root = self._build()
        return self._root

    @abstractmethod
    def _build(self) -> list[Any]: ...

    def _from_model(self, _event: Any) -> None:
        if self._root is not None and self.later():
            self.stale = True  # shown with the answer (ModelControls.refresh_stale)
            return
        self.refresh()

    def refresh(self) -> None:
        """Show the model's value (if the widgets are built)."""
        self.stale = False
        if self._root is not None:
            self._syncing = True
            try:
                self._show(self.value)
            finally:
                self._syncing = False

    @abstractmethod
    def _show(self, value: Any) -> None: ...

    def _parse(self, raw: Any) -> Any:
        """The checked value of a widget's ``raw`` value (a URL field's rules)."""
        return parse(self.name, raw)

    def _set(self, raw: Any) -> bool:
        """Set the model from a widget value, checked like a URL value; False if refused."""
        try:
            value = self._parse(raw)
        except ValueError as exc:
            self._refuse([str(exc)])
            self.refresh()
            return False
        setattr(self.owner, self.name, value)
        return True


class SliderControl(_Control):
    """A typed box (the parameter's whole range) above a slider (the classroom range)."""

    def __init__(
        self,
        owner: param.Parameterized,
        name: str,
        label: str,
        refuse: Refuse,
        *,
        start: float,
        end: float,
        step: float,
        fmt: str = "0[.]000",
        integer: bool = False,
    ) -> None:
        super().__init__(owner, name, label, refuse)
        self.start, self.end, self.step = start, end, step
        self.fmt, self.integer = fmt, integer
        #: is an answer in work? (ModelControls); a slider moved meanwhile waits for it
        self.busy: Callable[[], bool] = lambda: False
        self.pending: Any = None
        #: the last value the hand set the model to
        self._hand: Any = None
        #: the hand let go of the slider (ModelControls)
        self.released: Callable[[], None] = lambda: None
        #: positions the hand set since it last let go, and when the last was set
        self._moves = 0
        self._moved_at = 0.0

    def _build(self) -> Any:
        v = self.value
        css = [f"ctl-{self.name}"]
        self.box = NumericInput(
            title=self.label,
            description=self.tip or None,
            value=v,
            mode="int" if self.integer else "float",
            format=self.fmt,
            sizing_mode="stretch_width",
            css_classes=css,
            stylesheets=self.stylesheets,
        )
        self.slider = Slider(
            start=min(self.start, v),
            end=max(self.end, v),
            step=self.step,
            value=v,
            show_value=False,
            title=None,
            sizing_mode="stretch_width",
            css_classes=[f"slider-{self.name}"],
        )
        self.box.on_change("value", self._typed)
        self.slider.on_change("value", self._slid)
        self.slider.on_change("value_throttled", self._released)
        return [self.box, self.slider]

    @property
    def dragging(self) -> bool:
        """Has the hand moved the handle more than once without letting go? BokehJS sends
        ``value_throttled`` only at a release. A click on the track (or a key) sends one
        position and its release in one message: not a drag, so its answer, which may be
        shown before the release is read, writes the address in the same message. A
        drag whose hand has not moved for DRAG_IDLE_S has ended: its release may not
        come (BokehJS sends ``value_throttled`` only when it changes)."""
        return self._moves > 1 and time.monotonic() - self._moved_at < DRAG_IDLE_S

    def _rounded(self, raw: Any) -> Any:
        return round(raw) if self.integer else round(float(raw), 10)

    def _released(self, _attr: str, _old: Any, _new: Any) -> None:
        self._moves = 0
        if self.pending is not None:
            # let go while an older position's answer is in work: that answer is stale
            # for good, and showing it would hold up the release's (the page is busy
            # enough in a drag); the newest position supersedes it now
            self.flush()
        else:
            self.released()

    def _show(self, value: Any) -> None:
        self.box.value = value
        if self.pending is not None or value == self._hand:
            # the handle is where the hand put it, or beyond (its newest position waits,
            # or is on its way): an echo would pull it back, and the release would apply
            # that value. (The hand's 1.0750000000000002 is the model's 1.075: a change.)
            return
        # a typed value beyond the classroom range widens the slider to reach it
        self.slider.update(start=min(self.start, value), end=max(self.end, value), value=value)
        self._hand = None  # the handle shows a value the hand did not set

    def _typed(self, _attr: str, _old: Any, new: Any) -> None:
        if not self._syncing and new != self.value:
            if new is None:  # an emptied box: put the value back
                self.refresh()
                return
            self._set(new)

    def _slid(self, _attr: str, _old: Any, new: Any) -> None:
        if not self._syncing and new == self.value and self.pending is not None:
            # back where the model is: the position that waited is not the hand's now
            self.pending = None
            self._moves += 1
            self._moved_at = time.monotonic()
        elif not self._syncing and new != self.value:
            value = self._rounded(new)
            self._moves += 1
            self._moved_at = time.monotonic()
            if self.busy():  # a drag: the newest position waits for the answer in work
                self.pending = value
                return
            self.pending = None
            self._hand = value
            self._set(value)

    def flush(self) -> None:
        """Apply the newest position the slider was dragged to while busy, if any."""
        value, self.pending = self.pending, None
        if value is not None and value != self.value:
            self._hand = value
            self._set(value)


class ChoiceControl(_Control):
    """A drop-down (``buttons=False``) or a row of toggle buttons over a Selector."""

    def __init__(self, owner, name, label, refuse, *, buttons: bool = False) -> None:
        super().__init__(owner, name, label, refuse)
        self.buttons = buttons
        self.options = [str(o) for o in owner.param[name].objects]

    def _build(self) -> Any:
        css = [f"ctl-{self.name}"]
        if self.buttons:
            self.widget = RadioButtonGroup(
                labels=self.options,
                active=self.options.index(str(self.value)),
                css_classes=css,
                sizing_mode="stretch_width",
            )
            self.widget.on_change("active", lambda _a, _o, new: self._pick(self.options[new]))
            return [Div(text=self.label, css_classes=["ctl-label"]), self.widget]
        self.widget = Select(
            title=self.label,
            description=self.tip or None,
            options=self.options,
            value=str(self.value),
            css_classes=css,
            sizing_mode="stretch_width",
            stylesheets=self.stylesheets,
        )
        self.widget.on_change("value", lambda _a, _o, new: self._pick(new))
        return [self.widget]

    def _pick(self, value: str) -> None:
        if not self._syncing and value != self.value:
            self._set(value)

    def _show(self, value: Any) -> None:
        if self.buttons:
            self.widget.active = self.options.index(str(value))
        else:
            self.widget.value = str(value)


class NumberControl(_Control):
    """A typed box only (nu, seed)."""

    def __init__(self, owner, name, label, refuse, *, integer: bool = False, fmt: str = "0[.]0000"):
        super().__init__(owner, name, label, refuse)
        self.integer, self.fmt = integer, fmt

    def _build(self) -> Any:
        self.box = NumericInput(
            title=self.label,
            description=self.tip or None,
            value=self.value,
            mode="int" if self.integer else "float",
            format=None if self.integer else self.fmt,
            css_classes=[f"ctl-{self.name}"],
            sizing_mode="stretch_width",
            stylesheets=self.stylesheets,
        )
        self.box.on_change("value", self._typed)
        return [self.box]

    def _typed(self, _attr: str, _old: Any, new: Any) -> None:
        if not self._syncing and new != self.value:
            if new is None:
                self.refresh()
                return
            self._set(new)

    def _show(self, value: Any) -> None:
        self.box.value = value


class ModelControls:
    """The model's settings in two groups: the four of every lesson (lambda_M, chi_BM, N,
    kappa/sigma0), always shown, and the others (``more``), built when first opened."""

    #: the controls of the first group, in order
    MAIN = ("lambda_m", "chi_bm", "segments", "kappa_ratio")

    def __init__(
        self,
        muscle: Muscle,
        chain: Chain,
        refuse: Refuse,
        busy: Callable[[], bool] | None = None,
        later: Callable[[], bool] | None = None,
        released: Callable[[], None] | None = None,
    ) -> None:
        self.muscle, self.chain = muscle, chain
        self.toggle_more: Callable[..., None] | None = None
        m, c = muscle, chain
        seg_hi = _bounds(DashboardLimits.param.segments)[1]
        self.lambda_m = SliderControl(
            c,
            "lambda_m",
            "λ_M: whole-muscle stretch",
            refuse,
            start=0.5,
            end=1.7,
            step=0.005,
            fmt="0.000",
        )
        # Fine near the paper's 0.0015 (critical chi_BM is ~8e-4): the slider spans
        # [0, 0.01] in steps of 1e-5; the box takes any value in [0, 1].
        self.chi_bm = SliderControl(
            m,
            "chi_bm",
            "χ_BM: base-material fraction",
            refuse,
            start=0.0,
            end=0.01,
            step=1e-5,
            fmt="0.00000",
        )
        self.segments = SliderControl(
            c,
            "segments",
            "N: segments",
            refuse,
            start=3,
            end=seg_hi,
            step=1,
            fmt="0",
            integer=True,
        )
        self.kappa_ratio = SliderControl(
            m,
            "kappa_ratio",
            "κ/σ₀: bulk modulus / max stress",
            refuse,
            start=0.1,
            end=100.0,
            step=0.1,
            fmt="0.0[00]",
        )
        self.activation = SliderControl(
            m, "activation", "a: activation", refuse, start=0.0, end=1.0, step=0.01, fmt="0.00"
        )
        self.curves = ChoiceControl(m, "curves", "Curve family", refuse)
        self.lame = ChoiceControl(m, "lame", "Lamé convention", refuse, buttons=True)
        self.nu = NumberControl(m, "nu", "\u03bd: Poisson's ratio", refuse)
        self.model = ChoiceControl(c, "model", "Model", refuse, buttons=True)
        self.perturbation = SliderControl(
            c,
            "perturbation",
            "Perturbation a (\u00d7 l_s)",
            refuse,
            start=0.001,
            end=0.05,
            step=0.001,
            fmt="0.000[000]",
        )
        self.t_end = SliderControl(
            c,
            "t_end",
            "t_end: muscle time (s)",
            refuse,
            start=0.5,
            end=20.0,
            step=0.5,
            fmt="0.0[0]",
        )
        self.seed = NumberControl(c, "seed", "Seed", refuse, integer=True)
        # one stylesheet model for the main boxes, one for the others (built later, and
        # perhaps into another document)
        main, more = [InlineStyleSheet(css=INPUT_CSS)], [InlineStyleSheet(css=INPUT_CSS)]
        for name, control in self.widgets.items():
            control.stylesheets = main if name in self.MAIN else more
            if isinstance(control, SliderControl):
                if busy is not None:
                    control.busy = busy
                if released is not None:
                    control.released = released
            if later is not None:
                control.later = later
        self._perturb: Button | None = None  # fmt: skip

    def next_seed(self, *_: Any) -> None:
        """ "Perturb again": a new random start, the next seed."""
        self.chain.seed = (self.chain.seed + 1) % 2**32

    def flush(self) -> None:
        """An answer is shown: apply the sliders' newest positions dragged to meanwhile
        (one request for them all)."""
        for control in self.widgets.values():
            if isinstance(control, SliderControl):
                control.flush()

    def moving(self) -> bool:
        """Whether a slider's newer position waits for the answer being shown (a drag)."""
        return any(
            isinstance(c, SliderControl) and c.pending is not None for c in self.widgets.values()
        )

    def dragging(self) -> bool:
        """Whether the hand is still on a slider (its release is yet to come)."""
        return any(isinstance(c, SliderControl) and c.dragging for c in self.widgets.values())

    def refresh_stale(self) -> None:
        """Show the controls the model's newest values they have not shown yet (``later``:
        an answer is being shown, and the echo goes in the same message)."""
        for control in self.widgets.values():
            if control.stale:
                control.refresh()

    @property
    def widgets(self) -> dict[str, _Control]:
        """The controls by parameter name: one for every URL field."""
        return {n: getattr(self, n) for n in URL_FIELDS}

    def main(self) -> list[Any]:
        """The Bokeh models of the four main controls, top to bottom."""
        return [m for n in self.MAIN for m in getattr(self, n).models()]

    def more_toggle(self) -> list[Any]:
        """A button and, under it, the other settings: built when the button is first
        pressed, then shown and hidden by it (Bokeh models: no Panel card to pay for)."""
        # (a placeholder child: Bokeh warns about an empty layout)
        box = Column(
            Div(text=""),
            sizing_mode="stretch_width",
            visible=False,
            css_classes=["more-settings"],
        )
        button = Button(
            label="More settings ▸",
            button_type="light",
            sizing_mode="stretch_width",
            css_classes=["ctl-more"],
        )

        def toggle(_event: Any = None) -> None:
            if self._perturb is None:
                box.children = [self.more()]
            box.visible = not box.visible
            button.label = "More settings ▾" if box.visible else "More settings ▸"

        button.on_event("button_click", toggle)
        self.toggle_more = toggle
        return [button, box]

    def more(self) -> Any:
        """The Bokeh column of the other settings (built on first call)."""
        if self._perturb is not None:
            return self._more
        if self._perturb is None:
            self._perturb = Button(
                label="Perturb again (next seed)",
                button_type="primary",
                css_classes=["ctl-perturb_again"],
            )
            self._perturb.on_event("button_click", self.next_seed)
        names = [n for n in URL_FIELDS if n not in self.MAIN]
        self._more = Column(
            *(m for n in names for m in getattr(self, n).models()),
            self._perturb,
            sizing_mode="stretch_width",
            css_classes=["controls-more"],
        )
        return self._more


class Presets:
    """One button per paper case (muscle_core.paper.PRESETS); ``apply(settings, figure)``."""

    def __init__(self, apply: Callable[[dict[str, Any], str | None], None]) -> None:
        self._apply = apply
        self.cases = dict(PRESETS)

    def click(self, label: str) -> None:
        settings, figure = self.cases[label]
        self._apply(dict(settings), figure)

    def models(self) -> list[Any]:
        """One Bokeh button per case, in order."""
        buttons = []
        for label in self.cases:
            b = Button(
                # "λ_M = 1.15" stays on one line when a narrow sidebar wraps the label
                label=label.replace(" = ", "\u00a0=\u00a0"),
                sizing_mode="stretch_width",
                css_classes=["preset"],
                # a long label wraps in a narrow sidebar (1366 px) instead of overflowing it
                stylesheets=[WRAP_LABEL],
            )
            b.on_event("button_click", lambda _e, label=label: self.click(label))
            buttons.append(b)
        return buttons
