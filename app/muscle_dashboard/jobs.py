"""When and where the dashboard's work runs: off the event loop, newest request wins.

* :class:`Newest` numbers the requests of one kind and says whether an answer is the
  newest one's: the one rule behind every kind of background work of a session (the
  views' run, the stability map, the paper figures, the PNG zip). A stale answer is
  never shown.
* :class:`Background` runs one kind of job on the shared thread pool and hands its
  result to the session's event loop (``dispatch``), newest only.
* :class:`Scheduler` is the views' run: at most one at a time per session, only the
  newest waiting request kept, and a running request that a newer one supersedes is
  asked to stop (its cancel flag), so that the worker is free for the newest; a worker
  does not start a request that was superseded while it waited in the queue. A setting
  this server process has answered before (for any session) is read from its caches
  on the event loop (0.04 ms) instead of a round trip to a worker.
* Where the runs go: :class:`ProcessWork`, worker processes (MUSCLE_DASHBOARD_PROCESSES;
  default two where the server may use two or more cores, else one; 0 = the thread
  pool). The solver's callbacks are Python, so threads of one process share one core
  through the GIL: measured, two solver threads and the event loop gave 30 updates/s at
  31 ms of CPU each, on one core (benchmarks/classroom.py, rate). Worker processes
  compute beside the event loop, which serves pages and patches; with two, one slow
  setting (a split at N = 200 can take 0.5 s) does not hold up the others' runs (a class
  of 60 after arrival: update p95 0.11 s with two workers, 0.22 s with one).

``executor=None`` computes synchronously (tests, benchmarks).
"""

from __future__ import annotations

import itertools
import logging
import os
import signal
import site
import sys
import threading
from collections.abc import Callable, Mapping
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from . import runner
from .runner import Outcome, Snapshot, compute

__all__ = ["EXECUTOR", "Background", "Newest", "ProcessWork", "Scheduler", "default_runs"]

log = logging.getLogger("muscle_dashboard")

#: shared by every session of this server process: the stability map, the paper
#: figures, and the runs when no worker process is used
EXECUTOR = ThreadPoolExecutor(max_workers=2, thread_name_prefix="muscle-dashboard")
_APP_DIR = str(Path(__file__).resolve().parent.parent)

Dispatch = Callable[[Callable[[], None]], None]


def _inline(fn: Callable[[], None]) -> None:
    fn()


class Newest:
    """Request numbers of one kind of work; only the newest request's answer is shown."""

    def __init__(self) -> None:
        self.latest = 0
        self.shown = 0
        self.superseded = 0

    def ticket(self) -> int:
        """Number a new request (it supersedes every earlier one)."""
        self.latest += 1
        return self.latest

    def current(self, ticket: int) -> bool:
        """Whether ``ticket`` is still the newest request."""
        return ticket == self.latest

    def accept(self, ticket: int) -> bool:
        """True (once) if the answer to ``ticket`` is to be shown; counts the others."""
        if ticket != self.latest or ticket <= self.shown:
            self.superseded += 1
            return False
        self.shown = ticket
        return True


class Background:
    """One kind of background job of one session, newest request wins.

    ``submit(fn, *args, done=..., failed=...)`` runs ``fn(*args)`` on the executor; on
    the session's event loop, ``done(result)`` or ``failed(exc)`` is called if no newer
    job of this kind was submitted meanwhile.
    """

    def __init__(self, executor: Executor | None, dispatch: Dispatch | None = None) -> None:
        self.executor = executor
        self.dispatch = dispatch or _inline
        self.newest = Newest()

    @property
    def busy(self) -> bool:
        return self.newest.shown < self.newest.latest

    def submit(
        self,
        fn: Callable[..., Any],
        *args: Any,
        done: Callable[[Any], None],
        failed: Callable[[BaseException], None],
    ) -> int:
        ticket = self.newest.ticket()
        if self.executor is None:
            future: Future = Future()
            try:
                future.set_result(fn(*args))
            except Exception as exc:
                future.set_exception(exc)
            self._finish(ticket, future, done, failed)
            return ticket
        return self.follow(self.executor.submit(fn, *args), done=done, failed=failed, ticket=ticket)

    def follow(
        self,
        future: Future,
        *,
        done: Callable[[Any], None],
        failed: Callable[[BaseException], None],
        ticket: int | None = None,
    ) -> int:
        """As :meth:`submit`, for a job already started elsewhere (a worker process)."""
        ticket = self.newest.ticket() if ticket is None else ticket
        future.add_done_callback(
            lambda f: self.dispatch(lambda: self._finish(ticket, f, done, failed))
        )
        return ticket

    def _finish(self, ticket: int, future: Future, done, failed) -> None:
        if not self.newest.accept(ticket):
            return  # a newer job of this kind was asked for meanwhile
        try:
            result = future.result()
        except Exception as exc:
            failed(exc)
            return
        done(result)


