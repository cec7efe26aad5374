"""Where the views go: the page's arrangement, and nothing else.

The views (:mod:`.views`) and controls (:mod:`.controls`) are objects of the dashboard;
each gives its own block of Bokeh models (``models()``), and this module arranges the
blocks. Only what is on screen when the page opens is built then: the four main
controls and the paper's cases (the other settings behind a button), and the Live tab's
stage, which fills the window (a projector's 1920 x 1080 or a laptop's 1366 x 768):
(a) force-length beside (b) the spectrum, (c) the chain with its player beside (d) the
status. (e) the stability map with (f) the trajectories, the paper figures with the
downloads, and the protocol runs (:mod:`.protocols_view`) are built when their tabs are
first opened. The letters follow the reading order. Plots are restyled for a room
(:func:`projector`), and a presentation mode hides the sidebar (in the browser: a button
and the P key, installed by ``app/main.py``).

Every Panel object costs server CPU at every page open (a pane or layout 3-5 ms, a
card 10 ms; benchmarks/classroom_profile.py): the views of a tab are one Bokeh layout
in one Panel pane, and headings are part of their view's layout.
"""

from __future__ import annotations

from contextlib import nullcontext
from typing import TYPE_CHECKING, Any

import panel as pn
from bokeh.models import (
    Axis,
    Button,
    ColorBar,
    Column,
    CustomJS,
    Div,
    Legend,
    Row,
    Spacer,
    Span,
)
from bokeh.models import Line as BkLine
from bokeh.models import Text as BkText

from . import text
from .held import unseen
from .player import SLOW_MOTION_NAME
from .views import explain

if TYPE_CHECKING:
    from .dashboard import Dashboard

__all__ = ["CSS", "HEADERS", "main", "page", "sidebar", "template"]

#: projector-friendly sizes for the page itself (the figures' own text: figures.bokeh)
# The widgets live in shadow roots, which the page's font-size does not reach; Bokeh sizes
# their text by the --bokeh-font-size variable, which does.
CSS = """
:root { --bokeh-font-size: 17px; }
body { font-size: 17px; }
.view-title { font-size: 1.25em; font-weight: 600; }
body.presenting #sidebar, body.presenting #sidebar-toggle { display: none !important; }
:root { --side-width: clamp(340px, 27vw, 560px); }
body.presenting { --side-width: clamp(400px, 38vw, 800px); }
@media (max-width: 1500px) { html:root { --sidebar-width: 320px; } }
"""
SIDEBAR_WIDTH = 400
STATUS_WIDTH = 480
#: the spectrum's square plotting area (muscle_core.figures.style) with its axes and legend
SPECTRUM_WIDTH = 600
#: the right-hand column of the stage, (b) the spectrum over (d) the status: its width
#: follows the window (--side-width in CSS; wider in presentation mode)
SIDE_WIDTH = 520
SIDE_STYLE = {"width": "var(--side-width)", "flex": "0 0 var(--side-width)"}
#: a title line in that column, at 16 px (12 pt) bold, fits 340 px up to this length
SIDE_TITLE_CHARS = 38
#: the most lines the spectrum's title has when so broken (4 in 347 of 672 settings: λ_M,
#: χ_BM, N and kappa_ratio over their ranges); it always has as many (LiveFigure)
SIDE_TITLE_LINES = 4
#: the stage fills the window below the page's header, the tabs and the top row
STAGE_HEIGHT = "calc(100vh - 135px)"
MIN_STAGE_HEIGHT = 560
#: the tab of (e) the map and (f) the trajectories
MAP_TAB = 1
MIN_PLOT_HEIGHT = 160
NO_WRAP = {"white-space": "nowrap", "overflow": "hidden", "text-overflow": "ellipsis"}
#: text sizes of the plots (12 pt = 16 px) and the factor on their line widths
TEXT = {"axis_label": "13pt", "ticks": "12pt", "note": "12pt"}
LINE_SCALE = 1.6
_LABEL_SIZE = {ColorBar: "major_label_text_font_size", Legend: "label_text_font_size"}
PRESENT_LABEL = "Presentation mode (P)"

