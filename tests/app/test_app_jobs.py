"""Newest request wins, for every kind of background work; a superseded run is stopped."""

import threading

import pytest
from manual_executor import ManualExecutor
from muscle_dashboard import jobs, runner

from muscle_core import Chain, Muscle


def test_only_the_newest_ticket_is_accepted_once():
    newest = jobs.Newest()
    first, second = newest.ticket(), newest.ticket()
    assert not newest.accept(first)  # superseded before it answered
    assert newest.accept(second)
    assert not newest.accept(second)  # an answer is shown once
    assert newest.superseded == 2


def test_background_shows_only_the_newest_result():
    pool = ManualExecutor()
    shown, failed = [], []
    bg = jobs.Background(pool)
    bg.submit(lambda x: x, "old", done=shown.append, failed=failed.append)
    bg.submit(lambda x: x, "new", done=shown.append, failed=failed.append)
    assert bg.busy
    pool.finish(1)  # the newer one finishes first
    pool.finish(0)  # then the stale one: dropped
    assert shown == ["new"] and failed == [] and not bg.busy


def test_background_reports_the_newest_failure():
    failed, shown = [], []

    def boom():
        raise RuntimeError("no")

    jobs.Background(None).submit(boom, done=shown.append, failed=failed.append)
    assert [str(e) for e in failed] == ["no"] and shown == []


def test_a_newer_request_stops_the_run_in_flight():
    pool = ManualExecutor()
    delivered = []
    sched = jobs.Scheduler(delivered.append, executor=pool)
    snap = lambda i: runner.Snapshot.of(i, Muscle(), Chain())  # noqa: E731
    sched.submit(snap)
    (_future, _fn, (running, cancel)) = pool.jobs[0]
    assert isinstance(cancel, threading.Event) and not cancel.is_set()
    sched.submit(snap)  # supersedes it: the worker is asked to stop
    assert cancel.is_set() and len(pool.jobs) == 1
    pool.finish(0, lambda s, c: runner.Outcome(s))
    # the stale outcome is dropped and the newest request starts at once
    assert delivered == [] and len(pool.jobs) == 2
    pool.finish(1, lambda s, c: runner.Outcome(s))
    assert [o.id for o in delivered] == [2]
    assert running.id == 1


def test_a_cancelled_run_stops_early_and_is_not_cached():
    runner.RUNS.clear()
    cancel = threading.Event()
    cancel.set()
    snap = runner.Snapshot.of(0, Muscle(), Chain(lambda_m=1.2, segments=30))
    out = runner.compute(snap, cancel)
    assert out.result is not None and out.result.status == 2  # cancelled
    assert out.result.t.size < 201 and snap.run_key not in runner.RUNS
    done = runner.compute(snap)
    assert done.result.status == 0 and snap.run_key in runner.RUNS


@pytest.mark.slow
def test_a_worker_process_computes_and_stops_when_cancelled():
    work = jobs.ProcessWork(1)
    try:
        muscle = Muscle()
        done, _ = work.start(runner.Snapshot.of(0, muscle, Chain(muscle, lambda_m=0.9)))
        out = runner.adopt(done.result(timeout=120))
        assert out.error is None and out.result.status == 0 and out.verdict.stable
        # adopted: this process's caches hold the run and the force-length columns
        key = out.snapshot.run_key
        assert runner.RUNS.get(key, lambda: None) is out.result
        # a slow run (the negative-damping strip at N = 200: its 20,000 steps take over a
        # second) stops once cancelled
        strip = Chain(muscle, lambda_m=1.699, segments=200)
        slow, cancel = work.start(runner.Snapshot.of(0, muscle, strip))
        threading.Timer(0.3, cancel).start()
        stopped = slow.result(timeout=120)
        assert stopped.result.status == 2  # cancelled, not stopped by the budget
        assert stopped.result.wall_time < 1.0
    finally:
        work.pool.shutdown(wait=True)


