"""Curve families against published values, sympy and finite differences."""

import math
import warnings

import numpy as np
import pytest

from muscle_core.curves import (
    FAMILIES,
    DeGroote2016ForceVelocity,
    PiecewisePolynomial,
    SFUForceVelocity,
    Thelen2003ForceVelocity,
    get_family,
)

# Published in reference/curves.json (flexodeal.cc notes), independent of this code.
SFU_PEAK, SFU_PEAK_AT, SFU_FA1 = 0.9984, 0.9772, 0.9941


def fd(f, x, h=1e-6):
    return (f(x + h) - f(x - h)) / (2 * h)


@pytest.mark.parametrize("name", list(FAMILIES))
@pytest.mark.parametrize("part", ["active", "passive", "velocity"])
def test_derivative_matches_finite_difference(name, part):
    curve = getattr(FAMILIES[name], part)
    x = np.linspace(0.45, 1.7, 397) if part != "velocity" else np.linspace(-0.9, 0.7, 397)
    # keep away from breakpoints, where a central difference straddles a kink
    breaks = {
        "sfu": [0.4, 1.0, 1.25, 1.5, 1.65, 1.75, -1.2, -0.25, 0.0, 0.05, 0.75],
        "thelen2003": [1.0, 0.0, -1.0],
        "degroote2016": [],
    }[name]
    keep = np.all(np.abs(x[:, None] - np.array(breaks or [99.0])) > 1e-4, axis=1)
    x = x[keep]
    np.testing.assert_allclose(curve.derivative(x), fd(curve, x), rtol=1e-6, atol=1e-6)


def test_degroote_equals_sympy_biomechanics():
    sympy = pytest.importorskip("sympy")
    from sympy.physics import biomechanics as bm

    lsym, vsym = sympy.symbols("l v")
    fam = FAMILIES["degroote2016"]
    pairs = [
        (bm.FiberForceLengthActiveDeGroote2016.with_defaults(lsym), lsym, fam.active),
        (bm.FiberForceLengthPassiveDeGroote2016.with_defaults(lsym), lsym, fam.passive),
        (bm.FiberForceVelocityDeGroote2016.with_defaults(vsym), vsym, fam.velocity),
    ]
    for expr, sym, curve in pairs:
        e = expr.doit()
        f = sympy.lambdify(sym, e, "numpy")
        df = sympy.lambdify(sym, sympy.diff(e, sym), "numpy")
        x = np.linspace(0.3, 1.8, 301) if sym is lsym else np.linspace(-1.0, 1.0, 301)
        np.testing.assert_allclose(curve(x), f(x), rtol=0, atol=1e-12)
        np.testing.assert_allclose(curve.derivative(x), df(x), rtol=0, atol=1e-12)


def test_sfu_published_values():
    fam = FAMILIES["sfu"]
    x = np.linspace(0.9, 1.05, 150001)
    fa = fam.active(x)
    assert fa.max() == pytest.approx(SFU_PEAK, abs=1e-4)
    assert x[fa.argmax()] == pytest.approx(SFU_PEAK_AT, abs=1e-4)
    assert float(fam.active(1.0)) == pytest.approx(SFU_FA1, abs=1e-4)
    assert float(fam.velocity(0.0)) == pytest.approx(1.0, abs=1e-12)
    assert float(fam.velocity.derivative(0.0)) == pytest.approx(6.091, abs=1e-3)
    assert float(fam.velocity(-1.0)) == pytest.approx(0.0078, abs=1e-4)
    # the published edge artefacts are kept, not cleaned
    assert float(fam.active(0.4)) == pytest.approx(-0.0043, abs=1e-4)
    assert float(fam.active(1.3999)) > 0 and float(fam.active(1.76)) == 0.0


def test_sfu_piecewise_curves_are_c1_at_their_breakpoints():
    fam = FAMILIES["sfu"]
    eps = 1e-9
    for curve, breaks in [
        (fam.passive, [1.0, 1.25, 1.5, 1.65]),
        (fam.velocity, [-1.2, -0.25, 0.0, 0.05, 0.75]),
    ]:
        for b in breaks:
            assert float(curve(b - eps)) == pytest.approx(float(curve(b + eps)), abs=1e-6)
            assert float(curve.derivative(b - eps)) == pytest.approx(
                float(curve.derivative(b + eps)), abs=1e-3
            )


