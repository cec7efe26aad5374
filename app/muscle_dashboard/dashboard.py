"""The dashboard's orchestration: model objects, requests, and showing their outcomes.

:class:`Dashboard` owns one :class:`~muscle_core.muscle.Muscle` and one
:class:`~muscle_core.chain.Chain`; the controls edit them, and every change becomes a
numbered request (:class:`~.jobs.Scheduler`) computed off the event loop (a worker
process by default, :func:`~.jobs.default_runs`), within the run budget
(:class:`~.runner.RunBudget`); a superseded run is cancelled. Results come back to the
session's event loop (``Document.add_next_tick_callback``) and are shown only if they
answer the newest request. The views (:mod:`.views`) are separate objects; where they
go is :mod:`.layout`'s business. Only what is on screen is built: the stability map and
the trajectories when their tab is first opened, the paper figures and the downloads
when theirs is, the protocol runs (:mod:`.protocols_view`) when theirs is, the other
settings when their button is pressed.
The stability map depends on neither lambda_M nor chi_BM: it is recomputed (as its own
newest-wins job) only when another of its settings changes, and a click on it sets both.
"""

from __future__ import annotations

import asyncio
import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import Executor
from contextlib import AbstractContextManager, contextmanager, nullcontext
from functools import partial
from typing import Any

import panel as pn
from panel.io.state import set_curdoc
from tornado.ioloop import IOLoop

from muscle_core.chain import Chain
from muscle_core.muscle import Muscle

from . import layout, text, urlstate
from .controls import DRAG_IDLE_S, ModelControls, Presets
from .held import held, track
from .jobs import EXECUTOR, Background, Scheduler, default_runs
from .runner import (
    CHAIN_FIELDS,
    MAPS,
    MUSCLE_FIELDS,
    Outcome,
    Snapshot,
    compute,
    compute_map,
    is_cached,
)
from .status import COMPUTING, headline, status_html
from .views import (
    NOT_APPLIED,
    NOT_COMPUTED,
    RUN_FAILED,
    RUN_STOPPED,
    BusyIndicator,
    ChainView,
    FigureView,
    MapView,
    Messages,
    StatusView,
    TrajectoryView,
)

__all__ = ["Dashboard"]

log = logging.getLogger("muscle_dashboard")

_DEFAULT = object()
_OVERLAY_DELAY_MS = 250  # the busy indicator only for updates slower than this
#: served, a drag's next position waits this long after an answer is shown (s), so that
#: a drag asks for fewer answers than the server could make (a 2-s sweep of lambda_M at
#: N = 17: 27 answers against 38, the plots still following the hand: the longest gap
#: 118 ms against 95). The release is applied at once. Its effect on a drag's latency in
#: the browser is within the machine's spread (benchmarks/browser_ab.py, four runs of
#: 8-12 rounds: chi_BM -3, -26, -23, +35 ms; lambda_M +10, +8, -10, +1 ms).
DRAG_PACE_S = 0.06


def _split_at(out: Outcome) -> float | None:
    """When the run splits (s), if it does: the player's slow motion starts near it."""
    return out.verdict.time_to_split if out.verdict is not None and out.verdict.split else None


def _loop_running() -> bool:
    try:
        asyncio.get_running_loop()
    except RuntimeError:
        return False
    return True


