"""Rodas3, a Rosenbrock method for stiff systems, and the banded LU it solves with.

Rodas3 (Sandu, Verwer, Blom, Spee, Carmichael and Potra 1997, "Benchmarking stiff ODE
solvers for atmospheric chemistry problems II: Rosenbrock solvers", Atmos. Environ. 31,
3459; the form of Hairer and Wanner, Solving ODEs II, Sec. IV.7) is stiffly accurate and
L-stable, of order 3 with an embedded order-2 estimate. A step from y with step h is

    G K_i = f(y + sum_j A_ij K_j) + sum_j (C_ij / h) K_j,   G = I / (gamma h) - J(y),
    y_new = y + sum_i M_i K_i,   error estimate sum_i E_i K_i,

four linear solves with one factored G and three evaluations of f (stage 2 has the
argument of stage 1). Each stage is linear in K: no Newton iteration, no convergence
test, and so none of CVODE's per-call overhead. It needs the exact Jacobian, which the
chain has (:meth:`~muscle_core.chain.ChainODE.jac_banded`).

The functions here are plain Python that numba compiles (muscle_core.kernels) and that
run as they are in the tests: ``band_factor`` and ``band_solve`` are Gaussian
elimination with partial pivoting on a band matrix (LAPACK's dgbtrf/dgbtrs, stored by
rows).
"""

from __future__ import annotations

__all__ = [
    "A",
    "C",
    "E",
    "ERROR_ORDER",
    "GAMMA",
    "M",
    "band_factor",
    "band_solve",
]

#: the diagonal gamma_ii
GAMMA = 0.5
#: A_ij and C_ij, j < i (rows: stages 2..4)
A = ((0.0,), (2.0, 0.0), (2.0, 0.0, 1.0))
C = ((4.0,), (1.0, -1.0), (1.0, -1.0, -8.0 / 3.0))
#: the new state's and the error estimate's weights
M = (2.0, 0.0, 1.0, 1.0)
E = (0.0, 0.0, 0.0, 1.0)
#: the step-size controller's exponent is -1 / ERROR_ORDER (embedded order + 1)
ERROR_ORDER = 3.0


def band_factor(a, n, kl, ku, piv):  # pragma: no cover - compiled by numba, tested as Python
    """LU of a band matrix with partial pivoting, in place; False if it is singular.

    ``a[i, d]`` holds M[i, i - kl + d] for d in [0, 2 kl + ku] (the last kl columns are
    room for the fill-in that row exchanges make; they must be zero on entry). ``piv[k]``
    is the row swapped with row k at step k; the multipliers stay where they were made.
    """
    for k in range(n):
        last = min(n - 1, k + kl)
        p = k
        big = abs(a[k, kl])
        for r in range(k + 1, last + 1):
            v = abs(a[r, k - r + kl])
            if v > big:
                big, p = v, r
        piv[k] = p
        if big == 0.0 or big != big:
            return False
        right = min(n - 1, k + ku + kl)
        if p != k:
            for j in range(k, right + 1):
                tmp = a[k, j - k + kl]
                a[k, j - k + kl] = a[p, j - p + kl]
                a[p, j - p + kl] = tmp
        pivot = a[k, kl]
        for r in range(k + 1, last + 1):
            lr = a[r, k - r + kl] / pivot
            a[r, k - r + kl] = lr
            if lr != 0.0:
                for j in range(k + 1, right + 1):
                    a[r, j - r + kl] -= lr * a[k, j - k + kl]
    return True


def band_solve(a, n, kl, ku, piv, b):  # pragma: no cover - compiled by numba, tested as Python
    """Solve M x = b in place with the factors of :func:`band_factor`."""
    for k in range(n):
        p = piv[k]
        if p != k:
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp
        bk = b[k]
        if bk != 0.0:
            for r in range(k + 1, min(n - 1, k + kl) + 1):
                b[r] -= a[r, k - r + kl] * bk
    for k in range(n - 1, -1, -1):
        s = b[k]
        for j in range(k + 1, min(n - 1, k + ku + kl) + 1):
            s -= a[k, j - k + kl] * b[j]
        b[k] = s / a[k, kl]
