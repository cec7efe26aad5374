"""The isometric chain compiled for the sfu curves (numba): right-hand side, Jacobian, run.

The chain's right-hand side (eq. odes_hill_only, scaled as in
:class:`~muscle_core.chain.ChainODE`) is called a few hundred times per run on a few
dozen segments. There numpy's per-call overhead is most of the cost: about 25 numpy calls
per evaluation, 38 us at N = 17 and 66 us at N = 200 (benchmarks/kernels.py). For the
default curves (sfu: F_A a sum of sines, F_V and F_P piecewise polynomials) and the
Neo-Hookean base material, :func:`chain_rhs` evaluates the same formulas in one compiled
loop over the segments, and :func:`chain_slopes` the segments' dF/dl and dF/de that the
banded Jacobian is made of (numpy's ``force_and_slopes`` takes about 117 us a call at
N = 17, called 20-50 times a run).
:func:`static_slope` is the static slope dF/dl (l, 0) at any stretches, the function
whose sign changes are a muscle's dips (:meth:`~muscle_core.muscle.Muscle.dips`).
:func:`chain_rodas3` is a whole run in one compiled loop (method "rodas3" of
:func:`muscle_core.integrate.integrate`; the method is :mod:`.rosenbrock`).
:func:`overdamped_balance` is the overdamped chain's force balance (its right-hand side:
N inverses of F_V inside a Newton iteration on the tension), which numpy took 0.8 ms a
call at N = 17, most of an overdamped run; :func:`overdamped_tension` is its Newton
loop for De Groote's and Thelen's closed-form F_V (random chains at N = 17, chi_BM
0.05, kappa/sigma0 1000: 58 and 31 us a call against numpy's 325 and 1258 us).

F_A's seven sines were most of a compiled evaluation (0.17 us a segment). Here F_A is its
Taylor polynomial of degree ACTIVE_DEGREE about the centre of each of ACTIVE_INTERVALS
equal pieces of [l_min, l_max], with coefficients from the sines' exact derivatives: it
differs from the sum of sines by 1.1e-15 at most, its slope by 4e-15 of the largest
slope (tests/test_kernels.py), and a right-hand side at N = 17 takes 0.95 us instead of
2.8 us (0.056 against 0.165 us a segment; 10.9 against 31 us at N = 200).

The numpy path (:class:`~muscle_core.muscle.HillForce`) stays the definition and the
fallback: for the other curve families, where numba is missing, and with
``MUSCLE_CORE_JIT=0``. The two agree to rounding (tests/test_kernels.py). The compiled
code is cached on disk where numba finds a writable cache directory (in-tree
``__pycache__``, else the user's cache, else NUMBA_CACHE_DIR); without one it is compiled
once per process.
"""

from __future__ import annotations

import functools
import math
import os
import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, NamedTuple, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import rosenbrock
from .curves import ForceVelocityCurve, PiecewisePolynomial, SFUActiveForceLength

if TYPE_CHECKING:
    from .muscle import Muscle

__all__ = [
    "chain_rhs",
    "chain_rodas3",
    "chain_slopes",
    "enabled",
    "frame_nonlinearity",
    "overdamped_balance",
    "overdamped_tension",
    "rodas3_enabled",
    "static_slope",
    "warm",
]

Array = NDArray[np.float64]
RHS = Callable[[Array, Array], None]
Slopes = Callable[[Array, Array, Array], None]

# params: the scalars of one setting, in this order
(_LAMBDA_M, _EPS0, _GAIN, _CHI, _ACTIVATION, _FA_LO, _FA_HI, _NH_K, _NH_MU, _NH_LA) = range(10)
_FA_SCALE = 10  # ACTIVE_INTERVALS / (l_max - l_min)


def _piece_table(pp: PiecewisePolynomial, derivative: bool = False) -> Array:
    """One row per piece: (left breakpoint, shift, coefficients highest power first),
    of the polynomial or (``derivative``) of its derivative."""
    starts = np.concatenate([[-np.inf], pp.breaks])
    return np.column_stack([starts, pp.shifts, pp.dcoeffs if derivative else pp.coeffs])


#: F_A's compiled form: a Taylor polynomial of this degree on each of this many equal
#: intervals of [l_min, l_max] (the module's docstring)
ACTIVE_INTERVALS, ACTIVE_DEGREE = 64, 11


@functools.cache
def _taylor_table(a: tuple, b: tuple, c: tuple, lo: float, hi: float) -> Array:
    amp, freq, shift = np.array(a), np.array(b), np.array(c)
    centres = lo + (np.arange(ACTIVE_INTERVALS) + 0.5) * (hi - lo) / ACTIVE_INTERVALS
    k = np.arange(ACTIVE_DEGREE, -1, -1)  # highest power first, as _piece_table
    # d^k/dx^k sin(b x + c) = b^k sin(b x + c + k pi / 2)
    phase = np.add.outer(np.multiply.outer(centres, freq) + shift, k * (np.pi / 2))
    weight = amp[:, None] * np.power.outer(freq, k)
    weight /= np.array([math.factorial(int(j)) for j in k])
    table = np.einsum("jik,ik->jk", np.sin(phase), weight)
    table.flags.writeable = False
    return table


def _active_table(active: SFUActiveForceLength) -> Array:
    """One row per interval of [l_min, l_max]: the Taylor coefficients of F_A = sum_k
    a_k sin(b_k l + c_k) about the interval's centre, highest power first (exact:
    the k-th derivative of each sine is known), for :func:`_active_py`."""
    return _taylor_table(
        tuple(active.a), tuple(active.b), tuple(active.c), active.l_min, active.l_max
    )


