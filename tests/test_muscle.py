"""Hill force, static curve, dip and critical chi_BM against published and brute-force values."""

import numpy as np
import pytest

from muscle_core import Muscle

# reference/curves.json "computed_here" values (published with the curve constants)
PUBLISHED = {
    "sfu": {"dip": (0.977, 1.3405), "slopes": (1.000, -1.307, 1.051)},
    "degroote2016": {"dip": (1.0317, 1.4021), "slopes": (1.067, -1.232, 0.933)},
    "thelen2003": {"dip": (1.0143, 1.3676), "slopes": (0.634, -0.437, 1.129)},
}


def brute_slope(m, x, h=1e-6):
    return (m.force(x + h, 0.0) - m.force(x - h, 0.0)) / (2 * h) / m.f0


@pytest.mark.parametrize("name", list(PUBLISHED))
def test_dip_and_slopes_match_published(name):
    m = Muscle(curves=name)
    lo, hi = m.dip()
    # De Groote's F_V(0) = 1.0023 scales the active part; the published scan left it out
    tol = 2e-3 if name == "degroote2016" else 5e-4
    assert lo == pytest.approx(PUBLISHED[name]["dip"][0], abs=tol)
    assert hi == pytest.approx(PUBLISHED[name]["dip"][1], abs=tol)
    slopes = m.stiffness(np.array([0.85, 1.15, 1.45])) / m.f0
    np.testing.assert_allclose(slopes, PUBLISHED[name]["slopes"], atol=5e-3)


def test_dip_agrees_with_a_brute_force_sign_scan():
    m = Muscle()
    x = np.linspace(0.5, 1.7, 120001)
    neg = brute_slope(m, x) < 0
    lo, hi = m.dip()
    inside = (x > lo + 1e-4) & (x < hi - 1e-4)
    outside = (x < lo - 1e-4) | (x > hi + 1e-4)
    assert neg[inside].all() and not neg[outside].any()


def test_force_is_the_papers_sum():
    m = Muscle(chi_bm=0.002, activation=0.7)
    fam, nh = m.family, m.base
    lam, e = np.array([0.9, 1.1, 1.3]), np.array([-0.02, 0.0, 0.03])
    expect = m.f0 * (
        (1 - 0.002) * (0.7 * fam.active(lam) * fam.velocity(e) + fam.passive(lam)) + 0.002 * nh(lam)
    )
    np.testing.assert_allclose(m.force(lam, e), expect, rtol=1e-14)
    f, dl, de = m.force_and_derivatives(lam, e)
    np.testing.assert_allclose(f, expect, rtol=1e-14)
    h = 1e-7
    np.testing.assert_allclose(dl, (m.force(lam + h, e) - m.force(lam - h, e)) / (2 * h), rtol=1e-6)
    np.testing.assert_allclose(de, (m.force(lam, e + h) - m.force(lam, e - h)) / (2 * h), rtol=1e-5)


@pytest.mark.parametrize("lame, published", [("paper", 8.3e-4), ("standard", 2.5e-3)])
def test_critical_chi_matches_published_and_binds(lame, published):
    m = Muscle(lame=lame)
    crit = m.critical_chi()
    assert crit.chi == pytest.approx(published, rel=0.02)
    x = np.linspace(1.0 + 1e-5, 1.749, 200001)  # inside the domain, off its kinks
    above = Muscle(lame=lame, chi_bm=crit.chi * (1 + 1e-6))
    below = Muscle(lame=lame, chi_bm=crit.chi * (1 - 1e-3))
    assert brute_slope(above, x).min() > -1e-6
    assert brute_slope(below, x).min() < 0
    # the bound is attained near the reported stretch
    s = brute_slope(below, x)
    assert x[s.argmin()] == pytest.approx(crit.stretch, abs=5e-3)


def test_papers_chi_removes_the_dip_above_one_but_not_below():
    m = Muscle(chi_bm=0.0015)
    dips = m.dips()
    assert all(hi <= 1.0 + 1e-9 for _, hi in dips)  # nothing left above l = 1
    crit = m.critical_chi()
    lo, hi = crit.unremovable[-1]
    assert lo == pytest.approx(0.977, abs=1e-3) and hi == 1.0


def test_no_dip_without_activation():
    m = Muscle(activation=0.0)
    assert m.dip() is None
    assert m.critical_chi().chi == 0.0


def test_re_msk_of_the_papers_muscle():
    m = Muscle()
    assert m.re_msk == pytest.approx(1060 * 0.3**2 * 5**2 / 2e5)  # 0.011925
    assert m.mass == pytest.approx(1060 * (525 / 2e5) * 0.3)


@pytest.mark.parametrize(
    "name, value",
    [
        ("chi_bm", 1.5),
        ("activation", -0.1),
        ("nu", 0.5),
        ("kappa_ratio", 0.0),
        ("curves", "x"),
        ("chi_bm", np.nan),
    ],
)
def test_param_bounds_refuse_bad_values(name, value):
    with pytest.raises(ValueError, match=name):
        Muscle(**{name: value})
