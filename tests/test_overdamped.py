"""The overdamped (Re_MSK -> 0) chain against the inertial one and its own constraint."""

import numpy as np
import pytest

from muscle_core import Chain, Muscle, kernels, simulate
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


def _stiff(**kw):
    """A stiff base material (chi_BM = 0.05, kappa/sigma0 = 1000): rates of ~2e4 1/s."""
    return Chain(Muscle(chi_bm=0.05, kappa_ratio=1000.0), lambda_m=1.15, model="overdamped", **kw)


@pytest.mark.parametrize(
    ("chain", "size"),
    # near the uniform chain, where every segment's rate responds: in the stiff one a
    # deviation of 1e-4 would carry 1.6 F0, past the active force, so 1e-6
    [(Chain(model="overdamped"), 1e-4), (_stiff(segments=6), 1e-6)],
)
def test_the_overdamped_jacobian_is_the_finite_difference_jacobian(chain, size):
    from muscle_core.overdamped import OverdampedChain

    model = OverdampedChain(chain)
    lam = chain.lambda_m + size * np.sin(np.arange(chain.segments))
    lam += chain.lambda_m - lam.mean()
    assert np.all(model.slopes(lam)[1] > 0)
    jac = model.jacobian(0.0, lam)
    h = 1e-3 * size
    fd = np.column_stack(
        [
            (model.rhs(0.0, lam + h * d) - model.rhs(0.0, lam - h * d)) / (2 * h)
            for d in np.eye(lam.size)
        ]
    )
    np.testing.assert_allclose(jac, fd, atol=1e-5 * np.abs(jac).max())


@pytest.mark.parametrize(
    ("curves", "size", "free"),
    # not Thelen's: there the free segments end on its flat eccentric branch (F_V' ~ 1e-2
    # to 6e-5), where T's round-off moves their rates more than a difference step does
    [("sfu", 4e-5, 5), ("degroote2016", 1e-4, 2)],
)
def test_the_jacobian_is_the_finite_difference_one_where_segments_sit_at_f_v_s_ends(
    curves, size, free
):
    from muscle_core.overdamped import OverdampedChain

    chain = Chain(
        Muscle(chi_bm=0.05, kappa_ratio=1000.0, curves=curves), lambda_m=1.15,
        model="overdamped", segments=6,
    )  # fmt: skip
    model = OverdampedChain(chain)
    lam = chain.lambda_m + size * np.sin(np.arange(6))  # some segments at an end of F_V
    lam += chain.lambda_m - lam.mean()
    moves = model.slopes(lam)[1] > 0
    # held: its force beyond what F_V reaches (the inverses round an end to 1e-13 inside
    # it, so that e alone counted 3 of 6 free for the sfu curves at size 1e-4, not 1)
    _, t = model.rates(lam)
    h, a = model.hill.split(lam)
    fv = model.hill.velocity
    y = (t - h) / a
    np.testing.assert_array_equal(moves, (y > fv(fv.e_min)) & (y < fv(fv.e_top)))
    assert moves.sum() == free
    jac = model.jacobian(0.0, lam)
    h = 1e-9
    fd = np.column_stack(
        [(model.rhs(0.0, lam + h * d) - model.rhs(0.0, lam - h * d)) / (2 * h) for d in np.eye(6)]
    )
    np.testing.assert_allclose(jac, fd, atol=1e-6 * np.abs(jac).max())
    # its rate is fixed, and it takes no part in the balance
    assert not np.any(jac[~moves]) and not np.any(jac[:, ~moves])


def test_bdf_agrees_with_rk45_where_the_base_material_is_stiff():
    chain = _stiff(segments=4, t_end=0.03, frames=11)
    rk45, bdf = simulate(chain, method="rk45"), simulate(chain, method="bdf")
    assert rk45.success and bdf.success and bdf.method == "bdf-overdamped"
    assert np.ptp(rk45.stretch, axis=1).max() > 0.01  # the deviations it integrates
    assert np.abs(bdf.stretch - rk45.stretch).max() < 1e-7


def test_auto_takes_bdf_for_a_stiff_chain_and_rk45_at_the_papers_muscle():
    from muscle_core.overdamped import STIFF_STEPS, OverdampedChain

    paper = simulate(Chain(model="overdamped"))
    assert paper.method == "rk45-overdamped" and paper.success
    chain = _stiff(segments=4)
    model = OverdampedChain(chain)
    assert model.stability_steps(chain.initial_stretch(), chain.t_end) > 30 * STIFF_STEPS
    res = simulate(chain)
    assert res.method == "bdf-overdamped" and res.success
    assert res.n_steps < 1000  # RK45's stability alone would need some 30,000
    # the base material stabilises lambda_M = 1.15 (fig. 6): back to the uniform chain
    np.testing.assert_allclose(res.stretch[-1], 1.15, atol=1e-9)