def _start_worker(app_dir: str, flags: Any) -> None:
    # Ctrl-C in the server's terminal reaches its whole process group: the server stops
    # its workers itself, and a worker interrupted in its start printed a traceback
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    site.addsitedir(app_dir)  # this package, importable in a spawned process
    runner.worker_start(flags)


#: The lab image sets these for the server (Dockerfile: freed memory goes back to the
#: system). They also fix glibc's mmap threshold at 128 kB, which switches off its
#: adaptive threshold: then every array of a run at N = 200 (the 201 x 400 solution is
#: 643 kB) is a fresh mapping whose pages fault in. A worker holds little (its caches are
#: 4 MiB) and runs one solve after another, so it keeps glibc's defaults. Worker CPU per
#: run at N = 200: 39.5 -> 30.6 and 38.4 -> 28.0 ms (medians of 46 settings, a worker of
#: each kind, interleaved, two runs); worker RSS 194.6 -> 197.4 MB.
WORKER_UNSET = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_")


class ProcessWork:
    """Runs :func:`~.runner.compute` in ``processes`` spawned worker processes.

    ``start(snap)`` returns the future of its outcome and a function that cancels it:
    each job has a byte of shared memory that the run's cancel hook reads (a
    ``threading.Event`` cannot cross processes). Spawned, not forked: the server has
    threads. The workers import muscle_core and this package's runner, never Panel.
    """

    SLOTS = 4096

    def __init__(self, processes: int = 1) -> None:
        self.processes = processes
        self.flags = get_context("spawn").RawArray("b", self.SLOTS)
        self._slots = itertools.count()
        self.pool = self._spawn()

    def _spawn(self) -> ProcessPoolExecutor:
        """A pool with every worker started now. A spawned child imports what its
        parent's ``sys.path`` reaches at the moment it is started, and the pool starts
        its workers on demand: one started later, when this package's directory is no
        longer on the path (Panel puts it there while it runs the app's code), could not
        load its initializer and would break the pool. So the directory is put on the
        path for the start of the workers only, and all of them are started at once."""
        pool = ProcessPoolExecutor(
            max_workers=self.processes,
            mp_context=get_context("spawn"),
            initializer=_start_worker,
            initargs=(_APP_DIR, self.flags),
        )
        added = _APP_DIR not in sys.path
        if added:
            sys.path.append(_APP_DIR)
        # a worker starts with glibc's own malloc thresholds (see WORKER_UNSET)
        unset = {k: os.environ.pop(k) for k in WORKER_UNSET if k in os.environ}
        try:
            for _ in range(self.processes):
                pool.submit(os.getpid)  # each submit starts a worker while none is idle
        finally:
            os.environ.update(unset)
            if added:
                sys.path.remove(_APP_DIR)
        return pool

    def start(self, snap: Snapshot) -> tuple[Future, Callable[[], None]]:
        # columns this process holds are not sent back (runner.adopt puts them in)
        lean = snap.force_length_key in runner.MUSCLE_FACTS
        return self._submit(runner.worker_compute, snap, lean)

    def call(self, fn: Callable[..., Any], *args: Any) -> tuple[Future, Callable[[], None]]:
        """``fn(*args, cancel)`` in a worker process, and a function that cancels it:
        ``cancel()`` is True once it has been called. ``fn`` must be importable there
        without Panel (e.g. :func:`.protocol_runs.compute_protocol`)."""
        return self._submit(runner.worker_call, fn, *args)

    def _submit(self, fn: Callable[..., Any], *args: Any) -> tuple[Future, Callable[[], None]]:
        """``fn(first, slot, *rest)``: the job's cancel flag is the byte of ``slot``."""
        slot = next(self._slots) % self.SLOTS
        self.flags[slot] = 0
        first, *rest = args
        try:
            future = self.pool.submit(fn, first, slot, *rest)
        except BrokenProcessPool:
            # a worker died (killed, out of memory): the class keeps a server that computes
            log.error("a dashboard worker process died; starting the workers again")
            self.pool.shutdown(wait=False, cancel_futures=True)
            self.pool = self._spawn()
            future = self.pool.submit(fn, first, slot, *rest)
        return future, lambda: self.flags.__setitem__(slot, 1)


_RUNS: dict[str, Any] = {}


