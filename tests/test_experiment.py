"""The chain under a protocol against independent references (issue 12, item 6)."""

from __future__ import annotations

import numpy as np
import pytest

from muscle_core import Chain, Muscle, simulate
from muscle_core.experiment import Experiment, ExperimentODE, run
from muscle_core.heterogeneity import Heterogeneity, draw
from muscle_core.integrate import BandLayout
from muscle_core.protocols import builtin, isometric, ramp, stretch_hold


def test_isometric_protocol_is_the_papers_chain():
    """Same equations written twice: the moving-end code with v = 0, s = r = 1, beta = 0."""
    chain = Chain(Muscle(), lambda_m=1.15, segments=17)
    ref = simulate(chain)
    exp = Experiment(isometric(1.15), segments=17, perturbation=0.01, damping=0.0)
    res = simulate(exp)  # the one simulate() dispatches an Experiment to experiment.run
    assert res.experiment is exp
    np.testing.assert_allclose(res.stretch, ref.stretch, atol=1e-9)
    np.testing.assert_allclose(res.stretch_final, ref.stretch_final, atol=1e-9)


@pytest.mark.parametrize("velocity", [0.05, -0.05])
def test_slow_ramp_of_a_uniform_chain_follows_the_static_curve_with_force_velocity(velocity):
    """Closed form: every segment stretches at e = v / eps0, so after the perturbation has
    decayed F(t) = F0 [a F_A(lambda_M) F_V(v / eps0) + F_P(lambda_M)] + beta F0 v / eps0."""
    mu = Muscle()
    lo, hi = (0.7, 0.95) if velocity > 0 else (0.95, 0.7)
    p = ramp(lo, hi, velocity=abs(velocity), t_start=0.5)
    res = run(Experiment(p, mu, segments=17, perturbation=0.01, frames=301))
    fam = mu.family
    e = velocity / mu.eps0
    late = res.t > 2.0
    lam = res.lambda_m[late]
    closed = mu.f0 * (fam.active(lam) * fam.velocity(e) + fam.passive(lam) + 0.1 * e)
    np.testing.assert_allclose(res.muscle_force[late], closed, rtol=2e-4)
    # and not the isometric curve: the force-velocity correction is visible
    static = mu.f0 * (fam.active(lam) + fam.passive(lam))
    assert np.max(np.abs(res.muscle_force[late] / static - 1.0)) > 0.03


