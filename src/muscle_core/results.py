"""What a simulation returns, whichever model ran it, and the one :func:`simulate` over them.

:func:`simulate` dispatches to the inertial chain (:mod:`muscle_core.chain`) or to its
Re_MSK -> 0 limit (:mod:`muscle_core.overdamped`) and wraps what they return in a
:class:`SimulationResult`, in the manner of ``scipy.integrate.solve_ivp``: it says
whether the run reached t_end and why not, with the frames it did reach. The models
import nothing from here, so there is no import cycle.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, overload

import numpy as np
from numpy.typing import NDArray

from . import kernels
from .chain import DEFAULT_RTOL, MAX_SEGMENTS, Chain, solve_inertial
from .chain import default_atol as inertial_atol
from .integrate import METHODS as INERTIAL_METHODS
from .integrate import wants_rodas3
from .muscle import HillForce
from .overdamped import DEFAULT_RTOL as OVERDAMPED_RTOL
from .overdamped import METHODS as OVERDAMPED_METHODS
from .overdamped import default_atol as overdamped_atol
from .overdamped import solve_overdamped
from .runcontrol import DEFAULT_MAX_STEPS, Cancel, SolverRecord, Status, Watch
from .scaling import NondimensionalRun, Scales

if TYPE_CHECKING:
    from .experiment import Experiment, ExperimentResult

__all__ = [
    "MODEL_METHODS",
    "MODEL_RTOL",
    "RTOL_RANGE",
    "SimulationResult",
    "Status",
    "check_memory",
    "check_method",
    "check_rtol",
    "memory_limit",
    "memory_needed",
    "simulate",
]

Array = NDArray[np.float64]


@dataclass
class SimulationResult(SolverRecord):
    """Outcome of :func:`simulate`, in the manner of ``scipy.integrate.solve_ivp``.

    t : output times, s, shape (frames,).
    stretch : l_i(t), shape (frames, N).
    strain_rate : e_i(t) = (d l_i/dt) / eps0, shape (frames, N).
    force : F(l_i, e_i), N, shape (frames, N); computed on first use.
    success : whether the run reached t_end.
    status : why it ended, a :class:`~muscle_core.runcontrol.Status` (an int, as
        solve_ivp's): 0 reached t_end, 1 stopped by its budget (max_steps, wall_time),
        2 cancelled, -1 failed. ``message`` says it in words, with how far it came.
    method : the integrator used.
    n_steps : step attempts (for CVODE accepted and rejected ones; for scipy's methods
        and RK45 the accepted steps; see :class:`~muscle_core.integrate.Integration`).
    n_rhs, n_jac : right-hand-side and Jacobian evaluations. wall_time : s in the solver.
    spread_floor : the absolute tolerance on the stretches (units of stretch). Below
        about this spread the solver's error, not the dynamics, sets the stretches: a
        spread near it is an upper bound, not a value (a decaying run levels off there).
    """

    t: Array
    stretch: Array
    strain_rate: Array
    success: bool
    status: Status
    message: str
    method: str
    n_steps: int
    n_rhs: int
    n_jac: int
    wall_time: float
    chain: Chain = field(repr=False)
    spread_floor: float = math.nan

    @cached_property
    def force(self) -> Array:
        """Segment forces F(l_i, e_i) in newtons, evaluated in bounded chunks of frames."""
        hill = HillForce(self.chain.muscle)
        lam, rate = self.stretch, np.nan_to_num(self.strain_rate)
        out = np.empty_like(lam)
        step = max(1, 200_000 // max(lam.shape[1], 1))  # O(N) temporaries, whatever N
        for a in range(0, lam.shape[0], step):
            b = min(lam.shape[0], a + step)
            out[a:b] = hill(lam[a:b].ravel(), rate[a:b].ravel()).reshape(b - a, -1)
        out *= self.chain.muscle.f0
        return out

    @property
    def spread(self) -> Array:
        """Standard deviation of the stretches at each output time."""
        return self.stretch.std(axis=1)

    @property
    def stretch_final(self) -> Array:
        return self.stretch[-1]

    def nondimensional(self) -> NondimensionalRun:
        """This run in the variables of eq. nondim_final (t_hat, u_hat, F_hat)."""
        scales = Scales.of(self.chain.muscle)
        return scales.rescale(self.t, self.stretch, self.force, self.chain.lambda_m)


@overload
def simulate(
    chain: Chain,
    *,
    method: str | None = ...,
    rtol: float | None = ...,
    atol: float | None = ...,
    max_steps: int = ...,
    wall_time: float | None = ...,
    cancel: Cancel | None = ...,
) -> SimulationResult: ...


@overload
def simulate(
    chain: Experiment,
    *,
    method: str | None = ...,
    rtol: float | None = ...,
    atol: float | None = ...,
    max_steps: int = ...,
    wall_time: float | None = ...,
    cancel: Cancel | None = ...,
) -> ExperimentResult: ...


def simulate(
    chain: Chain | Experiment,
    *,
    method: str | None = None,
    rtol: float | None = None,
    atol: float | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
    wall_time: float | None = None,
    cancel: Cancel | None = None,
) -> SimulationResult | ExperimentResult:
    """Integrate the chain from its perturbed start to ``chain.t_end``.

    An :class:`~muscle_core.experiment.Experiment` (a protocol, heterogeneous segments,
    titin; docs/protocols.md) is the inertial chain under a protocol: it runs through
    :func:`muscle_core.experiment.run` with the same (checked) options and returns its
    ExperimentResult.

    method : for the inertial model ``"cvode"`` (SUNDIALS BDF with the analytic banded
        Jacobian; the default), ``"rodas3"`` (a compiled Rosenbrock method, for the
        isometric chain with the sfu curves and numba: faster for small chains),
        ``"auto"`` (rodas3 up to N = 25 where it applies, else cvode), or scipy's
        ``"bdf"``, ``"radau"`` or ``"lsoda"``, each with the same analytic Jacobian
        (benchmarks/solvers.py compares them). For the overdamped
        model ``"auto"`` (the default: RK45, or BDF with the exact Jacobian where a
        stiff base material makes RK45 slow; overdamped.py), ``"rk45"`` or ``"bdf"``.
        Another method is refused (ValueError naming the choices).
    rtol : relative tolerance in (0, 1); default 1e-4 (inertial), 1e-6 (overdamped).
    atol : absolute tolerance (> 0) on the integrated state. The default scales with
        rtol and the perturbation amplitude a, so that small perturbations are solved
        as well as large ones and rtol alone sets the accuracy: inertial, rtol a on the
        scaled displacements (units of l_s, i.e. of stretch) and 10 rtol a on the scaled
        velocities (units of l_s eps0, i.e. of normalised strain rate), whose errors
        reach the stretches only through an integral over the step (1e-6 and 1e-5 at
        the defaults, :func:`muscle_core.chain.default_atol`); overdamped, 0.1 rtol a on
        the deviations l_i - lambda_M (1e-9 at the defaults).
    max_steps : the most step attempts of the whole run (see ``n_steps``), >= 1.
    wall_time : the most seconds the integration may take, or None (no limit).
    cancel : a ``threading.Event`` or a callable; once it is set (returns True) the run
        stops. Checked once per step attempt.

    Nothing that happens to the solver raises: the result says ``success`` and
    ``status`` (0 reached t_end, 1 stopped by max_steps or wall_time, 2 cancelled,
    -1 failed) and why in ``message``, with the frames it reached. Bad options and a
    chain longer than MAX_SEGMENTS raise ValueError naming the option and its range.
    """
    from .experiment import Experiment

    if isinstance(chain, Experiment):
        from .experiment import run as run_experiment

        # the options are those of an inertial chain of this muscle (_checked takes a Chain)
        method, rtol, atol = _checked(
            Chain(chain.muscle, segments=max(3, min(chain.segments, MAX_SEGMENTS))),
            method,
            rtol,
            atol,
            max_steps,
            wall_time,
            cancel,
        )
        watch = Watch(max_steps, wall_time, cancel)
        return run_experiment(chain, method=method, rtol=rtol, atol=atol, watch=watch)
    method, rtol, atol = _checked(chain, method, rtol, atol, max_steps, wall_time, cancel)
    if chain.model == "inertial":
        # numba compiles a kernel on its first use in a process (seconds, once): before
        # the run's clock starts, which would otherwise stop a short budget's first run
        kernels.warm(rodas3=wants_rodas3(method, 2 * (chain.segments - 1)))
    watch = Watch(max_steps, wall_time, cancel)  # the wall time counts from here
    if chain.model == "overdamped":
        run, lam, rate = solve_overdamped(chain, method=method, rtol=rtol, atol=atol, watch=watch)
        floor = overdamped_atol(chain, rtol) if atol is None else atol
    else:
        run, lam, rate = solve_inertial(chain, method=method, rtol=rtol, atol=atol, watch=watch)
        floor = inertial_atol(chain, rtol)[0] if atol is None else atol
    return SimulationResult(
        run.t,
        lam,
        rate,
        run.success,
        run.status,
        run.message,
        run.method,
        run.steps,
        run.rhs_evaluations,
        run.jacobian_evaluations,
        run.wall_time,
        chain,
        float(floor),
    )


#: the methods of each model, the default first
MODEL_METHODS = {"inertial": INERTIAL_METHODS, "overdamped": OVERDAMPED_METHODS}
#: the default relative tolerance of each model
MODEL_RTOL = {"inertial": DEFAULT_RTOL, "overdamped": OVERDAMPED_RTOL}
#: relative tolerances accepted by simulate (open interval)
RTOL_RANGE = (0.0, 1.0)


def _checked(
    chain: Chain,
    method: str | None,
    rtol: float | None,
    atol: float | None,
    max_steps: int,
    wall_time: float | None,
    cancel: Cancel | None,
) -> tuple[str, float, float | None]:
    """(method, rtol, atol) of the model, defaults filled in; ValueError names a bad one.

    atol None: the model's default, scaled by rtol and the perturbation (chain.default_atol,
    overdamped.default_atol).
    """
    if not isinstance(chain, Chain):
        raise TypeError(f"chain must be a muscle_core.Chain; got {type(chain).__name__}")
    if chain.segments > MAX_SEGMENTS:
        raise ValueError(
            f"segments must be a whole number in [3, {MAX_SEGMENTS}] for a simulation; "
            f"got {chain.segments}"
        )
    check_memory(chain)
    method = check_method(chain.model, method)
    check_rtol(rtol)
    if atol is not None and not (_number(atol) and atol > 0):
        raise ValueError(f"atol must be a number > 0; got {atol!r}")
    if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
        raise ValueError(f"max_steps must be a whole number >= 1; got {max_steps!r}")
    if wall_time is not None and not (_number(wall_time) and wall_time > 0):
        raise ValueError(f"wall_time must be a number of seconds > 0, or None; got {wall_time!r}")
    if cancel is not None and not (callable(cancel) or callable(getattr(cancel, "is_set", None))):
        raise TypeError("cancel must be a threading.Event, a callable returning bool, or None")
    if chain.model == "overdamped":
        return (
            method,
            OVERDAMPED_RTOL if rtol is None else float(rtol),
            None if atol is None else float(atol),
        )
    return method, MODEL_RTOL["inertial"] if rtol is None else float(rtol), atol


def memory_needed(chain: Chain, *, bytes_per_value: float = 0.0) -> int:
    """Bytes a run of ``chain`` holds at its peak, about: frames x 6N doubles.

    The solver's state at every frame (2(N - 1) values), the stretches and strain rates
    (N each) and the temporaries that turn one into the other (measured peak: 5.3 frames
    x N doubles). ``bytes_per_value`` adds a cost per stored stretch, e.g. of its JSON.
    """
    n, f = chain.segments, chain.frames
    return int(8 * f * (2 * (n - 1) + 4 * n + 2) + bytes_per_value * f * n)


def memory_limit() -> int:
    """The most bytes a run may hold: half this machine's memory (8 GiB if unknown)."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") // 2
    except (AttributeError, ValueError, OSError):
        return 8 * 2**30