class Dashboard:
    """The whole page's state and behaviour. ``location``: Panel's Location to sync with.

    ``defer_first``: compute settings that are not cached yet on the executor, after the
    page is drawn (default: when served and an executor is set); False computes them
    before drawing, as the in-process tests do. ``defer_figures`` (default: when served):
    the three live figures are built when first asked for, which the page does one per
    turn of the event loop after it is built (:meth:`build_figure`, then the layout's
    ``build_live``): a page's build holds the loop in five shorter steps, and other
    sessions' updates run between them.
    """

    def __init__(
        self,
        *,
        muscle: Muscle | None = None,
        chain: Chain | None = None,
        location: Any = None,
        executor: Executor | object | None = _DEFAULT,
        defer_first: bool | None = None,
        defer_figures: bool | None = None,
    ) -> None:
        self.muscle = muscle if muscle is not None else Muscle()
        self.chain = chain if chain is not None else Chain(self.muscle)
        if self.chain.muscle is not self.muscle:
            self.chain.muscle = self.muscle
        self._doc = pn.state.curdoc
        served = self._doc is not None and self._doc.session_context is not None
        # the session's event loop (Bokeh builds a page on it), for the busy timer and
        # for answers from other threads (_dispatch)
        self._loop = IOLoop.current() if served else None
        self._loop_thread = threading.get_ident()
        # the loop this page was built on, served or not (Panel's /liveness builds the app
        # without a session): answers from other threads are shown there (_dispatch)
        self._home_loop = IOLoop.current() if _loop_running() else None
        self._holding = False
        self._pacing = False  # a drag's answer was just shown (DRAG_PACE_S)
        self._paces = 0  # the newest pace's number (an older timer leaves it alone)
        self._t_request: dict[int, float] = {}
        self.last_update_ms: float | None = None
        self.loading = False
        self.map_loading = False
        self.messages = Messages()
        refusals: list[str] = []
        self._location: Any = None  # written with every result shown, once loaded
        if location is not None and served:
            # the URL is cleaned once the page has loaded (see urlstate), then written
            # with each result shown (in the same message as the views)
            refusals = urlstate.apply(location, self.muscle, self.chain)
            # Panel runs onload callbacks on its thread pool when the server has one
            # (--num-threads; panel/io/state.py _schedule_on_load): the URL is written on
            # the session's loop, under the document lock, as every result's is
            pn.state.onload(lambda: self._dispatch(partial(self._link_url, location)))
        elif location is not None:
            refusals = urlstate.sync(location, self.muscle, self.chain)

        # runs in the worker processes (jobs.default_runs), the rest on the thread pool;
        # an executor given (tests) takes both
        pool: Executor | None = EXECUTOR if executor is _DEFAULT else executor  # type: ignore[assignment]
        runs = default_runs() if executor is _DEFAULT and served else pool
        self.scheduler = Scheduler(self._deliver, executor=runs, dispatch=self._dispatch)
        self.map_jobs = Background(pool, self._dispatch)
        wanted = Snapshot.of(0, self.muscle, self.chain)
        if defer_first is None:
            defer_first = served and runs is not None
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
        #: served: a control shows a change of its setting with the change's answer, in
        #: the answer's message (one PATCH-DOC per move, not the echo and then the views)
        self.echo_with_answer = served
        self.controls = ModelControls(
            self.muscle,
            self.chain,
            refuse=self.show_messages,
            busy=lambda: self.scheduler.busy or (self._pacing and self.controls.dragging()),
            later=lambda: self.echo_with_answer,
            released=self._released,
        )
        self.presets = Presets(self.apply_preset)
        assert first.force_length and first.spectrum and first.result
        # the three live figures: built at once, or (served) one per turn of the loop
        # after the page (build_figure, then layout.main's build_live)
        self._force_length: FigureView | None = None
        self._spectrum: FigureView | None = None
        self._chain_view: ChainView | None = None
        self.defer_figures = served if defer_figures is None else defer_figures
        #: set by the layout when the figures wait: puts them on the page
        self.build_live: Callable[[], None] | None = None
        if not self.defer_figures:
            self._build_figures()
        self.status = StatusView(
            COMPUTING if self._first_pending else status_html(first),
            layout.HEADERS["status"],
            text.STATUS,
            layout.STATUS_WIDTH,
        )
        # this session's own busy indicator (Panel's template indicator follows
        # panel.state.busy, which is server-wide: any session's callback spins every user's)
        self.spinner = BusyIndicator()
        # the Panel panes that hold the views (set by the layout), for the loading overlay
        self.panes: list[Any] = []
        self.map_pane: Any = None
        # built when first shown (layout's lazy cards and tabs)
        self._trajectories: TrajectoryView | None = None
        #: the map and the trajectories are on a tab not shown: they are brought up to
        #: date when it is shown again (show_tab), not with every answer and frame
        self._map_tab_hidden = False
        self._map: MapView | None = None
        self._map_key: Any = None
        self._paper: Any = None
        self.paper_figure = "Fig. 3"
        self._downloads: Any = None
        self._protocols: Any = None
        self.muscle.param.watch(self._changed, list(MUSCLE_FIELDS))
        self.chain.param.watch(self._changed, list(CHAIN_FIELDS))
        self.show_messages(refusals)
        if served:
            self._doc.on_session_destroyed(self.release)
            track(self._doc)
        if self._first_pending:
            self.spinner.visible = True
            self._set_loading(True)
            self.request()

    def _link_url(self, location: Any) -> None:
        self._location = location
        urlstate.write(location, self.muscle, self.chain)

    def release(self, *_: Any) -> None:
        """An ended session: nothing process-wide refers to this dashboard any more."""
        if self._chain_view is not None:
            self._chain_view.on_frame.clear()

    # ---- the live figures ---------------------------------------------------------------
    #: the live figures that build_figure makes, one a call
    LIVE_FIGURES = 3

    def build_figure(self) -> bool:
        """Build the first of the live figures (a) force-length, (b) the spectrum and (c)
        the chain that is not built yet, of what is shown; False if none was missing.
        Served, the page builds one per turn of the event loop (app/main.py)."""
        out = self.current
        assert out.force_length and out.spectrum and out.result
        if self._force_length is None:
            self._force_length = FigureView(
                out.force_length, text.FORCE_LENGTH, layout.HEADERS["force_length"]
            )
        elif self._spectrum is None:
            self._spectrum = FigureView(
                out.spectrum,
                text.SPECTRUM,
                layout.HEADERS["spectrum"],
                title_chars=layout.SIDE_TITLE_CHARS,
                title_lines=layout.SIDE_TITLE_LINES,
                sizing_mode=None,
                width=layout.SPECTRUM_WIDTH,
            )
        elif self._chain_view is None:
            self._chain_view = ChainView(
                out.result, layout.HEADERS["chain"], text.CHAIN, split_at=_split_at(out)
            )
            self._chain_view.on_frame.append(self._on_frame)
        else:
            return False
        return True

    def _build_figures(self) -> None:
        while self.build_figure():
            pass

    @property
    def figures_built(self) -> bool:
        return self._chain_view is not None

    def _figures(self) -> tuple[FigureView, FigureView, ChainView]:
        """The three live figures, built now if they wait (served: until the next tick)."""
        if self._chain_view is None:
            self._build_figures()
        assert self._force_length and self._spectrum and self._chain_view
        return self._force_length, self._spectrum, self._chain_view

    @property
    def force_length(self) -> FigureView:
        return self._figures()[0]

    @property
    def spectrum(self) -> FigureView:
        return self._figures()[1]

    @property
    def chain_view(self) -> ChainView:
        return self._figures()[2]

    # ---- views built on first use -----------------------------------------------------
    @property
    def trajectories(self) -> TrajectoryView:
        """(d), built on first use from what is on screen."""
        if self._trajectories is None:
            assert self.current.trajectories is not None
            self._trajectories = TrajectoryView(
                self.current.trajectories,
                text.TRAJECTORIES,
                time=self.chain_view.time,
                header=layout.HEADERS["trajectories"],
            )
        return self._trajectories

    @property
    def map_view(self) -> MapView:
        """(f), built on first use. The map depends on neither lambda_M nor chi_BM and is
        cached process-wide; one not cached yet is computed off the event loop while the
        default settings' map is shown (the other settings' map replaces it when done)."""
        if self._map is None:
            wanted = Snapshot.of(self.scheduler.latest, self.muscle, self.chain)
            executor = self.map_jobs.executor
            snap = wanted
            if executor is not None and wanted.map_key not in MAPS:
                snap = Snapshot.of(0, Muscle(), Chain())
            messages: list[str] = []
            try:
                data = compute_map(snap)
            except Exception as exc:  # keep the session: show the default muscle's map
                messages.append(
                    f"could not compute the stability map ({type(exc).__name__}: {exc})"
                )
                snap = Snapshot.of(0, Muscle(), Chain())
                data = compute_map(snap)
            shown = self.current.snapshot
            self._map = MapView(
                data,
                text.MAP,
                self.pick,
                key=snap.map_key,
                current=(shown.lambda_m, shown.chi_bm),
                header=layout.HEADERS["map"],
            )
            self._map_key = snap.map_key
            self.show_messages(messages)
            if snap.map_key != wanted.map_key and not messages:
                self._request_map(wanted)
        return self._map

    @property
    def paper(self) -> Any:
        """The "Paper figures" tab, built when first opened."""
        if self._paper is None:
            from .paper_figures import PaperFigures

            self._paper = PaperFigures(self)
        return self._paper

    @property
    def downloads(self) -> Any:
        if self._downloads is None:
            from .downloads import Downloads

            self._downloads = Downloads(self)
        return self._downloads

    @property
    def protocols(self) -> Any:
        """The "Protocols" tab (:mod:`.protocols_view`), built when first opened."""
        if self._protocols is None:
            from .protocols_view import ProtocolsView

            self._protocols = ProtocolsView(self)
        return self._protocols

    def built_views(self) -> dict[str, Any]:
        """The views that exist now, by name."""
        views: dict[str, Any] = {
            "force_length": self.force_length,
            "spectrum": self.spectrum,
            "chain": self.chain_view,
        }
        if self._trajectories is not None:
            views["trajectories"] = self._trajectories
        if self._map is not None:
            views["map"] = self._map
        return views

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
        if self._map is not None:
            self._request_map(Snapshot.of(rid, self.muscle, self.chain))
        return rid

    def _stamp(self, rid: int, t0: float, snap: Snapshot) -> Snapshot:
        self._t_request = {rid: t0}
        return snap

    # ---- the stability map: its own job, only when its settings change ----------------
    def _request_map(self, snap: Snapshot) -> None:
        if snap.map_key == self._map_key:
            return
        self._map_key = snap.map_key
        assert self._map is not None
        self._map_loading(self.map_jobs.executor is not None)
        self.map_jobs.submit(
            compute_map,
            snap,
            done=partial(self._map_ready, snap),
            failed=self._map_failed,
        )

    def _map_loading(self, on: bool) -> None:
        self.map_loading = on
        if self.map_pane is not None:
            self.map_pane.loading = on

    def _map_ready(self, snap: Snapshot, data: Any) -> None:
        assert self._map is not None
        self._map_loading(False)
        with self._held():
            self._map.set_map(data, snap.map_key)

    def _map_failed(self, exc: BaseException) -> None:
        assert self._map is not None
        self._map_loading(False)
        self._map_key = None  # the next request tries again
        self.show_messages(
            [f"the stability map: {type(exc).__name__}: {exc}"], heading=NOT_COMPUTED
        )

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
        """Run ``fn`` on this session's event loop (from any thread)."""
        doc = self._doc
        if doc is None or doc.session_context is None:
            home = self._home_loop
            if home is not None and threading.get_ident() != self._loop_thread:
                # a run's future of a page without a session (the /liveness check's): not
                # on the worker pool's thread, where it ran beside the loop's page builds
                # and flipped Bokeh's process-wide validation switch (LiveFigure.show)
                home.add_callback(fn)
            else:
                fn()
            return

        def on_loop() -> None:
            try:
                fn()
            except Exception as exc:  # keep the session alive and say what happened
                self._failed(exc)

        def schedule() -> None:
            try:
                doc.add_next_tick_callback(on_loop)
            except Exception:  # the session has ended; nothing to show
                log.debug("session closed before a result arrived")

        if self._loop is None or threading.get_ident() == self._loop_thread:
            schedule()
        else:
            # From another thread (a run's future, Panel's onload), the document is only
            # touched on its loop. Seen before this: a first page at N = 200 whose run
            # was never collected (no answer to any later move, the worker idle) in 3 of
            # some 13 benchmark runs on a server that had just served another session;
            # suspected: Bokeh's held events (the loop's pn.io.hold during an update) are
            # read and reset without a lock, and a callback added from a thread then can
            # be lost. Not confirmed, not reported upstream.
            self._loop.add_callback(schedule)

    def in_turns(
        self,
        steps: list[Callable[[], object]],
        around: Callable[[], AbstractContextManager[Any]] = nullcontext,
    ) -> None:
        """Run ``steps`` in order, one per turn of the event loop: the I/O that is ready
        meanwhile (other sessions' messages) is handled between them (a timer's callback
        runs after it; a next-tick callback before). Each runs inside ``around()``.

        Served, the steps hold this page's document lock from the first to the last, and
        Bokeh answers the browser's pull under that lock: the pulled page holds what the
        steps made, which therefore need not be sent (:func:`.held.unseen`)."""
        if not steps:
            return
        context = None if self._doc is None else self._doc.session_context
        if self._loop is not None and context is not None:
            self._loop.spawn_callback(
                context.with_locked_document, partial(self._steps, steps, around)
            )
            return
        first, rest = steps[0], steps[1:]
        if self._loop is None:
            try:
                with around():
                    first()
            finally:
                self.in_turns(rest, around)
            return

        def step() -> None:
            try:
                with around():
                    first()
            finally:  # a step that fails (reported by _dispatch) leaves the others to run
                if rest:
                    assert self._loop is not None
                    self._loop.call_later(0.0, partial(self.in_turns, rest, around))

        self._dispatch(step)

    async def _steps(
        self,
        steps: list[Callable[[], object]],
        around: Callable[[], AbstractContextManager[Any]],
        doc: Any,
    ) -> None:
        with set_curdoc(doc):
            for k, step in enumerate(steps):
                if k:
                    # a timer, not a bare yield: the loop reads the sockets that are ready
                    # before it runs timers, and a yielded task before both
                    await asyncio.sleep(1e-6)
                try:
                    with around():  # never across the await: other sessions' checks stay on
                        step()
                except Exception as exc:  # keep the session: report it, build the rest
                    self._failed(exc)

    def _failed(self, exc: Exception) -> None:
        """A callback of this page failed: logged, and said on the page."""
        log.exception("dashboard update failed")
        self.show_messages([f"update failed: {type(exc).__name__}: {exc}"], heading=NOT_COMPUTED)

    def _set_busy(self, rid: int) -> None:
        if self._loop is not None:
            # an answer within the delay is feedback enough: no busy messages for it. A
            # plain timer on the loop: a Bokeh timeout callback (add_timeout_callback) cost
            # its registration and a run under the document lock on every move, though
            # most answers come within the delay
            self._loop.call_later(_OVERLAY_DELAY_MS / 1e3, partial(self._overlay_due, rid))
        else:
            self.spinner.visible = True

    def _overlay_due(self, rid: int) -> None:
        if self.scheduler.busy and self.scheduler.latest == rid:
            self._dispatch(partial(self._overlay_if_busy, rid))  # under the document lock

    def _overlay_if_busy(self, rid: int) -> None:
        # the spinner only: Panel's loading overlay on the views costs 5-10 ms of server
        # CPU per update (CSS classes and stylesheets on every model, on and off), which
        # a busy class pays on every update; it covers the views of the first page only
        if self.scheduler.busy and self.scheduler.latest == rid:
            self.spinner.visible = True

    def _set_loading(self, on: bool) -> None:
        """The loading overlay over the views (the layout's panes)."""
        if on == self.loading:
            return
        self.loading = on
        for pane in self.panes:
            pane.loading = on

    @contextmanager
    def _held(self):
        """One message to the browser for everything changed inside, none lost (held.py)."""
        with held(self._doc):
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
        if self.scheduler.busy:
            return
        if self._loop is not None and self.controls.dragging():
            # the hand is still on a slider: its newest position after DRAG_PACE_S
            self._pacing = True
            self._paces += 1
            paced = partial(self._paced, self._paces)
            self._loop.call_later(DRAG_PACE_S, partial(self._dispatch, paced))
            # a release that sends nothing (where the previous one was) ends the drag
            # once the hand rests: the address of what is on screen then
            rested = partial(self._dispatch, self._drag_rested)
            self._loop.call_later(DRAG_IDLE_S + DRAG_PACE_S, rested)
        else:
            self.controls.flush()  # a slider dragged meanwhile: its newest position

    def _drag_rested(self) -> None:
        if not self.controls.dragging():
            self._released()

    def _paced(self, pace: int) -> None:
        if pace != self._paces:
            return  # a newer answer's pace is on
        self._pacing = False
        if not self.scheduler.busy:
            self.controls.flush()

    def _show(self, out: Outcome) -> None:
        try:
            self.controls.refresh_stale()  # the controls' echo of the settings, in this message
            if out.error or out.result is None:
                # not a refused value ("Not applied:"): these settings were applied
                self.show_messages([f"these settings: {out.error}"], heading=NOT_COMPUTED)
                return
            # a message about an earlier run is stale beside this one (a refusal of a
            # typed value stays until dismissed)
            self.messages.clear_about_runs()
            self.force_length.update(out.force_length)
            self.spectrum.update(out.spectrum)
            if out.result is not self.current.result:
                self.chain_view.set_run(out.result, split_at=_split_at(out))
                if self._downloads is not None:
                    self._downloads.run_changed()
            self.current = out
            if not self._map_tab_hidden:
                self._follow_map_tab()
            t0 = self._t_request.get(out.id)
            self.last_update_ms = None if t0 is None else 1e3 * (time.perf_counter() - t0)
            self.status.show(status_html(out, server_ms=self.last_update_ms))
            if not self.controls.moving() and not self.controls.dragging():
                # not during a drag: each new address is a pushState in the browser (a
                # history entry, and 3-7 ms of the page's main thread with the style
                # recalculation it causes), and the release or its answer writes it
                self._write_url()
            if out.stopped:
                self.show_messages([out.stopped_text], heading=RUN_STOPPED)
            elif out.verdict is not None and out.verdict.state == "failed":
                self.show_messages([out.result.message], heading=RUN_FAILED)
        finally:
            if not self.scheduler.busy:
                self.spinner.visible = False
                self._set_loading(False)

    def _write_url(self) -> None:
        if self._location is not None:
            urlstate.write(self._location, self.muscle, self.chain)

    def _released(self) -> None:
        """The hand let go of a slider: the address of the answer on screen, unless an
        answer is still in work or waits (it writes the address when shown)."""
        if not self.scheduler.busy and not self.controls.moving():
            with self._held():
                self._write_url()

    def _on_frame(self, time_s: float) -> None:
        if self._trajectories is not None and not self._map_tab_hidden:
            self._trajectories.mark(time_s)

    def _follow_map_tab(self) -> None:
        """The map's marker and the trajectories of what is on screen (if built)."""
        out = self.current
        if self._trajectories is not None:
            self._trajectories.update(out.trajectories, self.chain_view.time)
        if self._map is not None:
            self._map.mark(out.snapshot.lambda_m, out.snapshot.chi_bm)

    def show_tab(self, index: int, map_tab: int = layout.MAP_TAB) -> None:
        """Tab ``index`` is shown now (the layout's tabs; ``map_tab`` holds the map and the
        trajectories). Leaving that tab stops their updates; coming back brings them up to
        date in one message."""
        hidden = index != map_tab
        if self._map_tab_hidden and not hidden:
            with self._held():
                self._map_tab_hidden = False
                self._follow_map_tab()
        self._map_tab_hidden = hidden

    # ---- presets, messages --------------------------------------------------------------
    def _reset(self) -> None:
        for obj, cls, names in (
            (self.muscle, Muscle, MUSCLE_FIELDS),
            (self.chain, Chain, CHAIN_FIELDS),
        ):
            obj.param.update(**{k: cls.param[k].default for k in names})

    def apply_preset(self, settings: dict[str, Any], figure: str | None = None) -> None:
        """Defaults, then ``settings`` (names of Muscle or Chain parameters), one request."""
        with self.hold():
            self._reset()
            for name, value in settings.items():
                target = self.muscle if name in MUSCLE_FIELDS else self.chain
                setattr(target, name, value)
        if figure is not None:
            self.paper_figure = figure  # what the paper tab shows when it is opened
            if self._paper is not None:
                self._paper.open_figure(figure)

    def show_messages(self, lines: list[str], heading: str = NOT_APPLIED) -> None:
        self.messages.show(lines, heading)

    def clear_messages(self, *_: Any) -> None:
        self.messages.clear()

    # ---- the page ------------------------------------------------------------------------
    @property
    def verdict(self) -> str:
        return headline(self.current)

    def sidebar(self) -> list[Any]:
        return layout.sidebar(self)

    def main(self) -> list[Any]:
        return layout.main(self)

    def template(self) -> pn.template.BaseTemplate:
        return layout.template(self)

    def __panel__(self) -> pn.viewable.Viewable:
        return layout.page(self)
