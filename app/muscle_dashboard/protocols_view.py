"""The "Protocols" tab (issue 12, docs/protocols.md "The dashboard view").

A built-in protocol (:data:`muscle_core.protocols.BUILTINS`) run on a chain with
heterogeneous segments (:func:`muscle_core.heterogeneity.draw`) and the titin
stabiliser, with the dashboard's muscle: the whole-muscle force trace and the CoV of
segment lengths (with the isometric reference at the final length, for protocols that
end in an active hold), the segments' stretches, the titin map, and the field's
measures (:func:`muscle_core.measures.summary`). Everything is muscle_core's; this
module only asks and shows.

Built the page's cheap way: the settings are a ``param.Parameterized``
(:class:`ProtocolSettings`) edited by the controls of :mod:`.controls`, the figures are
PlotData of :mod:`muscle_core.protocol_figures` drawn by the generic Bokeh renderer
(:class:`~.views.FigureView`), and the whole tab is one Bokeh layout in one Panel pane,
made when the tab is first opened. What it asks for and gets back is
:mod:`.protocol_runs`'s. Served, a run goes to the dashboard's worker processes (as the
live runs do), else to the shared thread pool, through :class:`~.jobs.Background` (newest
request wins); a superseded run is asked to stop (its cancel flag), and every run has the
server's budget (:data:`.runner.BUDGET`): one over it stops and says so, with the CLI
command that runs it in full.
"""

from __future__ import annotations

import html
import logging
import math
import threading
from collections.abc import Callable
from concurrent.futures.process import BrokenProcessPool
from typing import TYPE_CHECKING, Any

import numpy as np
import param
from bokeh.models import Column, Div, Row

from muscle_core.figures import PlotData
from muscle_core.figures.protocols import RUN_LAYERS, TRAJECTORY_LAYERS, runs_spec
from muscle_core.heterogeneity import MAX_COV
from muscle_core.muscle import Muscle
from muscle_core.protocols import builtin
from muscle_core.validation import coerce

from . import text
from .controls import ChoiceControl, NumberControl, SliderControl
from .jobs import Background, ProcessWork
from .protocol_runs import (
    MAX_SEGMENTS,
    OUTCOMES,
    RUN_LABELS,
    SETTINGS,
    ProtocolOutcome,
    ProtocolRequest,
    ProtocolSettings,
    compute_protocol,
    keep,
    titin_map,
)
from .runner import MUSCLE_FIELDS, STOPPED
from .views import NOT_COMPUTED, RUN_STOPPED, BusyIndicator, FigureView, Messages, explain

if TYPE_CHECKING:
    from .dashboard import Dashboard

log = logging.getLogger(__name__)

__all__ = [
    "RUN_LABELS",
    "ProtocolOutcome",
    "ProtocolRequest",
    "ProtocolSettings",
    "ProtocolsView",
    "compute_protocol",
]

HEADERS = {
    "force": "Force trace",
    "cov": "Length inhomogeneity",
    "trajectories": "Stretches",
    "titin": "Titin stabiliser",
    "measures": "Measures",
}


# ---- placeholders: the figures as drawn before the first run arrives --------------------


def _empty_traces(kind: str, column: str, title: str) -> PlotData:
    layers = {name: {"t": np.zeros(0), column: np.zeros(0)} for name in RUN_LAYERS}
    return PlotData(
        kind, layers, title, (0.0, 1.0), (0.0, 1.0),
        extra={"labels": RUN_LABELS}, spec=runs_spec(kind, RUN_LABELS),
    )  # fmt: skip


def _empty_trajectories() -> PlotData:
    layers = {name: {"t": np.zeros(0), "stretch": np.zeros(0)} for name in TRAJECTORY_LAYERS}
    # two lines, as the run's title (protocol_trajectory_data): BokehJS keeps the room of
    # the title it first laid out, and cut the first line of a longer one
    title = "Computing…\n(dashed: λ_M)"
    return PlotData("protocol_trajectories", layers, title, (0.0, 1.0), (0.9, 1.3))


# ---- the measures, as HTML -------------------------------------------------------------


def _g(x: float | None, unit: str = "", digits: int = 4) -> str:
    if x is None or not math.isfinite(x):
        return "n/a"
    return f"{x:.{digits}g}{' ' + unit if unit else ''}"