def test_banded_jacobian_is_the_finite_difference_jacobian_with_every_term():
    het = draw(9, strength_cov=0.1, length_cov=0.05, seed=4)
    exp = Experiment(builtin("stretch-hold"), Muscle(chi_bm=0.001), 9, het, titin_stiffness=1.3)
    ode = ExperimentODE(exp)
    rng = np.random.default_rng(1)
    ode.set_piece(0.2, 1.1, 0.4, 0.7, 0.5, 1.1 + rng.uniform(-0.01, 0.01, 9))
    y = rng.uniform(-0.02, 0.02, ode.size)
    dense = BandLayout(ode.size).sparse(ode.jac_banded(0.3, y)).toarray()
    fd = np.empty_like(dense)
    for j in range(ode.size):
        h = 1e-7
        yp, ym = y.copy(), y.copy()
        yp[j] += h
        ym[j] -= h
        fd[:, j] = (ode.rhs(0.3, yp) - ode.rhs(0.3, ym)) / (2 * h)
    np.testing.assert_allclose(dense, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


def _stretch_hold_run(frames: int = 4001):
    het = draw(20, strength_cov=0.05, seed=2)
    p = stretch_hold(0.9, 1.0, velocity=0.25, t_stretch=0.3, t_end=1.2)
    return run(Experiment(p, segments=20, heterogeneity=het, frames=frames), rtol=1e-8, atol=1e-11)


def _window(res, lo: float, hi: float):
    return (res.t > lo) & (res.t < hi)


def test_energy_balance_along_a_run():
    """Motor work = kinetic energy change + work taken up by the segments, on each piece."""
    res = _stretch_hold_run()
    for lo, hi in ((0.31, 0.69), (0.71, 1.19)):
        w = _window(res, lo, hi)
        t = res.t[w]
        motor = np.trapezoid(res.motor_power()[w], t)
        internal = np.trapezoid(res.internal_power()[w], t)
        ke = res.kinetic_energy()[w]
        scale = np.trapezoid(np.abs(res.internal_power()[w]), t) + 1e-12
        assert abs(motor - internal - (ke[-1] - ke[0])) < 1e-4 * scale


def test_momentum_balance_along_a_run():
    """d/dt sum m_i V_i = F_N - F_1 on each piece: the heterogeneous chain keeps creeping,
    so both sides are non-zero."""
    res = _stretch_hold_run()
    for lo, hi in ((0.32, 0.69), (0.71, 1.19)):
        w = _window(res, lo, hi)
        p = res.momentum()[w]
        impulse = np.trapezoid((res.muscle_force - res.wall_force)[w], res.t[w])
        change = p[-1] - p[0]
        assert abs(change) > 1e-3  # N s: a non-trivial check
        assert impulse == pytest.approx(change, rel=1e-3)
        # the two end forces differ only by that inertia, a small fraction of the force
        gap = np.max(np.abs(res.muscle_force - res.wall_force)[w])
        assert gap < 2e-3 * res.muscle_force.max()


def test_convergence_in_segments_is_second_order_for_a_smooth_profile():
    """With s(x), r(x) sampled at segment midpoints, the quasi-static tension solves the
    midpoint rule of mean_x l(T; x) = lambda_M: its error falls as 1/N^2."""
    p = stretch_hold(0.8, 0.9, velocity=0.2, t_stretch=0.3, t_end=1.5)
    q = []
    for n in (16, 32, 64, 128):
        x = (np.arange(n) + 0.5) / n
        het = Heterogeneity.from_arrays(1 + 0.1 * x, 1 + 0.02 * x, n)
        res = run(Experiment(p, segments=n, heterogeneity=het, frames=4), rtol=1e-8, atol=1e-10)
        assert res.success
        q.append(res.muscle_force[-1])
    d = np.abs(np.diff(q))
    orders = np.log2(d[:-1] / d[1:])
    assert np.all((orders > 1.8) & (orders < 2.2)), orders


def test_convergence_in_tolerance():
    n = 32
    x = (np.arange(n) + 0.5) / n
    het = Heterogeneity.from_arrays(1 + 0.1 * x, None, n)
    exp = Experiment(builtin("stretch-hold"), segments=n, heterogeneity=het, frames=41)
    ref = run(exp, rtol=1e-10, atol=1e-12)
    errs = []
    for rtol in (1e-3, 1e-5, 1e-7):
        res = run(exp, rtol=rtol, atol=rtol * 1e-2)
        errs.append(np.abs(res.stretch - ref.stretch).max())
    assert errs[0] > 10 * errs[1] > 100 * errs[2]
    assert errs[2] < 1e-5


def test_titin_binds_at_activation_and_carries_no_force_there():
    p = stretch_hold(1.0, 1.2, velocity=0.5, t_activate=0.2, t_rise=0.1, t_stretch=0.5, t_end=1.5)
    res = run(Experiment(p, segments=10, perturbation=0.01, titin_stiffness=2.0, frames=151))
    k = int(np.argmin(np.abs(res.t - 0.2)))
    assert np.all(np.isfinite(res.attached[-1]))
    np.testing.assert_allclose(res.attached[-1], res.stretch[k], atol=1e-9)
    # bound titin adds a k_T (l - l*) F0: from the run's own frames
    sf = res.experiment.forces()
    j = -1
    with_t = sf(res.stretch[j], res.strain_rate[j], 1.0, res.attached[j])
    without = sf(res.stretch[j], res.strain_rate[j], 1.0, None)
    np.testing.assert_allclose(with_t - without, 2.0 * (res.stretch[j] - res.attached[j]))


def test_a_failed_run_reports_and_keeps_its_frames():
    p = builtin("stretch-hold")
    res = run(Experiment(p, segments=50, heterogeneity=draw(50, strength_cov=0.1)), max_steps=50)
    assert not res.success
    assert "t =" in res.message
    assert res.t.size >= 1 and res.t[-1] < p.t_end


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"segments": 1}, r"segments must be a whole number in \[2, 100000\]"),
        ({"titin_stiffness": -1.0}, r"titin_stiffness must be a number in \[0, 100\]"),
        ({"damping": 20.0}, r"damping must be a number in \[0, 10\]"),
        ({"perturbation": 0.5}, r"perturbation must be a number in \[0, 0.1\]"),
        (
            {"segments": 5, "heterogeneity": Heterogeneity.uniform(6)},
            "heterogeneity has 6 segments",
        ),
        ({"start": "relaxed"}, "start must be one of rest, uniform; got 'relaxed'"),
    ],
)
def test_bad_experiments_are_refused(kw, message):
    with pytest.raises(ValueError, match=message):
        Experiment(builtin("isometric"), **kw)


