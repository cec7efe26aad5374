"""Rodas3 (muscle_core.rosenbrock, the compiled run of muscle_core.kernels, method "rodas3"):
its tableau against the order conditions, its band LU against LAPACK's, its runs against
the linear chain's closed form and CVODE, and its budget, cancel and failure paths."""

import math

import numpy as np
import pytest
from scipy.linalg import expm, solve_banded

from muscle_core import Chain, Muscle, kernels, rosenbrock, simulate
from muscle_core.chain import ChainODE, default_atol
from muscle_core.integrate import LBAND, UBAND, integrate
from muscle_core.runcontrol import Status, Watch

needs_numba = pytest.mark.skipif(not kernels.enabled(), reason="numba not available")


def classical_tableau():
    """(alpha, Gamma, b) of Hairer and Wanner's (7.4) from the implementation's (A, C, M):
    Gamma^-1 = diag(1 / gamma) - C, alpha = A Gamma, b^T = M^T Gamma (their (7.25))."""
    s = len(rosenbrock.M)
    a_mat, c_mat = np.zeros((s, s)), np.zeros((s, s))
    for i, (row_a, row_c) in enumerate(zip(rosenbrock.A, rosenbrock.C, strict=True), start=1):
        a_mat[i, :i], c_mat[i, :i] = row_a, row_c
    gamma = np.linalg.inv(np.eye(s) / rosenbrock.GAMMA - c_mat)
    return a_mat @ gamma, gamma, np.asarray(rosenbrock.M) @ gamma


def test_the_tableau_has_order_3_and_its_estimate_order_2():
    """Hairer and Wanner, Table IV.7.1 (beta = alpha + Gamma, sums over all indices)."""
    alpha, gamma, b = classical_tableau()
    beta = alpha + gamma
    one = np.ones(len(b))
    assert b @ one == pytest.approx(1.0, abs=1e-14)
    assert b @ beta @ one == pytest.approx(1 / 2, abs=1e-14)
    assert b @ (alpha @ one) ** 2 == pytest.approx(1 / 3, abs=1e-14)
    assert b @ beta @ beta @ one == pytest.approx(1 / 6, abs=1e-14)
    # the embedded solution (weights M - E) has order 2, not 3
    b_hat = (np.asarray(rosenbrock.M) - np.asarray(rosenbrock.E)) @ gamma
    assert b_hat @ one == pytest.approx(1.0, abs=1e-14)
    assert b_hat @ beta @ one == pytest.approx(1 / 2, abs=1e-14)
    assert abs(b_hat @ beta @ beta @ one - 1 / 6) > 1e-3


def test_the_tableau_is_l_stable():
    """R(z) = 1 + z b^T (I - z beta)^-1 1 (Hairer and Wanner (7.14)): |R| <= 1 on the
    left half-plane, R(-inf) = 0, and R(z) = exp(z) + O(z^4)."""
    alpha, gamma, b = classical_tableau()
    beta, one = alpha + gamma, np.ones(len(b))

    def r(z):
        return 1 + z * b @ np.linalg.solve(np.eye(len(b)) - z * beta, one)

    for z in [-1e-1, -1.0, -10.0, -1e3, 1j, 10j, 1e3j, -1 + 5j, -100 + 1e4j]:
        assert abs(r(z)) <= 1 + 1e-12
    assert abs(r(-1e12)) < 1e-10
    # the error falls as z^4: doubling z multiplies it by 2^4
    e1, e2 = abs(r(-1e-2) - math.exp(-1e-2)), abs(r(-2e-2) - math.exp(-2e-2))
    assert e2 / e1 == pytest.approx(16, rel=0.05)


@pytest.mark.parametrize("n", [1, 2, 5, 40])
def test_the_band_lu_solves_as_lapack_does(n):
    """Random band matrices (kl = 3, ku = 2) with a weak diagonal, so that rows are swapped."""
    kl, ku = LBAND, UBAND
    rng = np.random.default_rng(n)
    for _ in range(20):
        dense = np.zeros((n, n))
        for i in range(n):
            for j in range(max(0, i - kl), min(n, i + ku + 1)):
                dense[i, j] = rng.normal()
            dense[i, i] *= 1e-3
        rows = np.zeros((n, 2 * kl + ku + 1))  # rosenbrock's layout: a[i, j - i + kl]
        for i in range(n):
            for j in range(max(0, i - kl), min(n, i + ku + 1)):
                rows[i, j - i + kl] = dense[i, j]
        b = rng.normal(size=n)
        ab = np.zeros((kl + ku + 1, n))  # LAPACK's: ab[ku + i - j, j]
        for i in range(n):
            for j in range(max(0, i - kl), min(n, i + ku + 1)):
                ab[ku + i - j, j] = dense[i, j]
        want = solve_banded((kl, ku), ab, b)
        piv = np.empty(n, np.int64)
        assert rosenbrock.band_factor(rows, n, kl, ku, piv)
        got = b.copy()
        rosenbrock.band_solve(rows, n, kl, ku, piv, got)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12 * np.abs(want).max())


