"""Linear stability of the uniform state l_i = lambda_M (paper, Appendix A).

Linearising the chain about u = v = 0 with K = dF/dl and c = (dF/de) / eps0 at
(lambda_M, 0), each mode k = 1 .. N-1 of D0 (eigenvalue -mu_k, mu_k = 4 sin^2(k pi / 2N))
obeys

    m_i omega^2 + mu_k (c / l_s) omega + mu_k (K / l_s) = 0.           (damped)

The paper drops the force-velocity term (c = 0), which leaves

    omega_k = +- 2 sin(k pi / 2N) sqrt(-(N - 1) K / (l_s m)),           (undamped)

the appendix's formula with the square root its print lacks (docs/errata.md,
"Eigenvalues"). Both spectra are closed form and O(N). On the dip (K < 0) each has a
positive real root; the damped one, close to -K/c, is the growth rate a simulation
shows. The undamped one is right in sign but wrong in time scale by orders of magnitude.
The largest real part of either spectrum is also closed form from two modes only
(:func:`max_growth_rate`, :func:`undamped_growth_rate`), which is what a stability map
over millions of settings evaluates (:mod:`muscle_core.sweep`).

A force-velocity curve with a kink at e = 0 (thelen2003: slope 5 shortening, 10
lengthening) has no single damping: the linearised chain is piecewise linear, each
segment damped by the slope of its own side, and positively homogeneous. Its two
one-sided spectra (every segment on one side) bound its growth rate
(:func:`growth_rate_bounds`); the rate itself is :func:`kinked_growth_rate`, checked
against renormalised integrations of the piecewise-linear chain in the tests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .chain import Chain, chain_gain
from .measurement import FLOOR_FACTOR, GrowthFit, growth_fit
from .muscle import HillForce
from .results import SimulationResult
from .runcontrol import Status

__all__ = [
    "KINKED_NOTE",
    "LinearCoefficients",
    "StabilityReport",
    "damped_spectrum",
    "growth_rate_bounds",
    "kinked_growth_rate",
    "one_sided_growth_rates",
    "linear_coefficients",
    "linearised_spread",
    "measured_growth_rate",
    "mode_numbers",
    "predicted_window_rate",
    "report",
    "undamped_spectrum",
    "verdict",
    "Verdict",
    "SPLIT_FACTOR",
    "STATES",
    "max_growth_rate",
    "undamped_growth_rate",
]

Array = NDArray[np.float64]
Complex = NDArray[np.complex128]


@dataclass(frozen=True)
class LinearCoefficients:
    """Coefficients of the linearised chain at (lambda_M, 0), SI units.

    stiffness K = dF/dl (N); damping c = (dF/de) / eps0 (N s); node_mass m_i (kg);
    segment_length l_s (m); segments N. damping_shortening, damping_lengthening: c on
    either side of e = 0 (N s), equal unless F_V has a kink there (then ``damping`` is
    the side the curve's derivative at 0 takes, shortening for thelen2003).
    """

    stiffness: float
    damping: float
    node_mass: float
    segment_length: float
    segments: int
    damping_shortening: float
    damping_lengthening: float

    @property
    def kinked(self) -> bool:
        """True if the damping differs between shortening and lengthening."""
        return self.damping_shortening != self.damping_lengthening


def linear_coefficients(chain: Chain) -> LinearCoefficients:
    """K, c, m_i, l_s and N of ``chain`` linearised about its uniform state (lambda_M, 0).

    K = dF/dl (N) and c = (dF/de) / eps0 (N s) at lambda_M and zero strain rate: the
    coefficients of the per-mode quadratic m_i w^2 + mu_k (c / l_s) w + mu_k (K / l_s)
    (Appendix A with the force-velocity term kept, docs/errata.md "Damping").
    """
    mu = chain.muscle
    chain_gain(mu, chain.segments)  # ValueError if m_i l_s does not fit a float
    lam = np.array([chain.lambda_m])
    _, k, d = mu.force_and_derivatives(lam, np.array([0.0]))
    hill = HillForce(mu)
    amp = float(hill.split(lam)[1][0]) * mu.f0 / mu.eps0  # (1 - chi) a F_A F0 / eps0, N s
    short, long = hill.velocity.slopes_at_zero()
    return LinearCoefficients(
        float(k[0]),
        float(d[0]) / mu.eps0,
        chain.node_mass,
        chain.segment_length,
        chain.segments,
        amp * short,
        amp * long,
    )


def mode_numbers(segments: int) -> NDArray[np.float64]:
    """mu_k = 4 sin^2(k pi / 2N), k = 1 .. N-1: minus the eigenvalues of D0."""
    k = np.arange(1, segments, dtype=float)
    return 4.0 * np.sin(k * np.pi / (2.0 * segments)) ** 2


def undamped_spectrum(
    chain: Chain, *, as_printed: bool = False, coefficients: LinearCoefficients | None = None
) -> Complex:
    """The paper's spectrum (c = 0): 2(N-1) eigenvalues, 1/s.

    ``as_printed=True`` returns the formula exactly as the appendix prints it,
    omega_k = +- 2 (N-1)/(l_s m) K sin(k pi / 2N) (times i if K > 0), whose units are
    not 1/s: kept only to show the erratum. ``coefficients``: the chain's
    :func:`linear_coefficients`, if the caller has them (they are most of the cost).
    """
    lc = linear_coefficients(chain) if coefficients is None else coefficients
    s = np.sin(np.arange(1, lc.segments, dtype=float) * np.pi / (2.0 * lc.segments))
    if as_printed:
        mag = 2.0 * abs(lc.stiffness) / (lc.segment_length * lc.node_mass) * s
    else:
        mag = 2.0 * s * np.sqrt(abs(lc.stiffness) / (lc.segment_length * lc.node_mass))
    root = mag * (1j if lc.stiffness > 0 else 1.0)
    return np.concatenate([root, -root]).astype(np.complex128)


#: why a kinked force-velocity curve has bounds instead of one damped spectrum
KINKED_NOTE = (
    "F_V has a kink at e = 0 (its slopes differ for shortening and lengthening), so the "
    "linearised chain is piecewise linear: each segment is damped by its own side's slope. "
    "'damped' (every segment shortening) and 'damped_lengthening' are its one-sided "
    "spectra; their largest real parts bound the growth rate (growth_rate_bounds). "
    "growth_rate is the rate it settles to (one segment on the faster side, the others "
    "on the slower); a run from a random start shows a rate between, over its first "
    "e-foldings (growth_rate_predicted_window of simulate)."
)

#: which damping a spectrum uses: dF/de at e = 0 as the curve's derivative gives it, or
#: the slope of one side of a kinked force-velocity curve
SIDES = ("zero", "shortening", "lengthening")


def damped_spectrum(
    chain: Chain, *, side: str = "zero", coefficients: LinearCoefficients | None = None
) -> Complex:
    """Roots of m_i w^2 + mu_k (c/l_s) w + mu_k (K/l_s) = 0 for every mode: 2(N-1), 1/s.

    Uses the cancellation-free form of the quadratic formula: with b = mu_k c / l_s
    and q = -(b + sign(b) sqrt(b^2 - 4 m_i mu_k K / l_s)) / 2, the roots are q / m_i and
    (mu_k K / l_s) / q. At large N the two differ by more than 15 orders of magnitude.
    ``side``: the damping c, one of SIDES; "shortening" and "lengthening" give the
    one-sided spectra of a kinked force-velocity curve (every segment on that side).
    ``coefficients``: as for :func:`undamped_spectrum`.
    """
    lc = linear_coefficients(chain) if coefficients is None else coefficients
    mu = mode_numbers(lc.segments)
    a = lc.node_mass
    b = mu * _side_damping(lc, side) / lc.segment_length
    c = mu * lc.stiffness / lc.segment_length
    disc = np.sqrt((b * b - 4.0 * a * c).astype(np.complex128))
    sign = np.where(b >= 0.0, 1.0, -1.0)
    q = -0.5 * (b + sign * disc)
    with np.errstate(divide="ignore", invalid="ignore"):
        r2 = np.where(q != 0, c / q, 0.0)
    return np.concatenate([q / a, r2]).astype(np.complex128)


def _side_damping(lc: LinearCoefficients, side: str) -> float:
    if side not in SIDES:
        raise ValueError(f"side must be one of {', '.join(SIDES)}; got {side!r}")
    return {
        "zero": lc.damping,
        "shortening": lc.damping_shortening,
        "lengthening": lc.damping_lengthening,
    }[side]


def growth_rate_bounds(chain: Chain) -> tuple[float, float]:
    """(lower, upper): the largest real parts of the two one-sided damped spectra, 1/s.

    Every segment shortening (damping from F_V'(0-)) or every one lengthening (F_V'(0+)).
    The piecewise-linear chain of a kinked curve grows at a rate between them
    (:func:`kinked_growth_rate`); for a curve smooth at e = 0 both equal the damped rate.
    """
    _, lo, hi = _one_sided(linear_coefficients(chain))
    return lo, hi


def _one_sided(lc: LinearCoefficients) -> tuple[float, float, float]:
    """(growth rate, lower, upper) of one chain's coefficients: one_sided_growth_rates."""
    g, lo, hi = one_sided_growth_rates(
        lc.stiffness,
        lc.damping_shortening,
        lc.damping_lengthening,
        lc.node_mass,
        lc.segment_length,
        lc.segments,
    )
    return float(g), float(lo), float(hi)


def one_sided_growth_rates(
    stiffness: ArrayLike,
    damping_shortening: ArrayLike,
    damping_lengthening: ArrayLike,
    node_mass: ArrayLike,
    segment_length: ArrayLike,
    segments: ArrayLike,
) -> tuple[Array, Array, Array]:
    """(growth rate, lower, upper) of the chain linearised with a one-sided damping each side.

    lower and upper are :func:`max_growth_rate` with either damping (N s); the growth
    rate is :func:`kinked_growth_rate` of them where that closed form holds (both
    dampings positive and every slow root real, i.e. the overdamped chain), else the
    upper bound; equal dampings give the damped rate itself. Elementwise, as
    :func:`max_growth_rate`: what :func:`report` and the stability maps use.
    """
    c_s = np.asarray(damping_shortening, dtype=float)
    c_l = np.asarray(damping_lengthening, dtype=float)
    r_s = max_growth_rate(stiffness, c_s, node_mass, segment_length, segments)[0]
    r_l = max_growth_rate(stiffness, c_l, node_mass, segment_length, segments)[0]
    lower, upper = np.minimum(r_s, r_l), np.maximum(r_s, r_l)
    c_min = np.minimum(c_s, c_l)
    mu_1 = 4.0 * np.sin(np.pi / (2.0 * np.asarray(segments, dtype=float))) ** 2
    k = np.asarray(stiffness, dtype=float)
    # m w^2 + mu (c w + K) / l_s = 0 has real roots for every mode iff K <= 0 or
    # mu_1 c^2 >= 4 m K l_s (the smallest mu binds); the larger damping is then real too
    real = (k <= 0.0) | (mu_1 * c_min**2 >= 4.0 * np.asarray(node_mass) * k * segment_length)
    closed = (c_min > 0.0) & real
    growth = np.where(
        c_s == c_l, upper, np.where(closed, kinked_growth_rate(lower, upper, segments), upper)
    )
    return growth, lower, upper


def kinked_growth_rate(lower: ArrayLike, upper: ArrayLike, segments: ArrayLike) -> Array:
    """Growth rate of the piecewise-linear chain from its one-sided rates, 1/s.

    Overdamped (Re_MSK -> 0), each segment i moves as eps0 e_i = r_i z_i with z_i its
    distance from a common threshold (the tension), r_i the one-sided rate of its side,
    and sum r_i z_i = 0. A class of n segments on one side has n - 1 modes of its own,
    at its rate; the two classes part at rho = N r_a r_b / (n_a r_b + n_b r_a), which
    lies between. Members of the faster class drift across the threshold until it holds
    one segment: the only pattern whose class modes do not outgrow the parting mode.
    So every start ends at

        rho = N r_hi r_lo / ((N - 1) r_lo + r_hi),   r_hi, r_lo = upper, lower,

    one segment on the faster side, N - 1 on the slower. The pattern takes several
    e-foldings of r_hi - rho to form, so a run shows a rate between the transient one of
    its start (:func:`linearised_spread`) and rho. Equal bounds give that rate; elementwise.
    """
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    n = np.asarray(segments, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = n * hi * lo / ((n - 1.0) * lo + hi)
    return np.where(hi == lo, hi, np.where(np.isfinite(rho), rho, 0.0))


def linearised_spread(chain: Chain, t: ArrayLike, *, rtol: float = 1e-9) -> Array:
    """Spread of the linearised chain from ``chain``'s own start at times t (s).

    A curve smooth at e = 0: the exact solution, mode by mode (each of the per-mode
    quadratic's two roots, velocities zero at t = 0). A kinked curve: the piecewise-
    linear chain, overdamped, integrated with RK45 at ``rtol`` (each segment damped by
    its side's slope, the tension solved exactly from the sorted stiffness forces).
    This is linear theory's prediction for the very window a run is fitted over.
    """
    t = np.asarray(t, dtype=float)
    lc = linear_coefficients(chain)
    n = chain.segments
    x0 = chain.initial_displacement()
    if not lc.kinked:
        from scipy.fft import dst

        q0 = dst(x0, type=1, norm="ortho")  # D0's orthonormal sine modes, O(N log N)
        mu = mode_numbers(n)
        a = lc.node_mass
        b = mu * lc.damping / lc.segment_length
        c = mu * lc.stiffness / lc.segment_length
        disc = np.sqrt((b * b - 4.0 * a * c).astype(np.complex128))
        q = -0.5 * (b + np.where(b >= 0.0, 1.0, -1.0) * disc)
        slow, fast = c / q, q / a
        out = np.empty(t.size)
        for j, tj in enumerate(t):
            # q(t) = q0 (fast e^{slow t} - slow e^{fast t}) / (fast - slow): q' = 0 at t = 0
            with np.errstate(over="ignore", under="ignore", invalid="ignore"):
                amp = (fast * np.exp(slow * tj) - slow * np.exp(fast * tj)) / (fast - slow)
            x = dst(q0 * amp.real, type=1, norm="ortho")
            out[j] = np.diff(np.concatenate(([0.0], x, [0.0]))).std()
        return out
    from scipy.integrate import solve_ivp

    eps0, f0 = chain.muscle.eps0, chain.muscle.f0
    kk = lc.stiffness / f0  # per F0, per unit stretch; c per F0 per unit e below
    cs, cl = lc.damping_shortening * eps0 / f0, lc.damping_lengthening * eps0 / f0
    d0 = np.diff(np.concatenate(([0.0], x0, [0.0])))
    scale = float(np.abs(d0).max())
    sol = solve_ivp(
        lambda _t, d: eps0 * _piecewise_rates(kk * d, cs, cl),
        (0.0, float(t.max())),
        d0 / scale,
        t_eval=t,
        rtol=rtol,
        atol=1e-3 * rtol,
    )
    return sol.y.std(axis=0) * scale


def predicted_window_rate(result: SimulationResult, fit: GrowthFit | None = None) -> float:
    """Linear theory's growth rate over the window a run's rate is fitted on, 1/s.

    The log-slope of :func:`linearised_spread` (from the run's own start) over the
    frames of ``fit`` (default :func:`muscle_core.measurement.growth_fit` of the run).
    For a curve smooth at e = 0 it is the damped rate (every slow root is nearly the
    same); for a kinked one, the rate of the piecewise-linear chain over that window,
    which is what the run should show. NaN without a window.
    """
    fit = growth_fit(result) if fit is None else fit
    if not np.isfinite(fit.rate):
        return float("nan")
    t = result.t
    stop = int(np.searchsorted(t, fit.t_stop, side="right"))
    sel = t[:stop] >= fit.t_start
    spread = linearised_spread(result.chain, t[:stop])
    return float(np.polyfit(t[:stop][sel], np.log(spread[sel]), 1)[0])


def _piecewise_rates(kd: Array, c_short: float, c_long: float) -> Array:
    """Strain rates e_i with K d_i + c_i e_i = T, sum e_i = 0, c_i by the sign of e_i.

    e_i = g(T - K d_i), g(z) = z / c_long (z > 0) or z / c_short; sum g is increasing and
    piecewise linear in T with breaks at the K d_i, so T is exact from the sorted values.
    """
    s = np.sort(kd)
    n = s.size
    below = np.arange(n)
    cum = np.concatenate(([0.0], np.cumsum(s)))
    tot = cum[-1]
    f = (below * s - cum[:-1]) / c_long + ((n - below) * s - (tot - cum[:-1])) / c_short
    j = int(np.searchsorted(f, 0.0))  # the root lies in [s[j-1], s[j]]: j values below
    if j == 0:
        return np.zeros(n)
    tension = (cum[j] / c_long + (tot - cum[j]) / c_short) / (j / c_long + (n - j) / c_short)
    z = tension - kd
    e = np.where(z > 0.0, z / c_long, z / c_short)
    return e - e.mean()


def measured_growth_rate(result: SimulationResult) -> float:
    """Growth rate (1/s) fitted to the spread over the run's linear window.

    :func:`muscle_core.measurement.growth_fit` chooses the window (forces within 1 % of
    their linearisation, spread far above the solver's floor) and says which it is;
    this is its rate. NaN if no window has enough frames.
    """
    return growth_fit(result).rate


@dataclass(frozen=True)
class StabilityReport:
    """Predicted against measured stability of one chain.

    growth_rate_predicted: largest real part of the damped spectrum, 1/s; for a kinked
        force-velocity curve the rate of the piecewise-linear chain, kinked_growth_rate.
    growth_rate_undamped: largest real part of the paper's undamped spectrum, 1/s.
    stable: the linear verdict, growth_rate_predicted < 0.
    slope: dF/dl at (lambda_M, 0) in units of F0; its sign alone decides ``stable``.
    growth_rate_bounds: (lower, upper), the one-sided spectra's largest real parts
        (growth_rate_bounds); equal unless F_V is kinked at e = 0.
    oscillatory: the fastest-growing (or slowest-decaying) mode is complex: damping too
        weak or negative (a F_A < 0) to hold the chain on its slow manifold.
    """

    growth_rate_predicted: float
    growth_rate_undamped: float
    stable: bool
    slope: float
    growth_rate_bounds: tuple[float, float] = (np.nan, np.nan)
    oscillatory: bool = False

    @property
    def neutral(self) -> bool:
        """The largest real part is zero: to linear order a perturbation neither grows
        nor decays. This is the case without damping at lambda_M (a = 0, chi_BM = 1, or
        F_A(lambda_M) = 0, e.g. beyond sfu's 1.75) and a slope >= 0: undamped
        oscillations. Not ``stable`` (that is asymptotic), and not growing either."""
        return self.growth_rate_predicted == 0.0

    @property
    def word(self) -> str:
        """The verdict in words: 'stable', 'neutral (no damping)' or 'unstable'."""
        if self.stable:
            return "stable"
        return "neutral (no damping)" if self.neutral else "unstable"


def report(chain: Chain, *, coefficients: LinearCoefficients | None = None) -> StabilityReport:
    """The linear verdict of ``chain``: largest real parts of both spectra, 1/s.

    ``stable`` follows the damped spectrum (docs/design.md, "Linear stability"); the
    undamped one is the paper's, shown beside it. No simulation is run.
    ``coefficients``: as for :func:`undamped_spectrum`.
    """
    lc = linear_coefficients(chain) if coefficients is None else coefficients
    damped = damped_spectrum(chain, coefficients=lc)
    undamped = undamped_spectrum(chain, coefficients=lc)
    top = damped[np.argmax(damped.real)]
    grow = float(top.real)
    bounds = (grow, grow)
    if lc.kinked:
        grow, lo, hi = _one_sided(lc)
        bounds = (lo, hi)
    return StabilityReport(
        grow,
        float(undamped.real.max()),
        grow < 0.0,
        lc.stiffness / chain.muscle.f0,
        bounds,
        bool(top.imag != 0.0),
    )


#: a run has split once the spread of stretches has grown this many times
SPLIT_FACTOR = 10.0


#: states of a run (Verdict.state), in the order verdict() decides them
STATES = ("failed", "settles", "oscillates", "splits", "grows")
#: a run whose strain rates, over the last quarter of its frames, exceed this many times
#: its stretch deviations (rms e > OSCILLATION_RATIO rms(l - lambda_M)) and that the
#: frames do not follow as a slow motion oscillates: on the slow manifold e ~ (r/eps0) d
#: with |r| the slow rate (measured |e|/|d| <= 0.4 in settling, growing and split runs
#: above the floor), while an inertial oscillation has e ~ (omega/eps0) d (100-2000 in
#: the sfu strips of negative damping)
OSCILLATION_RATIO = 10.0


@dataclass(frozen=True)
class Verdict:
    """What a simulation at its finite perturbation shows (the linear verdict,
    :func:`report`, is about infinitesimal ones).

    stable: the run settles back to the uniform state (``state == "settles"``).
    split: the spread grew at least SPLIT_FACTOR times at some point of the run.
    time_to_split: the first output time at which it did, s (None if it never did).
    state: "settles" (the spread at t_end is below its start and the chain at rest, or
        at the solver's floor), "splits" (the spread grew SPLIT_FACTOR-fold, strain
        rates of one sign), "oscillates" (at t_end the strain rates still reverse: a
        bounded oscillation, e.g. where negative damping is limited by the saturating
        force-velocity curve), "grows" (larger than at the start, not yet split) or
        "failed" (the spread is not finite everywhere).
    """

    stable: bool
    split: bool
    time_to_split: float | None
    state: str = "settles"


def verdict(result: SimulationResult) -> Verdict:
    """What a run shows, from the spread s(t) of its stretches and its strain rates.

    A run whose solver failed, or whose spread is not finite everywhere (NaN frames), is
    neither stable nor split: "failed" (its frames up to the failure are still there).
    A run the budget stopped is judged on the frames it reached. See :class:`Verdict`
    for the states.
    """
    s = result.spread
    if result.status == Status.FAILED or s.size == 0 or not np.all(np.isfinite(s)):
        return Verdict(False, False, None, "failed")
    over = np.flatnonzero(s >= SPLIT_FACTOR * s[0])
    t_split = float(result.t[over[0]]) if over.size else None
    floor = float(np.nan_to_num(result.spread_floor, nan=0.0))
    if s[-1] <= FLOOR_FACTOR * floor:
        state = "settles"  # at the solver's floor its strain rates are noise
    elif _oscillating(result):
        state = "oscillates"
    elif t_split is not None:
        state = "splits"
    else:
        state = "settles" if s[-1] < s[0] else "grows"
    return Verdict(state == "settles", t_split is not None, t_split, state)


def _oscillating(result: SimulationResult) -> bool:
    """Fast strain rates over the last quarter of the frames that no slow motion explains.

    Fast: rms(e) > OSCILLATION_RATIO rms(d) in some frame. Not slow: the strain rates
    reverse (median sign changes per segment >= 2), or they disagree with the frames'
    own central differences of the stretches (an oscillation faster than the frames,
    which may alias to no sign change at all).
    """
    start = 3 * result.t.size // 4
    e = result.strain_rate[start:]
    d = result.stretch[start:] - result.chain.lambda_m
    if e.shape[0] < 3 or not np.all(np.isfinite(e)):
        return False
    rms_e, rms_d = np.sqrt((e * e).mean(axis=1)), np.sqrt((d * d).mean(axis=1))
    if not np.any(rms_e > OSCILLATION_RATIO * rms_d):
        return False
    if np.median(np.count_nonzero(np.diff(np.sign(e), axis=0), axis=0)) >= 2:
        return True
    dt = np.diff(result.t[start:])
    central = (d[2:] - d[:-2]) / ((dt[1:] + dt[:-1])[:, None] * result.chain.muscle.eps0)
    mismatch = np.sqrt(np.mean((e[1:-1] - central) ** 2))
    return bool(mismatch > 0.5 * np.sqrt(np.mean(e[1:-1] ** 2)))


# ---------------------------------------------------------------------------------------
# The largest growth rate in closed form (for maps: O(1) per point whatever N)
# ---------------------------------------------------------------------------------------
def _max_real_root(b: Array, k: Array) -> Array:
    """Largest real part of the roots of w^2 + b w + k = 0, elementwise.

    Real roots use the cancellation-free pair q = -(b + sign(b) sqrt(b^2 - 4k)) / 2 and
    k / q (the two differ by many orders of magnitude here); complex ones have real part
    -b/2. ``fmax`` drops the 0/0 of the double root b = k = 0, whose roots are both 0.
    """
    disc = b * b
    disc -= 4.0 * k
    real = disc >= 0.0
    s = np.sqrt(np.maximum(disc, 0.0, out=disc), out=disc)
    q = np.copysign(s, b, out=s)
    q += b
    q *= -0.5
    with np.errstate(divide="ignore", invalid="ignore"):
        other = k / q
    top = np.fmax(q, other, out=other)
    return np.where(real, top, -0.5 * b)


def _mode_factors(
    segments: ArrayLike, node_mass: ArrayLike, segment_length: ArrayLike
) -> tuple[Array, Array]:
    """mu_k / (m_i l_s) for k = 1 and k = N - 1."""
    n = np.asarray(segments, dtype=float)
    scale = 1.0 / (np.asarray(node_mass, float) * np.asarray(segment_length, float))
    half = np.pi / (2.0 * n)
    return 4.0 * np.sin(half) ** 2 * scale, 4.0 * np.cos(half) ** 2 * scale


def max_growth_rate(
    stiffness: ArrayLike,
    damping: ArrayLike,
    node_mass: ArrayLike,
    segment_length: ArrayLike,
    segments: ArrayLike,
) -> tuple[Array, NDArray[np.int64]]:
    """Largest real part of the damped spectrum, and the mode k where it is attained.

    Arguments broadcast against each other: K = dF/dl (N), c = (dF/de)/eps0 (N s), m_i
    (kg), l_s (m), N. With p = mu_k / m_i, beta = c / l_s and gamma = K / l_s, mode k has
    the roots of w^2 + p beta w + p gamma = 0 (Appendix A with damping). Let r(p) be the
    largest real part of those roots. On p > 0:

    * gamma < 0: r = 2|gamma| / (beta + sqrt(beta^2 + 4|gamma|/p)) > 0 increases with p;
    * gamma > 0, beta > 0: r = -p beta / 2 decreases while the roots are complex
      (p < 4 gamma / beta^2), then r = -2 gamma / (beta + sqrt(beta^2 - 4 gamma / p))
      increases towards -gamma / beta;
    * gamma > 0, beta < 0: r = p |beta| / 2 or (p|beta| + sqrt(p^2 beta^2 - 4 p gamma))/2,
      increasing; gamma > 0, beta = 0: r = 0; gamma = 0: r = max(0, -p beta), monotone.

    So r never has an interior maximum, and the largest real part over k = 1 .. N-1 is
    max(r(p_1), r(p_{N-1})), with mu_1 = 4 sin^2(pi/2N), mu_{N-1} = 4 cos^2(pi/2N): two
    quadratics per point, whatever N. Ties go to k = N - 1.
    """
    K = np.asarray(stiffness, dtype=float)
    c = np.asarray(damping, dtype=float)
    n = np.asarray(segments, dtype=np.int64)
    # per-N factors on the (usually scalar) N, m_i, l_s, before broadcasting to the grid
    lo, hi = _mode_factors(n, node_mass, segment_length)
    shape = np.broadcast_shapes(K.shape, c.shape, lo.shape)

    def top(f: Array) -> Array:
        b, k = (np.atleast_1d(np.broadcast_to(x, shape)) for x in (c * f, K * f))
        return _max_real_root(b, k).reshape(shape)

    r_lo, r_hi = top(lo), top(hi)
    mode = np.broadcast_to(np.where(r_hi >= r_lo, n - 1, 1), shape).astype(np.int64)
    return np.maximum(r_lo, r_hi), mode


def undamped_growth_rate(
    stiffness: ArrayLike, node_mass: ArrayLike, segment_length: ArrayLike, segments: ArrayLike
) -> Array:
    """Largest real part of the paper's undamped spectrum (c = 0), 1/s.

    omega_k = +- 2 sin(k pi / 2N) sqrt(-K / (l_s m_i)) (Appendix A, with its square root):
    real only on the dip (K < 0), largest at k = N - 1; zero elsewhere.
    """
    K = np.asarray(stiffness, dtype=float)
    n = np.asarray(segments, dtype=float)
    s = 2.0 * np.cos(np.pi / (2.0 * n))  # 2 sin((N-1) pi / 2N)
    ml = np.asarray(node_mass, float) * np.asarray(segment_length, float)
    return s * np.sqrt(np.maximum(-K, 0.0) / ml)