def test_a_worker_starts_with_glibcs_own_malloc_thresholds(monkeypatch):
    """The server's fixed malloc thresholds (the lab image's ENV) are not a worker's:
    with them, every large array of a run is a fresh mapping (jobs.WORKER_UNSET)."""
    import os

    monkeypatch.setenv("MALLOC_MMAP_THRESHOLD_", "131072")
    monkeypatch.setenv("MALLOC_TRIM_THRESHOLD_", "131072")
    monkeypatch.setenv("MALLOC_ARENA_MAX", "2")
    work = jobs.ProcessWork(1)
    try:
        names = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_ARENA_MAX")
        seen = [work.pool.submit(os.getenv, n).result(timeout=120) for n in names]
        assert seen == [None, None, "2"]
        assert os.environ["MALLOC_MMAP_THRESHOLD_"] == "131072"  # the server keeps its own
    finally:
        work.pool.shutdown(wait=True)


def test_a_worker_outlives_a_ctrl_c_in_the_servers_terminal():
    """Ctrl-C sends SIGINT to the server's whole process group; the server ends its
    workers itself, so a worker ignores it (it died with a traceback when hit during
    its start, and an idle one broke the pool)."""
    import os
    import signal
    import time

    work = jobs.ProcessWork(1)
    try:
        pid = work.pool.submit(os.getpid).result(timeout=120)
        os.kill(pid, signal.SIGINT)
        time.sleep(0.5)
        assert work.pool.submit(os.getpid).result(timeout=30) == pid
    finally:
        work.pool.shutdown(wait=True)


def test_two_workers_by_default_where_two_cores_are_there(monkeypatch, caplog):
    for cores, want in ((1, 1), (2, 2), (8, 2)):
        monkeypatch.setattr(jobs.os, "sched_getaffinity", lambda _pid, c=cores: set(range(c)))
        assert jobs.default_processes() == want
    made = []
    monkeypatch.setattr(jobs, "ProcessWork", lambda n: made.append(n) or f"work({n})")
    monkeypatch.setattr(jobs, "_RUNS", {})
    assert jobs.default_runs({}) == "work(2)"  # 8 cores, nothing set
    for raw, want in (("1", 1), ("abc", 2), ("-1", 2), ("99", 2)):
        jobs._RUNS.clear()
        caplog.clear()
        assert jobs.default_runs({"MUSCLE_DASHBOARD_PROCESSES": raw}) == f"work({want})"
        bad = raw in ("abc", "-1", "99")
        assert bad == ("MUSCLE_DASHBOARD_PROCESSES must be" in caplog.text)
    jobs._RUNS.clear()
    assert jobs.default_runs({"MUSCLE_DASHBOARD_PROCESSES": "0"}) is jobs.EXECUTOR


def test_a_worker_process_runs_a_protocol_request_and_stops_it_when_cancelled():
    """The Protocols tab's runs go to the live runs' worker processes (no Panel there)."""
    from muscle_dashboard import protocol_runs as pr

    work = jobs.ProcessWork(1)
    try:
        muscle = Muscle()
        settings = pr.ProtocolSettings(segments=10)
        done, _ = work.call(pr.compute_protocol, pr.ProtocolRequest.of(settings, muscle))
        out = done.result(timeout=120)
        assert out.error is None and out.result.success and out.summary is not None
        # superseded as soon as asked: the run stops at once. In full it takes 4,448 steps;
        # cancelled before the worker starts it, at most one. On a loaded machine the
        # worker may begin before the cancel lands (a CI run beside it: one flake), so
        # the bar is "a few", not "one".
        settings.param.update(segments=100, protocol="heidlauf2017")
        slow, cancel = work.call(pr.compute_protocol, pr.ProtocolRequest.of(settings, muscle))
        cancel()
        stopped = slow.result(timeout=120)
        assert stopped.cancelled and stopped.summary is None
        assert stopped.result.n_steps < 100
    finally:
        work.pool.shutdown(wait=True)
