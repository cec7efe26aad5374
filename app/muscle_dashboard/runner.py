"""Requests and their results: what the dashboard asks muscle_core for, off the event loop.

A :class:`Snapshot` freezes the settings at the moment of a control change (the widgets
keep moving while the worker runs). :func:`compute` turns it into an :class:`Outcome`:
the :class:`~muscle_core.figures.PlotData` of each view and the numbers of the status
panel. Everything is cached process-wide by what it depends on: the force-length columns,
the dips and the critical chi_BM by the muscle alone (a lambda_M move recomputes only the
marker), the spectrum by muscle, lambda_M and N, the run by every setting. Cached
columns are shared objects, and a live figure re-sends only the layers whose columns
changed. :func:`compute_map` makes the stability map, which depends on neither lambda_M
nor chi_BM.

:class:`Scheduler` numbers the requests, runs at most one at a time per session on a
thread pool, keeps only the newest waiting request, and hands an outcome to the page
only if it answers the newest request: a stale result never replaces a fresher one.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Hashable, Mapping
from concurrent.futures import Executor, Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from muscle_core import figures
from muscle_core.chain import Chain, SimulationResult, simulate
from muscle_core.figures import PlotData
from muscle_core.muscle import CriticalChi, Muscle
from muscle_core.stability import (
    StabilityReport,
    Verdict,
    measured_growth_rate,
    report,
    verdict,
)
from muscle_core.sweep import stability_map

__all__ = [
    "EXECUTOR",
    "Outcome",
    "Scheduler",
    "Snapshot",
    "compute",
    "compute_map",
    "is_cached",
    "map_axes",
]

#: Muscle parameters the dashboard controls (all others keep the paper's values)
MUSCLE_FIELDS = (
    "curves",
    "activation",
    "chi_bm",
    "kappa_ratio",
    "nu",
    "lame",
    "f0",
    "length",
    "eps0",
    "sigma0",
    "density",
)
#: Chain parameters the dashboard controls
CHAIN_FIELDS = ("lambda_m", "segments", "perturbation", "seed", "t_end", "frames", "model")

#: shared by every session of this server process; two workers for two cores
EXECUTOR = ThreadPoolExecutor(max_workers=2, thread_name_prefix="muscle-dashboard")


@dataclass(frozen=True)
class Snapshot:
    """The settings of one request, immutable."""

    id: int
    muscle: tuple[tuple[str, Any], ...]
    chain: tuple[tuple[str, Any], ...]

    @classmethod
    def of(cls, rid: int, muscle: Muscle, chain: Chain) -> Snapshot:
        return cls(
            rid,
            tuple((k, getattr(muscle, k)) for k in MUSCLE_FIELDS),
            tuple((k, getattr(chain, k)) for k in CHAIN_FIELDS),
        )

    def build(self) -> Chain:
        """Fresh model objects: the worker never touches the ones the widgets edit."""
        return Chain(Muscle(**dict(self.muscle)), **dict(self.chain))

    @property
    def lambda_m(self) -> float:
        return float(dict(self.chain)["lambda_m"])

    @property
    def chi_bm(self) -> float:
        return float(dict(self.muscle)["chi_bm"])

    # Each view depends on part of the settings; its key says which.
    @property
    def hill(self) -> tuple[tuple[str, Any], ...]:
        """The muscle settings without chi_BM (critical chi_BM and the map ignore it)."""
        return tuple((k, v) for k, v in self.muscle if k != "chi_bm")

    @property
    def force_length_key(self) -> Hashable:
        return ("force_length", self.muscle)

    @property
    def spectrum_key(self) -> Hashable:
        c = dict(self.chain)
        return ("spectrum", self.muscle, self.lambda_m, c["segments"])

    @property
    def run_key(self) -> Hashable:
        return ("run", self.muscle, self.chain)

    @property
    def map_key(self) -> Hashable:
        return ("map", self.hill, dict(self.chain)["segments"])


@dataclass
class Outcome:
    """Everything one request produced: the views' PlotData and the status numbers.

    ``trajectories`` has no time marker (the player sets it).
    """

    snapshot: Snapshot
    force_length: PlotData | None = None
    spectrum: PlotData | None = None
    trajectories: PlotData | None = None
    result: SimulationResult | None = None
    report: StabilityReport | None = None
    verdict: Verdict | None = None
    growth_measured: float = math.nan
    critical: CriticalChi | None = None
    dips: list[tuple[float, float]] = field(default_factory=list)
    re_msk: float = math.nan
    timings: dict[str, float] = field(default_factory=dict)
    error: str | None = None

    @property
    def id(self) -> int:
        return self.snapshot.id


def _nbytes(obj: Any, depth: int = 0) -> int:
    """Bytes of the arrays a cache entry holds (arrays, xarray objects, and containers
    or dataclasses of them)."""
    size = getattr(obj, "nbytes", None)
    if isinstance(size, int):
        return size
    if depth > 4:
        return 0
    if isinstance(obj, Mapping):
        return sum(_nbytes(v, depth + 1) for v in obj.values())
    if isinstance(obj, list | tuple):
        return sum(_nbytes(v, depth + 1) for v in obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return sum(_nbytes(getattr(obj, f.name), depth + 1) for f in dataclasses.fields(obj))
    return 0


class _LRU:
    """A small thread-safe LRU cache (several sessions share it), bounded in entries
    and in the bytes of the arrays it holds: a lab server's memory must not grow with
    the settings its students try."""

    def __init__(self, size: int, max_mb: float) -> None:
        self.size = size
        self.max_bytes = int(max_mb * 2**20)
        self._data: OrderedDict[Hashable, tuple[Any, int]] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()

    def __contains__(self, key: Hashable) -> bool:
        with self._lock:
            return key in self._data

    def __len__(self) -> int:
        with self._lock:
            return len(self._data)

    @property
    def nbytes(self) -> int:
        with self._lock:
            return self._bytes

    def get(self, key: Hashable, make: Callable[[], Any]) -> Any:
        with self._lock:
            if key in self._data:
                self._data.move_to_end(key)
                return self._data[key][0]
        value = make()
        size = _nbytes(value)
        if size > self.max_bytes:
            return value  # too big to keep: computed for this request only
        with self._lock:
            if key in self._data:
                self._bytes -= self._data.pop(key)[1]
            self._data[key] = (value, size)
            self._bytes += size
            while len(self._data) > self.size or self._bytes > self.max_bytes:
                self._bytes -= self._data.popitem(last=False)[1][1]
        return value

    def clear(self) -> None:
        with self._lock:
            self._data.clear()
            self._bytes = 0


# Shared by every session of the process. Figure columns are a few kB (3 MB for
# trajectories at N = 1000); a run at N = 1000 is about 3 MB (stretch and strain rate,
# 201 frames). 28 MB in all: enough for the presets and a few recent settings, small
# against a session (~6 MB), and the server's memory does not grow with the settings
# its users try (benchmarks/load, churn).
FIGURES = _LRU(64, max_mb=8)
RUNS = _LRU(12, max_mb=12)
MUSCLE_FACTS = _LRU(64, max_mb=4)
MAPS = _LRU(16, max_mb=4)


def _timed(timings: dict[str, float], name: str, fn: Callable[[], Any]) -> Any:
    start = time.perf_counter()
    try:
        return fn()
    finally:
        timings[name] = time.perf_counter() - start


def compute(snap: Snapshot) -> Outcome:
    """Answer one request (runs on a worker thread). Errors become ``Outcome.error``."""
    out = Outcome(snap)
    t0 = time.perf_counter()
    try:
        chain = snap.build()
        muscle = chain.muscle
        tm = out.timings
        out.critical = _timed(
            tm,
            "critical_chi",
            lambda: MUSCLE_FACTS.get(("critical", snap.hill), muscle.critical_chi),
        )
        out.dips = _timed(tm, "dips", lambda: MUSCLE_FACTS.get(("dips", snap.muscle), muscle.dips))
        out.re_msk = muscle.re_msk
        base = _timed(
            tm,
            "force_length",
            lambda: MUSCLE_FACTS.get(
                snap.force_length_key,
                lambda: figures.force_length_data(muscle, critical=out.critical, dips=out.dips),
            ),
        )
        out.force_length = figures.with_lambda_m(base, chain.lambda_m)
        out.report = _timed(tm, "report", lambda: report(chain))
        out.spectrum = _timed(
            tm,
            "spectrum",
            lambda: FIGURES.get(snap.spectrum_key, lambda: figures.spectrum_data(chain)),
        )
        out.result = _timed(tm, "simulate", lambda: RUNS.get(snap.run_key, lambda: simulate(chain)))
        result = out.result
        out.trajectories = _timed(
            tm,
            "trajectories",
            lambda: FIGURES.get(
                ("trajectories", snap.run_key), lambda: figures.trajectory_data(result)
            ),
        )
        out.verdict = verdict(result)
        out.growth_measured = measured_growth_rate(result)
    except Exception as exc:  # a bad combination must not take the session down
        out.error = f"{type(exc).__name__}: {exc}"
    out.timings["compute"] = time.perf_counter() - t0
    return out


def is_cached(snap: Snapshot, *, stability_map: bool = False) -> bool:
    """Whether :func:`compute` (and, with ``stability_map``, :func:`compute_map`) would
    only read the caches for ``snap``: then it is cheap enough for the event loop."""
    keys = (
        (MUSCLE_FACTS, ("critical", snap.hill)),
        (MUSCLE_FACTS, ("dips", snap.muscle)),
        (MUSCLE_FACTS, snap.force_length_key),
        (FIGURES, snap.spectrum_key),
        (RUNS, snap.run_key),
        (FIGURES, ("trajectories", snap.run_key)),
    )
    if stability_map:
        keys += ((MAPS, snap.map_key),)
    return all(key in cache for cache, key in keys)


def map_axes(snap: Snapshot, critical: CriticalChi) -> tuple[np.ndarray, np.ndarray]:
    """The map's grid: lambda_M over the curve family's domain (within Chain's bounds) in
    steps of 0.01; chi_BM from 0 to 0.003, or to about twice the critical chi_BM (at most
    0.01, the slider's end) when that is larger, in 61 steps."""
    muscle = dict(snap.muscle)
    lo, hi = Muscle(curves=muscle["curves"]).family.domain
    c_lo, c_hi = Chain.param.lambda_m.bounds
    lo, hi = max(lo, c_lo), min(hi, c_hi)
    lam = np.linspace(lo, hi, round((hi - lo) / 0.01) + 1)
    top = 0.003
    if 1.5 * critical.chi > top:
        top = min(0.01, math.ceil(2.0 * critical.chi / 0.001) * 0.001)
    return lam, np.linspace(0.0, top, 61)


def compute_map(snap: Snapshot) -> PlotData:
    """The stability map's columns for these settings (without the current marker)."""

    def make() -> PlotData:
        chain = snap.build()
        critical = MUSCLE_FACTS.get(("critical", snap.hill), chain.muscle.critical_chi)
        lam, chi = map_axes(snap, critical)
        return figures.map_data(stability_map(chain, lambda_m=lam, chi_bm=chi))

    return MAPS.get(snap.map_key, make)


class Scheduler:
    """Request ids, one run at a time, newest-wins delivery.

    ``submit(make)`` numbers a new request and calls ``make(id)`` for its snapshot. If a
    run is in flight the snapshot waits (replacing any older waiting one); when the run
    ends its outcome is delivered only if it answers the newest request, then the
    waiting snapshot starts. ``executor=None`` computes synchronously (tests,
    benchmarks). ``dispatch`` moves a finished future back to the page's event loop.
    """

    def __init__(
        self,
        deliver: Callable[[Outcome], None],
        *,
        executor: Executor | None = EXECUTOR,
        dispatch: Callable[[Callable[[], None]], None] | None = None,
        work: Callable[[Snapshot], Outcome] = compute,
    ) -> None:
        self.deliver = deliver
        self.executor = executor
        self.dispatch = dispatch or (lambda fn: fn())
        self.work = work
        self.latest = 0
        self.delivered = 0
        self.superseded = 0
        self._running: Snapshot | None = None
        self._waiting: Snapshot | None = None

    @property
    def busy(self) -> bool:
        return self._running is not None or self._waiting is not None

    def submit(self, make: Callable[[int], Snapshot]) -> int:
        self.latest += 1
        snap = make(self.latest)
        if self.executor is None:
            self._finish(snap, self.work(snap))
            return snap.id
        if self._running is not None:
            if self._waiting is not None:
                self.superseded += 1
            self._waiting = snap
        else:
            self._start(snap)
        return snap.id

    def _start(self, snap: Snapshot) -> None:
        assert self.executor is not None
        self._running = snap
        future = self.executor.submit(self.work, snap)
        future.add_done_callback(lambda f: self.dispatch(lambda: self._collect(snap, f)))

    def _collect(self, snap: Snapshot, future: Future) -> None:
        try:
            outcome = future.result()
        except Exception as exc:  # compute() catches its own; this is a crashed worker
            outcome = Outcome(snap, error=f"{type(exc).__name__}: {exc}")
        self._running = None
        self._finish(snap, outcome)
        if self._waiting is not None and self._running is None:
            waiting, self._waiting = self._waiting, None
            self._start(waiting)

    def _finish(self, snap: Snapshot, outcome: Outcome) -> None:
        if snap.id != self.latest or snap.id <= self.delivered:
            self.superseded += 1
            return
        self.delivered = snap.id
        self.deliver(outcome)
