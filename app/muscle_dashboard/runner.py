"""Requests and their results: what the dashboard asks muscle_core for, off the event loop.

A :class:`Snapshot` freezes the settings at the moment of a control change (the widgets
keep moving while the worker runs). :func:`compute` turns it into an :class:`Outcome`:
the :class:`~muscle_core.figures.PlotData` of each view and the numbers of the status
panel. Everything is cached process-wide by what it depends on: the force-length columns,
the dips and the critical chi_BM by the muscle alone (a lambda_M move recomputes only the
marker), the spectrum by muscle, lambda_M and N, the run and what is read from it (the
stability report, the verdict, the measured growth rate) by every setting. A setting
that some session asked for before costs look-ups only (0.04 ms against 5 ms for a
new lambda_M at N = 17): a class moves the same sliders over the same grids. Cached
columns are shared objects, and a live figure re-sends only the layers whose columns
changed. :func:`compute_map` makes the stability map, which depends on neither lambda_M
nor chi_BM.

Every run has a budget (:class:`RunBudget`: wall time and solver steps, from the
environment) and a cancel hook: a run that would stall the class's shared workers stops
and says so ("this setting needs more than the server allows; use the CLI"),
and a run whose request was superseded stops early (:mod:`.jobs`, which says when and
where the work runs).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import multiprocessing
import os
import threading
import time
import weakref
from collections import OrderedDict
from collections.abc import Callable, Hashable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from muscle_core import figures, kernels
from muscle_core.chain import Chain
from muscle_core.figures import PlotData
from muscle_core.measurement import GrowthFit, growth_fit
from muscle_core.muscle import CriticalChi, Muscle
from muscle_core.paper import MAP_CHI
from muscle_core.results import SimulationResult, simulate
from muscle_core.runcontrol import Status
from muscle_core.stability import (
    LinearCoefficients,
    StabilityReport,
    Verdict,
    linear_coefficients,
    report,
    verdict,
)
from muscle_core.sweep import stability_map
from muscle_core.validation import MODEL_PARAMETERS

__all__ = [
    "BUDGET",
    "STOPPED",
    "Outcome",
    "RunBudget",
    "Snapshot",
    "compute",
    "compute_map",
    "is_cached",
    "map_axes",
]

log = logging.getLogger("muscle_dashboard")

#: the model settings of a request, by owner (every setting the model has)
MUSCLE_FIELDS = tuple(n for n, owner in MODEL_PARAMETERS.items() if owner is Muscle)
CHAIN_FIELDS = tuple(n for n, owner in MODEL_PARAMETERS.items() if owner is Chain)

#: what a student sees when a run used up its budget
STOPPED = "this setting needs more than the server allows; use the CLI"


@dataclass(frozen=True)
class RunBudget:
    """The most one dashboard run may take: ``seconds`` of wall time and ``steps`` solver
    steps. Set by MUSCLE_DASHBOARD_RUN_SECONDS and MUSCLE_DASHBOARD_RUN_STEPS.

    The defaults keep the slowest run of a class under about 2 s: the classroom ranges
    (N <= 1000, t_end <= 100 s) take at most ~700 steps and 0.35 s here, while the
    negative-damping strip of the sfu curve (lambda_M 1.69-1.70) takes 190,000-215,000
    steps and 8-9 s, and the worst valid link of issue 9 536,000 steps and 211 s.
    """

    seconds: float = 2.0
    steps: int = 20_000

    @classmethod
    def from_environment(cls, env: Mapping[str, str] = os.environ) -> RunBudget:
        values: dict[str, Any] = {}
        for name, key, kind, lo, hi in (
            ("seconds", "MUSCLE_DASHBOARD_RUN_SECONDS", float, 0.05, 3600.0),
            ("steps", "MUSCLE_DASHBOARD_RUN_STEPS", int, 100, 100_000_000),
        ):
            raw = env.get(key, "").strip()
            if not raw:
                continue
            try:
                value = kind(raw)
                if not lo <= value <= hi:
                    raise ValueError
            except ValueError:
                # the server stays up: one line naming the variable, and the default (said
                # by the server, not again by each worker process that reads it too)
                if multiprocessing.parent_process() is None:
                    log.error(
                        "%s must be a %s in [%g, %g]; got %r (using %s)",
                        key, "number" if kind is float else "whole number", lo, hi, raw,
                        getattr(cls, name),
                    )  # fmt: skip
                continue
            values[name] = value
        return cls(**values)


BUDGET = RunBudget.from_environment()


Cancel = threading.Event | Callable[[], bool]


def _run(chain: Chain, cancel: Cancel | None) -> SimulationResult:
    """One dashboard run: within the server's budget, stopped early once ``cancel`` is set.
    The inertial chain by the faster solver for its size ("auto": the compiled Rodas3 for
    a class's N = 17, CVODE for large chains), the overdamped one by its own default
    (RK45, or BDF where a stiff base material needs it); at the library's default
    tolerance."""
    method = "auto" if chain.model == "inertial" else None
    return simulate(
        chain, method=method, wall_time=BUDGET.seconds, max_steps=BUDGET.steps, cancel=cancel
    )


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
        """Model objects apart from the ones the widgets edit: a fresh chain, and this
        process's muscle of these settings (made once: half of a build's 1 ms; nothing
        here changes a muscle)."""
        muscle = MUSCLES.get(self.muscle, lambda: Muscle(**dict(self.muscle)))
        return Chain(muscle, **dict(self.chain))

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

    ``trajectories`` (no time marker: the player sets it) is made when first asked for
    (only a session that opened the trajectories needs them), and cached with the run.
    """

    snapshot: Snapshot
    force_length: PlotData | None = None
    #: the force-length columns without the lambda_M marker (they depend on the muscle)
    force_length_base: PlotData | None = None
    spectrum: PlotData | None = None
    result: SimulationResult | None = None
    report: StabilityReport | None = None
    verdict: Verdict | None = None
    growth_measured: float = math.nan
    #: the fit behind growth_measured: its window, and whether the run had a linear phase
    growth: GrowthFit | None = None
    critical: CriticalChi | None = None
    dips: list[tuple[float, float]] = field(default_factory=list)
    re_msk: float = math.nan
    timings: dict[str, float] = field(default_factory=dict)
    error: str | None = None

    @property
    def id(self) -> int:
        return self.snapshot.id

    @property
    def trajectories(self) -> PlotData | None:
        result = self.result
        if result is None:
            return None
        return FIGURES.get(
            ("trajectories", self.snapshot.run_key), lambda: figures.trajectory_data(result)
        )

    @property
    def stopped(self) -> bool:
        """The run used up its budget (it shows the frames it reached)."""
        return self.result is not None and self.result.status == Status.BUDGET

    @property
    def stopped_text(self) -> str:
        """Why the run stopped, said to a student (:data:`STOPPED`). For either model: a
        stiff base material at N = 200 takes 2.4-6.9 s inertial and 3.0-5.1 s overdamped
        on the CLI (chi_BM 0.05, kappa/sigma0 1000, the three curve families)."""
        return STOPPED


