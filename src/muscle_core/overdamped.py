"""The overdamped chain: the Re_MSK -> 0 limit of eq. nondim_final.

Without inertia every segment carries the same tension T(t), and the fixed total length
makes the strain rates sum to zero:

    F(l_i, e_i) = T(t),   sum_i e_i = 0,   d l_i / dt = eps0 e_i,   i = 1 .. N.

Given the stretches, each e_i is the inverse force-velocity curve at
(T/F0 - (1-chi) F_P - chi F_NH) / ((1-chi) a F_A), and T solves sum_i e_i(T) = 0, which
is monotone in T (F_V is inverted on its increasing part: ``ForceVelocityCurve.e_top``);
a safeguarded Newton iteration finds it, compiled for the sfu curves
(:func:`muscle_core.kernels.overdamped_balance`) and, from numpy's H_i and A_i, for De
Groote's and Thelen's (:func:`muscle_core.kernels.overdamped_tension`). The resulting ODE in l has
the slow roots -K/c of the damped spectrum as its rates: at the paper's muscle about
1 1/s, where explicit RK45 takes a few dozen steps. A stiff base material makes them
fast (chi_BM = 0.05 and kappa/sigma0 = 1000: 1.8e4 1/s; RK45 reached t = 0.33 s of 6 in
15 s at N = 4), so ``"auto"`` takes BDF with the exact Jacobian (:meth:`jacobian`) where
RK45 would be held by stability rather than accuracy; where BDF fails or stalls
(:data:`WINDOW`), RK45 takes it :data:`RESCUE_STEPS` steps further and BDF goes on.
It integrates the deviations d_i = l_i - lambda_M, so that rtol bounds their error (a
relative tolerance on l ~ 1 would allow errors of 1e-6 in deviations of 1e-7).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from . import kernels
from .chain import Chain
from .integrate import GAVE_UP, Integration, step_through
from .muscle import HillForce
from .runcontrol import Status, Watch

if TYPE_CHECKING:
    from scipy.integrate import OdeSolver

__all__ = [
    "ATOL_SCALE",
    "DEFAULT_RTOL",
    "METHODS",
    "STIFF_STEPS",
    "OverdampedChain",
    "default_atol",
    "solve_overdamped",
]

#: the default first: "auto" is RK45, or BDF where the chain is stiff (module docstring)
METHODS = ("auto", "rk45", "bdf")
#: "auto" takes BDF where RK45's stability (|h rate| <= 3.3) alone needs more steps
STIFF_STEPS = 5000.0
#: its default relative tolerance, on the deviations l_i - lambda_M
DEFAULT_RTOL = 1e-6
#: default absolute tolerance per unit of rtol and of the perturbation amplitude a, as
#: chain.default_atol: atol = rtol a ATOL_SCALE (1e-9 at the defaults)
ATOL_SCALE = 0.1


def default_atol(chain: Chain, rtol: float) -> float:
    """Absolute tolerance on the deviations l_i - lambda_M: rtol a ATOL_SCALE."""
    return rtol * chain.perturbation * ATOL_SCALE


Array = NDArray[np.float64]


class OverdampedChain:
    """Force balance of a massless chain; ``rates(l)`` returns e_i and the tension."""

    def __init__(self, chain: Chain) -> None:
        mu = chain.muscle
        self.chain = chain
        self.eps0 = mu.eps0
        self.hill = HillForce(mu)
        self.tension = float(self.hill.velocity(0.0))  # warm start, in units of F0
        self.n_rhs = 0
        # the same balance compiled: for the sfu curves whole (kernels.overdamped_balance),
        # for De Groote's and Thelen's its loop on T (kernels.overdamped_tension)
        self._balance = kernels.overdamped_balance(mu)
        self._tension = kernels.overdamped_tension(mu)

    def rates(self, lam: Array, *, strict: bool = True) -> tuple[Array, float]:
        """Strain rates e_i (normalised by eps0) and tension T / F0 at stretches l.

        ``strict`` refuses segments that have no active force (a F_A <= 0), where the
        balance does not fix a strain rate; otherwise such a segment moves at the
        curve's extreme rate (only trial stages of the integrator go there).
        """
        if self._balance is not None:
            lam = np.array(lam, dtype=float, order="C")  # the one type the kernel is for
            e = np.empty_like(lam)
            t, refused = self._balance(lam, e, self.tension, strict)
            if refused < 0:
                if np.isfinite(t):
                    self.tension = t
                return e, t
            # a segment without active force: numpy's path says which, below
        h, a = self.hill.split(lam)
        if np.any(a <= 0.0):
            if strict:
                i = int(np.argmin(a))
                raise ValueError(
                    "the overdamped model needs a*F_A(l) > 0 on every segment (activation "
                    f"> 0, stretch inside the active range); segment {i + 1} has "
                    f"l = {lam[i]:.4f}"
                )
            a = np.maximum(a, 1e-12)
        if self._tension is not None:
            if not (np.isfinite(h).all() and np.isfinite(a).all()):
                # a NaN or infinite stretch (a failing trial step): no balance, as numpy's
                # path and the sfu kernel, and the tension kept
                return np.full(lam.shape, np.nan), math.nan
            e = np.empty(lam.shape)
            t = self._tension(h, a, e, self.tension)
            if math.isfinite(t):
                self.tension = t
            return e, t
        fv = self.hill.velocity
        # below lo every e_i sits at e_min (sum < 0), above hi at e_top (sum > 0)
        v_min, v_top = float(fv(fv.e_min)), float(fv(fv.e_top))
        lo = float(np.min(h + a * v_min))
        hi = float(np.max(h + a * v_top))
        t = min(max(self.tension, lo), hi)
        tol = 1e-13 * lam.size
        for _ in range(200):
            e = fv.inverse((t - h) / a)
            g = float(e.sum())
            if abs(g) <= tol or hi - lo <= 1e-15 * max(1.0, abs(t)):
                break
            if g > 0:
                hi = t
            else:
                lo = t
            # dg/dT = sum de_i/dT; a segment on a flat part of F_V does not respond, nor
            # one held at an end (its force outside F_V's range; De Groote's F_V rises
            # through both ends: counted, they made each Newton step a fraction of the
            # way, and 200 steps ended with sum e_i = -13 at chi_BM 0.05, kappa 1000)
            gain = a * fv.derivative(e)
            y = (t - h) / a
            moves = (gain > 1e-9) & (y > v_min) & (y < v_top)
            slope = float(np.sum(np.where(moves, 1.0 / np.where(moves, gain, 1.0), 0.0)))
            step = t - g / slope if slope > 0 else lo - 1.0
            # Newton inside the bracket, bisection otherwise (rtsafe)
            t = step if lo < step < hi else 0.5 * (lo + hi)
        e -= e.mean()  # the last round-off, so that sum(l) stays exact
        if np.isfinite(t):  # a NaN stretch (a failing trial step) must not spoil the next
            self.tension = t
        return e, t

    def rhs(self, t: float, lam: Array) -> Array:
        self.n_rhs += 1
        return self.eps0 * self.rates(lam, strict=False)[0]

    def slopes(self, lam: Array) -> tuple[Array, Array]:
        """(k, c): k_i = K_i / C_i and c_i = 1 / C_i at the balance of stretches l, zero
        for a segment whose rate does not respond (a flat part or an end of F_V).

        K = dF/dl and C = dF/de over F0, so a segment's rate moves as de_i = c_i dT -
        k_i dl_i, and sum_i de_i = 0 gives dT = sum_j k_j dl_j / sum_j c_j.
        """
        e, t = self.rates(lam, strict=False)
        _, big_k, big_c = self.hill.with_slopes(lam, e)
        # held at an end: its force beyond F_V's range, as in the balance (an inverse
        # may round an end to 1e-13 inside it, so e alone does not tell)
        h, a = self.hill.split(lam)
        fv = self.hill.velocity
        with np.errstate(divide="ignore", invalid="ignore"):
            y = (t - h) / a
        moves = (big_c > 1e-9) & (y > float(fv(fv.e_min))) & (y < float(fv(fv.e_top)))
        c = np.where(moves, 1.0 / np.where(moves, big_c, 1.0), 0.0)
        return big_k * c, c

    def jacobian(self, t: float, lam: Array) -> Array:
        """d(dl/dt)/dl = eps0 (w k^T - diag(k)), w = c / sum c (:meth:`slopes`): N x N.

        Diagonal plus rank one: the implicit solver's linear algebra is dense, which at
        N = 1000 costs 0.06 s per LU factorisation here, and BDF refactorises rarely.
        """
        k, c = self.slopes(lam)
        total = float(c.sum())
        jac = np.outer(c / total, k) if total > 0.0 else np.zeros((k.size, k.size))
        jac[np.diag_indices(k.size)] -= k
        return self.eps0 * jac

    def fastest_rate(self, lam: Array) -> float:
        """eps0 max|k_i|, 1/s: the spectral radius of :meth:`jacobian`, about (near the
        uniform chain at chi_BM = 0.05, kappa/sigma0 = 1000, N = 4: 18,383 against
        18,382 1/s; at the paper's muscle, N = 17: 1.405 against 1.405)."""
        k, _ = self.slopes(lam)
        return self.eps0 * float(np.abs(k).max())

    def stability_steps(self, lam: Array, t_end: float) -> float:
        """RK45 steps that stability alone would need over t_end: its stable steps are
        at most 3.3 / eps0 max|K_i / C_i|, over every segment whose F_V has a slope,
        held or not: a segment held at an end at the start (most of a stiff chain) comes
        free within milliseconds (:meth:`fastest_rate` counts only the free ones: with it
        De Groote's chain at chi_BM 0.05, kappa/sigma0 1000, N = 200 went to RK45 and
        reached t = 2.79 s of 6 in 20 s)."""
        e, _ = self.rates(lam, strict=False)
        _, big_k, big_c = self.hill.with_slopes(lam, e)
        slope = big_c > 1e-9
        if not slope.any():
            return 0.0
        fastest = self.eps0 * float(np.abs(big_k[slope] / big_c[slope]).max())
        return fastest * t_end / 3.3


#: "auto" leaves BDF for RK45 when BDF fails, or when its last WINDOW steps were on
#: average shorter than SLOW times RK45's stability limit 3.3 / (eps0 max|k_i|) there.
#: The runs that needed it (BDF's steps at 1e-9 s where RK45 went on at 1e-4 s, with
#: Thelen's curves or the sfu curve's end) were a balance that did not hold (F_V
#: inverted past its top; Newton steps counting segments held at an end), fixed since.
#: De Groote's chain at chi_BM 0.3, kappa 1e4 still stalls BDF for good (steps of 1e-13
#: s at t = 4e-7 s, where segments come free of F_V's ends: a kink in the rates that
#: BDF's Newton iteration cannot converge across), and RK45, held by stability to steps
#: of 1e-6 s (its fastest rate 3.2e6 1/s), used up the 500,000-step budget at t = 0.48 s
#: of 6 (266 s). So RK45 takes only RESCUE_STEPS steps past the stall, and BDF goes on
#: from there (again and again, within the run's budget).
WINDOW, SLOW = 30, 1e-3
RESCUE_STEPS = 200


def _after(steps: int) -> Callable[[OdeSolver], bool]:
    """A give-up test that ends a leg after ``steps`` steps."""
    taken = [0]

    def done(_solver: OdeSolver) -> bool:
        taken[0] += 1
        return taken[0] >= steps

    return done


def _slower_than_rk45(model: OverdampedChain, lam_m: float) -> Callable[[OdeSolver], bool]:
    times: list[float] = []

    def slow(solver: OdeSolver) -> bool:
        times.append(solver.t)
        if len(times) <= WINDOW or len(times) % 5:
            return False
        fastest = model.fastest_rate(solver.y + lam_m)
        mean_step = (times[-1] - times[-1 - WINDOW]) / WINDOW
        return fastest > 0.0 and mean_step * fastest < SLOW * 3.3

    return slow


def solve_overdamped(
    chain: Chain,
    *,
    method: str = "auto",
    rtol: float = DEFAULT_RTOL,
    atol: float | None = None,
    watch: Watch | None = None,
) -> tuple[Integration, Array, Array]:
    """Integrate the overdamped chain from the same start as the inertial one.

    ``method``: ``"rk45"``, ``"bdf"`` (scipy's, with :meth:`OverdampedChain.jacobian`)
    or ``"auto"``: BDF where RK45 would need more than STIFF_STEPS steps for stability
    alone at the start, else RK45; a BDF that stalls is taken past the stall by
    RESCUE_STEPS steps of RK45, then goes on (method ``"bdf+rk45"``). Returns the
    solver's outcome, the stretches and the strain rates (NaN where the balance has
    none); :func:`muscle_core.results.simulate` checks the options and wraps these in a
    SimulationResult. ``watch`` (the run's budget) counts the accepted steps. ``atol``
    (on the deviations l_i - lambda_M) defaults to :func:`default_atol`.
    """
    from scipy.integrate import BDF, RK45

    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}; got {method!r}")
    model = OverdampedChain(chain)
    t_eval = np.linspace(0.0, chain.t_end, chain.frames)
    lam0 = chain.initial_stretch()
    lam_m = chain.lambda_m
    atol = default_atol(chain, rtol) if atol is None else atol
    watch = watch if watch is not None else Watch()
    start = time.perf_counter()
    solver: BDF | RK45 | None = None
    auto = method == "auto"
    legs: list[BDF] = []  # every BDF leg, for its Jacobian evaluations
    if auto:
        stiff = model.stability_steps(lam0, chain.t_end) > STIFF_STEPS
        method = "bdf" if stiff else "rk45"
    try:
        model.rates(lam0)  # refuse a start the balance cannot hold
        fun = lambda t, d: model.rhs(t, d + lam_m)  # noqa: E731
        if method == "rk45":
            solver = RK45(fun, 0.0, lam0 - lam_m, chain.t_end, rtol=rtol, atol=atol)
            t, dev, status, msg = step_through(solver, t_eval, watch)
        else:
            jac = lambda t, d: model.jacobian(t, d + lam_m)  # noqa: E731
            solver = BDF(fun, 0.0, lam0 - lam_m, chain.t_end, rtol=rtol, atol=atol, jac=jac)
            slow = _slower_than_rk45(model, lam_m) if auto else None
            legs.append(solver)
            t, dev, status, msg = step_through(solver, t_eval, watch, slow)
            while auto and status == Status.FAILED:
                # RK45 from where BDF got, past what stalled it, then BDF again
                rest = np.concatenate(([solver.t], t_eval[t.size :]))
                solver = RK45(fun, solver.t, solver.y, chain.t_end, rtol=rtol, atol=atol)
                t2, dev2, status, msg = step_through(solver, rest, watch, _after(RESCUE_STEPS))
                t, dev = np.concatenate((t, t2[1:])), np.concatenate((dev, dev2[1:]))
                method = "bdf+rk45"
                if status != Status.FAILED or msg != GAVE_UP:
                    break  # the end, the budget, or RK45 itself failed
                rest = np.concatenate(([solver.t], t_eval[t.size :]))
                solver = BDF(fun, solver.t, solver.y, chain.t_end, rtol=rtol, atol=atol, jac=jac)
                legs.append(solver)
                slow = _slower_than_rk45(model, lam_m)
                t2, dev2, status, msg = step_through(solver, rest, watch, slow)
                t, dev = np.concatenate((t, t2[1:])), np.concatenate((dev, dev2[1:]))
        lam = dev + lam_m
    except ValueError as exc:
        t, lam, status, msg = t_eval[:1], lam0[None, :], Status.FAILED, str(exc)
    wall = time.perf_counter() - start
    if status in (Status.BUDGET, Status.CANCELLED):
        msg = watch.stop_message(float(t[-1]), chain.t_end, t.size, t_eval.size)
    rate = np.full_like(lam, np.nan)
    if status != Status.FAILED:
        try:
            for j in range(t.size):
                rate[j] = model.rates(lam[j])[0]
        except ValueError:  # a frame the balance cannot hold keeps NaN from there on
            pass
    jac_evals = sum(leg.njev for leg in legs)
    run = Integration(
        t, lam, status, msg, f"{method}-overdamped", watch.steps, model.n_rhs, jac_evals, wall
    )
    return run, lam, rate
