"""Neo-Hookean base material (paper eq. force_neohookean) against closed forms."""

import numpy as np
import pytest

from muscle_core.material import NeoHookean


def test_lame_parameters_as_printed_and_standard():
    nu = 0.499
    paper, std = NeoHookean(5.0, nu, "paper"), NeoHookean(5.0, nu, "standard")
    assert paper.lame_lambda == pytest.approx(nu / ((1 - nu) * (1 - 2 * nu)))  # 498.0
    assert std.lame_lambda == pytest.approx(nu / ((1 + nu) * (1 - 2 * nu)))  # 166.4
    assert paper.lame_lambda == pytest.approx(498.0, abs=0.1)
    assert std.lame_lambda == pytest.approx(166.4, abs=0.1)
    assert paper.lame_mu == pytest.approx(1 / (2 * 1.499))


@pytest.mark.parametrize("lame", ["paper", "standard"])
def test_value_slope_and_support(lame):
    nh = NeoHookean(5.0, 0.499, lame)
    mu, la = nh.lame_mu, nh.lame_lambda
    # zero at and below l = 1, continuous at 1 with slope k (2 mu + lambda)
    assert float(nh(1.0)) == 0.0
    assert np.all(nh(np.linspace(0.5, 0.999, 20)) == 0.0)
    assert float(nh.derivative(1.0)) == pytest.approx(5.0 * (2 * mu + la))
    # closed form at a few stretches, and finite-difference slope
    x = np.array([1.05, 1.2, 1.6])
    np.testing.assert_allclose(nh(x), 5.0 * (mu * x + (la * np.log(x) - mu) / x), rtol=1e-14)
    h = 1e-6
    np.testing.assert_allclose(nh.derivative(x), (nh(x + h) - nh(x - h)) / (2 * h), rtol=1e-6)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"kappa_ratio": 0.0}, "kappa_ratio"),
        ({"nu": 0.5}, "nu"),
        ({"lame": "x"}, "lame"),
        ({"kappa_ratio": float("nan")}, "kappa_ratio"),
    ],
)
def test_bad_parameters_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        NeoHookean(**kwargs)
