"""The dashboard: control groups, the six views, presets, URL state and downloads.

:class:`Dashboard` owns one :class:`~muscle_core.muscle.Muscle` and one
:class:`~muscle_core.chain.Chain`; the widgets edit them, and every change becomes a
numbered request (:class:`~.runner.Scheduler`) computed on a worker thread. Results come
back to the session's event loop through ``add_next_tick_callback`` and are shown only
if they answer the newest request. The stability map depends on neither lambda_M nor
chi_BM: it is recomputed (as its own newest-wins job) only when another of its settings
changes, and a click on it sets both sliders.
"""

from __future__ import annotations

import html
import io
import logging
import time
from collections.abc import Callable
from concurrent.futures import Executor, Future
from contextlib import ExitStack, contextmanager
from functools import partial
from typing import Any

import holoviews as hv
import panel as pn
import param

from muscle_core.chain import Chain, simulate
from muscle_core.muscle import Muscle
from muscle_core.reproduce import FIG5B_CHIS, FIG7_CHIS, PAPER_LAMBDAS, STABILISED_CHI

from . import export, live, text, urlstate
from .controls import ModelControls, Presets
from .runner import (
    CHAIN_FIELDS,
    EXECUTOR,
    MUSCLE_FIELDS,
    RUNS,
    Outcome,
    Scheduler,
    Snapshot,
    compute,
    compute_map,
    is_cached,
)
from .status import headline, status_html
from .views import ChainView, FigureView, MapView, TrajectoryView, explain

__all__ = ["Dashboard"]

log = logging.getLogger("muscle_dashboard")

_DEFAULT = object()
_OVERLAY_DELAY_MS = 250  # show the loading overlay only for updates slower than this
_COMPUTING = '<div class="status" data-verdict="computing"><b>Computing these settings…</b></div>'

PAPER_FIGURES = ("Fig. 3", "Fig. 6", "Fig. 7", "Fig. 5b")