# Presentation mode, in the browser: a class on <body> hides the sidebar (CSS above); the
# status and the explanations are hidden, so that the three views take the window.
# Installed when the document is ready (the key works before the button is first used).
_PRESENT = """
window.__muscle_present = () => {
  const on = !document.body.classList.contains("presenting");
  document.body.classList.toggle("presenting", on);
  for (const m of hide) m.visible = !on;
  button.label = on ? "Leave presentation (Esc)" : label;
};
document.addEventListener("keydown", (e) => {
  const fields = ["INPUT", "SELECT", "TEXTAREA"];
  const typing = e.composedPath().some((el) => fields.includes(el.tagName));
  if (typing || e.ctrlKey || e.metaKey || e.altKey) return;
  const presenting = document.body.classList.contains("presenting");
  if (e.key === "p" || e.key === "P" || (e.key === "Escape" && presenting)) {
    e.preventDefault();
    window.__muscle_present();
  }
});
"""

# The spectrum's legend covers its points in a short window (at 1366 x 768 the frame is
# some 115 px tall and the legend 50): it is shown only in a window at least
# LEGEND_MIN_HEIGHT px tall; the explanation under the stage names the colours too. The
# slow-motion button, greyed out for a run that does not split (player.GREYED), is
# announced so: aria-disabled on its <button>, set here, as a Bokeh property change
# (html_attributes, disabled) re-renders the button and lays out the whole page. The
# figures and the player can reach the page after it is ready: both are looked up by
# name (then by id) after a change of the document, once that change has been applied
# (a lookup by name in the middle of a patch reads models not yet filled in, and
# throws), and when the window is resized.
_FIT_PAGE = """
const doc = button.document;
const ids = {};
const find = (name) => {
  let m = ids[name] == null ? null : doc.get_model_by_id(ids[name]);
  if (m == null) {
    try { m = doc.get_model_by_name(name); } catch (e) { m = null; }
    ids[name] = m == null ? null : m.id;
  }
  return m;
};
let slow_el = null, due = false;
const fit = () => {
  due = false;
  const legend = find(legend_name);
  const show = window.innerHeight >= min_height;
  if (legend != null && legend.visible !== show) legend.visible = show;
  const slow = find(slow_name);
  if (slow == null) return;
  if (slow_el == null || !slow_el.isConnected) {
    slow_el = null;
    const walk = (v) => {
      if (v.model === slow && v.button_el != null) slow_el = v.button_el;
      for (const c of (v.child_views ?? [])) if (slow_el == null) walk(c);
    };
    for (const r of Object.values(Bokeh.index)) walk(r);
  }
  const off = String(slow.tags[0] < 0);
  if (slow_el != null && slow_el.getAttribute("aria-disabled") !== off)
    slow_el.setAttribute("aria-disabled", off);
};
const later = () => { if (!due) { due = true; setTimeout(fit, 0); } };
fit();
window.addEventListener("resize", later);
doc.on_change(later);
"""
#: the window height (px) from which the spectrum shows its legend (_FIT_PAGE)
LEGEND_MIN_HEIGHT = 900
SPECTRUM_LEGEND = "spectrum-legend"

#: each view's heading; the letters follow the reading order (left to right, then down;
#: the Live tab, then the next)
HEADERS = {
    "force_length": "(a) Force-length",
    "spectrum": "(b) Eigenvalue spectrum",
    "chain": "(c) The chain",
    "status": "(d) Status",
    "map": "(e) Stability map: click to set λ_M and χ_BM",
    "trajectories": "(f) Stretch trajectories",
}


def sidebar(dash: Dashboard) -> list[Any]:
    """The four controls of every lesson first (in view at 1366 x 768), then the paper's
    cases and the other settings."""
    heading = Div(text="<b>The paper's cases</b>", css_classes=["presets-title"])
    controls = Column(
        *dash.controls.main(),
        heading,
        *dash.presets.models(),
        *dash.controls.more_toggle(),
        sizing_mode="stretch_width",
    )
    return [pn.pane.Bokeh(controls, sizing_mode="stretch_width")]


