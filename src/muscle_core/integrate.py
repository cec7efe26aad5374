"""Stiff integration of banded ODE systems: SUNDIALS CVODE first, scipy as peers.

Every system here has an analytic Jacobian in LAPACK banded layout (``jac_banded``),
with ``LBAND`` sub- and ``UBAND`` super-diagonals. Measured in benchmarks/solvers.py,
CVODE (BDF) with that Jacobian is the fastest choice, so it is the default:

* up to ``DENSE_TEMPLATE_MAX`` unknowns, CVODE's band direct solver. sksundae hands
  the Jacobian callback a dense (n, n) template even for a band solver, so this path
  costs O(n^2) memory and is kept for small systems;
* above that, CVODE's GMRES preconditioned by the exact banded matrix I - gamma J,
  factored with LAPACK (dgbtrf). GMRES then converges in one iteration: a direct band
  solve with the analytic Jacobian, in O(n) memory.

For the isometric chain with the sfu curves, ``"rodas3"`` runs the whole integration in
one compiled loop (:mod:`.rosenbrock`, :func:`muscle_core.kernels.chain_rodas3`): Rodas3,
linearly implicit, one band LU and four solves a step, every frame the end of a step. It
has none of CVODE's per-call overhead, which is most of a small chain's run, and more
steps: faster for small chains, slower for large ones; ``"auto"`` picks by size
(:data:`AUTO_RODAS3_MAX_SIZE`). At the default rtol it is the more accurate of the two
(benchmarks/solvers.py: 1.6e-6 against 5.9e-5 in stretch at N = 17).

scipy's BDF, Radau (sparse analytic Jacobian) and LSODA (banded analytic Jacobian) are
available for comparison; they run through :func:`step_through`, the stepping loop that
the overdamped model's RK45 uses too.

Every run has a budget (:class:`~muscle_core.runcontrol.Watch`: step attempts, wall
time, a cancellation hook), checked once per step attempt (by Rodas3 every
RODAS3_CHUNK / n attempts, between compiled calls), and ends with the frames it
reached. CVODE is checked from its right-hand side: once the budget is used up, the
callbacks return NaN, CVODE's corrector fails within a few dozen cheap calls and
returns the frames so far (scikit-sundae gives no other way out of a running solve
that keeps them); the result then says why it stopped, not CVODE's failure.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import NDArray

from .runcontrol import DEFAULT_MAX_STEPS, Status, Watch, solver_text

if TYPE_CHECKING:
    from collections.abc import Callable

    from scipy.integrate import OdeSolver
    from scipy.sparse import csc_matrix

__all__ = [
    "AUTO_RODAS3_MAX_SIZE",
    "DENSE_TEMPLATE_MAX",
    "GAVE_UP",
    "LBAND",
    "METHODS",
    "UBAND",
    "BandLayout",
    "BandedODE",
    "Integration",
    "integrate",
    "step_through",
    "wants_rodas3",
]

Array = NDArray[np.float64]

#: band structure shared by every interleaved (x_i, w_i) system in this package
LBAND, UBAND = 3, 2
#: largest system (unknowns) that uses CVODE's band direct solver
DENSE_TEMPLATE_MAX = 2000
METHODS = ("cvode", "rodas3", "auto", "bdf", "radau", "lsoda")
#: "auto" takes the compiled Rodas3 up to this many unknowns (N <= 25), CVODE above: at
#: N = 17 Rodas3 took 1.3-1.4 ms against CVODE's 1.7-3.7 ms (lambda_M 0.9, 1.2, 1.4), at
#: N = 25 1.9 ms against 1.7-3.6 ms, at N = 40 3.0-3.2 against 1.8-6.4 ms, at N = 200 16
#: against 4.5-15 ms: every frame ends one of its steps, CVODE steps past frames
AUTO_RODAS3_MAX_SIZE = 48


class BandedODE(Protocol):
    size: int

    def rhs(self, t: float, y: Array, out: Array | None = None) -> Array: ...

    def jac_banded(self, t: float, y: Array) -> Array: ...


class BandLayout:
    """Index maps from the LAPACK band layout to dense and CSC storage."""

    def __init__(self, size: int) -> None:
        self.size = size

    @cached_property
    def index(self) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
        """(rows, cols, mask) of the band positions inside the matrix, column-major."""
        m = self.size
        off = np.arange(-UBAND, LBAND + 1)  # row - col, matching the rows of ab
        cols = np.broadcast_to(np.arange(m), (off.size, m))
        rows = cols + off[:, None]
        mask = (rows >= 0) & (rows < m)
        return rows.T[mask.T], cols.T[mask.T], mask.T.ravel()

    @cached_property
    def pattern(self) -> csc_matrix:
        """Every band entry as a structural non-zero, CSC with sorted indices."""
        from scipy.sparse import csc_matrix

        rows, cols, _ = self.index
        p = csc_matrix((np.ones(rows.size), (rows, cols)), shape=(self.size, self.size))
        p.sort_indices()
        return p

    def csc_data(self, ab: Array) -> Array:
        """Band values in the CSC order of :attr:`pattern`."""
        return ab.T.ravel()[self.index[2]]

    def sparse(self, ab: Array) -> csc_matrix:
        from scipy.sparse import csc_matrix

        p = self.pattern
        return csc_matrix((self.csc_data(ab), p.indices, p.indptr), shape=p.shape)

    def matvec(self, ab: Array, v: Array) -> Array:
        """J v from the band layout."""
        out = ab[UBAND] * v
        for k in range(1, UBAND + 1):
            out[:-k] += ab[UBAND - k, k:] * v[k:]
        for k in range(1, LBAND + 1):
            out[k:] += ab[UBAND + k, :-k] * v[:-k]
        return out


@dataclass
class Integration:
    """Raw outcome of an integration: the states at the times reached and the work done.

    t, y : the output times reached (a prefix of the requested ones) and the states there.
    status : :class:`~muscle_core.runcontrol.Status` (0: reached the end, 1: stopped by
        the budget, 2: cancelled, -1: failed); ``success`` is ``status == 0``.
    steps : step attempts. For scipy's methods and RK45 the accepted steps, counted by
        :func:`step_through`; for CVODE, whose step counter scikit-sundae does not
        expose, its step attempts (accepted or rejected, and the few trial evaluations
        of its start-up), each seen as a new time at which it evaluates the right-hand
        side (its Newton iterations within one attempt share that time); for Rodas3 its
        step attempts, accepted or rejected.
    rhs_evaluations, jacobian_evaluations : calls of the model's right-hand side and
        Jacobian. wall_time : seconds in the solver, callbacks included.
    """

    t: Array
    y: Array
    status: Status
    message: str
    method: str
    steps: int
    rhs_evaluations: int
    jacobian_evaluations: int
    wall_time: float = 0.0

    @property
    def success(self) -> bool:
        return self.status == Status.REACHED_END


def integrate(
    ode: BandedODE,
    t_eval: Array,
    y0: Array,
    *,
    method: str = "cvode",
    rtol: float = 1e-4,
    atol: float | Array = 1e-6,
    watch: Watch | None = None,
) -> Integration:
    """Integrate ``ode`` from y0 at t_eval[0] and report the state at every t_eval reached.

    watch : the run's budget (:class:`~muscle_core.runcontrol.Watch`: step attempts, wall
        time, cancellation; default 500,000 attempts); a run that exceeds it stops with
        the frames it reached, status BUDGET or CANCELLED.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    if method == "auto":
        small = wants_rodas3(method, ode.size) and getattr(ode, "rodas3", None) is not None
        method = "rodas3" if small else "cvode"
    watch = watch if watch is not None else Watch(DEFAULT_MAX_STEPS)
    layout = BandLayout(ode.size)
    counts = [0, 0]  # right-hand sides, Jacobians
    start = time.perf_counter()
    if method == "cvode":
        t, y, status, msg, name = _cvode(ode, layout, t_eval, y0, rtol, atol, watch, counts)
    elif method == "rodas3":
        t, y, status, msg, name = _rodas3(ode, t_eval, y0, rtol, atol, watch, counts)
    else:
        t, y, status, msg, name = _scipy(ode, layout, method, t_eval, y0, rtol, atol, watch, counts)
    wall = time.perf_counter() - start
    if status in (Status.BUDGET, Status.CANCELLED):
        msg = watch.stop_message(float(t[-1]), float(t_eval[-1]), t.size, t_eval.size)
    return Integration(t, y, status, msg, name, watch.steps, counts[0], counts[1], wall)