#: what holds no arrays, checked first (most of what a PlotData holds: titles, limits)
_SCALARS = frozenset({str, float, int, bool, bytes, type(None)})


def _nbytes(obj: Any, depth: int = 0) -> int:
    """Bytes of the arrays a cache entry holds (arrays, xarray objects, and containers
    or dataclasses of them)."""
    if type(obj) in _SCALARS:
        return 0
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

    def get(
        self,
        key: Hashable,
        make: Callable[[], Any],
        keep: Callable[[Any], bool] | None = None,
    ) -> Any:
        """The cached value of ``key``, or ``make()`` (kept unless ``keep`` says no)."""
        with self._lock:
            if key in self._data:
                self._data.move_to_end(key)
                return self._data[key][0]
        value = make()
        if keep is not None and not keep(value):
            return value  # computed for this request only
        self.put(key, value)
        return value

    def put(self, key: Hashable, value: Any) -> None:
        """Keep ``value`` for ``key`` (replacing what was there), unless it is too big."""
        size = _nbytes(value)
        if size > self.max_bytes:
            return
        with self._lock:
            if key in self._data:
                self._bytes -= self._data.pop(key)[1]
            self._data[key] = (value, size)
            self._bytes += size
            while len(self._data) > self.size or self._bytes > self.max_bytes:
                self._bytes -= self._data.popitem(last=False)[1][1]

    def clear(self) -> None:
        with self._lock:
            self._data.clear()
            self._bytes = 0