def _piece_py(table, x):  # pragma: no cover - compiled by numba
    """A piecewise polynomial of :func:`_piece_table` at x: the piece whose left
    breakpoint is the last one <= x, by Horner's rule in (x - its shift)."""
    k = 0
    while k + 1 < table.shape[0] and table[k + 1, 0] <= x:
        k += 1
    dx = x - table[k, 1]
    v = table[k, 2]
    for j in range(3, table.shape[1]):
        v = v * dx + table[k, j]
    return v


def _segment_py(y, i, nodes, lambda_m):  # pragma: no cover - compiled by numba
    """(stretch, strain rate) of segment i, between nodes i-1 and i (0 and N fixed)."""
    x_left = y[2 * i - 2] if i > 0 else 0.0
    w_left = y[2 * i - 1] if i > 0 else 0.0
    x_right = y[2 * i] if i < nodes else 0.0
    w_right = y[2 * i + 1] if i < nodes else 0.0
    return x_right - x_left + lambda_m, w_right - w_left


def _active_py(lam, p, fa):  # pragma: no cover - compiled by numba
    """(F_A, F_A') at ``lam``: zero outside [l_min, l_max], inside the Taylor polynomial
    of F_A about the centre of ``lam``'s interval (:func:`_active_table`), by Horner's
    rule with its derivative alongside."""
    lo, scale = p[_FA_LO], p[_FA_SCALE]
    if not (lo <= lam <= p[_FA_HI]):
        return 0.0, 0.0
    j = min(int((lam - lo) * scale), fa.shape[0] - 1)
    dx = lam - (lo + (j + 0.5) / scale)
    v = fa[j, 0]
    d = 0.0
    for q in range(1, fa.shape[1]):
        d = d * dx + v
        v = v * dx + fa[j, q]
    return v, d


def _split_py(lam, p, fa, fp):  # pragma: no cover - compiled by numba
    """(H, A) at stretch ``lam``, F / F0 = H + A F_V(e), as
    :meth:`~muscle_core.muscle.HillForce.split`: H = (1 - chi) F_P(l) + chi F_NH(l),
    A = (1 - chi) a F_A(l). NaN stretches give a NaN H."""
    chi = p[3]
    h = _piece(fp, lam)
    a = p[4] * _active(lam, p, fa)[0]
    if chi != 0.0:
        nh = 0.0
        if lam >= 1.0:
            nh = p[7] * (p[8] * lam + (p[9] * math.log(lam) - p[8]) / lam)
        h = h * (1.0 - chi) + chi * nh
        a *= 1.0 - chi
    return h, a


# compiled by _compiled(), before the kernels, which call them
_piece = _piece_py
_segment = _segment_py
_active = _active_py
_split = _split_py


def _rhs_py(y, out, p, fa, fv, fp):  # pragma: no cover - compiled by numba
    """dy/dt of the chain; see :class:`~muscle_core.chain.ChainODE` (the same formulas).

    y = (x_1, w_1, ..., x_{N-1}, w_{N-1}); segment i spans nodes i-1 and i (node 0 and
    node N fixed at 0). F/F0 = (1 - chi) [a F_A(l) F_V(e) + F_P(l)] + chi F_NH(l).
    """
    nodes = y.size // 2
    lambda_m, eps0, gain = p[0], p[1], p[2]
    chi, activation = p[3], p[4]
    nh_k, nh_mu, nh_la = p[7], p[8], p[9]
    f_prev = 0.0
    for i in range(nodes + 1):
        lam, e = _segment(y, i, nodes, lambda_m)
        if lam != lam or e != e:
            f = math.nan
        else:
            # _split's H and A, written out: through _split this loop took 10.9-12.8 us
            # a call at N = 200 against 9.3-10.8 us (four interleaved pairs)
            f = _active(lam, p, fa)[0] * _piece(fv, e) * activation + _piece(fp, lam)
            if chi != 0.0:
                nh = 0.0
                if lam >= 1.0:
                    nh = nh_k * (nh_mu * lam + (nh_la * math.log(lam) - nh_mu) / lam)
                f = f * (1.0 - chi) + chi * nh
        f *= gain
        if i > 0:
            out[2 * i - 2] = eps0 * y[2 * i - 1]
            out[2 * i - 1] = f - f_prev
        f_prev = f


def _slopes_at_py(lam, e, p, fa, fv, dfv, dfp):  # pragma: no cover - compiled by numba
    """(dF/dl, dF/de) / F0 of one segment at stretch ``lam`` and strain rate ``e`` (eq.
    force_hill_plus_bm differentiated, as :func:`~muscle_core.muscle.force_and_slopes`):

        K = (1 - chi) [a F_A'(l) F_V(e) + F_P'(l)] + chi F_NH'(l),   C = (1 - chi) a F_A(l) F_V'(e).
    """
    chi, activation = p[3], p[4]
    nh_k, nh_mu, nh_la = p[7], p[8], p[9]
    # NaN (CVODE's failure mode) propagates as in numpy: no test for it here
    fa_v, fa_d = _active(lam, p, fa)
    kk = activation * fa_d * _piece(fv, e) + _piece(dfp, lam)
    cc = activation * fa_v * _piece(dfv, e)
    if chi != 0.0:
        nh_d = 0.0
        if lam >= 1.0:
            nh_d = nh_k * (nh_mu + (nh_la - nh_la * math.log(lam) + nh_mu) / (lam * lam))
        kk = kk * (1.0 - chi) + chi * nh_d
        cc *= 1.0 - chi
    return kk, cc


# compiled by _compiled(), before the kernels that call it
_slopes_at = _slopes_at_py