def test_auto_leaves_bdf_for_rk45_where_bdf_stalls(monkeypatch):
    # Every window is made to look slow (the stalls of benchmarks/overdamped_stiff.py's
    # grid were fixed in the balance, but for one): auto must go on with RK45 from where
    # BDF got, and back and forth between them to the end
    from muscle_core import overdamped

    monkeypatch.setattr(overdamped, "SLOW", 1e9)
    chain = Chain(
        Muscle(chi_bm=0.005, kappa_ratio=100.0, curves="thelen2003"), lambda_m=1.15,
        model="overdamped", t_end=0.5, frames=11,
    )  # fmt: skip
    rk45, auto = simulate(chain, method="rk45"), simulate(chain)
    assert rk45.success and auto.success
    assert auto.method == "bdf+rk45-overdamped" and auto.n_jac > 0
    np.testing.assert_allclose(auto.stretch, rk45.stretch, atol=1e-7)


def test_auto_goes_back_to_bdf_after_rk45_has_taken_it_past_a_stall():
    # De Groote's chain with a stiff base material: BDF stalls at t = 4e-7 s (steps of
    # 1e-13 s where segments come free of F_V's ends) and RK45, held to steps of 1e-6 s
    # by its stability, used up 500,000 steps at t = 0.48 s of 6 (266 s)
    muscle = Muscle(chi_bm=0.3, kappa_ratio=1e4, curves="degroote2016")
    chain = Chain(muscle, lambda_m=1.15, model="overdamped")
    res = simulate(chain, max_steps=20_000)
    # numpy's balance (MUSCLE_CORE_JIT=0) happens not to stall BDF here; the compiled one does
    rescued = "bdf+rk45-overdamped" if kernels.enabled() else res.method
    assert res.success and res.method == rescued and res.n_jac > 0
    assert res.n_steps < 5000
    # the base material stabilises lambda_M = 1.15: back to the uniform chain
    np.testing.assert_allclose(res.stretch[-1], 1.15, atol=1e-9)
    # and the start agrees with RK45 alone (a second method), frame by frame
    short = Chain(muscle, lambda_m=1.15, model="overdamped", t_end=3e-3, frames=7)
    rk45, auto = simulate(short, method="rk45"), simulate(short)
    rescued = "bdf+rk45-overdamped" if kernels.enabled() else auto.method
    assert rk45.success and auto.success and auto.method == rescued
    spread = np.ptp(rk45.stretch, axis=1)
    assert spread[0] > 0.01 and spread[-1] < 0.5 * spread[0]  # a decay, not a still chain
    np.testing.assert_allclose(auto.stretch, rk45.stretch, atol=1e-7)


@pytest.mark.skipif(not kernels.enabled(), reason="numba is not available")
@pytest.mark.parametrize("curves", ["sfu", "degroote2016", "thelen2003"])
@pytest.mark.parametrize("chi, kappa", [(0.0, 1.0), (0.0015, 1.0), (0.05, 100.0), (0.3, 1000.0)])
def test_the_compiled_balance_is_numpys(chi, kappa, curves):
    from muscle_core.overdamped import OverdampedChain

    mu = Muscle(chi_bm=chi, kappa_ratio=kappa, curves=curves)
    chain = Chain(mu, lambda_m=1.15, model="overdamped")
    compiled, plain = OverdampedChain(chain), OverdampedChain(chain)
    # the sfu curves' whole balance, or De Groote's and Thelen's loop on T
    assert (compiled._balance is not None) == (curves == "sfu")
    assert (compiled._tension is not None) == (curves != "sfu")
    plain._balance = plain._tension = None
    rng = np.random.default_rng(7)
    # every A_i > 0 here: where one is floored at 1e-12 (non-strict, a trial step past
    # the active range) round-off in T is multiplied by 1e12 and the two paths part
    for k in range(100):  # small and large spreads: stiff chains put segments at F_V's ends
        lam = 1.15 + rng.normal(0.0, 0.05 if k % 2 else 0.002, chain.segments)
        plain.tension = compiled.tension
        e, t = compiled.rates(lam, strict=False)
        e_np, t_np = plain.rates(lam, strict=False)
        assert t == pytest.approx(t_np, rel=1e-9, abs=1e-9)
        np.testing.assert_allclose(e, e_np, rtol=0, atol=1e-9)
        assert abs(e.sum()) < 1e-12
    # beyond the active curve's range no strain rate balances a segment (Thelen's F_A is
    # a Gaussian, zero in floating point only far out; De Groote's nowhere near)
    far = {"sfu": 1.8, "thelen2003": 40.0}.get(curves)
    if far is not None:
        lam = np.full(chain.segments, 1.15)
        lam[3] = far
        with pytest.raises(ValueError, match=rf"segment 4 has l = {far:.4f}"):
            compiled.rates(lam)


