"""A compiled right-hand side and Jacobian of the isometric chain for the sfu curves (numba).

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
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .curves import PiecewisePolynomial, SFUActiveForceLength

if TYPE_CHECKING:
    from .muscle import Muscle

__all__ = ["chain_rhs", "chain_slopes", "enabled", "static_slope", "warm"]

Array = NDArray[np.float64]
RHS = Callable[[Array, Array], None]
Slopes = Callable[[Array, Array, Array], None]

# params: the scalars of one setting, in this order
_LAMBDA_M, _EPS0, _GAIN, _CHI, _ACTIVATION, _FA_LO, _FA_HI, _NH_K, _NH_MU, _NH_LA = range(10)


def _piece_table(pp: PiecewisePolynomial, derivative: bool = False) -> Array:
    """One row per piece: (left breakpoint, shift, coefficients highest power first),
    of the polynomial or (``derivative``) of its derivative."""
    starts = np.concatenate([[-np.inf], pp.breaks])
    return np.column_stack([starts, pp.shifts, pp.dcoeffs if derivative else pp.coeffs])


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


# compiled by _compiled(), before the kernels, which call them
_piece = _piece_py
_segment = _segment_py


def _rhs_py(y, out, p, fa, fv, fp):  # pragma: no cover - compiled by numba
    """dy/dt of the chain; see :class:`~muscle_core.chain.ChainODE` (the same formulas).

    y = (x_1, w_1, ..., x_{N-1}, w_{N-1}); segment i spans nodes i-1 and i (node 0 and
    node N fixed at 0). F/F0 = (1 - chi) [a F_A(l) F_V(e) + F_P(l)] + chi F_NH(l).
    """
    nodes = y.size // 2
    lambda_m, eps0, gain = p[0], p[1], p[2]
    chi, activation = p[3], p[4]
    fa_lo, fa_hi = p[5], p[6]
    nh_k, nh_mu, nh_la = p[7], p[8], p[9]
    f_prev = 0.0
    for i in range(nodes + 1):
        lam, e = _segment(y, i, nodes, lambda_m)
        if lam != lam or e != e:
            f = math.nan
        else:
            # F_A: sum of sines on [l_min, l_max], zero outside
            fa_v = 0.0
            if fa_lo <= lam <= fa_hi:
                for k in range(fa.shape[1]):
                    fa_v += fa[0, k] * math.sin(fa[1, k] * lam + fa[2, k])
            f = fa_v * _piece(fv, e) * activation + _piece(fp, lam)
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
    fa_lo, fa_hi = p[5], p[6]
    nh_k, nh_mu, nh_la = p[7], p[8], p[9]
    # NaN (CVODE's failure mode) propagates as in numpy: no test for it here
    fa_v = 0.0
    fa_d = 0.0
    if fa_lo <= lam <= fa_hi:
        for j in range(fa.shape[1]):
            phase = fa[1, j] * lam + fa[2, j]
            fa_v += fa[0, j] * math.sin(phase)
            fa_d += fa[0, j] * fa[1, j] * math.cos(phase)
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


class _Kernels(NamedTuple):
    rhs: Callable[..., None]
    slopes: Callable[..., None]
    static_slope: Callable[..., None]


def enabled() -> bool:
    """Whether the compiled path is available (numba importable, MUSCLE_CORE_JIT not 0)."""
    return _compiled() is not None


def warm() -> None:
    """Compile (or load from numba's cache) now, so that a server's first run does not
    wait for it (:func:`chain_rhs` does the same on first use)."""
    _compiled()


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
    try:
        try:
            kernel = _jit(numba, cache=True, nogil=True)
        except RuntimeError:  # numba found no writable cache directory
            kernel = _jit(numba, nogil=True)
        _first_call(kernel)
    except Exception as exc:  # a broken numba or LLVM must not stop a run
        warnings.warn(
            f"muscle_core.kernels: numba could not compile the chain's right-hand side "
            f"({type(exc).__name__}: {exc}); the numpy path is used",
            RuntimeWarning,
            stacklevel=2,
        )
        return None
    return kernel


_PY = (_rhs_py, _slopes_py, _static_slope_py)


def _jit(numba: Any, **options: bool) -> _Kernels:
    """The kernels compiled with ``options``; their inlined helpers first (the kernels
    read the helpers' module names when they compile)."""
    global _piece, _segment, _slopes_at
    _piece = numba.njit(inline="always", **options)(_piece_py)
    _segment = numba.njit(inline="always", **options)(_segment_py)
    _slopes_at = numba.njit(inline="always", **options)(_slopes_at_py)
    return _Kernels(*(numba.njit(**options)(f) for f in _PY))


def _first_call(kernel: _Kernels) -> None:
    from .muscle import Muscle

    args = _arguments(Muscle(), 1.0, 1.0, 1.0)
    y = np.zeros(4)
    y.flags.writeable = False
    kernel.rhs(y, np.empty(4), *args)
    kernel.slopes(y, np.empty(3), np.empty(3), *args, *_derivatives(Muscle()))
    kernel.static_slope(np.ones(2), np.empty(2), *args[:3], *_derivatives(Muscle()))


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
        ]
    )
    fa = np.ascontiguousarray(np.vstack([active.a, active.b, active.c]))
    return p, fa, _piece_table(fv), _piece_table(fp)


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