def _slopes_py(y, k, c, p, fa, fv, fp, dfv, dfp):  # pragma: no cover - compiled by numba
    """g dF/dl / F0 and g dF/de / F0 of every segment (:func:`_slopes_at`) at the scaled
    chain state ``y``, into ``k`` and ``c`` (length N)."""
    nodes = y.size // 2
    lambda_m, gain = p[0], p[2]
    for i in range(nodes + 1):
        lam, e = _segment(y, i, nodes, lambda_m)
        kk, cc = _slopes_at(lam, e, p, fa, fv, dfv, dfp)
        k[i] = gain * kk
        c[i] = gain * cc


def _static_slope_py(x, out, p, fa, fv, dfv, dfp):  # pragma: no cover - compiled by numba
    """dF/dl (l, 0) / F0 at every stretch l of ``x``, into ``out`` (:func:`_slopes_at`)."""
    for i in range(x.size):
        out[i] = _slopes_at(x[i], 0.0, p, fa, fv, dfv, dfp)[0]


def _inverse_velocity_py(y, fv, dfv, knots, kvals):  # pragma: no cover - compiled by numba
    """The strain rate e with F_V(e) = y, clamped to [e_min, e_top]: the scalar form of
    :meth:`~muscle_core.curves.ForceVelocityCurve.inverse` (the knot interval whose end
    values enclose y, the secant start, Newton steps inside the bracket, else bisection).
    ``knots`` are e_min, the curve's knots below e_top and e_top; ``kvals`` F_V there."""
    n = knots.size
    y_c = min(max(y, kvals[0]), kvals[n - 1])
    k = 0  # numpy's searchsorted (left) of y_c in kvals, then clipped to [1, n - 1]
    while k < n and kvals[k] < y_c:
        k += 1
    k = min(max(k, 1), n - 1)
    lo, hi = knots[k - 1], knots[k]
    v_lo, v_hi = kvals[k - 1], kvals[k]
    x = lo + (y_c - v_lo) / (v_hi - v_lo) * (hi - lo) if v_hi > v_lo else lo
    eps = 2.220446049250313e-16
    tol = 4.0 * eps * max(1.0, abs(y_c))
    for _ in range(100):
        r = _piece(fv, x) - y_c
        if abs(r) <= tol or hi - lo <= 4.0 * eps * max(1.0, abs(x)):
            break
        if r < 0:
            lo = x
        elif r > 0:
            hi = x
        df = _piece(dfv, x)
        step = x - r / df if df != 0.0 else math.nan
        x = step if lo < step < hi else 0.5 * (lo + hi)
    return x


_inverse_velocity = _inverse_velocity_py  # compiled by _compiled_balance()


def _balance_py(lam, e, t0, strict, p, fa, fv, dfv, fp, knots, kvals, ends):  # pragma: no cover
    """The overdamped chain's force balance at stretches ``lam``: the strain rates into
    ``e`` and the tension T / F0, returned as (T, -1); or (NaN, i) where ``strict`` and
    segment i has no active force. The same algorithm as
    :meth:`~muscle_core.overdamped.OverdampedChain.rates` (its numpy form): every
    segment carries T = H_i + A_i F_V(e_i) with sum e_i = 0, solved for T by
    :func:`_tension_py`, each e_i by :func:`_inverse_velocity_py`."""
    n = lam.size
    h = np.empty(n)
    a = np.empty(n)
    floor = False
    for i in range(n):
        x = lam[i]
        if not math.isfinite(x):  # as numpy's path: no balance, NaN rates (a failing trial)
            for j in range(n):
                e[j] = math.nan
            return math.nan, -1
        hh, aa = _split(x, p, fa, fp)
        if aa <= 0.0:
            if strict:
                return math.nan, i
            floor = True
        h[i] = hh
        a[i] = aa
    if floor:  # as numpy's path: every A_i raised to 1e-12 once one is not positive
        for i in range(n):
            a[i] = max(a[i], 1e-12)
    return _tension(h, a, e, t0, _SFU, ends, ends, fv, dfv, knots, kvals), -1


def _nonlinearity_py(  # pragma: no cover - compiled by numba
    stretch, rate, frames, out, lam_m, k0, c_short, c_long, p, fa, fv, fp
):
    """The per-frame nonlinearity of :func:`muscle_core.measurement.nonlinearity` (its
    formulas, one pass per frame and no temporaries) at the rows ``frames`` of
    ``stretch`` and ``rate`` (frames x N), into ``out``: |sum d S / (K sum d^2) - 1| +
    |sum e D / sum c e^2 - 1| about (lam_m, 0), with K = ``k0``; inf where it is not
    finite and every rate is, NaN where a rate is unknown."""
    h0, a0 = _split(lam_m, p, fa, fp)
    fv0 = _piece(fv, 0.0)
    f0 = h0 + a0 * fv0
    n = stretch.shape[1]
    for j in frames:
        sds = sdd = sce = sed = 0.0
        rates_known = True
        for i in range(n):
            lam, e = stretch[j, i], rate[j, i]
            if not math.isfinite(e):
                rates_known = False
            h, a = _split(lam, p, fa, fp)
            d = lam - lam_m
            sds += d * (h + a * fv0 - f0)
            sdd += d * d
            sce += (c_long if e > 0.0 else c_short) * e * e
            sed += e * a * (_piece(fv, e) - fv0)
        den = k0 * sdd
        if den != 0.0:
            dk = sds / den
        else:  # numpy's x / 0: inf, or NaN for 0 / 0
            dk = math.inf if sds != 0.0 else math.nan
        dc = sed / sce if sce != 0.0 else 1.0
        nl = abs(dk - 1.0) + abs(dc - 1.0)
        if rates_known and not math.isfinite(nl):
            nl = math.inf
        out[j] = nl