class Dashboard(pn.viewable.Viewer):
    """The whole page. ``location``: Panel's Location to sync with (None: no URL).

    ``defer_first``: compute settings that are not cached yet on the executor, after the
    page is drawn (default: when served and an executor is set); False computes them
    before drawing, as the in-process tests do.
    """

    last_update_ms = param.Number(default=None, allow_None=True, doc="Last server update, ms.")

    def __init__(
        self,
        *,
        muscle: Muscle | None = None,
        chain: Chain | None = None,
        location: Any = None,
        executor: Executor | object | None = _DEFAULT,
        defer_first: bool | None = None,
        **params: Any,
    ) -> None:
        super().__init__(**params)
        live.install()
        self.muscle = muscle if muscle is not None else Muscle()
        self.chain = chain if chain is not None else Chain(self.muscle)
        if self.chain.muscle is not self.muscle:
            self.chain.muscle = self.muscle
        self._doc = pn.state.curdoc
        self._holding = False
        self._t_request: dict[int, float] = {}
        self.messages = pn.pane.Alert(
            "",
            alert_type="warning",
            visible=False,
            sizing_mode="stretch_width",
            css_classes=["messages"],
            styles={"font-size": "1.1em"},
        )
        self._dismiss = pn.widgets.Button(label="Dismiss", color="light", visible=False, width=110)
        self._dismiss.on_click(self.clear_messages)
        self.messages.param.watch(lambda e: setattr(self._dismiss, "visible", e.new), "visible")
        refusals = urlstate.sync(location, self.muscle, self.chain) if location else []
        if location is not None and self._doc is not None and self._doc.session_context:
            pn.state.onload(partial(urlstate.rewrite, location, self.muscle, self.chain))

        self.scheduler = Scheduler(
            self._deliver,
            executor=EXECUTOR if executor is _DEFAULT else executor,  # type: ignore[arg-type]
            dispatch=self._dispatch,
        )
        wanted = Snapshot.of(0, self.muscle, self.chain)
        served = self._doc is not None and self._doc.session_context is not None
        if defer_first is None:
            defer_first = served and self.scheduler.executor is not None
        # Settings whose results are not cached (a link to other settings) are computed
        # off the event loop: the page is drawn from the defaults' results (cached
        # process-wide after the first page) under the loading overlay, with the status
        # saying so, and updated when the run is done.
        self._first_pending = bool(defer_first) and not is_cached(wanted)
        if self._first_pending:
            first = compute(Snapshot.of(0, Muscle(), Chain()))
        else:
            first = compute(wanted)
            if first.error:
                # settings that cannot be computed (from a link): fall back to the defaults
                refusals.append(
                    f"could not compute these settings ({first.error}); showing defaults"
                )
                self._reset()
                first = compute(Snapshot.of(0, self.muscle, self.chain))
        self.current: Outcome = first
        self.controls = ModelControls(self.muscle, self.chain)
        self.presets = Presets(self.apply_preset)
        assert first.force_length and first.spectrum and first.trajectories and first.result
        self.force_length = FigureView(first.force_length, text.FORCE_LENGTH)
        self.spectrum = FigureView(first.spectrum, text.SPECTRUM)
        self.trajectories = TrajectoryView(first.trajectories, text.TRAJECTORIES, time=0.0)
        self.chain_view = ChainView(first.result)
        self.chain_view.player.param.watch(self._on_frame, "value")
        snap = wanted if not self._first_pending else first.snapshot
        if self._first_pending and is_cached(wanted, stability_map=True):
            snap = wanted  # the map of the wanted settings is there already
        try:
            first_map = compute_map(snap)
        except Exception as exc:  # keep the session: show the default muscle's map instead
            refusals.append(f"could not compute the stability map ({type(exc).__name__}: {exc})")
            snap = Snapshot.of(0, Muscle(), Chain())
            first_map = compute_map(snap)
        self.map_view = MapView(
            first_map,
            text.MAP,
            self.pick,
            key=snap.map_key,
            current=(first.snapshot.lambda_m, first.snapshot.chi_bm),
        )
        self._map_wanted = snap.map_key
        self._map_latest = 0
        self.status = pn.pane.HTML(
            _COMPUTING if self._first_pending else status_html(first),
            css_classes=["status-panel"],
            sizing_mode="stretch_width",
            styles={"font-size": "1.15em"},
        )
        self.spinner = pn.indicators.LoadingSpinner(
            value=True,
            visible=False,
            size=34,
            color="light",
            bgcolor="dark",
            label="",
            margin=(5, 10),
            css_classes=["busy"],
        )
        self.paper = PaperFigures(self)
        self._build_exports()
        self.muscle.param.watch(self._changed, list(MUSCLE_FIELDS))
        self.chain.param.watch(self._changed, list(CHAIN_FIELDS))
        self.show_messages(refusals)
        if served:
            self._doc.on_session_destroyed(self.release)
        if self._first_pending:
            for pane in self._panes():
                pane.loading = True
            self.request()

    def release(self, *_: Any) -> None:
        """Let an ended session's dashboard be freed (see ModelControls.release)."""
        self.controls.release()

    # ---- requests ---------------------------------------------------------------------
    def _changed(self, *events: Any) -> None:
        if not self._holding:
            self.request()

    def request(self) -> int:
        """Ask for the views of the current settings; returns the request id."""
        t0 = time.perf_counter()
        rid = self.scheduler.submit(
            lambda i: self._stamp(i, t0, Snapshot.of(i, self.muscle, self.chain))
        )
        if self.scheduler.busy:
            self._set_busy(rid)
        self._request_map(Snapshot.of(rid, self.muscle, self.chain))
        return rid

    # ---- the stability map: its own job, only when its settings change ----------------
    def _request_map(self, snap: Snapshot) -> None:
        if snap.map_key == self._map_wanted:
            return
        self._map_wanted = snap.map_key
        self._map_latest += 1
        job = self._map_latest
        executor = self.scheduler.executor
        if executor is None:
            future: Future = Future()
            try:
                future.set_result(compute_map(snap))
            except Exception as exc:
                future.set_exception(exc)
            self._map_ready(job, snap, future)
            return
        self.map_view.figure.pane.loading = True
        future = executor.submit(compute_map, snap)
        future.add_done_callback(lambda f: self._dispatch(partial(self._map_ready, job, snap, f)))

    def _map_ready(self, job: int, snap: Snapshot, future: Future) -> None:
        if job != self._map_latest:
            return  # a newer map was asked for meanwhile
        self.map_view.figure.pane.loading = False
        try:
            data = future.result()
        except Exception as exc:
            self._map_wanted = None  # the next request tries again
            self.show_messages(
                [f"could not compute the stability map: {type(exc).__name__}: {exc}"]
            )
            return
        with self._held():
            self.map_view.set_map(data, snap.map_key)

    def pick(self, lambda_m: float, chi_bm: float) -> None:
        """Set lambda_M and chi_BM (a click on the map), rounded to the sliders' steps."""
        lam_step = float(self.controls.lambda_m.step)
        chi_step = float(self.controls.chi_bm.step)
        lo, hi = Chain.param.lambda_m.bounds
        lam = min(max(round(lambda_m / lam_step) * lam_step, lo), hi)
        chi = min(max(round(chi_bm / chi_step) * chi_step, 0.0), 1.0)
        with self.hold():
            self.chain.lambda_m = round(lam, 6)
            self.muscle.chi_bm = round(chi, 8)

    def _stamp(self, rid: int, t0: float, snap: Snapshot) -> Snapshot:
        self._t_request = {rid: t0}
        return snap

    @contextmanager
    def hold(self):
        """Change several settings as one request."""
        self._holding = True
        try:
            yield
        finally:
            self._holding = False
        self.request()

    def _dispatch(self, fn: Callable[[], None]) -> None:
        """Run ``fn`` on this session's event loop (from a worker thread)."""
        doc = self._doc
        if doc is None or doc.session_context is None:
            fn()
            return

        def on_loop() -> None:
            from panel.io.state import set_curdoc

            with set_curdoc(doc):
                try:
                    fn()
                except Exception as exc:  # keep the session alive and say what happened
                    log.exception("dashboard update failed")
                    self.show_messages([f"update failed: {type(exc).__name__}: {exc}"])

        try:
            doc.add_next_tick_callback(on_loop)
        except Exception:  # the session has ended; nothing to show
            log.debug("session closed before a result arrived")

    def _set_busy(self, rid: int) -> None:
        self.spinner.visible = True
        doc = self._doc
        if doc is not None and doc.session_context is not None:
            doc.add_timeout_callback(partial(self._overlay_if_busy, rid), _OVERLAY_DELAY_MS)

    def _overlay_if_busy(self, rid: int) -> None:
        if self.scheduler.busy and self.scheduler.latest == rid:
            for pane in self._panes():
                pane.loading = True

    def _panes(self) -> list[Any]:
        return [
            self.force_length.figure.pane,
            self.spectrum.figure.pane,
            self.trajectories.figure.pane,
            self.chain_view.figure.pane,
            self.status,
        ]

    def _documents(self) -> set[Any]:
        figs = (self.force_length, self.spectrum, self.trajectories, self.chain_view, self.map_view)
        return {
            f.document
            for view in figs
            for f in view.figure.bokeh_figures()
            if f.document is not None
        }

    @contextmanager
    def _held(self):
        """One batch of browser events for everything changed inside.

        No ``freeze``: an update replaces data and properties only, never models, and
        Bokeh's unfreeze always walks the whole model graph (tens of ms on this page).
        """
        with ExitStack() as stack:
            for doc in self._documents():
                stack.enter_context(pn.io.hold(doc))
            yield

    def _deliver(self, out: Outcome) -> None:
        """Show one outcome (on the event loop; only the newest request's)."""
        if self._first_pending:
            self._first_pending = False
            if out.error:
                # settings that cannot be computed (from a link): fall back to the defaults
                self.show_messages(
                    [f"could not compute these settings ({out.error}); showing defaults"]
                )
                with self.hold():  # one new request, for the defaults
                    self._reset()
                return
        with self._held():
            self._show(out)

    def _show(self, out: Outcome) -> None:
        try:
            if out.error or out.result is None:
                self.show_messages([f"could not compute these settings: {out.error}"])
                return
            snap = out.snapshot
            self.force_length.update(out.force_length)
            self.spectrum.update(out.spectrum)
            if out.result is not self.current.result:
                self.chain_view.set_run(out.result)
                self.figures_download.visible = False
            self.trajectories.update(out.trajectories, self.chain_view.time)
            self.map_view.mark(snap.lambda_m, snap.chi_bm)
            self.current = out
            t0 = self._t_request.get(out.id)
            self.last_update_ms = None if t0 is None else 1e3 * (time.perf_counter() - t0)
            self.status.object = status_html(out, server_ms=self.last_update_ms)
        finally:
            if not self.scheduler.busy:
                self.spinner.visible = False
                for pane in self._panes():
                    pane.loading = False

    def _on_frame(self, event: Any) -> None:
        self.trajectories.mark(self.chain_view.time)

    # ---- presets, messages --------------------------------------------------------------
    def _reset(self) -> None:
        for obj, cls in ((self.muscle, Muscle), (self.chain, Chain)):
            defaults = {
                k: cls.param[k].default for k in (MUSCLE_FIELDS if cls is Muscle else CHAIN_FIELDS)
            }
            obj.param.update(**defaults)

    def apply_preset(self, settings: dict[str, Any], figure: str | None = None) -> None:
        """Defaults, then ``settings`` (names of Muscle or Chain parameters), one request."""
        with self.hold():
            self._reset()
            for name, value in settings.items():
                target = self.muscle if name in MUSCLE_FIELDS else self.chain
                setattr(target, name, value)
        if figure is not None:
            self.paper.open_figure(figure)

    def show_messages(self, lines: list[str]) -> None:
        if not lines:
            return
        body = "<br>".join(html.escape(line) for line in lines)
        self.messages.object = f"<b>Not applied:</b> {body}"
        self.messages.visible = True

    def clear_messages(self, *_: Any) -> None:
        self.messages.visible = False
        self.messages.object = ""

    # ---- downloads ---------------------------------------------------------------------
    def _build_exports(self) -> None:
        self.csv_download = pn.widgets.FileDownload(
            callback=self._csv,
            filename="muscle-run.csv",
            label="Run as CSV",
            color="default",
            sizing_mode="stretch_width",
        )
        self.netcdf_download = pn.widgets.FileDownload(
            callback=self._netcdf,
            filename="muscle-run.nc",
            label="Run as netCDF",
            color="default",
            sizing_mode="stretch_width",
        )
        self.figures_button = pn.widgets.Button(
            label="Prepare figures (PNG)",
            sizing_mode="stretch_width",
            description="Draws the five live figures with matplotlib, in the background.",
        )
        self.figures_button.on_click(self._prepare_figures)
        self.figures_download = pn.widgets.FileDownload(
            filename="muscle-figures.zip",
            label="Download figures (zip of PNG)",
            color="success",
            visible=False,
            sizing_mode="stretch_width",
        )

    def _csv(self) -> io.StringIO:
        assert self.current.result is not None
        return io.StringIO(export.to_csv(self.current.result))

    def _netcdf(self) -> io.BytesIO:
        assert self.current.result is not None
        return io.BytesIO(export.to_netcdf(self.current.result))

    def _prepare_figures(self, *_: Any) -> None:
        result = self.current.result
        if result is None:
            return
        self.figures_button.loading = True
        self.figures_download.visible = False
        run = self.current.id
        future = export.submit_figures(
            result, self.chain_view.player.value, self.map_view.figure.data
        )
        future.add_done_callback(lambda f: self._dispatch(partial(self._figures_ready, run, f)))

    def _figures_ready(self, run: int, future: Future) -> None:
        self.figures_button.loading = False
        try:
            data = future.result()
        except Exception as exc:
            self.show_messages([f"could not draw the figures: {type(exc).__name__}: {exc}"])
            return
        if run == self.current.id:
            self.figures_download.file = io.BytesIO(data)
            self.figures_download.visible = True

    # ---- layout ------------------------------------------------------------------------
    @property
    def verdict(self) -> str:
        return headline(self.current)

    def sidebar(self) -> list[Any]:
        downloads = pn.Card(
            self.csv_download,
            self.netcdf_download,
            self.figures_button,
            self.figures_download,
            title="Download",
            collapsible=True,
            sizing_mode="stretch_width",
        )
        return [self.presets, self.controls, downloads]

    def main(self) -> list[Any]:
        def card(title: str, *objs: Any, **kw: Any) -> pn.Card:
            opts = {"sizing_mode": "stretch_width", "margin": (6, 6), **kw}
            return pn.Card(
                *objs, title=title, collapsible=False, header_css_classes=["view-title"], **opts
            )

        live_tab = pn.Column(
            pn.Row(
                # the verdict needs less room than the map beside it: a click on the map
                # changes the verdict in view
                card(
                    "(e) Status", self.status, explain(text.STATUS), width=560, sizing_mode="fixed"
                ),
                card("(f) Stability map: click to set λ_M and χ_BM", self.map_view),
                sizing_mode="stretch_width",
            ),
            card("(a) Force-length", self.force_length),
            card("(c) The chain", self.chain_view, explain(text.CHAIN)),
            pn.Row(
                card("(d) Stretch trajectories", self.trajectories),
                card("(b) Eigenvalue spectrum", self.spectrum),
                sizing_mode="stretch_width",
            ),
            sizing_mode="stretch_width",
        )
        tabs = pn.Tabs(
            ("Live", live_tab),
            ("Paper figures", self.paper),
            dynamic=False,
            sizing_mode="stretch_width",
        )
        tabs.param.watch(self._on_tab, "active")
        self.tabs = tabs
        return [pn.Row(self.messages, self._dismiss, sizing_mode="stretch_width"), tabs]

    def _on_tab(self, event: Any) -> None:
        if event.new == 1:
            self.paper.ensure_started()

    def template(self) -> pn.template.BootstrapTemplate:
        sidebar = self.sidebar()
        tmpl = pn.template.BootstrapTemplate(
            title="muscle-core · dynamical stability of skeletal muscle",
            sidebar=sidebar,
            main=self.main(),
            header=[self.spinner],
            sidebar_width=400,
            # Panel's template indicator follows panel.state.busy, which is server-wide
            # (any session's callback spins every user's); self.spinner is this session's.
            busy_indicator=None,
        )
        tmpl.config.raw_css.append(_CSS)
        return tmpl

    def __panel__(self) -> pn.viewable.Viewable:
        sidebar = self.sidebar()
        return pn.Row(pn.Column(*sidebar, width=400), pn.Column(*self.main()))


