"""Short versions of benchmarks/load/run_load.py, so CI exercises the machinery.

The bars themselves (20 sessions for 30 s, 200 sessions opened and closed) are
measured by the benchmark, run by hand; these runs are small and assert only
correctness: every update answered, sessions cleaned up, server healthy.
"""

import asyncio

import pytest
import run_load
from harness import LabServer

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def probed_server():
    """The image's command with a short unused-session lifetime, as docker run -e would."""
    server = LabServer(
        env={"PANEL_UNUSED_SESSION_LIFETIME": "2000", "PANEL_CHECK_UNUSED_SESSIONS": "500"},
        probe=True,
    )
    with server:
        yield server
    server.cleanup()


def test_three_sessions_moving_sliders_for_five_seconds(probed_server):
    r = asyncio.run(
        run_load._concurrent(
            probed_server,
            sessions=3,
            duration=5,
            think=(0.1, 0.3),
            settle=0.25,
            timeout=180,
            seed=1,
        )
    )
    assert r["updates_per_session_min"] >= 1, r
    assert r["all_answered"], r["unanswered"]
    assert r["updates_acknowledged"] == r["updates_sent"]
    assert r["latency_s_p95"] is not None and r["latency_s_p95"] > 0
    # The dashboard marks its status panel with css class "status-panel" (harness.ANSWER_CSS);
    # without it the harness would fall back to the weaker generic answer rule.
    assert r["answer_rule"].startswith("change of a model"), r["answer_rule"]


@pytest.fixture(scope="module")
def churn(probed_server):
    return asyncio.run(
        run_load._churn(
            probed_server, sessions=20, wave=10, settle=0.25, cleanup_timeout=120, seed=2
        )
    )


def test_twenty_sessions_opened_and_closed_are_cleaned_up(churn):
    assert churn["failed_sessions"] == 0
    assert churn["peak_session_count"] >= 5  # the probe saw them live ...
    assert churn["cleaned_up"], churn["sessions_after_cleanup"]  # ... and Bokeh destroyed them


def test_twenty_sessions_opened_and_closed_leave_memory_within_50_mb(churn):
    assert churn["rss_growth_within_50mb"], churn["rss_by_sessions_done_mb"]


def test_client_dropping_mid_computation_leaves_the_server_healthy(probed_server):
    r = asyncio.run(run_load._disconnect(probed_server, clients=2, cleanup_timeout=60, seed=3))
    assert all(d["busy_seen"] for d in r["drops"]), r["drops"]
    assert r["dropped_while_busy"] >= 1, r["drops"]  # some drop landed mid-computation
    assert r["live"] and r["server_alive"]
    assert r["new_session_answered"]
    assert r["cleaned_up"], r["sessions_after_cleanup"]
    assert r["server_log_tracebacks"] == 0, probed_server.log()[-3000:]