# Rodas3's tableau (muscle_core.rosenbrock, whose order conditions the tests check), as
# constants the compiled loop folds in. Stage 2 has stage 1's argument (A21 = 0: no new
# f), and the new state is stage 4's argument plus K4 (M = A4 + e4: stiffly accurate),
# with K4 the error estimate (E = e4); the loop relies on the three.
_G = rosenbrock.GAMMA
(_A21,), (_A31, _A32), (_A41, _A42, _A43) = rosenbrock.A
(_C21,), (_C31, _C32), (_C41, _C42, _C43) = rosenbrock.C
assert _A21 == 0.0
assert rosenbrock.M == (_A41, _A42, _A43, 1.0) and rosenbrock.E == (0.0, 0.0, 0.0, 1.0)
_EXPONENT = -1.0 / rosenbrock.ERROR_ORDER
#: the step-size controller's bounds and safety factor (Hairer and Wanner's, KPP's)
_FAC_MIN, _FAC_MAX, _SAFETY = 0.2, 6.0, 0.9
_KL, _KU = 3, 2  # the chain's band (integrate.LBAND, UBAND)

# compiled by _compiled(), before the Rodas3 kernel, which calls them
_rhs = _band_factor = _band_solve = _slopes = None


def _rodas3_py(  # pragma: no cover - compiled by numba
    y, state, t_out, k, y_out, atol, rtol, attempts, p, fa, fv, fp, dfv, dfp
):
    """Rodas3 (:mod:`.rosenbrock`) on the chain from state[0] to the output times
    t_out[k:], each frame into y_out; y is the state at state[0] (updated in place).

    state = (t, next step, attempts, right-hand sides, Jacobians) in and out (a next step
    <= 0: estimated). Every frame is the end of a step. Stops after
    ``attempts`` step attempts (to let the caller check its budget). Returns (frames
    reached, code): 0 all of them, 1 the attempts used up, -1 the step size fell below
    rounding or a state was not finite.
    """
    n = y.size
    nodes = n // 2
    eps0 = p[1]
    f0, k1, k2 = np.empty(n), np.empty(n), np.empty(n)
    k3, k4, ys, fs = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    kk, cc = np.empty(nodes + 1), np.empty(nodes + 1)
    g = np.zeros((n, 2 * _KL + _KU + 1))
    piv = np.empty(n, np.int64)
    t, h = state[0], state[1]
    t_end = t_out[t_out.size - 1]
    h_min = 16.0 * 2.220446049250313e-16 * max(abs(t), abs(t_end), 1.0)
    _rhs(y, f0, p, fa, fv, fp)
    _slopes(y, kk, cc, p, fa, fv, fp, dfv, dfp)
    state[3] += 1.0
    state[4] += 1.0
    if h <= 0.0:  # a first step: 1 % of |y| / |f| in the error's norm (Hairer-Wanner)
        d0 = d1 = 0.0
        for i in range(n):
            scale = atol[i] + rtol * abs(y[i])
            d0 += (y[i] / scale) ** 2
            d1 += (f0[i] / scale) ** 2
        h = 0.01 * math.sqrt(d0 / d1) if d0 > 1e-10 and d1 > 1e-10 else 1e-6
        h = min(h, t_end - t)
    rejected = False
    used = 0
    while k < t_out.size:
        if used >= attempts:
            state[0], state[1] = t, h
            return k, 1
        target = t_out[k]
        # a step ends on every frame (no interpolation: a cubic between the steps' ends
        # gets the stiff strain rates wrong); one up to 10 % longer than proposed does
        # rather than leave a sliver before it
        last = t + 1.1 * h >= target
        hh = target - t if last else h
        if hh < h_min:
            state[0], state[1] = t, h
            return k, -1
        # G = I / (gamma h) - J, rows of the band (rosenbrock.band_factor's layout)
        d = 1.0 / (_G * hh)
        g[:, :] = 0.0
        for j in range(nodes):
            x, w = 2 * j, 2 * j + 1
            g[x, 3] = d
            g[x, 4] = -eps0
            g[w, 2] = kk[j] + kk[j + 1]
            g[w, 3] = d + cc[j] + cc[j + 1]
            if j > 0:
                g[w, 0] = -kk[j]
                g[w, 1] = -cc[j]
            if j + 1 < nodes:
                g[w, 4] = -kk[j + 1]
                g[w, 5] = -cc[j + 1]
        used += 1
        state[2] += 1.0
        err = np.nan
        if _band_factor(g, n, _KL, _KU, piv):
            inv = 1.0 / hh
            for i in range(n):
                k1[i] = f0[i]
            _band_solve(g, n, _KL, _KU, piv, k1)
            for i in range(n):
                k2[i] = f0[i] + _C21 * inv * k1[i]  # stage 2 has stage 1's argument
            _band_solve(g, n, _KL, _KU, piv, k2)
            for i in range(n):
                ys[i] = y[i] + _A31 * k1[i] + _A32 * k2[i]
            _rhs(ys, fs, p, fa, fv, fp)
            for i in range(n):
                k3[i] = fs[i] + inv * (_C31 * k1[i] + _C32 * k2[i])
            _band_solve(g, n, _KL, _KU, piv, k3)
            for i in range(n):
                ys[i] = y[i] + _A41 * k1[i] + _A42 * k2[i] + _A43 * k3[i]
            _rhs(ys, fs, p, fa, fv, fp)
            state[3] += 2.0
            for i in range(n):
                k4[i] = fs[i] + inv * (_C41 * k1[i] + _C42 * k2[i] + _C43 * k3[i])
            _band_solve(g, n, _KL, _KU, piv, k4)
            total = 0.0
            for i in range(n):
                new = ys[i] + k4[i]  # M = A4 + e4; the error estimate E K = K4
                scale = atol[i] + rtol * max(abs(y[i]), abs(new))
                total += (k4[i] / scale) ** 2
            err = math.sqrt(total / n)
        if err <= 1.0:  # accepted (NaN is not)
            for i in range(n):
                y[i] = ys[i] + k4[i]
            t = target if last else t + hh
            _rhs(y, f0, p, fa, fv, fp)
            _slopes(y, kk, cc, p, fa, fv, fp, dfv, dfp)
            state[3] += 1.0
            state[4] += 1.0
            if last:
                for i in range(n):
                    y_out[k, i] = y[i]
                k += 1
            fac = _SAFETY * err**_EXPONENT if err > 0.0 else _FAC_MAX
            fac = min(_FAC_MAX, max(_FAC_MIN, fac))
            h_new = hh * (min(fac, 1.0) if rejected else fac)
            h = max(h_new, h) if last else h_new  # a step cut short to end on a frame
            rejected = False
        else:
            fac = _FAC_MIN if err != err else max(_FAC_MIN, _SAFETY * err**_EXPONENT)
            h = hh * min(fac, 1.0)
            rejected = True
    state[0], state[1] = t, h
    return k, 0