def projector(plot: Any) -> Any:
    """Text and lines of a Bokeh plot sized for a projector: every label at least 16 px,
    lines thicker (the figures' own sizes suit a paper page; muscle_core.figures.bokeh)."""
    for axis in (*plot.below, *plot.left, *plot.right, *plot.above):
        if isinstance(axis, Axis):
            axis.update(
                axis_label_text_font_size=TEXT["axis_label"],
                major_label_text_font_size=TEXT["ticks"],
                major_tick_line_width=2,
                axis_line_width=1.5,
            )
        elif isinstance(axis, (ColorBar, Legend)):
            axis.update(**{_LABEL_SIZE[type(axis)]: TEXT["ticks"]})
            if isinstance(axis, ColorBar):
                axis.title_text_font_size = TEXT["axis_label"]
    for item in (*plot.center, *plot.renderers):
        glyph = getattr(item, "glyph", item)
        if isinstance(glyph, (BkLine, Span)):
            glyph.line_width = LINE_SCALE * glyph.line_width
        elif isinstance(glyph, BkText):
            glyph.text_font_size = TEXT["note"]
        elif isinstance(item, Legend):
            item.label_text_font_size = TEXT["ticks"]
    return plot


def _view(name: str, dash_view: Any, **params: Any) -> Column:
    """A view's heading and plot (its explanation goes below the stage), sized by the
    stage: the plot takes the height the heading leaves. The plot's CSS class is
    ``view-<name>`` (for tests and benchmarks)."""
    figure = dash_view.figure
    plot = projector(figure.figure)
    plot.update(
        sizing_mode="stretch_both", min_height=MIN_PLOT_HEIGHT, css_classes=[f"view-{name}"]
    )
    if plot.frame_width is not None:  # the spectrum's square frame: square-ish by the stage
        plot.update(frame_width=None, frame_height=None)
    # one line, whatever the width: a heading that wraps would resize the plot under it,
    # and a resized plot is drawn twice
    heading = figure.heading
    heading.styles = {**heading.styles, **NO_WRAP}
    extra = [dash_view.player.models()] if hasattr(dash_view, "player") else []
    return figure.block(*extra, **{"sizing_mode": "stretch_both", **params})


def live(dash: Dashboard, *, figures: bool = True) -> tuple[Column, Column, Any]:
    """The first tab. On top, messages, the busy indicator and the presentation button;
    then the stage, which fills the window: (a) force-length beside (b) the spectrum, (c)
    the chain with its player beside (d) the status; the explanations under the stage.
    In presentation mode (the button, or the P key; Esc leaves it) the sidebar, the
    status and the explanations are hidden and the three views take the window.
    ``figures=False``: the stage is empty; :func:`fill_stage` then puts the figures and
    the status on it together, so that a page never shows a verdict without the views it
    is about. Returns the tab, its stage and the status."""
    status, explanations, present = _live_parts(dash)
    stage = Column(
        *(_stage_rows(dash, status) if figures else [Spacer(sizing_mode="stretch_both")]),
        sizing_mode="stretch_width",
        css_classes=["stage"],
        styles={"height": STAGE_HEIGHT, "min-height": f"{MIN_STAGE_HEIGHT}px"},
    )
    tab = Column(
        present,
        Row(dash.messages.models(), dash.spinner.models(), sizing_mode="stretch_width"),
        stage,
        explanations,
        sizing_mode="stretch_width",
    )
    return tab, stage, status


def _stage_rows(dash: Dashboard, status: Any) -> list[Row]:
    for legend in dash.spectrum.figure.figure.legend:
        legend.name = SPECTRUM_LEGEND  # shown in a tall enough window only (_FIT_PAGE)
    spectrum = _view(
        "spectrum", dash.spectrum, width=SIDE_WIDTH, sizing_mode="stretch_height",
        styles=SIDE_STYLE,
    )  # fmt: skip
    return [
        Row(_view("force_length", dash.force_length), spectrum, sizing_mode="stretch_both"),
        Row(_view("chain", dash.chain_view), status, sizing_mode="stretch_both"),
    ]


def fill_stage(dash: Dashboard, stage: Column, status: Any) -> None:
    """The figures and the status onto the stage of a page built with ``figures=False``.
    The stage's children change, not the Bokeh pane's object: Panel's dynamic Tabs would
    show the replaced object again after a tab switch (docs/upstream-panel-dynamic-tabs-
    stale-model.md)."""
    stage.children = _stage_rows(dash, status)