def _cvode(ode, layout, t_eval, y0, rtol, atol, watch, counts):
    from sksundae.cvode import CVODE, CVODEJacTimes, CVODEPrecond

    n = layout.size
    nan = float("nan")

    def rhs(t, y, yp):
        counts[0] += 1
        if t != watch.last_t:  # a new step attempt
            watch.last_t = t
            watch.tick()
        if watch.status is not None:  # stop: CVODE fails fast on NaN (module docstring)
            yp.fill(nan)
            return
        ode.rhs(t, y, yp)

    def jac(t, y):
        counts[1] += 1
        return ode.jac_banded(t, y)

    common = {"method": "BDF", "rtol": rtol, "atol": atol, "max_num_steps": watch.max_steps}
    if n <= DENSE_TEMPLATE_MAX:
        rows, cols, mask = layout.index

        def jacfn(t, y, yp, jj):
            if watch.status is not None:
                jj[rows, cols] = nan
                return
            jj[rows, cols] = jac(t, y).T.ravel()[mask]

        solver = CVODE(rhs, linsolver="band", lband=LBAND, uband=UBAND, jacfn=jacfn, **common)
        name = "cvode-band"
    else:
        from scipy.linalg.lapack import dgbtrf, dgbtrs

        state: dict[str, Any] = {}

        def psetup(t, y, yp, jok, jnew, gamma):
            if watch.status is not None:
                jnew[0] = 0
                return
            if jok and "ab" in state:
                jnew[0] = 0
            else:
                state["ab"] = jac(t, y)
                jnew[0] = 1
            m = np.zeros((2 * LBAND + UBAND + 1, n))
            m[LBAND:] = -gamma * state["ab"]
            m[LBAND + UBAND] += 1.0
            lu, piv, info = dgbtrf(m, LBAND, UBAND)
            if info != 0:
                raise RuntimeError(f"banded LU of I - gamma J failed (info={info})")
            state["lu"] = (lu, piv)

        def psolve(t, y, yp, r, z, gamma, delta, lr):
            if watch.status is not None:
                z.fill(nan)
                return
            lu, piv = state["lu"]
            z[:] = dgbtrs(lu, LBAND, UBAND, r, piv)[0]

        def jtimes(t, y, yp, v, jv):
            if watch.status is not None:
                jv.fill(nan)
                return
            jv[:] = layout.matvec(state["ab"], v)

        solver = CVODE(
            rhs,
            linsolver="gmres",
            krylov_dim=5,
            precond=CVODEPrecond(psetup, psolve, "left"),
            jactimes=CVODEJacTimes(None, jtimes),
            **common,
        )
        name = "cvode-gmres-band-precond"
    tspan = np.asarray(t_eval, float)
    # scikit-sundae returns every internal step for a 2-point tspan: add an output time
    # just before the end, so that CVODE's first target (which sets its first step) is
    # still about the end, as in that one-step mode
    pad = tspan.size == 2
    if pad:
        tspan = np.array([tspan[0], tspan[1] - 1e-9 * (tspan[1] - tspan[0]), tspan[1]])
    with solver_text() as text:
        sol = solver.solve(tspan, np.asarray(y0, float))
    t, y = np.asarray(sol.t), np.asarray(sol.y)
    if not sol.success:  # the last row is where CVODE gave up, not an output time
        t, y = t[:-1], y[:-1]
    if pad:
        keep = [i for i in (0, 2) if i < t.size]
        t, y = t[keep], y[keep]
    if watch.status is not None:
        return t, y, watch.status, "", name
    if sol.success:
        return t, y, Status.REACHED_END, str(sol.message), name
    said = " ".join(text.getvalue().split())  # SUNDIALS' own text: where and why
    return t, y, Status.FAILED, f"{sol.message}{f' ({said})' if said else ''}", name