class _Kernels(NamedTuple):
    rhs: Callable[..., None]
    slopes: Callable[..., None]
    static_slope: Callable[..., None]
    rodas3: Callable[..., tuple[int, int]]
    nonlinearity: Callable[..., None]


def enabled() -> bool:
    """Whether the compiled path is available (numba importable, MUSCLE_CORE_JIT not 0)."""
    return _compiled() is not None


def rodas3_enabled() -> bool:
    """Whether the compiled Rodas3 run is available (:func:`enabled`, and numba compiled
    it); compiles it if not done yet."""
    return _rodas3() is not None


def warm(rodas3: bool = True, balance: bool = False) -> None:
    """Compile (or load from numba's cache) now, so that a server's first run does not
    wait for it (:func:`chain_rhs`, :func:`chain_rodas3` and :func:`overdamped_balance`
    do the same on first use); ``rodas3=False``: without the Rodas3 run; ``balance``:
    with the overdamped model's balance."""
    _compiled()
    if rodas3:
        _rodas3()
    if balance:
        _compiled_balance()


@functools.cache
def _rodas3() -> Callable[..., tuple[int, int]] | None:
    """The Rodas3 kernel, compiled on first use: it takes longer than the other three
    together (a fresh process's first run compiled all four in 7.9 s, the other three in
    3.2 s), and a CVODE run does not need it. None
    where the kernels are off, or if numba fails on it (a warning says so)."""
    kernel = _compiled()
    if kernel is None:
        return None
    from .muscle import Muscle

    try:
        kernel.rodas3(
            np.zeros(4), np.zeros(5), np.array([0.0, 0.1]), 1, np.zeros((2, 4)), np.ones(4),
            1e-4, 1, *_arguments(Muscle(), 1.0, 1.0, 1.0), *_derivatives(Muscle()),
        )  # fmt: skip
    except Exception as exc:  # a broken numba or LLVM must not stop a run
        _warn("the Rodas3 run", exc, "method 'rodas3' is not available")
        return None
    return kernel.rodas3


def _warn(what: str, exc: Exception, instead: str, stacklevel: int = 3) -> None:
    warnings.warn(
        f"muscle_core.kernels: numba could not compile {what} ({type(exc).__name__}: {exc}); "
        f"{instead}",
        RuntimeWarning,
        stacklevel=stacklevel,
    )


@functools.cache
def _compiled() -> _Kernels | None:
    """The compiled kernels, compiled here for the arguments CVODE passes (a read-only
    state); None without numba, with MUSCLE_CORE_JIT=0, or if numba fails on it (then a
    warning says so and the numpy path runs)."""
    if os.environ.get("MUSCLE_CORE_JIT", "1").strip() == "0":
        return None
    try:
        import numba
    except ImportError:
        return None
    return _compile(numba, "the chain's right-hand side", _jit, _first_call)


_K = TypeVar("_K")


def _compile(
    numba: Any, what: str, jit: Callable[..., _K], first_call: Callable[[_K], object]
) -> _K | None:
    """``jit(numba, **options)``, cached on disk where numba finds a writable directory,
    then ``first_call`` on it (which compiles); None if numba fails, with a warning that
    names ``what``: a broken numba or LLVM must not stop a run."""
    try:
        try:
            kernel = jit(numba, cache=True, nogil=True)
        except RuntimeError:  # numba found no writable cache directory
            kernel = jit(numba, nogil=True)
        first_call(kernel)
    except Exception as exc:
        _warn(what, exc, "the numpy path is used", stacklevel=4)
        return None
    return kernel


_PY = (_rhs_py, _slopes_py, _static_slope_py)


def _jit(numba: Any, **options: bool) -> _Kernels:
    """The kernels compiled with ``options``; their inlined helpers first (the kernels
    read the helpers' module names when they compile)."""
    global _piece, _segment, _active, _split, _slopes_at, _rhs, _slopes
    global _band_factor, _band_solve
    _piece = numba.njit(inline="always", **options)(_piece_py)
    _active = numba.njit(inline="always", **options)(_active_py)
    _split = numba.njit(inline="always", **options)(_split_py)
    _segment = numba.njit(inline="always", **options)(_segment_py)
    _slopes_at = numba.njit(inline="always", **options)(_slopes_at_py)
    _rhs, _slopes, static_slope = (numba.njit(**options)(f) for f in _PY)
    _band_factor = numba.njit(**options)(rosenbrock.band_factor)
    _band_solve = numba.njit(**options)(rosenbrock.band_solve)
    rodas3, nonlinearity = (numba.njit(**options)(f) for f in (_rodas3_py, _nonlinearity_py))
    return _Kernels(_rhs, _slopes, static_slope, rodas3, nonlinearity)


