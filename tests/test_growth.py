"""Growth rates that hold away from the paper's cases (issue 10 items 1, 2, 3, 6).

References, each independent of muscle_core.stability and muscle_core.measurement:

* linear theory as a dense matrix: the linearised chain of Appendix A with the damping
  kept, in SI units, built here from K and c of Muscle.force_and_derivatives and solved
  with numpy's dense eigenvectors (no closed form, no sine modes);
* the piecewise-linear chain of a kinked F_V, integrated here with its tension found
  by brentq, and its damping from one-sided finite differences of F_V itself;
* scipy's Radau with its own finite-difference Jacobian at rtol 1e-9 (SI state).
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from muscle_core import Chain, Muscle, simulate
from muscle_core.measurement import FLOOR_FACTOR, growth_fit
from muscle_core.stability import (
    growth_rate_bounds,
    kinked_growth_rate,
    predicted_window_rate,
    report,
    verdict,
)

# ---------------------------------------------------------------------------------------
# references
# ---------------------------------------------------------------------------------------


def one_sided_damping(chain, side):
    """dF/de at (lambda_M, 0 from one side) / eps0, N s, from the curves' values only."""
    mu, lam = chain.muscle, chain.lambda_m
    h = 1e-9 if side == "lengthening" else -1e-9
    f = mu.force(lam, h) - mu.force(lam, 0.0)
    return float(f) / h / mu.eps0


def dense_jacobian(chain, damping=None):
    """J of (u, v) in SI: m_i u'' = (K/l_s) D0 u + (c/l_s) D0 u' (Appendix A, damped)."""
    mu = chain.muscle
    n = chain.segments
    _, k, d = mu.force_and_derivatives(chain.lambda_m, 0.0)
    c = float(d) / mu.eps0 if damping is None else damping
    d0 = -2 * np.eye(n - 1) + np.eye(n - 1, k=1) + np.eye(n - 1, k=-1)
    ls, m = chain.segment_length, chain.node_mass
    z, one = np.zeros((n - 1, n - 1)), np.eye(n - 1)
    return np.block([[z, one], [float(k) / (ls * m) * d0, c / (ls * m) * d0]])


def dense_linear_stretch(chain, t):
    """Stretches of the linearised chain from chain's start, by dense eigenvectors."""
    jac = dense_jacobian(chain)
    w, v = np.linalg.eig(jac)
    n, ls = chain.segments, chain.segment_length
    y0 = np.concatenate([chain.initial_displacement() * ls, np.zeros(n - 1)])
    coef = np.linalg.solve(v, y0)
    with np.errstate(under="ignore"):
        y = (v[None, :, :] * (coef * np.exp(np.outer(t, w)))[:, None, :]).sum(axis=2).real
    u = y[:, : n - 1]
    zero = np.zeros((t.size, 1))
    return chain.lambda_m + np.diff(np.hstack([zero, u, zero]), axis=1) / ls, w


def window_rate(t, s, fit):
    sel = (t >= fit.t_start) & (t <= fit.t_stop)
    return float(np.polyfit(t[sel], np.log(s[sel]), 1)[0])


def piecewise_linear_rhs(chain):
    """d' = eps0 e with K d_i + c_i e_i = T, sum e = 0, c_i by the sign of e_i (brentq)."""
    mu = chain.muscle
    k = float(mu.stiffness(chain.lambda_m))
    cs = one_sided_damping(chain, "shortening") * mu.eps0
    cl = one_sided_damping(chain, "lengthening") * mu.eps0

    def rates(d):
        def g(tension):
            z = tension - k * d
            return np.where(z > 0, z / cl, z / cs)

        kd = k * d
        lo, hi = kd.min() - 1.0, kd.max() + 1.0
        tension = brentq(lambda x: g(x).sum(), lo, hi, xtol=1e-14 * (hi - lo), rtol=1e-15)
        e = g(tension)
        return mu.eps0 * (e - e.mean())

    return lambda t, d: rates(d)


def piecewise_linear_spread(chain, t):
    d0 = chain.initial_stretch() - chain.lambda_m
    sol = solve_ivp(piecewise_linear_rhs(chain), (0, t[-1]), d0, t_eval=t, rtol=1e-10, atol=1e-16)
    return sol.y.std(axis=0)


# ---------------------------------------------------------------------------------------
# item 1: tolerances scale with the perturbation; rtol alone tightens
# ---------------------------------------------------------------------------------------
LINEAR_CASES = {
    "sfu splits": (Muscle(), 1.22, 23, 4),
    "degroote decays": (Muscle(curves="degroote2016", activation=0.8), 0.9, 15, 8),
}


