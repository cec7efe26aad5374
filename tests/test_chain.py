"""The isometric chain: Jacobian, invariants, the paper's Fig. 3, second methods."""

import numpy as np
import pytest

from muscle_core import Chain, Muscle, simulate
from muscle_core.chain import ChainODE
from muscle_core.integrate import BandLayout


def dense(ab, m):
    J = np.zeros((m, m))
    for i in range(m):
        for j in range(max(0, i - 3), min(m, i + 3)):
            J[i, j] = ab[2 + i - j, j]
    return J


@pytest.mark.parametrize("curves", ["sfu", "degroote2016", "thelen2003"])
@pytest.mark.parametrize("chi_bm", [0.0, 0.0015])
def test_analytic_jacobian_matches_finite_differences(curves, chi_bm):
    c = Chain(Muscle(curves=curves, chi_bm=chi_bm), segments=7)
    ode = ChainODE(c)
    rng = np.random.default_rng(5)
    y = np.zeros(ode.size)
    y[0::2] = rng.uniform(-0.05, 0.05, 6)
    y[1::2] = rng.uniform(0.002, 0.02, 6) * rng.choice([-1, 1], 6)
    J = dense(ode.jac_banded(0.0, y), ode.size)
    h = 1e-7
    Jfd = np.array(
        [(ode.rhs(0, y + d) - ode.rhs(0, y - d)) / (2 * h) for d in np.eye(ode.size) * h]
    ).T
    np.testing.assert_allclose(J, Jfd, rtol=1e-5, atol=1e-6 * np.abs(J).max())
    # band layout conversions: sparse and matvec equal the dense matrix
    lay = BandLayout(ode.size)
    ab = ode.jac_banded(0.0, y)
    np.testing.assert_allclose(lay.sparse(ab).toarray(), dense(ab, ode.size))
    v = rng.normal(size=ode.size)
    np.testing.assert_allclose(lay.matvec(ab, v), dense(ab, ode.size) @ v, rtol=1e-12)


def test_initial_perturbation_follows_design():
    c = Chain(segments=12, perturbation=0.02, seed=7, lambda_m=1.1)
    eta = np.random.default_rng(7).uniform(-0.02, 0.02, 11)
    np.testing.assert_array_equal(c.initial_displacement(), eta)
    lam0 = c.initial_stretch()
    assert lam0.sum() == pytest.approx(12 * 1.1, abs=1e-12)
    assert np.all(np.abs(lam0 - 1.1) <= 2 * 0.02)
    r = simulate(Chain(segments=12, perturbation=0.02, seed=7, lambda_m=1.1, t_end=0.1))
    np.testing.assert_allclose(r.stretch[0], lam0, atol=1e-15)
    np.testing.assert_allclose(r.strain_rate[0], 0.0, atol=1e-15)


def test_total_length_is_conserved():
    r = simulate(Chain())
    np.testing.assert_allclose(r.stretch.sum(axis=1), 17 * 1.15, atol=1e-10)


def test_fig3_verdicts_and_the_split_state():
    """0.85 and 1.45 settle back; 1.15 splits into two groups of equal force."""
    out = {lm: simulate(Chain(lambda_m=lm)) for lm in (0.85, 1.15, 1.45)}
    for lm in (0.85, 1.45):
        r = out[lm]
        assert r.success
        assert r.spread[-1] < 0.05 * r.spread[0]
    r = out[1.15]
    final = r.stretch_final
    low, high = final[final < 1.15], final[final > 1.15]
    assert low.size and high.size
    assert np.ptp(low) < 0.02 and np.ptp(high) < 0.02  # two tight populations
    assert high.mean() - low.mean() > 0.5
    # at the split state every segment carries the same force (the masses are at rest)
    f = r.force[-1]
    assert np.ptp(f) / f.mean() < 1e-3
    # each population sits where the static curve rises: the split state is stable
    m = r.chain.muscle
    assert m.stiffness(low.mean()) > 0 and m.stiffness(high.mean()) > 0


def test_cvode_agrees_with_scipy_radau():
    c = Chain(t_end=3.0)
    a = simulate(c, rtol=1e-7, atol=1e-10)
    b = simulate(c, method="radau", rtol=1e-7, atol=1e-10)
    assert a.success and b.success
    np.testing.assert_allclose(a.stretch, b.stretch, atol=1e-5)


def test_band_and_gmres_paths_agree(monkeypatch):
    import muscle_core.integrate as integ

    c = Chain(segments=60, t_end=2.0)
    a = simulate(c, rtol=1e-7, atol=1e-10)
    monkeypatch.setattr(integ, "DENSE_TEMPLATE_MAX", 10)
    b = simulate(c, rtol=1e-7, atol=1e-10)
    assert a.method == "cvode-band" and b.method == "cvode-gmres-band-precond"
    np.testing.assert_allclose(a.stretch, b.stretch, atol=1e-5)


def test_smallest_chain():
    r = simulate(Chain(segments=3, lambda_m=0.9))
    assert r.success and r.stretch.shape == (201, 3)


def test_memory_is_linear_in_n():
    import tracemalloc

    def peak(n):
        tracemalloc.start()
        r = simulate(Chain(segments=n, t_end=0.02, frames=3))
        _, p = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        assert r.success
        return p

    p1, p2 = peak(4000), peak(8000)
    assert p2 / p1 < 2.6  # O(N): doubling N at most ~doubles the peak
    assert p2 < 100e6


def test_solver_failure_is_reported_not_raised():
    r = simulate(Chain(t_end=6.0), max_steps=5)
    assert not r.success
    assert r.message