def _first_call(kernel: _Kernels) -> None:
    from .muscle import Muscle

    args = _arguments(Muscle(), 1.0, 1.0, 1.0)
    y = np.zeros(4)
    y.flags.writeable = False
    kernel.rhs(y, np.empty(4), *args)
    kernel.slopes(y, np.empty(3), np.empty(3), *args, *_derivatives(Muscle()))
    kernel.static_slope(np.ones(2), np.empty(2), *args[:3], *_derivatives(Muscle()))
    frames = np.zeros(1, dtype=np.intp)
    kernel.nonlinearity(np.ones((1, 2)), np.zeros((1, 2)), frames, np.empty(1), 1.0, 1.0,
                        1.0, 1.0, *args)  # fmt: skip


def _arguments(muscle: Muscle, lambda_m: float, eps0: float, gain: float) -> tuple[Array, ...]:
    """(p, fa, fv, fp): the kernel's constants for this muscle (sfu curves)."""
    fam, base = muscle.family, muscle.base
    active, fv, fp = fam.active, fam.velocity.piecewise, fam.passive.piecewise
    if not isinstance(active, SFUActiveForceLength) or fv is None or fp is None:
        raise ValueError(f"the compiled kernel is for the sfu curves; got {muscle.curves!r}")
    p = np.array(
        [
            lambda_m,
            eps0,
            gain,
            float(muscle.chi_bm),
            float(muscle.activation),
            active.l_min,
            active.l_max,
            base.kappa_ratio,
            base.lame_mu,
            base.lame_lambda,
            ACTIVE_INTERVALS / (active.l_max - active.l_min),
        ]
    )
    return p, _active_table(active), _piece_table(fv), _piece_table(fp)


def _derivatives(muscle: Muscle) -> tuple[Array, Array]:
    """(dfv, dfp): the tables of F_V' and F_P' (sfu curves)."""
    fv, fp = muscle.family.velocity.piecewise, muscle.family.passive.piecewise
    if fv is None or fp is None:
        raise ValueError(f"the compiled kernel is for the sfu curves; got {muscle.curves!r}")
    return _piece_table(fv, derivative=True), _piece_table(fp, derivative=True)


def _applies(muscle: Muscle) -> bool:
    fam = muscle.family
    return (
        type(fam.active) is SFUActiveForceLength
        and fam.velocity.piecewise is not None
        and fam.passive.piecewise is not None
    )


def chain_rhs(muscle: Muscle, lambda_m: float, eps0: float, gain: float) -> RHS | None:
    """``rhs(y, out)`` of the chain compiled for this muscle, or None where it does not apply.

    It applies to the sfu curves (any chi_BM, kappa_ratio, nu, lame, activation); the
    other families keep the numpy path. gain = F0 / (m_i l_s eps0) (ChainODE).
    """
    kernel = _compiled()
    if kernel is None or not _applies(muscle):
        return None
    f, p, fa, fv, fp = kernel.rhs, *_arguments(muscle, lambda_m, eps0, gain)

    def rhs(y: Array, out: Array) -> None:
        f(y, out, p, fa, fv, fp)

    return rhs


def chain_slopes(muscle: Muscle, lambda_m: float, gain: float) -> Slopes | None:
    """``slopes(y, k, c)``: g K / F0 and g C / F0 of the chain's N segments at the scaled
    state ``y`` into ``k`` and ``c`` (:meth:`~muscle_core.chain.ChainODE.jac_banded`),
    compiled for this muscle; None where :func:`chain_rhs` does not apply."""
    kernel = _compiled()
    if kernel is None or not _applies(muscle):
        return None
    f, args = kernel.slopes, (*_arguments(muscle, lambda_m, 1.0, gain), *_derivatives(muscle))

    def slopes(y: Array, k: Array, c: Array) -> None:
        f(y, k, c, *args)

    return slopes


#: the compiled run's signature: (y, state, t_out, k, y_out, atol, rtol, attempts) ->
#: (frames reached, code); see _rodas3_py
Run = Callable[[Array, Array, Array, int, Array, Array, float, int], tuple[int, int]]


def chain_rodas3(muscle: Muscle, lambda_m: float, eps0: float, gain: float) -> Run | None:
    """The chain integrated by Rodas3 (:mod:`.rosenbrock`) in one compiled loop, with the
    right-hand side of :func:`chain_rhs` and the exact Jacobian of :func:`chain_slopes`;
    None where they do not apply. :func:`muscle_core.integrate.integrate` drives it."""
    if not _applies(muscle):
        return None
    f = _rodas3()
    if f is None:
        return None
    args = (*_arguments(muscle, lambda_m, eps0, gain), *_derivatives(muscle))

    def run(
        y: Array, state: Array, t_out: Array, k: int, y_out: Array, atol: Array,
        rtol: float, attempts: int,
    ) -> tuple[int, int]:  # fmt: skip
        return f(y, state, t_out, k, y_out, atol, rtol, attempts, *args)

    return run


#: ``nonlinearity(stretch, rate, frames, out, lambda_m, k0, c_short, c_long)``
Nonlinearity = Callable[[Array, Array, NDArray[np.intp], Array, float, float, float, float], None]


def frame_nonlinearity(muscle: Muscle) -> Nonlinearity | None:
    """``nonlinearity(stretch, rate, frames, out, lambda_m, k0, c_short, c_long)``:
    :func:`muscle_core.measurement.nonlinearity`'s per-frame measure compiled for this
    muscle (:func:`_nonlinearity_py`), or None where :func:`chain_rhs` does not apply.
    numpy's evaluation of F_A's sines over every frame was most of a growth fit (1.5 ms
    at N = 17, 8.5 ms at N = 200, on a dashboard run)."""
    kernel = _compiled()
    if kernel is None or not _applies(muscle):
        return None
    f, args = kernel.nonlinearity, _arguments(muscle, 0.0, 1.0, 1.0)

    def nonlinearity(
        stretch: Array, rate: Array, frames: NDArray[np.intp], out: Array, lambda_m: float,
        k0: float, c_short: float, c_long: float,
    ) -> None:  # fmt: skip
        f(stretch, rate, frames, out, lambda_m, k0, c_short, c_long, *args)

    return nonlinearity