def measures_html(out: ProtocolOutcome) -> str:
    """The measures of one outcome (muscle_core.measures.summary) as a table."""
    if out.error:
        msg = html.escape(out.error)
        return (
            f'<div class="protocol-measures" data-state="error"><b>Could not run:</b> {msg}</div>'
        )
    res, s = out.result, out.summary
    assert res is not None and s is not None
    exp = res.experiment
    het = s["heterogeneity"]
    split = s["split"]
    rows = [
        ("Protocol", html.escape(f"{exp.protocol.name}: {exp.protocol.description}")),
        (
            "Chain",
            f"N = {exp.segments}; "
            + (
                f"strength CoV {100 * het['strength_cov']:.3g} %, optimal-length CoV "
                f"{100 * het['optimal_length_cov']:.3g} % as drawn "
                f"(seed {out.request['heterogeneity_seed']})"
                if het
                else "uniform segments"
            ),
        ),
        ("Force at t_end", _g(s["force_final"], "N")),
        ("Peak force", f"{_g(s['force_peak'], 'N')} at t = {_g(s['force_peak_time'], 's', 3)}"),
        (
            "CoV of lengths",
            f"{_g(s['cov_initial_percent'], '%', 3)} at the start, "
            f"{_g(s['cov_max_percent'], '%', 3)} at most, "
            f"{_g(s['cov_final_percent'], '%', 3)} at t_end",
        ),
        (
            "Split",
            f"at t = {_g(split['time_to_split'], 's', 3)}; at t_end {split['long_segments']} long "
            f"segments, size {_g(split['size'], digits=3)} (mean long &minus; mean short stretch)"
            if split["split"]
            else "none (no gap > 0.1 between sorted stretches)",
        ),
    ]
    fe = s.get("residual_force_enhancement")
    if fe is not None:
        rows.append(
            (
                "Residual force enhancement",
                f'<span class="enhancement">{_g(fe["enhancement_percent"], "%", 3)}</span>: '
                f"{_g(fe['force_after_stretch'], 'N')} after the length change against "
                f"{_g(fe['force_isometric'], 'N')} isometric at λ_M = {fe['lambda_final']:g}",
            )
        )
    elif exp.protocol.stretched_then_held() is None:
        rows.append(
            ("Residual force enhancement", "n/a: the protocol does not end in an active hold")
        )
    rows.append(
        (
            "Titin k_T",
            f"{exp.titin_stiffness:g} F0; the uniform chain at the final λ_M = "
            f"{exp.protocol.lambda_final:g} needs k_T &gt; {_g(out.critical_titin, 'F0', 4)} (T2)",
        )
    )
    unloaded = s["titin_unloaded_min"]
    if unloaded is not None:
        note = " (negative: the linear element pushes, outside (T1))" if unloaded < 0 else ""
        rows.append(("Titin-borne passive force, least", f"{_g(unloaded, 'F0', 3)}{note}"))
    final = s["final_state"]
    if final is not None:
        rows.append(
            (
                "Final state",
                (
                    f"equilibrium, {'stable' if final['stable'] else 'unstable'} "
                    f"(growth rate {_g(final['growth_rate'], '1/s', 3)})"
                )
                if final["equilibrium"]
                else html.escape(final["note"]),
            )
        )
    solver = s["solver"]
    ok = "reached t_end" if res.success else html.escape(res.message)
    rows.append(
        (
            "Solver",
            f"{html.escape(str(solver['name']))}, {ok}; {solver['steps']} steps, "
            f"{1e3 * out.seconds:.0f} ms with the measures",
        )
    )
    table = "".join(f'<tr><th scope="row">{k}</th><td>{v}</td></tr>' for k, v in rows)
    return f'<div class="protocol-measures" data-state="done"><table>{table}</table></div>'


def stopped_text(req: ProtocolRequest) -> str:
    """What a student sees when a protocol run used up the budget."""
    return f"{STOPPED}: {req.cli()}"


# ---- controls: param parameters of ProtocolSettings, checked by its own bounds ---------


class _Checked:
    """A control of :class:`ProtocolSettings`: a value is checked against its parameter."""

    owner: param.Parameterized
    name: str

    def _parse(self, raw: Any) -> Any:
        return coerce(type(self.owner), self.name, raw, label=self.name)


class _Slider(_Checked, SliderControl):
    pass


