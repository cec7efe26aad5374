"""simulate(): every option does what it says or is refused; status codes; run budgets."""

import threading
import time

import numpy as np
import pytest

from muscle_core import Chain, Muscle, SimulationResult, simulate
from muscle_core.results import Status


def test_status_beside_success():
    ok = simulate(Chain(t_end=1.0))
    assert ok.success and ok.status == Status.REACHED_END == 0
    assert ok.solver_info()["status"] == 0
    failed = simulate(Chain(Muscle(activation=0.0), model="overdamped"))
    assert not failed.success and failed.status == Status.FAILED == -1


def test_two_frames_are_two_frames():
    """scikit-sundae's solve() returns every internal step for a 2-point time span."""
    r = simulate(Chain(frames=2))
    assert r.t.tolist() == [0.0, 6.0] and r.stretch.shape == (2, 17)
    # the end state is the one a run with more frames reaches
    np.testing.assert_allclose(r.stretch[-1], simulate(Chain()).stretch[-1], atol=1e-3)


@pytest.mark.parametrize("rtol", [0, 10, -1e-3, float("nan"), 1.0])
def test_rtol_outside_its_range_is_refused(rtol):
    with pytest.raises(ValueError, match=r"rtol must be a number in \(0, 1\)"):
        simulate(Chain(), rtol=rtol)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"atol": 0.0}, "atol must be a number > 0"),
        ({"max_steps": 0}, "max_steps must be a whole number >= 1"),
        ({"max_steps": 2.5}, "max_steps must be a whole number >= 1"),
        ({"wall_time": -1.0}, "wall_time must be a number of seconds > 0"),
        (
            {"method": "rk45"},
            "method must be one of cvode, rodas3, auto, bdf, radau, lsoda for the inertial",
        ),
    ],
)
def test_bad_options_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        simulate(Chain(), **kwargs)


def test_overdamped_refuses_a_method_it_does_not_use():
    with pytest.raises(
        ValueError, match="method must be one of auto, rk45, bdf for the overdamped model"
    ):
        simulate(Chain(model="overdamped"), method="cvode")
    assert simulate(Chain(model="overdamped", t_end=1.0), method="rk45").success


def test_overdamped_honours_rtol():
    """A given rtol is used (the default is 1e-6): looser takes fewer steps and errs more."""
    c = Chain(model="overdamped", t_end=3.0)
    default = simulate(c)  # rtol 1e-6
    loose = simulate(c, rtol=1e-3)
    tight = simulate(c, rtol=1e-9, atol=1e-12)
    assert loose.n_steps < default.n_steps < tight.n_steps
    err_default = np.abs(default.stretch - tight.stretch).max()
    err_loose = np.abs(loose.stretch - tight.stretch).max()
    assert err_default < 1e-4 < err_loose


def test_rk45_steps_are_steps_not_stages():
    r = simulate(Chain(model="overdamped"))
    # RK45 costs six right-hand sides an accepted step (first-same-as-last), more with the
    # start-up and rejected steps; a count of distinct stage times would be near n_rhs
    assert 6 * r.n_steps <= r.n_rhs < 8 * r.n_steps


@pytest.mark.parametrize("method", ["bdf", "radau", "lsoda"])
def test_scipy_methods_receive_max_steps(method):
    r = simulate(Chain(), method=method, max_steps=5)
    assert r.status == Status.BUDGET and not r.success and r.n_steps == 5
    assert "stopped: budget of 5 steps" in r.message
    assert 1 <= r.t.size < 201 and r.stretch.shape == (r.t.size, 17)


def test_cvode_max_steps_counts_the_whole_run():
    full = simulate(Chain())
    r = simulate(Chain(), max_steps=full.n_steps // 2)
    assert r.status == Status.BUDGET and r.n_steps == full.n_steps // 2
    # the frames it reached are the full run's first frames
    np.testing.assert_allclose(r.stretch, full.stretch[: r.t.size], atol=1e-12)
    assert 1 < r.t.size < full.t.size
    np.testing.assert_array_equal(r.t, full.t[: r.t.size])


#: the issue-9 link: every value valid, yet 536,000 solver steps and 211 s at the step limit
STALLING = {"lambda_m": 0.4, "perturbation": 0.1, "segments": 1000, "t_end": 100.0}


def stalling(**changes):
    return Chain(Muscle(activation=0.01, kappa_ratio=10000), **{**STALLING, **changes})


@pytest.mark.parametrize(
    "chain, method",
    [
        (stalling(), None),  # CVODE's band solver
        (stalling(segments=1500), None),  # CVODE's GMRES with the band preconditioner
        (stalling(), "radau"),
        (Chain(model="overdamped", segments=300, t_end=1000.0), None),
    ],
    ids=["cvode-band", "cvode-gmres", "radau", "overdamped"],
)
def test_a_long_run_stops_within_its_wall_time(chain, method):
    simulate(Chain(t_end=0.1))  # imports done: the budget is about the run
    start = time.perf_counter()
    r = simulate(chain, method=method, wall_time=0.5)
    elapsed = time.perf_counter() - start
    assert r.status == Status.BUDGET and not r.success
    assert r.message.startswith("stopped: budget of 0.5 s wall time")
    assert elapsed < 0.5 + 1.5  # a generous margin on a loaded machine; the run takes minutes
    assert r.t.size >= 1 and r.stretch.shape == (r.t.size, chain.segments)
    assert np.isfinite(r.stretch).all()


@pytest.mark.parametrize("kind", ["event", "callable"])
def test_cancel_stops_a_running_simulation(kind):
    simulate(Chain(t_end=0.1))
    event = threading.Event()
    hook = event if kind == "event" else event.is_set
    timer = threading.Timer(0.3, event.set)
    start = time.perf_counter()
    timer.start()
    r = simulate(stalling(), cancel=hook)
    elapsed = time.perf_counter() - start
    timer.cancel()
    assert r.status == Status.CANCELLED and r.message.startswith("cancelled; reached t = ")
    assert 0.3 <= elapsed < 0.3 + 1.5


def test_an_already_cancelled_run_does_not_start():
    event = threading.Event()
    event.set()
    r = simulate(Chain(), cancel=event)
    assert r.status == Status.CANCELLED and r.t.tolist() == [0.0]


def test_budgets_that_are_not_reached_change_nothing():
    a = simulate(Chain())
    b = simulate(Chain(), wall_time=3600.0, cancel=threading.Event())
    np.testing.assert_array_equal(a.stretch, b.stretch)
    assert b.success and b.n_steps == a.n_steps and b.n_rhs == a.n_rhs


def test_solver_text_goes_into_the_message_not_stdout(capfd):
    r = simulate(Chain(frames=2, t_end=1e-300))
    out, _ = capfd.readouterr()
    assert out == ""
    assert not r.success and "tstop" in r.message  # SUNDIALS' own explanation


def test_result_is_a_simulation_result():
    assert isinstance(simulate(Chain(t_end=0.5)), SimulationResult)