# Projector-friendly sizes for the page itself (Bokeh text is scaled in live.install).
_CSS = """
body { font-size: 17px; }
.bk-panel-models-layout-Card .card-title, .view-title { font-size: 1.25em; font-weight: 600; }
"""


class PaperFigures(pn.viewable.Viewer):
    """The paper's multi-run figures, recomputed off the event loop on request."""

    def __init__(self, dash: Dashboard, **params: Any) -> None:
        super().__init__(**params)
        self.dash = dash
        self.choice = pn.widgets.RadioButtonGroup(
            label="Figure",
            options=list(PAPER_FIGURES),
            value="Fig. 3",
            color="default",
        )
        self.refresh = pn.widgets.Button(label="Recompute with the current settings")
        self.pane = pn.pane.Bokeh(None, sizing_mode="stretch_width", min_height=420)
        self.caption = pn.pane.HTML("", styles={"font-size": "1.1em"})
        self.choice.param.watch(lambda e: self.open_figure(e.new), "value")
        self.refresh.on_click(lambda _e: self.open_figure(self.choice.value))
        self._latest = 0
        self._started = False

    def open_figure(self, figure: str) -> None:
        """Compute ``figure`` for the current settings in the background, then show it."""
        self._started = True
        if self.choice.value != figure:
            self.choice.value = figure  # its watcher calls show again
            return
        self._latest += 1
        rid = self._latest
        snap = Snapshot.of(rid, self.dash.muscle, self.dash.chain)
        self.pane.loading = True
        executor = self.dash.scheduler.executor
        if executor is None:
            self._ready(rid, figure, _paper_figure(figure, snap))
            return
        future = executor.submit(_paper_figure, figure, snap)
        future.add_done_callback(
            lambda f: self.dash._dispatch(partial(self._collect, rid, figure, f))
        )

    def _collect(self, rid: int, figure: str, future: Future) -> None:
        try:
            model, caption = future.result()
        except Exception as exc:
            self.pane.loading = False
            self.dash.show_messages([f"could not draw {figure}: {type(exc).__name__}: {exc}"])
            return
        self._ready(rid, figure, (model, caption))

    def _ready(self, rid: int, figure: str, made: tuple[Any, str]) -> None:
        if rid != self._latest:
            return  # a newer figure was asked for meanwhile
        model, caption = made
        self.pane.object = model
        self.caption.object = caption
        self.pane.loading = False

    def ensure_started(self) -> None:
        """Compute the first figure when the tab is first opened (not for every page)."""
        if not self._started:
            self._started = True
            self.open_figure(self.choice.value)

    def __panel__(self) -> pn.viewable.Viewable:
        return pn.Column(
            pn.Row(self.choice, self.refresh),
            explain(text.PAPER),
            self.caption,
            self.pane,
            sizing_mode="stretch_width",
        )