def static_slope(muscle: Muscle) -> Callable[[ArrayLike], Array] | None:
    """``x -> dF/dl (x, 0) / F0`` of this muscle compiled (the numpy definition is
    :meth:`~muscle_core.muscle.Muscle.static_slope`'s fallback), or None where
    :func:`chain_rhs` does not apply. The dips' scan and bisection call it about 30 times
    (muscle.negative_intervals), where numpy's per-call overhead is most of the cost."""
    kernel = _compiled()
    if kernel is None or not _applies(muscle):
        return None
    p, fa, fv, _fp = _arguments(muscle, 0.0, 1.0, 1.0)
    f, args = kernel.static_slope, (p, fa, fv, *_derivatives(muscle))

    def slope(x: ArrayLike) -> Array:
        lam = np.array(x, dtype=float, order="C")  # contiguous, 0-d kept 0-d
        out = np.empty_like(lam)
        f(lam.reshape(-1), out.reshape(-1), *args)
        return out

    return slope


# The balance's loop on T, shared by the families: the sfu curves invert F_V by their
# piecewise tables (_inverse_velocity_py, from _balance_py's H_i and A_i), De Groote's
# and Thelen's by their closed forms (curves.py, from numpy's HillForce.split).
_SFU, _DE_GROOTE, _THELEN = 0, 1, 2
#: the tables a closed-form family does not use (the kernel's argument types)
_NO_TABLE, _NO_KNOTS = np.zeros((1, 3)), np.zeros(1)


def _fv_closed_py(e, code, c):  # pragma: no cover - compiled by numba
    """(F_V(e), F_V'(e)) of a closed-form family, as its value_and_derivative: code
    _DE_GROOTE (c = d1, d2, d3, d4) or _THELEN (c = Af, Flen, k)."""
    if code == 1:
        z = c[1] * e + c[2]
        return c[0] * math.asinh(z) + c[3], c[0] * c[1] / math.sqrt(z * z + 1.0)
    af, flen, k = c[0], c[1], c[2]
    if e > 0.0:
        de = 1.0 + e * k
        return (1.0 + e * k * flen) / de, k * (flen - 1.0) / (de * de)
    if e > -1.0:
        dc = 1.0 - e / af
        return (1.0 + e) / dc, (1.0 + 1.0 / af) / (dc * dc)
    return 0.0, 0.0


def _fv_closed_inverse_py(y, code, c, ends):  # pragma: no cover - compiled by numba
    """The family's closed-form inverse of F_V, as its ``inverse``; ``ends`` = (e_min,
    e_max, F_V(e_min), F_V(e_max))."""
    if code == 1:
        yc = min(max(y, min(ends[2], ends[3])), max(ends[2], ends[3]))
        e = (math.sinh((yc - c[3]) / c[0]) - c[2]) / c[1]
    else:
        af, flen, k = c[0], c[1], c[2]
        yc = min(max(y, 0.0), flen * (1.0 - 1e-12))
        e = (yc - 1.0) / (k * (flen - yc)) if yc > 1.0 else (yc - 1.0) / (1.0 + yc / af)
    return min(max(e, ends[0]), ends[1])


def _tension_py(h, a, e, t0, code, c, ends, fv, dfv, knots, kvals):  # pragma: no cover
    """The balance T = H_i + A_i F_V(e_i), sum e_i = 0, for given H and A (no NaN, every
    A_i > 0), by Newton's method on T inside a bracket: the rates into ``e``, T
    returned. The same loop as numpy's
    :meth:`~muscle_core.overdamped.OverdampedChain.rates`. ``code`` _SFU: F_V from the
    tables ``fv``, ``dfv``, ``knots``, ``kvals`` (:func:`_balance_arguments`); else the
    closed form ``c`` (:func:`_tension_arguments`). ``ends`` = (e_min, e_top, F_V(e_min),
    F_V(e_top))."""
    n = h.size
    v_min, v_top = ends[2], ends[3]
    lo, hi = math.inf, -math.inf
    for i in range(n):
        lo = min(lo, h[i] + a[i] * v_min)
        hi = max(hi, h[i] + a[i] * v_top)
    t = min(max(t0, lo), hi)
    tol = 1e-13 * n
    for _ in range(200):
        g = 0.0
        for i in range(n):
            y = (t - h[i]) / a[i]
            if code == 0:
                e[i] = _inverse_velocity(y, fv, dfv, knots, kvals)
            else:
                e[i] = _fv_closed_inverse(y, code, c, ends)
            g += e[i]
        if abs(g) <= tol or hi - lo <= 1e-15 * max(1.0, abs(t)):
            break
        if g > 0:
            hi = t
        else:
            lo = t
        slope = 0.0  # dg/dT over the segments whose force F_V can reach and not flat
        for i in range(n):
            if v_min < (t - h[i]) / a[i] < v_top:
                d = _piece(dfv, e[i]) if code == 0 else _fv_closed(e[i], code, c)[1]
                gain = a[i] * d
                if gain > 1e-9:
                    slope += 1.0 / gain
        step = t - g / slope if slope > 0 else lo - 1.0
        t = step if lo < step < hi else 0.5 * (lo + hi)
    mean = 0.0
    for i in range(n):
        mean += e[i]
    mean /= n
    for i in range(n):
        e[i] -= mean  # the last round-off, so that sum(l) stays exact
    return t


