"""The overdamped (Re_MSK -> 0) chain against the inertial one and its own constraint."""

import numpy as np
import pytest

from muscle_core import Chain, Muscle, simulate
from muscle_core.stability import Verdict, verdict


@pytest.mark.parametrize("lambda_m", [0.85, 1.15])
def test_overdamped_matches_inertial_at_the_papers_re(lambda_m):
    inertial = simulate(Chain(lambda_m=lambda_m), rtol=1e-7, atol=1e-10)
    over = simulate(Chain(lambda_m=lambda_m, model="overdamped"))
    assert inertial.success and over.success
    assert inertial.chain.muscle.re_msk == pytest.approx(0.0119, abs=1e-4)
    # the split at 1.15 moves stretches by ~0.7; both models agree far better than that
    assert np.abs(inertial.stretch - over.stretch).max() < 1e-3


@pytest.mark.parametrize(
    "curves, lambda_m, bound",
    [("sfu", 1.2, 1e-4), ("degroote2016", 1.2, 2e-3), ("thelen2003", 1.25, 1e-5)],
)
def test_overdamped_is_the_first_order_limit_in_re(curves, lambda_m, bound):
    """The difference is O(Re_MSK): a tenth of the density gives a tenth of it.

    It is a time lag of order Re_MSK / eps0 (a fraction of a millisecond here) times how
    fast a segment moves during the split, so it differs by family: De Groote's split is
    the fastest (one segment jumps ~0.4 in stretch within half a second).
    """
    diffs = []
    for density in (1060.0, 106.0):
        mu = Muscle(curves=curves, density=density)
        inertial = simulate(Chain(mu, lambda_m=lambda_m, segments=13, seed=3), rtol=1e-8)
        over = simulate(
            Chain(mu, lambda_m=lambda_m, segments=13, seed=3, model="overdamped"), rtol=1e-9
        )
        assert inertial.spread.max() > 10 * inertial.spread[0]  # through a whole split
        diffs.append(np.abs(inertial.stretch - over.stretch).max())
    assert diffs[0] < bound
    assert 0.08 < diffs[1] / diffs[0] < 0.12, diffs


def test_overdamped_keeps_its_force_balance():
    r = simulate(Chain(lambda_m=1.15, model="overdamped"))
    # every segment carries the same force, and the total length is fixed
    f = r.force
    assert (np.ptp(f, axis=1) / f.mean(axis=1)).max() < 1e-9
    np.testing.assert_allclose(r.strain_rate.sum(axis=1), 0.0, atol=1e-12)
    np.testing.assert_allclose(r.stretch.sum(axis=1), 17 * 1.15, atol=1e-9)


def test_inertia_matters_when_re_is_large():
    """A negative control: at Re_MSK ~ 100 the two models part ways."""
    heavy = Muscle(density=1e5, eps0=50.0)  # Re_MSK = 112
    assert heavy.re_msk > 100
    a = simulate(Chain(heavy, lambda_m=1.15, t_end=0.3), rtol=1e-7, atol=1e-10)
    b = simulate(Chain(heavy, lambda_m=1.15, t_end=0.3, model="overdamped"))
    assert np.abs(a.stretch - b.stretch).max() > 1e-2


def test_overdamped_refuses_a_passive_muscle():
    r = simulate(Chain(Muscle(activation=0.0), model="overdamped"))
    assert not r.success and "activation" in r.message
    # a run that never started says so: not "grows" from its one frame
    assert verdict(r) == Verdict(False, False, None, "failed")