def test_displacement_controlled_end_reproduces_the_continuum_moving_end():
    """Claim 1's moving-end problem (continuum.py) pulls the end with a load F_ext(t); drive
    our chain with the end displacement it produced, as a table: our end force must be
    that load (to first order in the table spacing: lambda_M is piecewise linear), and
    the segment stretches the same. The table's kinks sample a smooth motion, so the
    velocity jumps are taken affinely (experiment.py)."""
    from muscle_core.continuum import MovingEnd, simulate_moving_end
    from muscle_core.protocols import Protocol, Schedule

    mu = Muscle()
    prob = MovingEnd(mu, segments=32)
    errors = []
    for frames in (101, 201, 401):
        ref = simulate_moving_end(prob, frames=frames)
        lam_m = 1.0 + ref.end_displacement / mu.length
        p = Protocol(Schedule(tuple(ref.t), tuple(lam_m)), Schedule.constant(1.0), prob.t_end)
        exp = Experiment(p, mu, 32, damping=0.0, frames=frames, velocity_jump="affine")
        res = run(exp, rtol=1e-8, atol=1e-11)
        assert res.success
        load = np.array([prob.load(t) for t in res.t]) * mu.f0
        errors.append(np.median(np.abs(res.muscle_force - load)[5:]))
        np.testing.assert_allclose(res.stretch, ref.stretch, atol=3e-5)
    assert errors[0] / errors[1] == pytest.approx(2.0, rel=0.15)
    assert errors[1] / errors[2] == pytest.approx(2.0, rel=0.15)
    assert errors[-1] < 1e-4 * mu.f0


def test_at_a_kink_the_nodes_keep_their_velocity_or_share_the_jump():
    """inertial: absolute node velocities are continuous across a kink of lambda_M, the end
    one jumps; affine: every node's velocity jumps by i l_s dv (experiment.py)."""
    p = ramp(1.0, 1.1, velocity=0.5, t_start=0.1, t_end=0.3)
    k = []
    for jump in ("inertial", "affine"):
        res = run(Experiment(p, segments=8, velocity_jump=jump, frames=301), rtol=1e-9, atol=1e-12)
        k.append(res)
    inertial, affine = k
    j = int(np.argmin(np.abs(inertial.t - 0.1)))  # the frame at the kink, before it
    ls = inertial.experiment.segment_length
    # just after the kink (one frame, 1 ms later) the affine chain already moves affinely
    expect = np.arange(1, 8) * ls * 0.5
    np.testing.assert_allclose(affine.velocity[j + 1], expect, rtol=1e-6)
    # the inertial chain's nodes start from rest at the kink and catch up within a few
    # milliseconds (measured: 94 % after 1 ms, 99.9 % after 5 ms at N = 8)
    assert np.all(inertial.velocity[j] == 0.0)
    assert inertial.velocity[j + 1, 0] < 0.99 * expect[0]  # the node by the wall lags most
    np.testing.assert_allclose(inertial.velocity[j + 5], expect, rtol=2e-3)
    # and the inertial chain took the jump in its last segment first: a lasting offset
    assert np.abs(inertial.stretch[-1] - affine.stretch[-1]).max() > 1e-6


def test_an_experiment_whose_chain_does_not_fit_a_float_is_refused():
    """L_opt = 1e-300 m is in range, but m_i l_s underflows: refused, not a ZeroDivisionError."""
    with pytest.raises(ValueError, match="floating point cannot hold"):
        Experiment(builtin("isometric"), Muscle(length=1e-300))


def _rest_acceleration(exp: Experiment) -> np.ndarray:
    """dw/dt of the chain at t = 0 with a = 0 and no motion: zero where it is at rest."""
    ode = ExperimentODE(exp)
    ode.set_piece(0.0, exp.protocol.lambda_start, 0.0, 0.0, 0.0, None)
    y = np.zeros(ode.size)
    y[0::2] = exp.initial_displacement()
    return ode.rhs(0.0, y)[1::2] / ode.gain