@pytest.mark.parametrize("curves", ["sfu", "degroote2016", "thelen2003"])
def test_a_nan_stretch_gives_nan_rates_and_keeps_the_tension(curves):
    from muscle_core.overdamped import OverdampedChain

    model = OverdampedChain(Chain(Muscle(curves=curves), model="overdamped"))
    lam = np.full(17, 1.15)
    _, t = model.rates(lam)
    for bad in (np.nan, np.inf):  # a failing solver's trial step
        lam[5] = bad
        with np.errstate(invalid="ignore", over="ignore"):  # the curves at inf
            e, t_nan = model.rates(lam, strict=False)
        assert np.isnan(e).all() and np.isnan(t_nan)
        assert model.tension == t  # the next call starts from the last good tension


@pytest.mark.parametrize("curves", ["sfu", "degroote2016", "thelen2003"])
@pytest.mark.parametrize("chi, kappa", [(0.0, 1.0), (0.05, 1000.0), (0.357, 1e4)])
def test_the_balance_holds_every_segment_at_the_tension_or_at_an_end_of_f_v(curves, chi, kappa):
    """The balance's own equations, checked on its answer: a segment whose force can
    reach T carries exactly T (h_i + a_i F_V(e_i) = T), one that cannot sits at the end
    of F_V its force points to, and sum e_i = 0. A stiff base material spreads the
    segments' passive forces far beyond F_V's range (+-270 F0 at chi_BM 0.05, kappa
    1000), so most of them sit at an end; with De Groote's curves, whose F_V rises
    through its ends, the Newton steps once counted those and stopped at sum e_i = -13.
    """
    from muscle_core.overdamped import OverdampedChain

    chain = Chain(Muscle(chi_bm=chi, kappa_ratio=kappa, curves=curves), model="overdamped")
    rng = np.random.default_rng(11)
    for compiled in (True, False):
        model = OverdampedChain(chain)
        assert (model._balance or model._tension) is not None or not kernels.enabled()
        if not compiled:
            model._balance = model._tension = None
        fv = model.hill.velocity
        v_min, v_top = float(fv(fv.e_min)), float(fv(fv.e_top))
        for k in range(40):
            lam = 1.15 + rng.uniform(-0.01, 0.01, chain.segments) * (1 + k % 3)
            e, t = model.rates(lam, strict=False)
            h, a = model.hill.split(lam)
            y = (t - h) / a
            free = (y > v_min) & (y < v_top)
            np.testing.assert_allclose(
                (h + a * fv(e))[free], t, rtol=1e-9, err_msg=f"{curves} chain {k}"
            )
            # T is found to 1e-15 of itself; where the segment that takes up the length
            # is on Thelen's flat eccentric branch (T ~ 2e5 F0, de/dT ~ 3e4 at kappa
            # 1e4) that leaves 2e-6 of sum e_i, which the last step spreads over all
            np.testing.assert_allclose(e[y <= v_min], fv.e_min, atol=1e-6)
            np.testing.assert_allclose(e[y >= v_top], fv.e_top, atol=1e-6)
            assert abs(e.sum()) < 1e-9


def test_a_stiff_chain_held_at_f_v_s_ends_at_the_start_counts_as_stiff():
    # De Groote's chain at chi_BM 0.05, kappa/sigma0 1000, N = 200 starts with every
    # segment held at an end of F_V (none free: the Jacobian is zero there), and they come
    # free within milliseconds at rates of some 5e5 1/s: auto must take BDF (counted by
    # the free segments alone it took RK45, which reached t = 2.79 s of 6 in 20 s)
    from muscle_core.overdamped import STIFF_STEPS, OverdampedChain

    chain = Chain(
        Muscle(chi_bm=0.05, kappa_ratio=1000.0, curves="degroote2016"), model="overdamped",
        segments=200, t_end=0.1, frames=3,
    )  # fmt: skip
    model = OverdampedChain(chain)
    lam = chain.initial_stretch()
    assert model.fastest_rate(lam) == 0.0
    assert model.stability_steps(lam, 6.0) > 100 * STIFF_STEPS
    res = simulate(chain)
    assert res.success and res.method == "bdf-overdamped"


@pytest.mark.skipif(not kernels.enabled(), reason="numba is not available")
def test_a_balance_numba_cannot_compile_warns_and_numpy_runs(monkeypatch):
    from muscle_core.overdamped import OverdampedChain

    def broken(numba, **options):
        raise ValueError("LLVM is broken here")

    monkeypatch.setattr(kernels, "_jit_balance", broken)
    kernels._compiled_balance.cache_clear()
    try:
        for curves in ("sfu", "thelen2003"):  # the sfu balance and the closed forms' loop
            with pytest.warns(RuntimeWarning, match="overdamped balance .*LLVM"):
                model = OverdampedChain(Chain(Muscle(curves=curves), model="overdamped"))
            kernels._compiled_balance.cache_clear()  # warn again for the next
            assert model._balance is None and model._tension is None
            e, _ = model.rates(np.full(17, 1.15) + 1e-3 * np.sin(np.arange(17)))
            assert abs(e.sum()) < 1e-12  # numpy's balance, in its place
    finally:
        monkeypatch.undo()
        kernels._compiled_balance.cache_clear()
    assert kernels.overdamped_balance(Muscle()) is not None
    assert kernels.overdamped_tension(Muscle(curves="thelen2003")) is not None