# Shared by every session of the process, bounded in bytes: figure columns are a few kB
# (3 MB for trajectories at N = 1000); a run is 55 kB at N = 17 and about 3 MB at
# N = 1000 (stretch and strain rate, 201 frames). The run cache holds the classroom's
# recent settings (a class moves lambda_M and chi_BM over their sliders' grids, and a
# setting seen before is answered from here, on the event loop, without a solve) and
# at most 24 MB; 41 MB in all in the server process and 17 MB in a worker (which keeps
# few runs: see worker_start), small against a class's sessions, and the
# server's memory does not grow with the settings its users try (benchmarks/load, churn).
FIGURES = _LRU(512, max_mb=8)
RUNS = _LRU(512, max_mb=24)
MUSCLE_FACTS = _LRU(1024, max_mb=8)  # per muscle: 30 kB of force-length columns, the dips
MAPS = _LRU(16, max_mb=4)
#: the Muscle objects of recent settings (Snapshot.build), shared by their chains
MUSCLES = _LRU(64, max_mb=1)
#: the numbers of a setting that cost a solve's read-out (report, verdict, measured
#: growth rate), by setting; kept beside the run they were read from (see _run_facts)
RUN_FACTS = _LRU(1024, max_mb=1)


def _timed(timings: dict[str, float], name: str, fn: Callable[[], Any]) -> Any:
    start = time.perf_counter()
    try:
        return fn()
    finally:
        timings[name] = time.perf_counter() - start


def compute(snap: Snapshot, cancel: Cancel | None = None) -> Outcome:
    """Answer one request (on a worker thread or process). Errors become ``Outcome.error``.

    ``cancel`` (an Event or a callable), once set, stops the run early (its request was
    superseded); a cancelled run is not cached. The model objects are built only if
    something is not cached: a setting seen before costs the caches' look-ups only.
    """
    out = Outcome(snap)
    t0, c0 = time.perf_counter(), time.thread_time()
    built: list[Chain] = []

    def model() -> Chain:
        if not built:
            built.append(snap.build())
        return built[0]

    try:
        tm = out.timings
        out.critical = _timed(
            tm,
            "critical_chi",
            lambda: MUSCLE_FACTS.get(
                ("critical", snap.hill), lambda: model().muscle.critical_chi()
            ),
        )
        out.dips = _timed(
            tm,
            "dips",
            lambda: MUSCLE_FACTS.get(("dips", snap.muscle), lambda: model().muscle.dips()),
        )
        out.re_msk = MUSCLE_FACTS.get(("re_msk", snap.muscle), lambda: model().muscle.re_msk)
        base = _timed(
            tm,
            "force_length",
            lambda: MUSCLE_FACTS.get(
                snap.force_length_key,
                lambda: figures.force_length_data(
                    model().muscle, critical=out.critical, dips=out.dips
                ),
            ),
        )
        out.force_length_base = base
        out.force_length = figures.with_lambda_m(base, snap.lambda_m)
        lc: list[LinearCoefficients] = []

        def coefficients() -> LinearCoefficients:  # the report's and the spectrum's
            if not lc:
                lc.append(linear_coefficients(model()))
            return lc[0]

        out.report = _timed(
            tm,
            "report",
            lambda: RUN_FACTS.get(
                ("report", snap.run_key),
                lambda: report(model(), coefficients=coefficients()),
            ),
        )
        out.spectrum = _timed(
            tm,
            "spectrum",
            lambda: FIGURES.get(
                snap.spectrum_key,
                lambda: figures.spectrum_data(model(), out.report, coefficients=coefficients()),
            ),
        )
        out.result = _timed(
            tm,
            "simulate",
            lambda: RUNS.get(snap.run_key, lambda: _run(model(), cancel), keep=_finished),
        )
        out.verdict, out.growth = _run_facts(snap, out.result)
        out.growth_measured = out.growth.rate
    except Exception as exc:  # a bad combination must not take the session down
        out.error = f"{type(exc).__name__}: {exc}"
    out.timings["compute"] = time.perf_counter() - t0
    out.timings["compute_cpu"] = time.thread_time() - c0
    return out


