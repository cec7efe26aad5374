"""Spectra against dense eigenvalues; growth rates against simulations; the sign rule."""

import numpy as np
import pytest

from muscle_core import Chain, Muscle, simulate
from muscle_core.chain import ChainODE
from muscle_core.stability import (
    damped_spectrum,
    measured_growth_rate,
    report,
    undamped_spectrum,
    verdict,
)


def assert_same_spectrum(a, b, rtol, atol=0.0):
    """Pair the eigenvalues by an optimal assignment, then compare the pairs."""
    from scipy.optimize import linear_sum_assignment

    a, b = np.asarray(a, complex), np.asarray(b, complex)
    assert a.size == b.size
    cost = np.abs(a[:, None] - b[None, :])
    i, j = linear_sum_assignment(cost)
    err = np.abs(a[i] - b[j])
    assert np.all(err <= atol + rtol * np.abs(b[j])), err.max()


def papers_jacobian(chain):
    """J(0, 0) exactly as the appendix writes it (u and v in SI units), c = 0."""
    n = chain.segments
    m = chain.muscle.mass
    ls = chain.segment_length
    k = float(chain.muscle.stiffness(chain.lambda_m))
    d0 = -2 * np.eye(n - 1) + np.eye(n - 1, k=1) + np.eye(n - 1, k=-1)
    z = np.zeros((n - 1, n - 1))
    return np.block([[z, (n - 1) / m * np.eye(n - 1)], [k / ls * d0, z]])


@pytest.mark.parametrize("n", [3, 17, 200])
@pytest.mark.parametrize("lambda_m", [0.85, 1.15])
def test_undamped_spectrum_equals_dense_eigenvalues(n, lambda_m):
    c = Chain(segments=n, lambda_m=lambda_m)
    dense = np.linalg.eigvals(papers_jacobian(c))
    ours = undamped_spectrum(c)
    assert ours.size == dense.size == 2 * (n - 1)
    assert_same_spectrum(ours, dense, rtol=1e-8, atol=1e-8 * np.abs(dense).max())


def fd_jacobian_si(chain):
    """Finite-difference Jacobian of the chain's right-hand side at rest, in (x, w) order."""
    ode = ChainODE(chain)
    y0 = np.zeros(ode.size)
    cols = []
    for d in np.eye(ode.size):
        h = 1e-7
        cols.append((ode.rhs(0, y0 + h * d) - ode.rhs(0, y0 - h * d)) / (2 * h))
    return np.array(cols).T


@pytest.mark.parametrize("n", [5, 17, 60, 200])
@pytest.mark.parametrize("lambda_m, chi_bm", [(0.85, 0.0), (1.15, 0.0), (1.15, 0.0015)])
def test_damped_spectrum_equals_dense_eigenvalues(n, lambda_m, chi_bm):
    # the scaled state (x, w) is a diagonal similarity of (u, v): the same eigenvalues
    c = Chain(Muscle(chi_bm=chi_bm), segments=n, lambda_m=lambda_m)
    dense = np.linalg.eigvals(fd_jacobian_si(c))
    ours = damped_spectrum(c)
    assert ours.size == dense.size
    # slow roots (about 1/s) and fast ones (up to 1e7 1/s) each to 1e-5 relative
    for sel in (lambda z: np.abs(z) < 1e3, lambda z: np.abs(z) >= 1e3):
        assert_same_spectrum(ours[sel(ours)], dense[sel(dense)], rtol=1e-5, atol=1e-6)


def test_spectrum_is_closed_form_at_a_million_segments():
    c = Chain(segments=1_000_000)
    z = damped_spectrum(c)
    assert z.size == 2 * 999_999 and np.all(np.isfinite(z))
    assert z.real.max() == pytest.approx(report(Chain()).growth_rate_predicted, rel=1e-3)


def test_undamped_is_fast_damped_is_close_to_minus_k_over_c():
    c = Chain(lambda_m=1.15)
    rep = report(c)
    mu = c.muscle
    k = float(mu.stiffness(1.15))
    cd = float(mu.damping(1.15)) / mu.eps0
    assert rep.growth_rate_predicted == pytest.approx(-k / cd, rel=1e-3)
    assert rep.growth_rate_undamped > 100 * rep.growth_rate_predicted


@pytest.mark.parametrize("lambda_m", [0.85, 1.15, 1.45])
def test_measured_growth_rate_matches_prediction_in_the_linear_regime(lambda_m):
    # a tiny perturbation keeps strain rates far below the curvature scale of F_V
    c = Chain(lambda_m=lambda_m, perturbation=1e-5, t_end=1.5)
    r = simulate(c, rtol=1e-8, atol=1e-14)
    assert measured_growth_rate(r) == pytest.approx(report(c).growth_rate_predicted, rel=0.02)


def test_the_verdict_depends_only_on_the_sign_of_the_slope():
    """Different sizes, densities, speeds and curve families: stable iff dF/dl > 0."""
    muscles = [
        Muscle(),
        Muscle(length=0.05, density=900.0, eps0=12.0),
        Muscle(length=1.2, eps0=2.0, f0=3000.0),
        Muscle(curves="degroote2016"),
        Muscle(curves="thelen2003", activation=0.6),
    ]
    for m in muscles:
        lo, hi = m.dip()
        for lm in (0.8, 0.5 * (lo + hi), 1.55):
            c = Chain(m, lambda_m=lm, t_end=4.0)
            slope = float(m.stiffness(lm))
            r = simulate(c)
            assert r.success
            v = verdict(r)
            assert v.stable == (slope > 0), (m.curves, lm)
            assert report(c).stable == (slope > 0)


@pytest.mark.parametrize(
    "muscle, lambda_m",
    [(Muscle(chi_bm=1.0), 0.5), (Muscle(activation=0.0), 1.2), (Muscle(), 1.8)],
)
def test_without_damping_the_verdict_is_neutral_and_the_spectrum_undamped(muscle, lambda_m):
    """No damping at lambda_M (chi_BM = 1; a = 0; F_A = 0 beyond sfu's 1.75): the chain is
    springs and masses, its spectrum the undamped one on the imaginary axis (the paper's
    Jacobian, dense), and linear theory says neither stable nor unstable but neutral."""
    c = Chain(muscle, lambda_m=lambda_m, segments=9)
    rep = report(c)
    assert rep.neutral and not rep.stable and rep.word == "neutral (no damping)"
    ours = damped_spectrum(c)
    assert np.all(ours.real == 0.0)
    dense = np.linalg.eigvals(papers_jacobian(c))
    assert_same_spectrum(ours, dense, rtol=1e-8, atol=1e-8 * np.abs(dense).max())
    for lam, word in ((0.85, "stable"), (1.15, "unstable")):  # damped: as before
        assert report(Chain(lambda_m=lam, segments=9)).word == word
