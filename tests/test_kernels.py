"""The compiled right-hand side and Jacobian (muscle_core.kernels) against the numpy definition."""

import os
import subprocess
import sys
from functools import partial

import numpy as np
import pytest

import muscle_core.chain as chain_mod
from muscle_core import Chain, Muscle, kernels, simulate
from muscle_core.chain import ChainODE
from muscle_core.muscle import HillForce

pytestmark = pytest.mark.skipif(not kernels.enabled(), reason="numba not available")


def states(ode, rng, count):
    """Random states whose stretches and rates reach every piece of F_A, F_V and F_P."""
    for _ in range(count):
        y = np.empty(ode.size)
        lam = rng.uniform(0.3, 1.9, ode.n)  # F_A's domain is [0.4, 1.75]; F_P bends at 1-1.65
        x = np.cumsum(lam - ode.lambda_m)[:-1]
        e = rng.uniform(-1.5, 1.0, ode.n)  # F_V's pieces: -1.2, -0.25, 0, 0.05, 0.75
        y[0::2], y[1::2] = x, np.cumsum(e)[:-1]
        yield y


SETTINGS = [
    {},
    {"chi_bm": 0.0015},
    {"chi_bm": 0.3, "kappa_ratio": 12.0, "nu": 0.3, "lame": "standard"},
    {"activation": 0.4, "chi_bm": 0.01},
]


@pytest.mark.parametrize("part", ["rhs", "jac_banded"])
@pytest.mark.parametrize("segments", [3, 4, 17, 200])
@pytest.mark.parametrize("settings", SETTINGS)
def test_compiled_kernels_equal_the_numpy_definition(part, segments, settings):
    """The right-hand side and the banded Jacobian, at states that reach every piece of
    F_A, F_V, F_P and F_NH (l < 1 and l >= 1)."""
    chain = Chain(Muscle(**settings), segments=segments, lambda_m=1.1)
    fast, ref = ChainODE(chain), ChainODE(chain, compiled=False)
    assert fast._compiled is not None and fast._slopes is not None
    assert ref._compiled is None and ref._slopes is None
    rng = np.random.default_rng(segments)
    for y in states(ref, rng, 20):
        want = getattr(ref, part)(0.0, y)
        scale = np.abs(want).max()
        got = getattr(fast, part)(0.0, y)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-13 * scale)


@pytest.mark.parametrize("settings", SETTINGS)
def test_the_compiled_static_slope_equals_the_numpy_definition(settings):
    """dF/dl (l, 0) / F0 across every piece of F_A, F_P and F_NH, outside F_A's domain too,
    for an array and for a scalar (the dips' scan and bisection call it both ways)."""
    muscle = Muscle(**settings)
    fast = kernels.static_slope(muscle)
    assert fast is not None
    x = np.linspace(0.3, 1.9, 4001)
    want = HillForce(muscle).with_slopes(x, np.zeros_like(x))[1]
    np.testing.assert_allclose(fast(x), want, rtol=1e-12, atol=1e-13 * np.abs(want).max())
    one = HillForce(muscle).with_slopes(np.array(1.2), np.array(0.0))[1]
    assert np.shape(fast(1.2)) == () and fast(1.2) == pytest.approx(float(one), rel=1e-12)


@pytest.mark.parametrize("settings", SETTINGS)
def test_the_compiled_nonlinearity_equals_the_numpy_definition(settings, monkeypatch):
    """measurement.nonlinearity per frame, compiled and numpy, at frames whose deviations
    from lambda_M span 1e-6 to 0.3 (every piece of F_A, F_V, F_P and F_NH is reached), at
    a frame with no deviation (K sum d^2 = 0: inf) and one with an unknown rate (NaN)."""
    from types import SimpleNamespace

    from muscle_core import measurement

    chain = Chain(Muscle(**settings), segments=17, lambda_m=1.1)
    rng = np.random.default_rng(4)
    size = np.repeat(10.0 ** rng.uniform(-6, -0.5, (40, 1)), 17, axis=1)
    stretch = 1.1 + size * rng.standard_normal((40, 17))
    rate = size * rng.uniform(-1.5, 1.0, (40, 17))
    stretch[5] = 1.1
    rate[7, 3] = np.nan
    run = SimpleNamespace(chain=chain, stretch=stretch, strain_rate=rate)
    assert kernels.frame_nonlinearity(chain.muscle) is not None
    got = measurement.nonlinearity(run)
    monkeypatch.setattr(measurement, "frame_nonlinearity", lambda muscle: None)
    want = measurement.nonlinearity(run)
    assert np.isinf(want[5]) and np.isnan(want[7])
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
    np.testing.assert_array_equal(np.isinf(got), np.isinf(want))
    finite = np.isfinite(want)
    np.testing.assert_allclose(got[finite], want[finite], rtol=1e-6, atol=1e-9)


def test_a_nan_state_gives_nan_where_it_reaches():
    """As the numpy path: a NaN position (CVODE's failure mode) reaches its neighbours."""
    chain = Chain(Muscle(), segments=5)
    fast, ref = ChainODE(chain), ChainODE(chain, compiled=False)
    y = np.zeros(fast.size)
    y[2] = np.nan  # the second node's position: its two segments, so nodes 1-3 feel it
    got = fast.rhs(0.0, y)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(ref.rhs(0.0, y)))
    np.testing.assert_array_equal(np.isnan(got[1::2]), [True, True, True, False])
    # the Jacobian: NaN in the rows and columns of the nodes next to the NaN position
    jac = fast.jac_banded(0.0, y)
    np.testing.assert_array_equal(np.isnan(jac), np.isnan(ref.jac_banded(0.0, y)))
    assert np.isnan(jac).any()