def _run_facts(snap: Snapshot, result: SimulationResult) -> tuple[Verdict, GrowthFit]:
    """The verdict and the growth-rate fit of ``result``, read once per run: cached
    beside the run they come from (a run made anew, e.g. after the run cache was
    cleared, is read anew)."""
    key = ("measured", snap.run_key)
    held = RUN_FACTS.get(key, lambda: None, keep=lambda _: False)
    if held is not None and held[0]() is result:
        return held[1]
    facts = (verdict(result), growth_fit(result))
    if _finished(result):
        RUN_FACTS.put(key, (weakref.ref(result), facts))
    return facts


def _finished(result: SimulationResult) -> bool:
    """Worth caching: a run that was not cancelled."""
    return result.status != Status.CANCELLED


def adopt(out: Outcome) -> Outcome:
    """An outcome made in a worker process, in this process's terms: what it computed
    joins this process's caches (so that the same setting asked again, by any session,
    is answered here without a worker), columns this process already holds are used
    instead of their copies (a figure sees them unchanged and does not re-send them),
    and force-length columns the worker left out (:func:`worker_compute`) are this
    process's. In-process outcomes come out unchanged."""
    if out.error is not None:
        return out
    snap = out.snapshot
    if out.result is not None:
        result = out.result
        out.result = RUNS.get(snap.run_key, lambda: result, keep=_finished)
    sent = out.force_length_base
    if out.critical is None:  # not made by compute(): nothing to adopt
        return out
    base = MUSCLE_FACTS.get(
        snap.force_length_key,
        lambda: (
            sent
            if sent is not None
            else figures.force_length_data(
                snap.build().muscle, critical=out.critical, dips=out.dips
            )
        ),  # evicted meanwhile: made again here (rare)
    )
    if base is not sent:
        out.force_length_base = base
        out.force_length = figures.with_lambda_m(base, snap.lambda_m)
    for key, value in (
        (("critical", snap.hill), out.critical),
        (("dips", snap.muscle), out.dips),
        (("re_msk", snap.muscle), out.re_msk),
    ):
        MUSCLE_FACTS.get(key, lambda value=value: value)
    spectrum, facts = out.spectrum, out.report
    if spectrum is not None:
        out.spectrum = FIGURES.get(snap.spectrum_key, lambda: spectrum)
    if facts is not None:
        RUN_FACTS.get(("report", snap.run_key), lambda: facts)
    if out.result is not None and out.verdict is not None and out.growth is not None:
        if _finished(out.result):
            RUN_FACTS.put(
                ("measured", snap.run_key), (weakref.ref(out.result), (out.verdict, out.growth))
            )
    return out


# ---- the worker processes' side (see jobs.ProcessWork) ------------------------------

_FLAGS: Any = None
#: what a worker answers for a request superseded while it waited in the queue
SUPERSEDED = "superseded before it started"


