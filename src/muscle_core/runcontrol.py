"""How a run ends: status codes, budgets (steps, wall time), cancellation, solver text.

A :class:`Watch` goes along with one integration. The integrator's callbacks call
:meth:`Watch.tick` once per step attempt; it counts the attempt and says whether the
run must stop: more than ``max_steps`` attempts, more than ``wall_time`` seconds, or
``cancel`` set. The run then ends with the frames it reached and a :class:`Status`
beside ``success``, as ``scipy.integrate.solve_ivp`` reports ``status``
(docs/conventions.md, "Run status").

SUNDIALS reports errors through scikit-sundae's handler, which prints them to
``sys.stdout``; :func:`solver_text` collects what the solver of this thread prints, so
that it goes into the result's message instead of a program's output (a ``--json``
stdout holds one JSON object and nothing else).
"""

from __future__ import annotations

import io
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from enum import IntEnum
from typing import Any, Protocol, TextIO

__all__ = ["DEFAULT_MAX_STEPS", "Cancel", "Status", "Watch", "solver_text"]

#: step attempts a run may take unless told otherwise
DEFAULT_MAX_STEPS = 500_000


class Status(IntEnum):
    """Why a run ended (``status`` of a result; negative: failure, as in solve_ivp)."""

    #: the solver could not go on (a step failed, or the model refused its state)
    FAILED = -1
    #: the run reached t_end
    REACHED_END = 0
    #: stopped: the run needed more steps or wall time than its budget
    BUDGET = 1
    #: stopped: the caller cancelled it
    CANCELLED = 2


class _Event(Protocol):
    def is_set(self) -> bool: ...


#: a cancellation hook: a ``threading.Event`` (set = cancel) or a callable returning True
Cancel = _Event | Callable[[], bool]


class Watch:
    """Step attempts of one run and its budget; :meth:`tick` says when to stop.

    max_steps : the most step attempts the run may take (>= 1).
    wall_time : the most seconds it may take from the Watch's creation, or None.
    cancel : a threading.Event or a callable; the run stops once it is set or True.
    """

    __slots__ = ("_cancelled", "deadline", "last_t", "max_steps", "status", "steps", "wall_time")

    def __init__(
        self,
        max_steps: int = DEFAULT_MAX_STEPS,
        wall_time: float | None = None,
        cancel: Cancel | None = None,
    ) -> None:
        self.max_steps = int(max_steps)
        self.wall_time = wall_time
        self.deadline = None if wall_time is None else time.perf_counter() + wall_time
        self._cancelled: Callable[[], Any] | None = None
        if cancel is not None:
            is_set = getattr(cancel, "is_set", None)
            self._cancelled = is_set if callable(is_set) else cancel  # type: ignore[assignment]
        self.steps = 0
        self.last_t = float("nan")
        #: None while running; set once the run must stop
        self.status: Status | None = None

    def _stop(self) -> Status | None:
        """Why the run must stop now (steps, wall time, cancel), or None."""
        if self.steps >= self.max_steps:
            return Status.BUDGET
        if self.deadline is not None and time.perf_counter() > self.deadline:
            return Status.BUDGET
        if self._cancelled is not None and self._cancelled():
            return Status.CANCELLED
        return None

    def tick(self) -> Status | None:
        """Count one step attempt; the Status to stop with, or None to go on."""
        if self.status is None:
            self.status = self._stop()
            if self.status is None:
                self.steps += 1  # an attempt that goes ahead
        return self.status

    def allowance(self, most: int) -> int:
        """Step attempts a compiled loop may make before it reports back with
        :meth:`spent`: ``most``, or what is left of the budget if that is less."""
        return max(0, min(most, self.max_steps - self.steps))

    def spent(self, attempts: int) -> Status | None:
        """Count ``attempts`` made in one go (a compiled loop, not :meth:`tick` each);
        the Status to stop with, or None to go on (the budget, the wall time, cancel)."""
        self.steps += attempts
        if self.status is None:
            self.status = self._stop()
        return self.status

    def stop_message(self, t_reached: float, t_end: float, frames: int, of: int) -> str:
        """What a stopped run says: why, and how far it came."""
        where = f"reached t = {t_reached:.6g} s of {t_end:.6g} s ({frames} of {of} frames)"
        if self.status is Status.CANCELLED:
            return f"cancelled; {where}"
        if self.steps >= self.max_steps:
            return f"stopped: budget of {self.max_steps} steps used up; {where}"
        return f"stopped: budget of {self.wall_time:g} s wall time used up; {where}"


_local = threading.local()
_lock = threading.Lock()
_installed: dict[str, Any] = {"count": 0, "router": None, "saved": None}


class _Router:
    """sys.stdout while solvers run: a capturing thread's text goes to its buffer."""

    def __init__(self, target: TextIO) -> None:
        self.target = target

    def write(self, s: str) -> int:
        buf = getattr(_local, "buffer", None)
        return (buf if buf is not None else self.target).write(s)

    def flush(self) -> None:
        if getattr(_local, "buffer", None) is None:
            self.target.flush()

    def __getattr__(self, name: str) -> Any:  # encoding, fileno, isatty, ...
        return getattr(self.target, name)


@contextmanager
def solver_text() -> Iterator[io.StringIO]:
    """Collect what this thread prints to sys.stdout (SUNDIALS' error text) meanwhile.

    Other threads' output passes through untouched; sys.stdout is restored when the
    last solver in any thread is done.
    """
    buf = io.StringIO()
    with _lock:
        if _installed["count"] == 0:
            _installed["saved"] = sys.stdout
            _installed["router"] = _Router(sys.stdout)
            sys.stdout = _installed["router"]
        _installed["count"] += 1
    _local.buffer = buf
    try:
        yield buf
    finally:
        _local.buffer = None
        with _lock:
            _installed["count"] -= 1
            if _installed["count"] == 0:
                if sys.stdout is _installed["router"]:  # nobody swapped it meanwhile
                    sys.stdout = _installed["saved"]
                _installed["router"] = _installed["saved"] = None


class SolverRecord:
    """What a run's solver did, as a result's ``solver_info()`` reports it (both
    :class:`~muscle_core.results.SimulationResult` and the protocol runs')."""

    method: str
    success: bool
    status: Status
    message: str
    n_steps: int
    n_rhs: int
    n_jac: int
    wall_time: float

    def solver_info(self) -> dict[str, object]:
        """The solver's name, outcome (``status``: :class:`Status`) and work, JSON-ready."""
        return {
            "name": self.method,
            "success": self.success,
            "status": int(self.status),
            "message": self.message,
            "steps": self.n_steps,
            "rhs_evaluations": self.n_rhs,
            "jacobian_evaluations": self.n_jac,
            "wall_seconds": self.wall_time,
        }