@pytest.mark.parametrize("curves", ["sfu", "degroote2016", "thelen2003"])
@pytest.mark.parametrize("chi_bm", [0.0, 0.01])
@pytest.mark.parametrize("lambda_m", [0.8, 1.0, 1.15, 1.4])
def test_a_relaxed_heterogeneous_chain_starts_at_rest(curves, chi_bm, lambda_m):
    # optimal lengths 0.48-1.36 (seed 6, strengths drawn first): at the uniform stretch
    # the shortest segment's passive force would be up to 5.6e4 F0 (Thelen's)
    het = draw(20, length_cov=0.3, strength_cov=0.1, seed=6)
    mu = Muscle(curves=curves, chi_bm=chi_bm)
    exp = Experiment(isometric(lambda_m), mu, 20, het, perturbation=0.0)
    eta = np.concatenate(([0.0], exp.initial_displacement(), [0.0]))
    lam = lambda_m + np.diff(eta)
    assert lam.sum() == pytest.approx(20 * lambda_m, rel=1e-12)
    # Newton's second law: every node's net force is zero, to round-off of the largest
    # passive force in the chain
    scale = max(1.0, float(np.abs(mu.family.passive(lam / np.array(het.optimal_length))).max()))
    assert np.abs(_rest_acceleration(exp)).max() < 1e-12 * scale
    uniform = Experiment(isometric(lambda_m), mu, 20, None, perturbation=0.0)
    assert not np.any(uniform.initial_displacement())
    # start="uniform": every segment at lambda_M, and then not at rest
    equal = Experiment(isometric(lambda_m), mu, 20, het, perturbation=0.0, start="uniform")
    assert not np.any(equal.initial_displacement())
    assert np.abs(_rest_acceleration(equal)).max() > 1e-3


@pytest.mark.parametrize("lambda_m", [0.5, 0.9, 1.0])
def test_where_the_passive_curve_is_slack_the_rest_state_is_the_nearest_to_uniform(lambda_m):
    from scipy.optimize import minimize

    het = draw(12, length_cov=0.3, seed=6)
    r = np.array(het.optimal_length)
    mu = Muscle(curves="thelen2003")
    exp = Experiment(isometric(lambda_m), mu, 12, het, perturbation=0.0)
    lam = lambda_m + np.diff(np.concatenate(([0.0], exp.initial_displacement(), [0.0])))
    # a second method: the projection of the uniform chain onto {l_i <= r_i, sum = N lambda}
    qp = minimize(
        lambda z: float(((z - lambda_m) ** 2).sum()),
        np.minimum(lambda_m, r),
        jac=lambda z: 2 * (z - lambda_m),
        bounds=[(None, float(x)) for x in r],
        constraints=[{"type": "eq", "fun": lambda z: z.sum() - 12 * lambda_m}],
        method="SLSQP",
        options={"ftol": 1e-14, "maxiter": 500},
    )
    assert qp.success
    np.testing.assert_allclose(lam, qp.x, atol=1e-7)
    assert np.all(lam <= r + 1e-12)  # every segment slack: no passive force


def test_a_start_within_round_off_of_the_slack_stretch_keeps_the_chains_length():
    # lambda_M one ulp below mean(r): x = N lambda / sum r is just under the slack
    # stretch 1, and round-off can leave no level below every cap
    het = draw(20, length_cov=0.3, seed=11)
    lam = float(np.nextafter(sum(het.optimal_length) / 20, 0.0))
    exp = Experiment(isometric(lam), Muscle(curves="thelen2003"), 20, het, perturbation=0.0)
    stretch = lam + np.diff(np.concatenate(([0.0], exp.initial_displacement(), [0.0])))
    assert stretch.sum() == pytest.approx(20 * lam, rel=1e-12)
    np.testing.assert_allclose(stretch, np.array(het.optimal_length) * lam * 20 / sum(
        het.optimal_length), rtol=1e-12)  # fmt: skip


def test_below_every_optimal_length_the_uniform_chain_is_at_rest_and_kept():
    narrow = draw(12, length_cov=0.1, seed=6)
    assert min(narrow.optimal_length) > 0.5
    mu = Muscle(curves="thelen2003")
    short = Experiment(isometric(0.5), mu, 12, narrow, perturbation=0.0)
    assert not np.any(short.initial_displacement())


@pytest.mark.parametrize("curves", ["degroote2016", "thelen2003"])
def test_a_chain_of_very_different_optimal_lengths_runs(curves):
    # seed 13 of a length CoV of 0.3: from the uniform stretch one segment started at
    # l~ = 9.9 under 1e24-1e30 F0, and the run never left t = 0 within 20,000 steps
    het = draw(20, length_cov=0.3, seed=13)
    exp = Experiment(builtin("campbell2011"), Muscle(curves=curves), 20, het, perturbation=0.01)
    res = run(exp, max_steps=20_000)
    assert res.success, res.message
    assert res.t[-1] == pytest.approx(6.0)