def worker_start(flags: Any) -> None:
    """Initialise a compute worker process: the shared cancel flags, one byte a job."""
    global _FLAGS
    _FLAGS = flags
    # the server answers a setting seen before from its own caches: a worker keeps the
    # muscle's facts (its dips and critical chi_BM take milliseconds), few runs
    RUNS.max_bytes = FIGURES.max_bytes = 4 * 2**20
    # a first compute of the defaults: imports, the solver's compiled code and the default
    # muscle's facts, so that a student's first run here does not pay them (0.22 s)
    kernels.warm(balance=True)  # and the overdamped model's, which the sidebar offers
    compute(Snapshot.of(0, Muscle(), Chain()))


def worker_compute(snap: Snapshot, slot: int, lean: bool = False) -> Outcome:
    """:func:`compute` in a worker process, cancelled once the flag of ``slot`` is set.

    A request superseded before the worker took it up is not computed (its answer would
    be dropped). ``lean``: the server holds this muscle's force-length columns, so they
    are not sent back (they are most of what an outcome at N = 17 weighs, 58 of 92 kB).
    """
    flags = _FLAGS
    if flags[slot]:
        return Outcome(snap, error=SUPERSEDED)
    out = compute(snap, cancel=lambda: bool(flags[slot]))
    if lean and out.error is None:
        out.force_length = out.force_length_base = None
    return out


def worker_call(fn: Callable[..., Any], slot: int, *args: Any) -> Any:
    """``fn(*args, cancel)`` in a worker process; ``cancel()`` is True once the flag of
    ``slot`` is set (a superseded request; :meth:`.jobs.ProcessWork.call`)."""
    flags = _FLAGS
    return fn(*args, lambda: bool(flags[slot]))


def is_cached(snap: Snapshot, *, stability_map: bool = False) -> bool:
    """Whether :func:`compute` (and, with ``stability_map``, :func:`compute_map`) would
    only read the caches for ``snap``: then it is cheap enough for the event loop."""
    keys = (
        (MUSCLE_FACTS, ("critical", snap.hill)),
        (MUSCLE_FACTS, ("dips", snap.muscle)),
        (MUSCLE_FACTS, ("re_msk", snap.muscle)),
        (MUSCLE_FACTS, snap.force_length_key),
        (RUN_FACTS, ("report", snap.run_key)),
        (RUN_FACTS, ("measured", snap.run_key)),
        (FIGURES, snap.spectrum_key),
        (RUNS, snap.run_key),
    )
    if stability_map:
        keys += ((MAPS, snap.map_key),)
    return all(key in cache for cache, key in keys)


def map_axes(snap: Snapshot, critical: CriticalChi) -> tuple[np.ndarray, np.ndarray]:
    """The map's grid: lambda_M over the curve family's domain (within Chain's bounds) in
    steps of 0.01; chi_BM over the paper's default map range (muscle_core.paper.MAP_CHI:
    0 to 0.003 in 61 steps), or to about twice the critical chi_BM (at most 0.01, the
    slider's end) when that is larger."""
    muscle = dict(snap.muscle)
    lo, hi = Muscle(curves=muscle["curves"]).family.domain
    c_lo, c_hi = Chain.param.lambda_m.bounds
    lo, hi = max(lo, c_lo), min(hi, c_hi)
    lam = np.linspace(lo, hi, round((hi - lo) / 0.01) + 1)
    start, top, count = MAP_CHI
    if 1.5 * critical.chi > top:
        top = min(0.01, math.ceil(2.0 * critical.chi / 0.001) * 0.001)
    return lam, np.linspace(start, top, count)


def compute_map(snap: Snapshot) -> PlotData:
    """The stability map's columns for these settings (without the current marker)."""

    def make() -> PlotData:
        chain = snap.build()
        critical = MUSCLE_FACTS.get(("critical", snap.hill), chain.muscle.critical_chi)
        lam, chi = map_axes(snap, critical)
        return figures.map_data(stability_map(chain, lambda_m=lam, chi_bm=chi))

    return MAPS.get(snap.map_key, make)
