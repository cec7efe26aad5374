"""Every dashboard run has a budget; a run that needs more stops and says so (issue 9 item 2)."""

import logging
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

import pytest
from muscle_dashboard import runner
from muscle_dashboard.runner import STOPPED, RunBudget

from muscle_core import Chain, Muscle


def test_the_budget_comes_from_the_environment():
    env = {"MUSCLE_DASHBOARD_RUN_SECONDS": "0.5", "MUSCLE_DASHBOARD_RUN_STEPS": "3000"}
    assert RunBudget.from_environment(env) == RunBudget(seconds=0.5, steps=3000)
    assert RunBudget.from_environment({}) == RunBudget()


@pytest.mark.parametrize(
    ("name", "raw"),
    [
        ("MUSCLE_DASHBOARD_RUN_SECONDS", "soon"),
        ("MUSCLE_DASHBOARD_RUN_SECONDS", "-1"),
        ("MUSCLE_DASHBOARD_RUN_STEPS", "1.5"),
        ("MUSCLE_DASHBOARD_RUN_STEPS", "0"),
    ],
)
def test_a_bad_budget_is_named_and_the_default_kept(name, raw, caplog):
    with caplog.at_level(logging.ERROR, logger="muscle_dashboard"):
        assert RunBudget.from_environment({name: raw}) == RunBudget()
    (record,) = caplog.records
    assert name in record.getMessage() and repr(raw) in record.getMessage()


def _logged_in_a_child(env):
    records = []
    handler = logging.Handler()
    handler.emit = records.append
    logging.getLogger("muscle_dashboard").addHandler(handler)
    RunBudget.from_environment(env)
    return len(records)


def test_a_worker_process_does_not_say_it_again():
    """The server names a bad budget once; its worker processes read it quietly."""
    env = {"MUSCLE_DASHBOARD_RUN_SECONDS": "soon"}
    with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
        assert pool.submit(_logged_in_a_child, env).result(timeout=120) == 0
    assert _logged_in_a_child(env) == 1


def test_a_run_beyond_the_budget_is_stopped_and_the_student_told(dashboard, monkeypatch):
    monkeypatch.setattr(runner, "BUDGET", RunBudget(seconds=60.0, steps=150))
    runner.RUNS.clear()
    dashboard.chain.lambda_m = 1.2  # on the dip: some 600 steps to split
    out = dashboard.current
    assert out.stopped and out.result.status == 1
    assert out.result.t[-1] < dashboard.chain.t_end  # the frames it reached are shown
    assert 'data-verdict="stopped"' in dashboard.status.object
    assert STOPPED in dashboard.status.object
    assert dashboard.messages.visible and STOPPED in dashboard.messages.object
    assert "use the CLI" in dashboard.messages.object
    assert "overdamped" not in dashboard.messages.object
    runner.RUNS.clear()


def test_an_overdamped_run_beyond_the_budget_points_to_the_cli(dashboard, monkeypatch):
    # on the CLI the overdamped chain reaches t_end at all but one stiff setting of
    # benchmarks/overdamped_stiff.py, and the inertial one is no faster at N = 200:
    # both are pointed to the CLI
    monkeypatch.setattr(runner, "BUDGET", RunBudget(seconds=60.0, steps=40))
    runner.RUNS.clear()
    with dashboard.hold():
        dashboard.muscle.param.update(kappa_ratio=10000, chi_bm=0.357, activation=0.657)
        dashboard.chain.param.update(model="overdamped", segments=4, lambda_m=1.567)
    assert dashboard.current.stopped
    for shown in (dashboard.messages.object, dashboard.status.object):
        assert STOPPED in shown and "use the CLI" in shown and "inertial" not in shown
    runner.RUNS.clear()


def test_the_default_budget_stops_the_slowest_valid_link():
    """The worst valid link of issue 9 took 536,000 steps and 211 s: now a few seconds."""
    muscle = Muscle(activation=0.01, kappa_ratio=10000)
    chain = Chain(muscle, lambda_m=0.4, perturbation=0.1, segments=1000, t_end=100)
    out = runner.compute(runner.Snapshot.of(0, muscle, chain))
    assert out.error is None and out.stopped
    assert out.result.wall_time <= runner.BUDGET.seconds + 0.5