def test_thelen_kink_at_zero_velocity():
    fv = FAMILIES["thelen2003"].velocity
    assert float(fv.derivative(-1e-12)) == pytest.approx(1 + 1 / 0.25)  # Hill: 5
    assert float(fv.derivative(1e-12)) == pytest.approx(2 + 2 / 0.25)  # Thelen: 10


@pytest.mark.parametrize("name", list(FAMILIES))
def test_force_velocity_inverse(name):
    fv = FAMILIES[name].velocity
    e = np.linspace(fv.e_min + 1e-3, min(fv.e_max, 0.7) - 1e-3, 301)
    np.testing.assert_allclose(fv.inverse(fv(e)), e, atol=1e-9)


@pytest.mark.parametrize("name", list(FAMILIES))
def test_force_velocity_inverse_beyond_the_curve_is_its_end_without_overflow(name):
    fv = FAMILIES[name].velocity
    lo, hi = sorted([fv.e_min, fv.e_top], key=lambda e: float(fv(e)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an overflow inside would raise here
        e = fv.inverse(np.array([-1e300, -1e6, 1e6, 1e300]))
    np.testing.assert_allclose(e, [lo, lo, hi, hi], rtol=0, atol=1e-12)


def test_sfu_force_velocity_top_is_the_last_cubics_maximum():
    # the stationary points of the last cubic, a (x - 0.05)^3 + b (x - 0.05)^2 + c (x -
    # 0.05) + d on [0.05, 0.75], by the quadratic formula: the smaller is its maximum
    fv = SFUForceVelocity()
    a, b, c, _ = fv.piecewise.coeffs[4]
    disc = math.sqrt(4 * b * b - 12 * a * c)
    top = 0.05 + (-2 * b - disc) / (6 * a)
    assert 0.05 < top < fv.e_max
    assert fv.e_top == pytest.approx(top, abs=1e-12)
    assert float(fv(fv.e_top)) > float(fv(fv.e_max))  # the published curve dips after it
    # continuous where inverting up to e_max jumped (from e = 0.705 to 0.75 at F_V(e_max))
    y = float(fv(fv.e_max)) + np.linspace(-1e-7, 1e-7, 1001)
    assert np.max(np.diff(fv.inverse(y))) < 1e-3
    for family in (DeGroote2016ForceVelocity(), Thelen2003ForceVelocity()):
        assert family.e_top == family.e_max  # increasing to the end


@pytest.mark.parametrize("name", list(FAMILIES))
def test_force_velocity_inverse_is_nondecreasing_and_exact_up_to_the_top(name):
    fv = FAMILIES[name].velocity
    top = float(fv(fv.e_top))
    y = np.linspace(float(fv(fv.e_min)), top + 0.01, 20_001)
    e = fv.inverse(y)
    assert np.all(np.diff(e) >= 0.0)  # no jump back: sfu's dip is not inverted
    assert e.max() == pytest.approx(fv.e_top, abs=1e-12)
    np.testing.assert_allclose(fv(e), np.minimum(y, top), rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", list(FAMILIES))
def test_force_velocity_inverse_of_nan_is_nan(name):
    e = FAMILIES[name].velocity.inverse(np.array([np.nan, 1.0]))
    assert np.isnan(e[0]) and np.isfinite(e[1])


def test_piecewise_polynomial_against_numpy_polyval():
    rng = np.random.default_rng(3)
    breaks = [0.0, 1.0, 2.5]
    pieces = [list(rng.normal(size=k)) for k in (1, 3, 4, 2)]
    shifts = [0.0, 0.0, 1.0, 2.5]
    pp = PiecewisePolynomial(breaks, pieces, shifts)
    x = rng.uniform(-1, 4, 500)
    k = np.searchsorted(breaks, x, side="right")
    ref = np.array([np.polyval(pieces[j], xi - shifts[j]) for xi, j in zip(x, k, strict=True)])
    dref = np.array(
        [np.polyval(np.polyder(pieces[j]), xi - shifts[j]) for xi, j in zip(x, k, strict=True)]
    )
    y, dy = pp.value_and_derivative(x)
    np.testing.assert_allclose(y, ref, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(dy, dref, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(pp.value(x.reshape(20, 25)), ref.reshape(20, 25), rtol=1e-13)


def test_unknown_family_is_refused_by_name():
    with pytest.raises(ValueError, match="sfu, degroote2016, thelen2003"):
        get_family("hill1938")
