"""Equilibria of a heterogeneous chain at fixed length, and their linear stability.

At rest (e_i = 0, no inertia) every segment carries the same tension T and the
stretches add up to the muscle's:

    F_i(l_i, 0) = T,  i = 1 .. N,      sum_i l_i = N lambda_M.                  (E1)

A uniform chain has the uniform solution l_i = lambda_M; a heterogeneous one does not,
and (E1) can have many solutions on the dip. :func:`equilibrium` solves (E1) by Newton's
method on (l, T), whose Jacobian is diagonal plus a border, so each step is O(N)
(eliminate dl_i = (dT - R_i) / K_i). Without a start it follows the branch of the
uniform chain: it scales the heterogeneity from 0 to its full size in steps, each
started from the last (continuation), and stops with an error at a fold.

Linearised about an equilibrium (paper, Appendix A, per segment), the chain is

    M u'' + C u' + K u = 0,   M = m_i I,   K = D^T diag(K_i) D / l_s,   C = D^T diag(c_i) D / l_s,

D the (N x N-1) difference matrix, K_i = dF_i/dl, c_i = (dF_i/de) / eps0: symmetric
tridiagonal K and C (the banded Jacobian of experiment.py in another form). With M and C
positive definite, the number of eigenvalues in the right half-plane equals the number
of negative eigenvalues of K (the Kelvin-Tait-Chetaev theorem: full dissipation
neither creates nor removes instability of a potential system), so ``stable`` is
lambda_min(K) > 0, one tridiagonal eigenvalue. The growth rate (largest real part) is
the largest real root of det Q(w) = 0, Q(w) = m_i w^2 I + w C + K: where the system is
overdamped (lambda_min(C)^2 > 4 m_i lambda_max(K), Duffin 1955, then every eigenvalue
is real), lambda_min(Q(w)) increases with w on (-lambda_min(C) / (2 m_i), inf), so that
root is found by bisection on tridiagonal eigenvalues, O(N) each. Otherwise (and in
the tests) dense eigenvalues of the 2(N-1) Jacobian decide.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from .experiment import Experiment, ExperimentODE
from .heterogeneity import Heterogeneity
from .integrate import BandLayout

__all__ = ["Equilibrium", "LinearStability", "equilibrium", "linear_stability"]

Array = NDArray[np.float64]

#: largest chain whose dense spectrum the fallback computes
DENSE_MAX = 1500


@dataclass(frozen=True)
class Equilibrium:
    """A solution of (E1): stretches l_i, tension T (N), at activation a and lambda_M."""

    stretch: Array
    tension: float
    lambda_m: float
    activation: float
    experiment: Experiment
    attached: Array | None
    newton_steps: int


def _forces(exp: Experiment, het: Heterogeneity | None):
    return exp.forces() if het is None else _with_het(exp, het).forces()


def _with_het(exp: Experiment, het: Heterogeneity) -> Experiment:
    return replace(exp, heterogeneity=het)


def _newton(sf, lam: Array, t: float, total: float, a: float, attached, *, tol: float, steps: int):
    for k in range(steps):
        f, kk, _ = sf.with_slopes(lam, np.zeros_like(lam), a, attached)
        r = f - t
        r_sum = lam.sum() - total
        if np.max(np.abs(r)) < tol and abs(r_sum) < tol * lam.size:
            return lam, t, k
        if np.any(np.abs(kk) < 1e-12):
            raise ValueError("equilibrium: a segment has zero stiffness (a fold of the curve)")
        inv = 1.0 / kk
        dt = (-r_sum + np.sum(r * inv)) / np.sum(inv)
        dl = (dt - r) * inv
        scale = min(1.0, 0.05 / max(np.max(np.abs(dl)), 1e-300))  # damped: stay on the branch
        lam = lam + scale * dl
        t = t + scale * dt
    raise ValueError(f"equilibrium: Newton did not converge in {steps} steps")


def equilibrium(
    exp: Experiment,
    lambda_m: float | None = None,
    *,
    activation: float | None = None,
    guess: Array | None = None,
    attached: Array | None = None,
    continuation_steps: int = 20,
    tol: float = 1e-12,
) -> Equilibrium:
    """Solve (E1) for ``exp``'s chain at lambda_M (default: the protocol's final value).

    activation : a (default: the protocol's final value; times the muscle's level).
    guess : starting stretches; default, continuation from the uniform chain.
    attached : titin binding points l* (default: lambda_M for every segment, i.e. bound
        at the uniform length before the heterogeneity redistributes it).
    Raises ValueError if Newton fails (e.g. the uniform branch ends in a fold).
    """
    proto = exp.protocol
    lam_m = proto.lambda_final if lambda_m is None else float(lambda_m)
    a = float(proto.activation(proto.t_end)) if activation is None else float(activation)
    n = exp.segments
    total = n * lam_m
    att = np.full(n, lam_m) if attached is None and exp.titin_stiffness else attached
    steps_total = 0
    if guess is not None:
        sf = exp.forces()
        lam = np.asarray(guess, dtype=float).copy()
        f0 = sf(lam, np.zeros(n), a, att)
        lam, t, k = _newton(sf, lam, float(f0.mean()), total, a, att, tol=tol, steps=200)
        steps_total += k
    else:
        s, r = exp.scales()
        lam = np.full(n, lam_m)
        t = float(_forces(exp, Heterogeneity.uniform(n))(lam, np.zeros(n), a, att).mean())
        if np.all(s == 1.0) and np.all(r == 1.0):
            lam, t, k = _newton(exp.forces(), lam, t, total, a, att, tol=tol, steps=100)
            steps_total += k
        else:
            # adaptive continuation in the size of the heterogeneity, eps: 0 -> 1
            eps, h = 0.0, 1.0 / continuation_steps
            while eps < 1.0:
                nxt = min(1.0, eps + h)
                het = Heterogeneity(tuple(1.0 + nxt * (s - 1.0)), tuple(1.0 + nxt * (r - 1.0)))
                try:
                    lam1, t1, k = _newton(
                        _forces(exp, het), lam, t, total, a, att, tol=tol, steps=60
                    )
                except ValueError:
                    h *= 0.5
                    if h < 1e-4:
                        raise ValueError(
                            "equilibrium: the branch of the uniform chain ends (a fold) at "
                            f"{100 * eps:.1f} % of the heterogeneity; give a guess"
                        ) from None
                    continue
                lam, t, eps = lam1, t1, nxt
                steps_total += k
                h = min(2.0 * h, 1.0 - eps) if eps < 1.0 else h
    return Equilibrium(lam, t * exp.muscle.f0, lam_m, a, exp, att, steps_total)


@dataclass(frozen=True)
class LinearStability:
    """Linear stability of an :class:`Equilibrium` (module docstring).

    stable : lambda_min(K) > 0.  stiffness_min : that eigenvalue, N/m.
    growth_rate : largest real part of the spectrum, 1/s.  overdamped : whether the
    cheap tridiagonal method applied (else dense eigenvalues, or NaN above DENSE_MAX).
    """

    stable: bool
    stiffness_min: float
    growth_rate: float
    overdamped: bool
    method: str


def _tridiagonal(diag_seg: Array, ls: float) -> tuple[Array, Array]:
    """Diagonal and off-diagonal of D^T diag(q) D / l_s for segment values q (length N)."""
    return (diag_seg[:-1] + diag_seg[1:]) / ls, -diag_seg[1:-1] / ls


def _lmin(d: Array, o: Array) -> float:
    from scipy.linalg import eigvalsh_tridiagonal

    if d.size == 1:
        return float(d[0])
    return float(eigvalsh_tridiagonal(d, o, select="i", select_range=(0, 0))[0])


def _lmax(d: Array, o: Array) -> float:
    from scipy.linalg import eigvalsh_tridiagonal

    if d.size == 1:
        return float(d[0])
    return float(eigvalsh_tridiagonal(d, o, select="i", select_range=(d.size - 1, d.size - 1))[0])


def jacobian_at(eq: Equilibrium) -> Array:
    """The banded Jacobian (LAPACK layout of integrate.py) of the chain at rest at ``eq``."""
    exp = eq.experiment
    ode = ExperimentODE(exp)
    ode.set_piece(0.0, eq.lambda_m, 0.0, eq.activation, 0.0, eq.attached)
    y = np.zeros(ode.size)
    y[0::2] = np.cumsum(eq.stretch - eq.lambda_m)[:-1]
    return ode.jac_banded(0.0, y)


def dense_spectrum(eq: Equilibrium) -> NDArray[np.complex128]:
    """Every eigenvalue of the linearised chain, dense (tests and small chains), 1/s."""
    ab = jacobian_at(eq)
    lay = BandLayout(ab.shape[1])
    return np.linalg.eigvals(lay.sparse(ab).toarray())


def linear_stability(eq: Equilibrium) -> LinearStability:
    """Stability and growth rate of the chain linearised at ``eq`` (module docstring)."""
    exp = eq.experiment
    sf = exp.forces()
    lam = eq.stretch
    _, k, c = sf.with_slopes(lam, np.zeros_like(lam), eq.activation, eq.attached)
    f0, eps0, ls, m = exp.muscle.f0, exp.muscle.eps0, exp.segment_length, exp.node_mass
    kd, ko = _tridiagonal(k * f0, ls)
    cd, co = _tridiagonal(c * f0 / eps0, ls)
    k_min = _lmin(kd, ko)
    c_min = _lmin(cd, co)
    k_max = _lmax(kd, ko)
    overdamped = c_min > 0.0 and c_min * c_min > 4.0 * m * max(k_max, 0.0)
    if overdamped:

        def q_min(w: float) -> float:
            return _lmin(m * w * w + w * cd + kd, w * co + ko)

        from scipy.optimize import brentq

        if k_min < 0.0:
            lo, hi = 0.0, max(1.0, -k_min / c_min)
            while q_min(hi) <= 0.0:
                lo, hi = hi, 2.0 * hi
        else:
            lo, hi = -(1.0 - 1e-9) * c_min / (2.0 * m), 0.0
            if q_min(lo) >= 0.0:
                overdamped = False
        if overdamped:
            rate = float(brentq(q_min, lo, hi, xtol=1e-14, rtol=1e-13, maxiter=500))
            return LinearStability(k_min > 0.0, k_min, rate, True, "tridiagonal")
    if exp.segments <= DENSE_MAX:
        rate = float(dense_spectrum(eq).real.max())
        return LinearStability(k_min > 0.0, k_min, rate, False, "dense")
    return LinearStability(k_min > 0.0, k_min, math.nan, False, "none")