class _Choice(_Checked, ChoiceControl):
    pass


class _Number(_Checked, NumberControl):
    pass


class ProtocolsView:
    """The tab: its settings, controls, figures and measures; one run per request."""

    def __init__(self, dash: Dashboard) -> None:
        self.dash = dash
        self.settings = ProtocolSettings()
        # this tab's own refusals and notices (the page's are on the first tab)
        self.messages = Messages()
        refuse = self.messages.show
        st = self.settings
        self.controls = [
            _Choice(st, "protocol", "Protocol", refuse),
            _Slider(st, "segments", "N: segments", refuse, start=3, end=MAX_SEGMENTS, step=1,
                    fmt="0", integer=True),
            _Slider(st, "strength_cov", "Strength CoV (F0_i / F0)", refuse, start=0.0, end=MAX_COV,
                    step=0.005, fmt="0.000"),
            _Slider(st, "length_cov", "Optimal-length CoV", refuse, start=0.0, end=MAX_COV,
                    step=0.005, fmt="0.000"),
            _Number(st, "heterogeneity_seed", "Seed of the draw", refuse, integer=True),
            _Slider(st, "titin", "k_T: titin stiffness (F0)", refuse, start=0.0, end=5.0,
                    step=0.01, fmt="0.00[0]"),
            _Slider(st, "perturbation", "Perturbation a (\u00d7 l_s)", refuse, start=0.001,
                    end=0.05, step=0.001, fmt="0.000[000]"),
            _Choice(st, "velocity_jump", "Velocity jumps", refuse, buttons=True),
            _Choice(st, "start", "Segments start", refuse, buttons=True),
        ]  # fmt: skip
        self.jobs = Background(dash.map_jobs.executor, dash._dispatch)
        #: served, the live runs' worker processes take this tab's runs too
        runs = dash.scheduler.executor
        self.processes = runs if isinstance(runs, ProcessWork) else None
        self._cancel: Callable[[], None] | None = None
        self._retried: ProtocolRequest | None = None  # last run again after its worker died
        self.current: ProtocolOutcome | None = None
        self.force = FigureView(
            _empty_traces("force_trace", "force", "Whole-muscle force"), text.PROTOCOL_FORCE,
            HEADERS["force"],
        )  # fmt: skip
        self.cov = FigureView(
            _empty_traces("cov_trace", "cov", "CoV of segment lengths"), text.PROTOCOL_COV,
            HEADERS["cov"],
        )  # fmt: skip
        self.trajectories = FigureView(
            _empty_trajectories(), text.PROTOCOL_TRAJECTORIES, HEADERS["trajectories"]
        )
        muscle = dash.muscle
        final = builtin(st.protocol).lambda_final
        self.titin_map = FigureView(
            titin_map(Muscle(**{k: getattr(muscle, k) for k in MUSCLE_FIELDS}), st.segments, final),
            text.PROTOCOL_TITIN,
            HEADERS["titin"],
            # its colour bar as wide as it needs, not the live chain's steady 140 px: at
            # 1366 px that left the map a frame of 130 px (it changes with a new run only)
            colorbar_border=0,
        )
        self.measures = Div(
            text='<div class="protocol-measures" data-state="computing"><b>Computing…</b></div>',
            css_classes=["protocol-measures-panel"],
            sizing_mode="stretch_width",
            styles={"font-size": "1.05em"},
        )
        self.busy = BusyIndicator(css_class="protocol-busy")
        self._root: Any = None
        self._pane: Any = None
        self._stale = False
        st.param.watch(self._changed, list(SETTINGS))
        muscle.param.watch(self._muscle_changed, list(MUSCLE_FIELDS))
        tabs = getattr(dash, "tabs", None)
        if tabs is not None:
            tabs.param.watch(self._tab_changed, "active")
        self.request()

    # ---- requests -----------------------------------------------------------------------
    def _changed(self, *_events: Any) -> None:
        self.request()

    def shown(self) -> bool:
        """Whether the tab is on screen (True without a page, e.g. in a notebook)."""
        tabs = getattr(self.dash, "tabs", None)
        if tabs is None or self._pane is None:
            return True
        holder = tabs.objects[tabs.active]
        return any(obj is self._pane for obj in getattr(holder, "objects", ()))

    def _muscle_changed(self, *_events: Any) -> None:
        # the other tabs' muscle: rerun now if this tab is on screen, else when it is next
        # opened (a hidden tab costs the shared pool nothing)
        if self.shown():
            self.request()
        else:
            self._stale = True

    def _tab_changed(self, _event: Any) -> None:
        if self._stale and self.shown():
            self._stale = False
            self.dash._dispatch(self.request)

    def request(self) -> int:
        """Ask for the current settings' run; a run in flight for older settings stops."""
        if self._cancel is not None:
            self._cancel()  # its answer would be stale: free the worker
            self._cancel = None
        req = ProtocolRequest.of(self.settings, self.dash.muscle)
        cached = OUTCOMES.get(req, lambda: None, keep=lambda _none: False)
        if cached is not None:  # computed by some session: no need for the pool
            ticket = self.jobs.newest.ticket()
            if self.jobs.newest.accept(ticket):
                self._show(cached)
            return ticket
        if self.processes is not None:
            future, self._cancel = self.processes.call(compute_protocol, req)
            self.busy.visible = True
            return self.jobs.follow(future, done=self._adopt, failed=self._failed)
        event = threading.Event()
        self._cancel = event.set
        self.busy.visible = self.jobs.executor is not None
        return self.jobs.submit(compute_protocol, req, event, done=self._show, failed=self._failed)

    def _adopt(self, out: ProtocolOutcome) -> None:
        """A worker process's outcome: into this process's cache (other sessions ask for
        the same settings), then shown."""
        if keep(out):
            OUTCOMES.get(out.request, lambda: out, keep=keep)
        self._show(out)

    def _failed(self, exc: BaseException) -> None:
        req = ProtocolRequest.of(self.settings, self.dash.muscle)
        if isinstance(exc, BrokenProcessPool) and self._retried != req:
            # its worker died (killed, out of memory), not these settings' fault: once
            # more, on new workers (ProcessWork respawns them), as the live runs do
            self._retried = req
            log.warning("a protocol run's worker process died; running it once more")
            self.request()
            return
        self.busy.visible = False
        self.messages.show(
            [f"protocol run failed: {type(exc).__name__}: {exc}"], heading=NOT_COMPUTED
        )

    def _show(self, out: ProtocolOutcome) -> None:
        """Show one outcome (on the event loop; only the newest request's)."""
        with self.dash._held():
            self.busy.visible = False
            if out.error or out.result is None or out.summary is None:
                self.measures.text = measures_html(out) if out.error else self.measures.text
                self.messages.show(
                    [f"could not run this protocol: {out.error or 'no result'}"],
                    heading=NOT_COMPUTED,
                )
                return
            self.messages.clear_about_runs()  # about an earlier run
            self.current = out
            for view, data in (
                (self.force, out.force),
                (self.cov, out.cov),
                (self.trajectories, out.trajectories),
                (self.titin_map, out.titin_map),
            ):
                view.update(data)
            self.measures.text = measures_html(out)
            if out.stopped:
                self.messages.show([stopped_text(out.request)], heading=RUN_STOPPED)

    # ---- the tab ----------------------------------------------------------------------------
    def models(self) -> Column:
        """The tab's Bokeh layout: controls on the left, figures and measures on the right."""
        if self._root is None:
            controls = Column(
                Div(text="<b>Protocol and chain</b>", css_classes=["protocol-title"]),
                *(m for c in self.controls for m in c.models()),
                self.busy.models(),
                explain(text.PROTOCOLS),
                width=360,
            )
            heading = Div(
                text=f'<div class="view-title" style="font-size:1.3em;font-weight:600">'
                f"{HEADERS['measures']}</div>",
                sizing_mode="stretch_width",
            )
            figures = Column(
                heading,
                self.measures,
                Row(self.force.models(), self.cov.models(), sizing_mode="stretch_width"),
                Row(
                    self.trajectories.models(), self.titin_map.models(), sizing_mode="stretch_width"
                ),
                sizing_mode="stretch_width",
            )
            self._root = Column(
                self.messages.models(),
                Row(controls, figures, sizing_mode="stretch_width"),
                sizing_mode="stretch_width",
            )
        return self._root

    def panel(self) -> Any:
        """The tab's one Panel pane (made once)."""
        if self._pane is None:
            import panel as pn

            self._pane = pn.pane.Bokeh(self.models(), sizing_mode="stretch_width")
        return self._pane
