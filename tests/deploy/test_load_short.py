"""Short versions of benchmarks/load/run_load.py, so CI exercises the machinery.

The bars themselves (20 sessions for 30 s, 200 sessions opened and closed) are
measured by the benchmark, run by hand; these runs are small and assert only
correctness: every update answered, sessions cleaned up, server healthy.
"""

import asyncio
import time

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


def test_twenty_sessions_opened_and_closed_are_cleaned_up(churn, probed_server):
    assert churn["failed_sessions"] == 0, (churn["failures"], probed_server.log()[-3000:])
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


def test_one_session_flooding_moves_does_not_hold_up_another(probed_server):
    """An anonymous page sends position after position as fast as its socket goes (no
    wait for any answer): the server takes them, another page's moves are still
    answered, and /liveness answers throughout."""
    from harness import RELEASE, BokehSession

    async def run() -> dict:
        victim, flood = (
            BokehSession(probed_server.base_url, origin=probed_server.origin) for _ in range(2)
        )
        await victim.open(timeout=120)
        await flood.open(timeout=120)

        def slider(s, end):
            return next(x for x in s.sliders if abs(x.end - end) < 1e-12)

        lam, chi = slider(victim, 1.7), slider(flood, 0.01)  # lambda_M, chi_BM
        stop = time.monotonic() + 6.0
        acks, latencies, live = [], [], []

        async def flooding():
            k = 0
            while time.monotonic() < stop:
                k += 1
                _, msgid = await flood.change(chi.id, "value", round(1e-5 * (k % 1000), 5))
                acks.append(flood._acks[msgid])
                if k % 50 == 0:
                    await asyncio.sleep(0)  # let the others' reads in

        async def moving():
            k = 0
            while time.monotonic() < stop:
                k += 1
                value = round(1.0 + 0.01 * (k % 30), 3)
                a = await victim.set_and_wait(lam.id, "value", value, timeout=60, also=RELEASE)
                latencies.append(a.latency if a.answered else None)
                await asyncio.sleep(0.3)

        async def probing():
            while time.monotonic() < stop:
                await asyncio.sleep(1.0)
                t0 = time.monotonic()
                code = await asyncio.to_thread(probed_server.liveness, "", 5.0)
                live.append((code, time.monotonic() - t0))

        await asyncio.gather(flooding(), moving(), probing())
        after = await victim.set_and_wait(lam.id, "value", 1.4, timeout=60, also=RELEASE)
        # every message of the flood acknowledged: none dropped, none left waiting
        done = await asyncio.wait_for(asyncio.gather(*acks, return_exceptions=True), 120)
        acked = sum(not isinstance(d, BaseException) for d in done)
        for s in (victim, flood):
            await s.close()
        return {"sent": len(acks), "acked": acked, "latencies": latencies, "live": live,
                "after": after}  # fmt: skip

    r = asyncio.run(run())
    assert r["sent"] > 1000, r["sent"]  # a flood, not a few moves
    assert r["acked"] == r["sent"], (r["acked"], r["sent"])
    assert r["latencies"] and None not in r["latencies"], r["latencies"]
    assert max(r["latencies"]) < 2.0, r["latencies"]
    assert r["live"] and all(code == 200 and s < 1.0 for code, s in r["live"]), r["live"]
    assert r["after"].answered
    assert probed_server.proc.poll() is None