@pytest.mark.parametrize("curves", ["degroote2016", "thelen2003"])
def test_other_families_keep_the_numpy_path(curves):
    ode = ChainODE(Chain(Muscle(curves=curves), segments=5))
    assert ode._compiled is None and ode._slopes is None
    assert kernels.static_slope(Muscle(curves=curves)) is None
    assert kernels.frame_nonlinearity(Muscle(curves=curves)) is None


def test_a_run_is_the_same_either_way(monkeypatch):
    """A splitting run: the same steps and frames (the rounding differs by ulps)."""
    chain = Chain(Muscle(), segments=17, lambda_m=1.15)
    fast = simulate(chain)
    monkeypatch.setattr(chain_mod, "ChainODE", partial(ChainODE, compiled=False))
    ref = simulate(chain)
    assert (fast.n_steps, fast.n_rhs) == (ref.n_steps, ref.n_rhs)
    np.testing.assert_allclose(fast.stretch, ref.stretch, rtol=1e-9)


def test_switched_off_by_the_environment():
    code = "from muscle_core import kernels; print(kernels.enabled())"
    env = {**os.environ, "MUSCLE_CORE_JIT": "0"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == "False", out.stderr


def test_a_kernel_numba_cannot_compile_falls_back_to_numpy(monkeypatch):
    def broken(kernel):
        raise RuntimeError("LLVM says no")

    monkeypatch.setattr(kernels, "_first_call", broken)
    kernels._compiled.cache_clear()
    try:
        with pytest.warns(RuntimeWarning, match="LLVM says no.*numpy path"):
            assert not kernels.enabled()
        chain = Chain(Muscle(), segments=17, lambda_m=1.15)
        ode = ChainODE(chain)
        assert ode._compiled is None and ode._slopes is None
        assert simulate(chain).success
    finally:
        kernels._compiled.cache_clear()
    monkeypatch.undo()
    assert kernels.enabled()


def test_the_compiled_active_curve_is_the_published_sum_of_sines():
    """F_A's Taylor table (kernels.ACTIVE_INTERVALS x ACTIVE_DEGREE) against the sum of
    sines, value and slope, across its domain and outside it (zero there)."""
    import numba

    from muscle_core.curves import SFUActiveForceLength

    p, fa, _, _ = kernels._arguments(Muscle(), 1.0, 1.0, 1.0)

    @numba.njit
    def evaluate(x, value, slope):
        for i in range(x.size):
            value[i], slope[i] = kernels._active(x[i], p, fa)

    x = np.linspace(0.3, 1.9, 200_001)
    value, slope = np.empty_like(x), np.empty_like(x)
    evaluate(x, value, slope)
    want, want_slope = SFUActiveForceLength().value_and_derivative(x)
    assert np.abs(value - want).max() < 2e-15
    assert np.abs(slope - want_slope).max() < 1e-14 * np.abs(want_slope).max()
    assert np.all(value[(x < 0.4) | (x > 1.75)] == 0.0)


def test_a_rodas3_numba_cannot_compile_leaves_cvode(monkeypatch):
    """Rodas3 compiles on first use, apart from the other kernels: if numba fails on it,
    a warning says so, method 'rodas3' is refused and 'auto' runs CVODE."""
    real = kernels._compiled()

    def broken(*args):
        raise RuntimeError("LLVM says no")

    monkeypatch.setattr(kernels, "_compiled", lambda: real._replace(rodas3=broken))
    kernels._rodas3.cache_clear()
    try:
        with pytest.warns(RuntimeWarning, match="LLVM says no.*'rodas3' is not available"):
            assert kernels._rodas3() is None
        chain = Chain(Muscle(), segments=17, lambda_m=1.15)
        assert simulate(chain, method="auto").method == "cvode-band"
        with pytest.raises(ValueError, match="method 'rodas3' could not be compiled by numba here"):
            simulate(chain, method="rodas3")
    finally:
        kernels._rodas3.cache_clear()
    monkeypatch.undo()
    assert simulate(Chain(Muscle(), segments=17), method="auto").method == "rodas3"


def test_a_cvode_run_does_not_compile_rodas3(monkeypatch):
    kernels._rodas3.cache_clear()
    try:
        assert simulate(Chain(Muscle(), segments=17)).method == "cvode-band"
        assert kernels._rodas3.cache_info().currsize == 0
        assert simulate(Chain(Muscle(), segments=40), method="auto").method == "cvode-band"
        assert kernels._rodas3.cache_info().currsize == 0
    finally:
        kernels._rodas3.cache_clear()


def test_compiling_is_not_counted_against_a_runs_wall_time(tmp_path):
    """A fresh process with an empty numba cache: its first CVODE run and its first Rodas3
    run (each compiling for seconds) finish within a 1-s wall-time budget."""
    code = (
        "from muscle_core import Chain, simulate\n"
        "a = simulate(Chain(), wall_time=1.0)\n"
        "b = simulate(Chain(), method='rodas3', wall_time=1.0)\n"
        "print(int(a.status), int(b.status), b.method)\n"
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.split() == ["0", "0", "rodas3"], out.stderr