#: a compiled Rodas3 call makes RODAS3_CHUNK / (unknowns) step attempts at most before
#: the budget and the cancel hook are looked at again (50 at N = 1000: about 20 ms)
RODAS3_CHUNK = 100_000


def wants_rodas3(method: str, size: int) -> bool:
    """Whether ``method`` runs Rodas3 on a system of ``size`` unknowns where it can."""
    return method == "rodas3" or (method == "auto" and size <= AUTO_RODAS3_MAX_SIZE)


def _why_no_rodas3(ode: BandedODE) -> str:
    from . import kernels

    if not hasattr(ode, "rodas3"):
        return "integrates the isometric chain only, not this system"
    if not kernels.enabled():
        return "needs numba (installed, and MUSCLE_CORE_JIT not 0)"
    if not kernels.rodas3_enabled():
        return "could not be compiled by numba here (its warning says why)"
    return "is compiled for the sfu curves only"


def _rodas3(ode, t_eval, y0, rtol, atol, watch, counts):
    run = getattr(ode, "rodas3", None)
    if run is None:
        raise ValueError(f"method 'rodas3' {_why_no_rodas3(ode)}; use method 'cvode'")
    # fresh, writable float arrays: the types the kernel was compiled for (kernels.warm)
    t_eval = np.array(t_eval, float)
    n = ode.size
    y = np.array(y0, float)
    frames = np.empty((t_eval.size, n))
    frames[0] = y
    tol = np.array(np.broadcast_to(np.asarray(atol, float), (n,)))
    state = np.array([t_eval[0], 0.0, 0.0, 0.0, 0.0])  # t, next step (0: estimate), counts
    k, code, used = 1, 0, 0
    while k < t_eval.size and code >= 0:
        if watch.spent(used) is not None:  # before each call, the first one too
            used = 0
            break
        before = state[2]
        allowed = watch.allowance(max(1, RODAS3_CHUNK // n))
        k, code = run(y, state, t_eval, k, frames, tol, float(rtol), allowed)
        used = int(state[2] - before)
    watch.steps += used  # the last call's attempts
    counts[0] += int(state[3])
    counts[1] += int(state[4])
    t, y_out = t_eval[:k], frames[:k]
    if code < 0:
        msg = (
            f"Rodas3: the step size fell below rounding at t = {state[0]:.6g} s (a state "
            "that is not finite, or a singular iteration matrix)"
        )
        return t, y_out, Status.FAILED, msg, "rodas3"
    if watch.status is not None:
        return t, y_out, watch.status, "", "rodas3"
    return t, y_out, Status.REACHED_END, "Reached the end of the output times.", "rodas3"


def _scipy(ode, layout, method, t_eval, y0, rtol, atol, watch, counts):
    from scipy.integrate import BDF, LSODA, Radau  # heavy import, only for the peers

    def rhs(t, y):
        counts[0] += 1
        return ode.rhs(t, y)

    def jac(t, y):
        counts[1] += 1
        return ode.jac_banded(t, y)

    kw: dict[str, object]
    if method == "lsoda":
        kw = {"jac": jac, "lband": LBAND, "uband": UBAND}
    else:
        kw = {"jac": lambda t, y: layout.sparse(jac(t, y))}
    cls = {"bdf": BDF, "radau": Radau, "lsoda": LSODA}[method]
    solver = cls(rhs, t_eval[0], y0, t_eval[-1], rtol=rtol, atol=atol, **kw)
    t, y, status, msg = step_through(solver, t_eval, watch)
    return t, y, status, msg, f"scipy-{method}"


#: step_through's message when its ``give_up`` said so (the caller goes on another way)
GAVE_UP = "gave up"


def step_through(
    solver: OdeSolver,
    t_eval: Array,
    watch: Watch,
    give_up: Callable[[OdeSolver], bool] | None = None,
) -> tuple[Array, Array, Status, str]:
    """Step a scipy OdeSolver to t_eval[-1], as solve_ivp does, within ``watch``'s budget.

    Frames come from the solver's dense output over each step, as solve_ivp's
    ``t_eval``. Returns (times reached, states there, status, message); a stopped run's
    message is left to the caller (:meth:`Watch.stop_message`). ``give_up(solver)``,
    asked after each step, ends the stepping with Status.FAILED and :data:`GAVE_UP`:
    the solver is then at solver.t, past the last frame returned.
    """
    y = np.empty((t_eval.size, solver.n))
    y[0] = solver.y
    k = 1
    while k < t_eval.size:
        stop = watch.tick()
        if stop is not None:
            return t_eval[:k], y[:k], stop, ""
        message = solver.step()
        if solver.status == "failed":
            return t_eval[:k], y[:k], Status.FAILED, str(message)
        j = int(np.searchsorted(t_eval, solver.t, side="right"))
        if j > k:
            y[k:j] = solver.dense_output()(t_eval[k:j]).T
            k = j
        if give_up is not None and k < t_eval.size and give_up(solver):
            return t_eval[:k], y[:k], Status.FAILED, GAVE_UP
    return (
        t_eval,
        y,
        Status.REACHED_END,
        "The solver successfully reached the end of the integration interval.",
    )
