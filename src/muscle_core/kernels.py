"""A compiled right-hand side of the isometric chain for the sfu curves (numba).

The chain's right-hand side (eq. odes_hill_only, scaled as in
:class:`~muscle_core.chain.ChainODE`) is called a few hundred times per run on a few
dozen segments. There numpy's per-call overhead is most of the cost: about 25 numpy calls
per evaluation, 38 us at N = 17 and 66 us at N = 200 (benchmarks/kernels.py). For the
default curves (sfu: F_A a sum of sines, F_V and F_P piecewise polynomials) and the
Neo-Hookean base material, :func:`chain_rhs` evaluates the same formulas in one compiled
loop over the segments.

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
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .curves import PiecewisePolynomial, SFUActiveForceLength

if TYPE_CHECKING:
    from .muscle import Muscle

__all__ = ["chain_rhs", "enabled", "warm"]

Array = NDArray[np.float64]
RHS = Callable[[Array, Array], None]

# params: the scalars of one setting, in this order
_LAMBDA_M, _EPS0, _GAIN, _CHI, _ACTIVATION, _FA_LO, _FA_HI, _NH_K, _NH_MU, _NH_LA = range(10)


def _piece_table(pp: PiecewisePolynomial) -> Array:
    """One row per piece: (left breakpoint, shift, coefficients highest power first)."""
    starts = np.concatenate([[-np.inf], pp.breaks])
    return np.column_stack([starts, pp.shifts, pp.coeffs])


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


_piece = _piece_py  # compiled by _compiled(), before _rhs_py, which calls it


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
        x_left = y[2 * i - 2] if i > 0 else 0.0
        w_left = y[2 * i - 1] if i > 0 else 0.0
        x_right = y[2 * i] if i < nodes else 0.0
        w_right = y[2 * i + 1] if i < nodes else 0.0
        lam = x_right - x_left + lambda_m
        e = w_right - w_left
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


def enabled() -> bool:
    """Whether the compiled path is available (numba importable, MUSCLE_CORE_JIT not 0)."""
    return _compiled() is not None


def warm() -> None:
    """Compile (or load from numba's cache) now, so that a server's first run does not
    wait for it (:func:`chain_rhs` does the same on first use)."""
    _compiled()


@functools.cache
def _compiled() -> Callable[..., None] | None:
    """The compiled kernel, compiled here for the arguments CVODE passes (a read-only
    state); None without numba, with MUSCLE_CORE_JIT=0, or if numba fails on it (then a
    warning says so and the numpy path runs)."""
    if os.environ.get("MUSCLE_CORE_JIT", "1").strip() == "0":
        return None
    try:
        import numba
    except ImportError:
        return None
    global _piece
    try:
        try:
            _piece = numba.njit(cache=True, nogil=True, inline="always")(_piece_py)
            kernel = numba.njit(cache=True, nogil=True)(_rhs_py)
        except RuntimeError:  # numba found no writable cache directory
            _piece = numba.njit(nogil=True, inline="always")(_piece_py)
            kernel = numba.njit(nogil=True)(_rhs_py)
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


def _first_call(kernel: Callable[..., None]) -> None:
    from .muscle import Muscle

    args = _arguments(Muscle(), 1.0, 1.0, 1.0)
    y = np.zeros(4)
    y.flags.writeable = False
    kernel(y, np.empty(4), *args)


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


def chain_rhs(muscle: Muscle, lambda_m: float, eps0: float, gain: float) -> RHS | None:
    """``rhs(y, out)`` of the chain compiled for this muscle, or None where it does not apply.

    It applies to the sfu curves (any chi_BM, kappa_ratio, nu, lame, activation); the
    other families keep the numpy path. gain = F0 / (m_i l_s eps0) (ChainODE).
    """
    fam = muscle.family
    kernel = _compiled()
    if (
        kernel is None
        or type(fam.active) is not SFUActiveForceLength
        or fam.velocity.piecewise is None
        or fam.passive.piecewise is None
    ):
        return None
    p, fa, fv, fp = _arguments(muscle, lambda_m, eps0, gain)

    def rhs(y: Array, out: Array) -> None:
        kernel(y, out, p, fa, fv, fp)

    return rhs