def default_processes() -> int:
    """Two worker processes where this process may run on two or more cores, else one."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    return 2 if cores >= 2 else 1


def default_runs(env: Mapping[str, str] = os.environ) -> ProcessWork | Executor:
    """Where a server's runs go: worker processes (MUSCLE_DASHBOARD_PROCESSES, default
    :func:`default_processes`), or the thread pool for 0; one per server process, started
    on first use."""
    if "runs" in _RUNS:
        return _RUNS["runs"]
    fallback = default_processes()
    raw = env.get("MUSCLE_DASHBOARD_PROCESSES", "").strip() or str(fallback)
    try:
        n = int(raw)
        if not 0 <= n <= 16:
            raise ValueError
    except ValueError:
        log.error(
            "MUSCLE_DASHBOARD_PROCESSES must be a whole number in [0, 16]; got %r (using %d)",
            raw, fallback,
        )  # fmt: skip
        n = fallback
    runs: ProcessWork | Executor = ProcessWork(n) if n > 0 else EXECUTOR
    _RUNS["runs"] = runs
    return runs


class Scheduler:
    """The views' run: numbered requests, one at a time, newest wins, superseded runs stop.

    ``submit(make)`` numbers a new request and calls ``make(id)`` for its snapshot. If a
    run is in flight the snapshot waits (replacing any older waiting one) and the run in
    flight is asked to stop; when it ends, its outcome is delivered only if it answers
    the newest request, then the waiting snapshot starts. ``dispatch`` moves a finished
    future back to the page's event loop.
    """

    def __init__(
        self,
        deliver: Callable[[Outcome], None],
        *,
        executor: Executor | ProcessWork | None = EXECUTOR,
        dispatch: Dispatch | None = None,
        work: Callable[[Snapshot, threading.Event], Outcome] = compute,
    ) -> None:
        self.deliver = deliver
        self.executor = executor
        self.dispatch = dispatch or _inline
        self.work = work
        self.newest = Newest()
        self._running: tuple[Snapshot, Callable[[], None]] | None = None
        self._waiting: Snapshot | None = None
        self._retried = -1  # the id of the snapshot last run again after its worker died

    @property
    def latest(self) -> int:
        return self.newest.latest

    @property
    def superseded(self) -> int:
        return self.newest.superseded

    @property
    def busy(self) -> bool:
        return self._running is not None or self._waiting is not None

    def submit(self, make: Callable[[int], Snapshot]) -> int:
        """Number a new request, make its snapshot and run it (or let it wait)."""
        snap = make(self.newest.ticket())
        idle = self._running is None and self._waiting is None
        if self.executor is None or (
            idle and isinstance(self.executor, ProcessWork) and runner.is_cached(snap)
        ):
            # a setting this process has answered before (any session's): read from the
            # caches here, well under a millisecond, instead of a round trip to a worker
            self._finish(snap, self.work(snap, threading.Event()))
            return snap.id
        if self._running is not None:
            if self._waiting is not None:
                self.newest.superseded += 1  # it never ran
            self._waiting = snap
            self._running[1]()  # the run in flight answers a stale request: stop it
        else:
            self._start(snap)
        return snap.id

    def _start(self, snap: Snapshot) -> None:
        executor = self.executor
        assert executor is not None
        if isinstance(executor, ProcessWork):
            future, cancel = executor.start(snap)
        else:
            event = threading.Event()
            future, cancel = executor.submit(self.work, snap, event), event.set
        self._running = (snap, cancel)
        future.add_done_callback(lambda f: self.dispatch(lambda: self._collect(snap, f)))

    def _collect(self, snap: Snapshot, future: Future) -> None:
        self._running = None
        try:
            outcome = runner.adopt(future.result())
        except BrokenProcessPool as exc:
            if self._retried != snap.id and self._waiting is None:
                # its worker died (killed, out of memory), not these settings' fault: once
                # more, on new workers (start respawns), rather than a page of defaults
                self._retried = snap.id
                self._start(snap)
                return
            outcome = Outcome(
                snap, error=f"the server's worker process stopped during this run ({exc})"
            )
        except Exception as exc:  # compute() catches its own; this is a crashed worker
            outcome = Outcome(snap, error=f"{type(exc).__name__}: {exc}")
        self._finish(snap, outcome)
        if self._waiting is not None and self._running is None:
            waiting, self._waiting = self._waiting, None
            self._start(waiting)

    def _finish(self, snap: Snapshot, outcome: Outcome) -> None:
        if self.newest.accept(snap.id):
            self.deliver(outcome)