def _live_parts(dash: Dashboard) -> tuple[Any, Row, Button]:
    """The status, the explanations and the presentation button."""
    status = dash.status.models()
    status.update(
        width=SIDE_WIDTH,
        sizing_mode="stretch_height",
        styles={**status.styles, "overflow-y": "auto", **SIDE_STYLE},
    )
    explanations = Row(
        *(
            explain(f"<b>{HEADERS[name]}.</b> {body}")
            for name, body in (
                ("force_length", text.FORCE_LENGTH),
                ("spectrum", text.SPECTRUM),
                ("chain", text.CHAIN),
                ("status", text.STATUS),
            )
        ),
        sizing_mode="stretch_width",
        css_classes=["explanations"],
    )
    present = Button(
        label=PRESENT_LABEL,
        button_type="primary",
        width=250,
        css_classes=["present"],
        # on the tabs' line, at the right: the stage keeps the window's height
        styles={"position": "absolute", "top": "-52px", "right": "0", "z-index": "10"},
    )
    present.js_on_event("button_click", CustomJS(code="window.__muscle_present?.()"))
    dash.present = present  # type: ignore[attr-defined]
    # for the page's document_ready (app/main.py)
    dash.presentation = CustomJS(  # type: ignore[attr-defined]
        args={
            "button": present,
            "hide": [status, explanations],
            "label": PRESENT_LABEL,
            "legend_name": SPECTRUM_LEGEND,
            "min_height": LEGEND_MIN_HEIGHT,
            "slow_name": SLOW_MOTION_NAME,
        },
        code=_PRESENT + _FIT_PAGE,
    )
    return status, explanations, present


def main(dash: Dashboard) -> list[Any]:
    # served, the figures are built on the next tick (Dashboard.defer_figures): the page
    # first holds the controls alone, and main.py schedules build_live right after
    waiting = dash.defer_figures and not dash.figures_built
    tab, stage, status = live(dash, figures=not waiting)
    live_pane = pn.pane.Bokeh(tab, sizing_mode="stretch_width", loading=dash.loading)
    dash.panes = [live_pane]
    if waiting:

        def build_live() -> None:
            dash.build_live = None
            doc = pn.state.curdoc
            with doc.models.freeze() if doc is not None else nullcontext(), unseen(doc):
                fill_stage(dash, stage, status)

        dash.build_live = build_live
    more = pn.Column(sizing_mode="stretch_width")
    paper = pn.Column(sizing_mode="stretch_width")
    protocols = pn.Column(sizing_mode="stretch_width")
    tabs = pn.Tabs(
        ("Live", live_pane),
        ("Stability map and trajectories", more),
        ("Paper figures and downloads", paper),
        ("Protocols", protocols),
        dynamic=True,
        sizing_mode="stretch_width",
    )
    lazy = {
        MAP_TAB: (more, lambda: [_more(dash)]),
        2: (paper, lambda: _paper(dash)),
        3: (protocols, lambda: [dash.protocols.panel()]),
    }

    def tab(event: Any) -> None:
        into, build = lazy.get(event.new, (None, None))
        if into is not None and build is not None and not into.objects:
            dash._dispatch(lambda: into.objects or into.extend(build()))
        dash._dispatch(lambda: dash.show_tab(event.new, map_tab=MAP_TAB))

    tabs.param.watch(tab, "active")
    dash.tabs = tabs  # type: ignore[attr-defined]
    return [tabs]


def _more(dash: Dashboard) -> pn.viewable.Viewable:
    projector(dash.map_view.figure.figure)
    projector(dash.trajectories.figure.figure)
    block = Column(dash.map_view.models(), dash.trajectories.models(), sizing_mode="stretch_width")
    pane = pn.pane.Bokeh(block, sizing_mode="stretch_width", loading=dash.map_loading)
    dash.map_pane = pane
    return pane


def _paper(dash: Dashboard) -> list[Any]:
    block = dash.paper.panel()
    dash.paper.ensure_started()
    downloads = pn.Column(
        pn.pane.HTML("<b>Download the current run and its figures</b>"),
        dash.downloads.panel(),
        width=SIDEBAR_WIDTH,
    )
    return [block, downloads]


def template(dash: Dashboard) -> pn.template.BaseTemplate:
    tmpl = pn.template.BootstrapTemplate(
        title="muscle-core · dynamical stability of skeletal muscle",
        sidebar=sidebar(dash),
        main=main(dash),
        sidebar_width=SIDEBAR_WIDTH,
        busy_indicator=None,  # server-wide; dash.spinner is this session's (in the views)
    )
    tmpl.config.raw_css.append(CSS)
    return tmpl


def page(dash: Dashboard) -> pn.viewable.Viewable:
    """The page without a template (notebooks, tests)."""
    return pn.Row(pn.Column(*sidebar(dash), width=SIDEBAR_WIDTH), pn.Column(*main(dash)))
