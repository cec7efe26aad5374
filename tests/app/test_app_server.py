"""Process tuning for a class: the collector's policy, a page that validates cleanly, and
writes to closed connections logged as one line."""

import asyncio
import gc
import logging

import panel as pn
import pytest
from bokeh.core.validation.check import check_integrity
from muscle_dashboard import server
from muscle_dashboard.dashboard import Dashboard
from tornado.iostream import StreamClosedError
from tornado.websocket import WebSocketClosedError


@pytest.fixture
def state(monkeypatch):
    st = {"tuned": True, "gc": True, "ended": 0, "alive": 0, "last": 0.0}
    monkeypatch.setattr(server, "_state", st)
    collected = []
    monkeypatch.setattr(server.gc, "collect", lambda *a: collected.append(a) or 0)
    monkeypatch.setattr(server.time, "monotonic", lambda: 100.0)
    return st, collected


def test_a_full_collection_follows_enough_ended_sessions(state):
    st, collected = state
    st["alive"] = 60
    for _ in range(9):
        server.session_ended()
    server._check()
    assert collected == []  # 9 ended, 51 alive: not yet a fifth
    server.session_ended()
    server._check()
    assert len(collected) == 1 and st["ended"] == 0  # 10 ended, 50 alive


def test_a_few_ended_sessions_are_collected_at_the_latest_after_the_interval(state, monkeypatch):
    st, collected = state
    st["alive"] = 3
    server.session_ended()
    server._check()
    assert collected == []
    monkeypatch.setattr(server.time, "monotonic", lambda: 100.0 + server.MAX_INTERVAL_S + 1)
    server._check()
    assert len(collected) == 1


def test_no_automatic_full_collection_once_tuned():
    """The thresholds: young collections as usual, generation 2 never by count."""
    t0, _, t2 = server.GC_THRESHOLDS
    assert t0 >= gc.get_threshold()[0] and t2 >= 2**30


def test_a_page_after_the_first_is_built_without_bokehs_property_checks(monkeypatch):
    """Bokeh's own switch, on for the process's first page, off for later ones, and on
    again once a build's part is done (a move's and a browser's values are checked)."""
    from bokeh.core.property.bases import validation_on
    from bokeh.models import Slider

    monkeypatch.setattr(server, "_state", {**server._state, "tuned": False})
    monkeypatch.delenv("MUSCLE_DASHBOARD_VALIDATE", raising=False)
    with server.property_checks()():
        assert validation_on()
        with pytest.raises(ValueError, match="value"):
            Slider(start=0, end=1, value="a")
    server._state["tuned"] = True  # the first page was built
    later = server.property_checks()
    with later():
        assert not validation_on()
    assert validation_on()
    with later():  # each part of one build
        assert not validation_on()
    monkeypatch.setenv("MUSCLE_DASHBOARD_VALIDATE", "1")
    with server.property_checks()():
        assert validation_on()


def test_the_page_validates_without_warnings(document):
    dash = Dashboard(executor=None)
    document.add_root(pn.Column(*dash.sidebar(), *dash.main()).get_root(document))
    document.add_root(dash.map_view.models())
    document.add_root(dash.trajectories.models())
    issues = check_integrity(document.models)
    assert issues.error == [] and issues.warning == []


def _never_retrieved(exc, quiet):
    """A task that fails with ``exc`` and is dropped unawaited (as Panel drops the write
    futures of a destroyed session), on a loop with or without the product's handler."""

    async def scenario():
        if quiet:
            server.quiet_closed_writes(asyncio.get_running_loop())

        async def write():
            raise exc

        task = asyncio.ensure_future(write())
        await asyncio.sleep(0)
        await asyncio.sleep(0)
        assert task.done()
        del task
        gc.collect()

    asyncio.run(scenario())


@pytest.mark.parametrize("exc", [WebSocketClosedError(), StreamClosedError()])
def test_a_write_to_a_closed_socket_is_one_info_line_not_a_traceback(exc, caplog):
    caplog.set_level(logging.INFO)
    _never_retrieved(exc, quiet=False)  # asyncio's default: an error with a traceback
    assert any(r.levelno == logging.ERROR and r.exc_info for r in caplog.records)
    caplog.clear()
    _never_retrieved(exc, quiet=True)
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert any("closed connection was dropped" in r.getMessage() for r in caplog.records)


def test_other_never_retrieved_errors_still_reach_the_log(caplog):
    _never_retrieved(ValueError("a real bug"), quiet=True)
    errors = [r for r in caplog.records if r.levelno == logging.ERROR]
    assert errors and "never retrieved" in errors[0].getMessage()
    assert isinstance(errors[0].exc_info[1], ValueError)