def test_a_singular_band_matrix_is_refused():
    rows = np.zeros((3, 2 * LBAND + UBAND + 1))
    assert not rosenbrock.band_factor(rows, 3, LBAND, UBAND, np.empty(3, np.int64))


def linear_case(rtol, **kw):
    """A splitting chain at 1e-8 perturbation and the closed form expm(J t) y0 of its
    linearisation: over 2.5 s its nonlinear terms stay below 1e-6 of the linear ones
    (smaller perturbations lose digits to lambda_M + d in the stretches)."""
    chain = Chain(Muscle(), lambda_m=1.22, segments=9, seed=3, perturbation=1e-8, **kw)
    ode = ChainODE(chain)
    t = np.linspace(0.0, chain.t_end, chain.frames)
    y0 = np.zeros(ode.size)
    y0[0::2] = chain.initial_displacement()
    ab = ChainODE(chain, compiled=False).jac_banded(0.0, np.zeros(ode.size))
    jac = np.zeros((ode.size, ode.size))
    for j in range(ode.size):
        for i in range(max(0, j - UBAND), min(ode.size, j + LBAND + 1)):
            jac[i, j] = ab[UBAND + i - j, j]
    exact = np.array([expm(jac * s) @ y0 for s in t])
    tol = np.empty(ode.size)
    tol[0::2], tol[1::2] = default_atol(chain, rtol)
    return ode, t, y0, tol, exact


def linear_error(rtol, frames):
    ode, t, y0, tol, exact = linear_case(rtol, t_end=2.5, frames=frames)
    run = integrate(ode, t, y0, method="rodas3", rtol=rtol, atol=tol)
    assert run.success and run.method == "rodas3" and run.y.shape == exact.shape
    return np.abs(run.y[:, 0::2] - exact[:, 0::2]).max() / np.abs(exact).max()


@needs_numba
def test_a_linear_run_follows_the_closed_form_and_tightens_with_rtol():
    """With 11 frames the controller sets the steps: the error follows rtol (measured
    1.2e-3, 1.5e-4, 1.5e-5); with 201 frames every frame ends a step and the error is
    the linearisation's (7.9e-7), whatever rtol."""
    errors = [linear_error(rtol, 11) for rtol in [1e-3, 1e-4, 1e-5]]
    assert errors[0] < 2e-3
    assert errors[1] < errors[0] / 5 and errors[2] < errors[1] / 5, errors
    assert linear_error(1e-3, 201) < 2e-6


@needs_numba
@pytest.mark.parametrize("lambda_m", [0.9, 1.2, 1.4])
def test_a_nonlinear_run_agrees_with_cvode_at_tight_tolerance(lambda_m):
    """The dashboard's runs (N = 17, a = 1e-3): within 1e-4 in stretch of CVODE at 1e-10,
    closer than CVODE itself at the default rtol, with the same final stretches' split."""
    chain = Chain(Muscle(), lambda_m=lambda_m, segments=17)
    ref = simulate(chain, rtol=1e-10)
    fast, default = simulate(chain, method="rodas3"), simulate(chain)
    assert fast.success and fast.method == "rodas3" and fast.n_steps >= chain.frames - 1
    err = np.abs(fast.stretch - ref.stretch).max()
    assert err < 1e-4
    assert err <= np.abs(default.stretch - ref.stretch).max()
    np.testing.assert_allclose(fast.strain_rate, ref.strain_rate, atol=1e-4)


@needs_numba
def test_the_budget_and_cancel_stop_a_run_with_its_frames():
    chain = Chain(Muscle(), lambda_m=1.2, segments=17)
    stopped = simulate(chain, method="rodas3", max_steps=50)
    assert stopped.status == Status.BUDGET and "budget of 50 steps" in stopped.message
    assert 1 < stopped.t.size < chain.frames and stopped.n_steps == 50
    full = simulate(chain, method="rodas3")
    np.testing.assert_array_equal(stopped.stretch, full.stretch[: stopped.t.size])
    cancelled = simulate(chain, method="rodas3", cancel=lambda: True)
    assert cancelled.status == Status.CANCELLED and cancelled.t.size == 1


@needs_numba
def test_a_state_that_is_not_finite_fails_with_a_message():
    ode, t, y0, tol, _ = linear_case(1e-4, t_end=0.5, frames=11)
    y0[3] = np.nan
    run = integrate(ode, t, y0, method="rodas3", rtol=1e-4, atol=tol, watch=Watch())
    assert run.status == Status.FAILED and run.t.size == 1
    assert "Rodas3" in run.message and "not finite" in run.message


def test_rodas3_needs_the_compiled_chain():
    chain = Chain(Muscle(curves="thelen2003"), segments=5)
    with pytest.raises(ValueError, match="method 'rodas3' is compiled for the sfu curves only"):
        simulate(chain, method="rodas3")