@pytest.mark.parametrize("case", LINEAR_CASES)
@pytest.mark.parametrize("a", [1e-3, 1e-5, 1e-7])
def test_small_perturbations_grow_at_the_linear_rate(case, a):
    mu, lam, n, seed = LINEAR_CASES[case]
    c = Chain(mu, lambda_m=lam, segments=n, seed=seed, perturbation=a, t_end=2.5)
    r = simulate(c)
    fit = growth_fit(r)
    ref, w = dense_linear_stretch(c, r.t)
    theory = float(w.real.max())
    assert fit.linear, fit.reason
    assert fit.rate == pytest.approx(theory, rel=0.01), fit.reason
    if a <= 1e-5:  # nonlinear terms are below 1e-4 of the spread: the solver's error shows
        # (measured: within 2 % of the spread above 100 floors, 0.7 % above 1000)
        s = ref.std(axis=1)
        err = np.abs(r.stretch - ref).max(axis=1) / s
        assert err[s > 1000 * r.spread_floor].max() < 1e-2
        assert err[s > 100 * r.spread_floor].max() < 5e-2


def test_rtol_alone_tightens_the_answer():
    mu, lam, n, seed = LINEAR_CASES["degroote decays"]
    c = Chain(mu, lambda_m=lam, segments=n, seed=seed, perturbation=1e-7, t_end=1.5)
    errs = []
    for rtol in (1e-4, 1e-6, 1e-8):
        r = simulate(c, rtol=rtol)
        ref, _ = dense_linear_stretch(c, r.t)
        errs.append((np.abs(r.stretch - ref).max(axis=1) / ref.std(axis=1)).max())
    assert errs[0] < 1e-2
    assert errs[1] < errs[0] / 10 and errs[2] < errs[1] / 10, errs


def test_a_tiny_perturbation_is_not_solved_as_noise():
    """The report: a = 1e-6 gave 2.23/s against 1.405/s with an absolute tolerance of 1e-6."""
    c = Chain(lambda_m=1.15, perturbation=1e-6, t_end=3.0)
    r = simulate(c)
    _, w = dense_linear_stretch(c, r.t)
    assert growth_fit(r).rate == pytest.approx(float(w.real.max()), rel=0.005)
    assert r.spread_floor < 1e-3 * r.spread[0]


# ---------------------------------------------------------------------------------------
# item 2: the fit reads only the linear window, and says which
# ---------------------------------------------------------------------------------------
A01_CASES = {
    # name: (muscle, lambda_M, N, seed, expected to have a linear window at a = 0.01)
    "degroote splits": (Muscle(curves="degroote2016"), 1.25, 19, 4, True),
    "degroote decays": (Muscle(curves="degroote2016"), 0.8, 29, 2, True),
    "degroote decays fast": (Muscle(curves="degroote2016"), 1.5, 13, 5, True),
    "sfu decays": (Muscle(), 1.5, 21, 3, True),
    "sfu decays, ascending": (Muscle(activation=0.7), 0.8, 13, 9, True),
    "sfu stabilised": (Muscle(chi_bm=0.001), 1.4, 25, 1, True),
    "sfu splits": (Muscle(), 1.1, 27, 6, False),
    "thelen decays": (Muscle(curves="thelen2003"), 1.45, 21, 4, True),
    # its piecewise-linear pattern (one segment far out) is skewed: 1.5-4 % nonlinear
    "thelen decays slowly": (Muscle(curves="thelen2003"), 1.4, 15, 6, False),
}


@pytest.mark.parametrize("case", A01_CASES)
def test_growth_rate_at_a_001_is_linear_theory_wherever_a_linear_phase_exists(case):
    mu, lam, n, seed, has_linear = A01_CASES[case]
    c = Chain(mu, lambda_m=lam, segments=n, seed=seed)
    r = simulate(c)
    fit = growth_fit(r)
    assert fit.linear == has_linear, fit.reason
    assert fit.frames >= 4 and fit.t_start < fit.t_stop and fit.reason
    assert fit.spread_stop >= FLOOR_FACTOR * r.spread_floor
    if mu.curves == "thelen2003":  # the piecewise-linear chain from the same start
        theory = window_rate(r.t, piecewise_linear_spread(c, r.t), fit)
    else:
        theory = window_rate(r.t, dense_linear_stretch(c, r.t)[0].std(axis=1), fit)
        assert theory == pytest.approx(report(c).growth_rate_predicted, rel=1e-3)
    assert predicted_window_rate(r, fit) == pytest.approx(theory, rel=2e-3)
    if fit.linear:
        assert fit.rate == pytest.approx(theory, rel=0.03), fit.reason