def _paper_figure(figure: str, snap: Snapshot) -> tuple[Any, str]:
    """(Bokeh model, caption) of one paper figure for these settings (worker thread)."""
    from muscle_core import figures

    base = snap.build()
    muscle_values = dict(snap.muscle)
    chain_values = dict(snap.chain)

    def run(lambda_m: float, chi: float):
        key = (
            "run",
            tuple({**muscle_values, "chi_bm": chi}.items()),
            tuple({**chain_values, "lambda_m": lambda_m}.items()),
        )
        return RUNS.get(
            key,
            lambda: simulate(
                Chain(
                    Muscle(**{**muscle_values, "chi_bm": chi}),
                    **{**chain_values, "lambda_m": lambda_m},
                )
            ),
        )

    if figure == "Fig. 5b":
        obj = figures.total_for_chis(base.muscle, FIG5B_CHIS)
        caption = "Total force-length curve for χ_BM = " + ", ".join(f"{c:g}" for c in FIG5B_CHIS)
    elif figure == "Fig. 7":
        obj = figures.stretch_panels({f"χ_BM = {c:g}": run(1.15, c) for c in FIG7_CHIS})
        caption = "λ_M = 1.15 for χ_BM = " + ", ".join(f"{c:g}" for c in FIG7_CHIS)
    else:
        chi = STABILISED_CHI if figure == "Fig. 6" else 0.0
        obj = figures.stretch_panels({f"λ_M = {lam:g}": run(lam, chi) for lam in PAPER_LAMBDAS})
        caption = f"χ_BM = {chi:g}; λ_M = " + ", ".join(f"{lam:g}" for lam in PAPER_LAMBDAS)
    model = hv.render(obj, backend="bokeh")
    return model, f"<b>{figure}</b>: {caption}"