_fv_closed = _fv_closed_py  # compiled by _compiled_balance()
_fv_closed_inverse = _fv_closed_inverse_py
_tension = _tension_py


class _Balances(NamedTuple):
    """The compiled balances: the sfu curves' whole (:func:`_balance_py`) and the loop
    on T (:func:`_tension_py`)."""

    balance: Callable[..., tuple[float, int]]
    tension: Callable[..., float]


@functools.cache
def _compiled_balance() -> _Balances | None:
    """The overdamped balance kernels, compiled on first use (an inertial run does not
    need them) and cached on disk where numba finds a writable directory; None where
    the kernels are off or numba fails on them (a warning says so: a broken numba or
    LLVM must not stop a run)."""
    if _compiled() is None:
        return None
    import numba

    return _compile(numba, "the overdamped balance", _jit_balance, _first_balance_call)


def _jit_balance(numba: Any, **options: bool) -> _Balances:
    """The balance kernels compiled with ``options``, what they inline first."""
    global _inverse_velocity, _fv_closed, _fv_closed_inverse, _tension
    inline = numba.njit(inline="always", **options)
    _inverse_velocity = inline(_inverse_velocity_py)
    _fv_closed = inline(_fv_closed_py)
    _fv_closed_inverse = inline(_fv_closed_inverse_py)
    _tension = numba.njit(**options)(_tension_py)
    return _Balances(numba.njit(**options)(_balance_py), _tension)


def _first_balance_call(kernels: _Balances) -> None:
    from .muscle import Muscle

    kernels.balance(np.ones(3), np.empty(3), 1.0, True, *_balance_arguments(Muscle()))
    for curves in ("degroote2016", "thelen2003"):
        args = _tension_arguments(Muscle(curves=curves))
        assert args is not None
        kernels.tension(np.ones(3), np.ones(3), np.empty(3), 1.0, *args)


def _balance_arguments(muscle: Muscle) -> tuple[Array, ...]:
    """(p, fa, fv, dfv, fp, knots, kvals, ends) of :func:`_balance_py` (sfu curves)."""
    p, fa, fv, fp = _arguments(muscle, 1.0, 1.0, 1.0)
    dfv, _dfp = _derivatives(muscle)
    curve = muscle.family.velocity
    top = curve.e_top  # the inverse's end, as ForceVelocityCurve.inverse's
    knots = np.array([curve.e_min, *(k for k in curve.knots if k < top), top])
    kvals = np.asarray(curve(knots), dtype=float)
    ends = np.array([curve.e_min, top, kvals[0], kvals[-1]])
    return p, fa, fv, dfv, fp, knots, kvals, ends


def _tension_arguments(muscle: Muscle) -> tuple[Any, ...] | None:
    """(code, c, ends, and the unused tables) of :func:`_tension_py` for De Groote's or
    Thelen's F_V, else None."""
    from .curves import DeGroote2016ForceVelocity, Thelen2003ForceVelocity

    fv = muscle.family.velocity
    if type(fv) is DeGroote2016ForceVelocity:
        code, c = _DE_GROOTE, np.array([fv.d1, fv.d2, fv.d3, fv.d4])
    elif type(fv) is Thelen2003ForceVelocity:
        code, c = _THELEN, np.array([fv.af, fv.flen, fv.k])
    else:
        return None
    if fv.e_top != fv.e_max:  # numpy's loop stops at e_top, these inverses at e_max
        return None
    ends = np.array([fv.e_min, fv.e_max, float(fv(fv.e_min)), float(fv(fv.e_max))])
    return code, c, ends, _NO_TABLE, _NO_TABLE, _NO_KNOTS, _NO_KNOTS


#: ``tension(H, A, e, T0) -> T``: :func:`overdamped_tension`'s kernel
Tension = Callable[[Array, Array, Array, float], float]


def overdamped_tension(muscle: Muscle) -> Tension | None:
    """``tension(H, A, e, T0)``: the overdamped balance for De Groote's or Thelen's
    curves, compiled (:func:`_tension_py`); the rates into ``e``, T / F0 returned. None
    for the other families (sfu: :func:`overdamped_balance`) or without the kernels."""
    args = _tension_arguments(muscle)
    if args is None:
        return None
    compiled = _compiled_balance()
    if compiled is None:
        return None
    f = compiled.tension

    def tension(h: Array, a: Array, e: Array, t0: float) -> float:
        return float(f(h, a, e, t0, *args))

    return tension


#: the compiled balance's signature: (l, e, T0, strict) -> (T, segment refused or -1)
Balance = Callable[[Array, Array, float, bool], tuple[float, int]]


def overdamped_balance(muscle: Muscle) -> Balance | None:
    """``balance(l, e, T0, strict)``: the overdamped chain's strain rates at stretches
    ``l`` into ``e`` and its tension T / F0, from the guess ``T0``, compiled for this
    muscle (:func:`_balance_py`); None where :func:`chain_rhs` does not apply. numpy's
    form, :meth:`~muscle_core.overdamped.OverdampedChain.rates`, calls about 40 numpy
    functions per Newton round of each of the N inverses."""
    # the kernel inverts F_V as the generic ForceVelocityCurve.inverse does
    velocity = type(muscle.family.velocity)
    if not _applies(muscle) or velocity.inverse is not ForceVelocityCurve.inverse:
        return None
    compiled = _compiled_balance()
    if compiled is None:
        return None
    f, args = compiled.balance, _balance_arguments(muscle)

    def balance(lam: Array, e: Array, t0: float, strict: bool) -> tuple[float, int]:
        return f(lam, e, t0, strict, *args)

    return balance