def test_sfu_has_no_linear_phase_at_a_001_when_it_splits():
    """Radau says so independently: the spread grows more than 3 % slower from the start."""
    c = Chain(lambda_m=1.1, segments=13, seed=6, t_end=0.12, frames=5)
    mu, n, ls, mi = c.muscle, c.segments, c.segment_length, c.node_mass

    def rhs(t, y):
        u, v = np.r_[0.0, y[: n - 1], 0.0], np.r_[0.0, y[n - 1 :], 0.0]
        f = mu.force(c.lambda_m + np.diff(u) / ls, np.diff(v) / (ls * mu.eps0))
        return np.concatenate([y[n - 1 :], np.diff(f) / mi])

    y0 = np.r_[c.initial_displacement() * ls, np.zeros(n - 1)]
    t = np.linspace(0.03, 0.12, 4)
    sol = solve_ivp(rhs, (0, 0.12), y0, method="Radau", t_eval=t, rtol=1e-9, atol=1e-14)
    u = sol.y[: n - 1].T
    s = (np.diff(np.hstack([np.zeros((4, 1)), u, np.zeros((4, 1))]), axis=1) / ls).std(axis=1)
    early = np.polyfit(t, np.log(s), 1)[0]
    theory = report(c).growth_rate_predicted
    assert early < 0.97 * theory
    fit = growth_fit(simulate(Chain(lambda_m=1.1, segments=13, seed=6)))
    assert not fit.linear and "no linear window" in fit.reason
    small = Chain(lambda_m=1.1, segments=13, seed=6, perturbation=1e-4)
    fit = growth_fit(simulate(small))
    assert fit.linear and fit.rate == pytest.approx(theory, rel=0.01)


def test_the_window_stays_above_the_solver_floor():
    c = Chain(Muscle(chi_bm=0.001), lambda_m=1.5, segments=17, seed=2)
    r = simulate(c)
    fit = growth_fit(r)
    assert r.spread[-1] < r.spread_floor  # the run levels off at its floor...
    assert fit.spread_stop >= FLOOR_FACTOR * r.spread_floor  # ...the fit does not go there
    theory = float(dense_linear_stretch(c, r.t[:2])[1].real.max())
    assert fit.linear and fit.rate == pytest.approx(theory, rel=0.01)


# ---------------------------------------------------------------------------------------
# item 3: a kinked force-velocity curve
# ---------------------------------------------------------------------------------------
THELEN = Muscle(curves="thelen2003")


@pytest.mark.parametrize("lam, n", [(1.25, 6), (1.1, 11), (1.5, 9), (0.8, 7)])
def test_one_sided_spectra_are_dense_eigenvalues(lam, n):
    c = Chain(THELEN, lambda_m=lam, segments=n)
    tops = [
        np.linalg.eigvals(dense_jacobian(c, one_sided_damping(c, s))).real.max()
        for s in ("shortening", "lengthening")
    ]
    lo, hi = growth_rate_bounds(c)
    assert lo == pytest.approx(min(tops), rel=1e-5)
    assert hi == pytest.approx(max(tops), rel=1e-5)
    assert lo < hi
    rep = report(c)
    assert rep.growth_rate_bounds == (lo, hi)
    assert lo < rep.growth_rate_predicted < hi
    assert rep.stable == (float(THELEN.stiffness(lam)) > 0)


@pytest.mark.parametrize("lam, n, seed", [(1.25, 6, 3), (1.5, 5, 1)])
def test_kinked_growth_rate_is_the_renormalised_piecewise_linear_chain(lam, n, seed):
    """Integrate the piecewise-linear chain, renormalising, until its rate converges."""
    c = Chain(THELEN, lambda_m=lam, segments=n, seed=seed)
    rhs = piecewise_linear_rhs(c)
    d = c.initial_stretch() - lam
    d /= np.linalg.norm(d)
    logs = []
    for _ in range(300):  # legs of 1 s: a decay leaves the round-off of sum(d) = 0 behind
        d = solve_ivp(rhs, (0, 1.0), d, rtol=1e-10, atol=1e-14).y[:, -1]
        d -= d.mean()
        logs.append(np.log(np.linalg.norm(d)))
        d /= np.linalg.norm(d)
    rates = [np.mean(logs[k : k + 50]) for k in (200, 250)]  # over 50 s each
    assert abs(rates[-1] - rates[-2]) < 1e-4 * abs(rates[-1])  # converged
    want = kinked_growth_rate(*growth_rate_bounds(c), n)
    assert float(want) == pytest.approx(rates[-1], rel=2e-3)
    assert report(c).growth_rate_predicted == pytest.approx(rates[-1], rel=2e-3)
    # one segment on the faster side, N - 1 on the slower: the pattern it settles to
    e = rhs(0.0, d)
    faster = e < 0 if lam < 1.3 else e > 0  # growth: shortening is faster; decay: lengthening
    assert faster.sum() == 1