def check_memory(
    chain: Chain, *, bytes_per_value: float = 0.0, label: str = "frames x segments"
) -> None:
    """ValueError, before any work, if a run of ``chain`` would not fit in memory."""
    need, limit = memory_needed(chain, bytes_per_value=bytes_per_value), memory_limit()
    if need > limit:
        raise ValueError(
            f"{label}: {chain.frames} frames of {chain.segments} segments need about "
            f"{_gib(need)} of memory (at most {_gib(limit)} here, half this machine's); "
            "use fewer frames or segments"
        )


def _gib(b: float) -> str:
    return f"{b / 2**30:.3g} GiB"


def check_method(model: str, method: str | None, *, label: str = "method") -> str:
    """The method to use for ``model`` (its default for None); ValueError if it has none such."""
    methods = MODEL_METHODS[model]
    if method is None:
        return methods[0]
    if method not in methods:
        raise ValueError(
            f"{label} must be one of {', '.join(methods)} for the {model} model; got {method!r}"
        )
    return method


def check_rtol(rtol: float | None, *, label: str = "rtol") -> None:
    """ValueError unless ``rtol`` is None (the default) or a number in RTOL_RANGE."""
    lo, hi = RTOL_RANGE
    if rtol is not None and not (_number(rtol) and lo < rtol < hi):
        shown = f"{rtol:g}" if isinstance(rtol, float) else repr(rtol)
        raise ValueError(f"{label} must be a number in ({lo:g}, {hi:g}); got {shown}")


def _number(x: object) -> bool:
    return (
        isinstance(x, (int, float, np.integer, np.floating))
        and not isinstance(x, bool)
        and math.isfinite(float(x))
    )
