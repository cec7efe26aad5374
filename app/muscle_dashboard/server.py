"""Process-wide tuning for a server that holds a whole class's sessions.

Garbage collection. A page open allocates tens of thousands of container objects that
live as long as the session; CPython's full collection scans every tracked object, and
with a class connected that is most of the heap (each page open then pays for all the
others). So, after the first page (imports done, shared caches warm), the objects alive
are frozen (``gc.freeze``: never scanned again) and automatic full collections are
switched off (a generation-2 threshold no count reaches): young collections still free
what dies young (an update's garbage). What a session leaves behind when it ends is
collected by an explicit full collection (:func:`_collect`), run from a periodic check
once enough sessions have ended since the last one (a fifth of those alive, at least
:data:`MIN_ENDED`), or every :data:`MAX_INTERVAL_S` seconds at the latest. The effect
is measured by benchmarks/classroom.py (README); ``MUSCLE_DASHBOARD_GC=default`` keeps
Python's own settings.

Writes to closed connections. Panel (1.9.4) writes a message as several websocket
frames; when the peer has gone, a later frame's write raises and the futures of the
earlier frames are dropped unretrieved, so asyncio logs each at garbage collection as
"Task exception was never retrieved" with a traceback. A student closing a tab during
an update is routine, so the loop's exception handler (:func:`quiet_closed_writes`)
logs those as one INFO line and passes every other error on
(docs/upstream-panel-write-futures.md).

Document validation. Bokeh checks every new document's models for consistency
(``settings.perform_document_validation``, BOKEH_VALIDATE_DOC): the first page of the
process is checked, and since every page is built by the same code, the others are not.
For the same reason a page after the first is built without Bokeh's check of each
property value against its type (:func:`property_checks`: Bokeh's own switch,
``bokeh.core.property.validation.validate``); values set after the build, a move's and
a browser's, are checked as before, and nothing is serialised inside the blocks it covers
(Bokeh 3.9 then sends data-spec fields as values: docs/upstream-bokeh-validate-dataspec.md).
Served, pages interleaved with those of the commit before (classroom.py --only pages,
16 each, results/classroom_pages29_checks.json): 0.217 s of server CPU with the checks,
0.202 s without (the smallest Panel page 0.109 s); in three more interleaved runs of
12, 12 and 20 pages, 0.345 / 0.279, 0.222 / 0.211 and 0.204 / 0.185 s.
MUSCLE_DASHBOARD_VALIDATE=1 keeps the checks on every page.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import logging
import os
import time
from collections.abc import Callable
from contextlib import AbstractContextManager
from typing import Any

__all__ = [
    "GC_THRESHOLDS",
    "page_built",
    "property_checks",
    "quiet_closed_writes",
    "session_ended",
]

log = logging.getLogger("muscle_dashboard")

#: (generation 0, 1, 2) thresholds once tuned; Python's own are (700, 10, 10). No count
#: reaches the third: full collections are the periodic check's.
GC_THRESHOLDS = (10_000, 10, 2**30)
#: the periodic check's period, and the most time between two full collections, s
CHECK_PERIOD_S = 30.0
MAX_INTERVAL_S = 900.0
#: a full collection once this many sessions (and a fifth of those alive) have ended
MIN_ENDED = 5

_state: dict[str, Any] = {"tuned": False, "gc": False, "ended": 0, "alive": 0, "last": 0.0}


def page_built() -> None:
    """Call after each page is built; the first call tunes the process."""
    _state["alive"] += 1
    if _state["tuned"]:
        return
    _state["tuned"] = True
    _warm_workers()
    try:
        quiet_closed_writes(asyncio.get_running_loop())
    except RuntimeError:  # no loop running here (a page built outside a server)
        pass
    from bokeh.settings import settings

    if os.environ.get("BOKEH_VALIDATE_DOC") is None:
        settings.perform_document_validation.set_value(False)
    mode = os.environ.get("MUSCLE_DASHBOARD_GC", "tuned").strip().lower()
    if mode == "default":
        return
    if mode != "tuned":
        log.error("MUSCLE_DASHBOARD_GC must be one of tuned, default; got %r (using tuned)", mode)
    gc.collect()
    gc.freeze()
    gc.set_threshold(*GC_THRESHOLDS)
    _state["gc"] = True
    _state["last"] = time.monotonic()
    from tornado.ioloop import PeriodicCallback

    PeriodicCallback(_check, CHECK_PERIOD_S * 1e3).start()


def property_checks() -> Callable[[], AbstractContextManager[Any]]:
    """What a page's build runs inside, decided when the page starts: Bokeh's property
    checks as usual for the process's first page (and with MUSCLE_DASHBOARD_VALIDATE=1),
    switched off for the later ones (module). Call the result for each part of the build:
    ``with checks(): ...``."""
    if not _state["tuned"] or os.environ.get("MUSCLE_DASHBOARD_VALIDATE", "").strip() == "1":
        return contextlib.nullcontext
    from bokeh.core.property.validation import validate

    return lambda: validate(False)


def quiet_closed_writes(loop: asyncio.AbstractEventLoop) -> None:
    """Make ``loop`` log a never-retrieved write to a closed websocket as one INFO line;
    every other context goes to the handler that was there (or asyncio's default)."""
    from tornado.iostream import StreamClosedError
    from tornado.websocket import WebSocketClosedError

    previous = loop.get_exception_handler()
    if getattr(previous, "quiets_closed_writes", False):
        return

    def handler(loop: asyncio.AbstractEventLoop, context: dict[str, Any]) -> None:
        exc = context.get("exception")
        if isinstance(exc, (WebSocketClosedError, StreamClosedError)) and isinstance(
            context.get("future"), asyncio.Future
        ):
            log.info("a message to a closed connection was dropped (%s)", type(exc).__name__)
            return
        if previous is not None:
            previous(loop, context)
        else:
            loop.default_exception_handler(context)

    handler.quiets_closed_writes = True  # type: ignore[attr-defined]
    loop.set_exception_handler(handler)


def _warm_workers() -> None:
    """Start the compute worker processes now (importing the solver takes a second or
    two), with a run of the default settings: the first student's move is then fast."""
    from muscle_core.chain import Chain
    from muscle_core.muscle import Muscle

    from . import jobs, runner

    runs = jobs.default_runs()
    if isinstance(runs, jobs.ProcessWork):
        runs.start(runner.Snapshot.of(0, Muscle(), Chain()))


def session_ended(*_: Any) -> None:
    """Call when a session is destroyed (its garbage waits for the next full collection)."""
    _state["ended"] += 1
    _state["alive"] = max(0, _state["alive"] - 1)


def _check() -> None:
    ended, alive = _state["ended"], _state["alive"]
    due = ended >= max(MIN_ENDED, alive // 5)
    stale = ended > 0 and time.monotonic() - _state["last"] > MAX_INTERVAL_S
    if due or stale:
        _collect()


def _collect() -> None:
    t0 = time.perf_counter()
    freed = gc.collect()
    log.info(
        "full garbage collection after %d ended sessions: %d objects in %.0f ms",
        _state["ended"], freed, 1e3 * (time.perf_counter() - t0),
    )  # fmt: skip
    _state["ended"] = 0
    _state["last"] = time.monotonic()