@pytest.mark.parametrize("lam, n, seed", [(1.3, 12, 9), (1.45, 21, 4)])
def test_a_thelen_run_follows_its_piecewise_linear_chain(lam, n, seed):
    c = Chain(THELEN, lambda_m=lam, segments=n, seed=seed, perturbation=1e-5)
    r = simulate(c)
    fit = growth_fit(r)
    want = window_rate(r.t, piecewise_linear_spread(c, r.t), fit)
    assert fit.linear, fit.reason
    assert fit.rate == pytest.approx(want, rel=0.01)
    assert predicted_window_rate(r, fit) == pytest.approx(want, rel=2e-3)
    lo, hi = report(c).growth_rate_bounds
    assert lo < fit.rate < hi


# ---------------------------------------------------------------------------------------
# item 6: negative damping where the published sfu active curve is negative
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("lam", [0.415, 1.705])
def test_negative_damping_strips_grow_then_oscillate(lam):
    mu = Muscle()
    assert float(mu.family.active(lam)) < 0 and float(mu.damping(lam)) < 0
    assert float(mu.stiffness(lam)) > 0  # the static curve rises ...
    c = Chain(mu, lambda_m=lam, segments=13, seed=5, t_end=0.3)
    rep = report(c)
    assert not rep.stable and rep.growth_rate_predicted > 100  # ... yet linearly unstable
    r = simulate(c)
    v = verdict(r)
    # the run neither settles nor splits: a bounded oscillation, saturated where F_V is
    # flat (e > 0.75 or e < -1.2 for sfu), so the negative damping stops feeding it
    assert v.state == "oscillates" and not v.stable
    assert r.spread.max() < 10 * r.spread[0]
    e = r.strain_rate[r.t > 0.1]
    assert e.max() > mu.family.velocity.e_max or e.min() < mu.family.velocity.e_min
    # an infinitesimal start grows as linear theory says over the run's own window
    tiny = Chain(mu, lambda_m=lam, segments=13, seed=5, perturbation=1e-9, t_end=0.04,
                 frames=801)  # fmt: skip
    r = simulate(tiny)
    fit = growth_fit(r)
    ref, _ = dense_linear_stretch(tiny, r.t)
    want = window_rate(r.t, ref.std(axis=1), fit)
    assert fit.linear and fit.rate == pytest.approx(want, rel=0.03)


def test_screening_a_large_run_finds_the_same_window(monkeypatch):
    """A long chain's frames are screened coarsely first; the window is the full pass's."""
    import muscle_core.measurement as measurement

    for lam in (1.25, 1.45):
        r = simulate(Chain(lambda_m=lam, segments=400, seed=2))
        screened = growth_fit(r)
        monkeypatch.setattr(measurement, "COARSE_POINTS", 10**12)
        full = growth_fit(r)
        monkeypatch.undo()
        assert (screened.t_start, screened.t_stop, screened.rate) == (
            full.t_start, full.t_stop, full.rate
        )  # fmt: skip


@pytest.mark.parametrize("lam, segments", [(0.533, 200), (0.874, 200), (1.15, 200), (1.493, 200),
                                           (1.64, 200), (1.2, 17)])  # fmt: skip
def test_the_fit_reads_only_resolved_frames_and_finds_the_full_passs_window(
    monkeypatch, lam, segments
):
    """growth_fit evaluates the nonlinearity on resolved frames only (a stable run's spread
    often reaches its floor within a few dozen frames); the window, rate and worst
    nonlinearity are those of the definition, every frame evaluated."""
    import muscle_core.measurement as measurement

    r = simulate(Chain(lambda_m=lam, segments=segments, seed=3))
    asked: list[int] = []
    real = measurement.nonlinearity

    def counting(result, frames=None, **kw):
        asked.append(result.t.size if frames is None else np.unique(frames).size)
        return real(result, frames, **kw)

    monkeypatch.setattr(measurement, "nonlinearity", counting)
    fast = growth_fit(r)
    monkeypatch.setattr(measurement, "_screened_nonlinearity", lambda result, frames: real(result))
    full = growth_fit(r)
    np.testing.assert_equal(fast.as_dict(), full.as_dict())  # NaN equals NaN here
    np.testing.assert_equal(fast.rate, full.rate)
    resolved = int((r.spread >= measurement.FLOOR_FACTOR * fast.floor).sum())
    assert sum(asked) <= resolved + 1  # + frame 1, which frame 0 borrows
