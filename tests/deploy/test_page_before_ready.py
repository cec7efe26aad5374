"""A page's answers reach it in the window between pulling its document and
``document_ready``: a browser pulls the document when its websocket opens and announces
``document_ready`` only once it has built the views (seconds on a weak laptop); the lab
command's Panel handles that announcement on its thread pool, later still.

Panel 1.9.4's hold dropped every change made in that window
(docs/upstream-panel-hold-before-ready.md): a link's first answer never came (the page
said "Computing these settings…" for good) and a click's answer was lost.
"""

import asyncio
import html
import random
import re

import pytest
from harness import BokehSession

pytestmark = pytest.mark.slow


def _verdict(text: str) -> str | None:
    """The status panel's verdict ("stable", "computing", ...) in an answer model's text."""
    found = re.search(r'data-verdict="([a-z]+)"', html.unescape(text))
    return found[1] if found else None


def _verdicts(session: BokehSession, events: list[dict]) -> list[str | None]:
    return [
        _verdict(str(e.get("new")))
        for e in events
        if e.get("kind") == "ModelChanged"
        and (e.get("model") or {}).get("id") in session.answer_ids
        and e.get("attr") == "text"
    ]


async def _answers_until(session: BokehSession, seconds: float) -> list[str | None]:
    """The verdicts of the answer models' new texts sent within ``seconds``, up to the
    first that is not "computing"."""
    texts: list[str | None] = []
    deadline = asyncio.get_running_loop().time() + seconds
    while (left := deadline - asyncio.get_running_loop().time()) > 0:
        try:
            _, events = await asyncio.wait_for(session._events.get(), left)
        except TimeoutError:
            break
        texts += _verdicts(session, events)
        if any(v not in (None, "computing") for v in texts):
            break
    return texts


def _pulled_verdicts(session: BokehSession) -> set[str | None]:
    return {
        _verdict(str(session.models[i]["attributes"].get("text", ""))) for i in session.answer_ids
    }


def test_a_links_first_answer_reaches_a_page_still_building(lab_server):
    # settings no page has asked for (so computed after the page is sent), at N = 200 so
    # that the run outlasts the pull
    chi_bm = round(random.uniform(0.002, 0.008), 6)
    query = f"?lambda_m=1.2&chi_bm={chi_bm}&segments=200"

    async def run() -> tuple[set[str | None], list[str | None]]:
        page = BokehSession(lab_server.base_url, origin=lab_server.origin, query=query)
        await page.open(timeout=120, ready=False)
        try:
            return _pulled_verdicts(page), await _answers_until(page, 20)
        finally:
            await page.close()

    pulled, texts = asyncio.run(run())
    assert "computing" in pulled, pulled  # the run outlasted the pull: the test tests
    assert any(v not in (None, "computing") for v in texts), (
        f"no answer before document_ready; the status got the verdicts {texts}"
    )


def test_a_click_before_document_ready_is_answered(lab_server):
    """A click on a slider's track: its position and its release in one message."""

    async def run() -> tuple[list[str | None], bool]:
        page = BokehSession(lab_server.base_url, origin=lab_server.origin)
        await page.open(timeout=120, ready=False)
        try:
            chi = next(s for s in page.sliders if abs(s.end - 0.01) < 1e-12)  # chi_BM
            value = round(random.uniform(0.001, 0.009), 5)
            _, msgid = await page.change(chi.id, "value", value, also=("value_throttled",))
            ack = page._acks[msgid]
            texts = await _answers_until(page, 20)
            acked = ack.done() and ack.exception() is None
            await page.send_ready()
            return texts, acked
        finally:
            await page.close()

    texts, acked = asyncio.run(run())
    assert acked
    assert any(v not in (None, "computing") for v in texts), (
        f"no answer before document_ready; the status got the verdicts {texts}"
    )


def test_clicks_right_after_document_ready_are_all_answered(lab_server):
    """Ten pages opened at once, each clicking chi_BM's track as soon as it has sent
    document_ready, three times. Panel 1.9.4 left an answer queued when it was queued while
    the page's previous message was being written (docs/upstream-panel-stranded-writes.md):
    16 of 200 such clicks went unanswered without app/muscle_dashboard/panel_fixes.py;
    without it, this test failed in 3 of 4 runs (1, 8 and 1 of 30 clicks)."""

    async def one(value: float) -> bool:
        page = BokehSession(lab_server.base_url, origin=lab_server.origin)
        try:
            await page.open(timeout=120)
            chi = next(s for s in page.sliders if abs(s.end - 0.01) < 1e-12)
            answer = await page.set_and_wait(
                chi.id, "value", value, timeout=20, also=("value_throttled",)
            )
            return answer.answered
        finally:
            await page.close()

    async def run() -> list[bool]:
        answered: list[bool] = []
        for _ in range(3):
            value = round(random.uniform(0.001, 0.009), 5)
            answered += await asyncio.gather(*(one(value) for _ in range(10)))
        return answered

    answered = asyncio.run(run())
    assert all(answered), f"{answered.count(False)} of {len(answered)} clicks unanswered"


def test_a_page_is_pulled_after_its_build_which_is_not_sent_twice(lab_server):
    """A served page builds its plots in turns after it is sent (Dashboard.in_turns), under
    its document lock, and Bokeh answers a pull under that lock: a client that connects at
    once pulls the built page, and is not sent the build as a patch before it (about 70 kB
    that its pull carries again)."""

    async def one() -> tuple[int, int]:
        page = BokehSession(lab_server.base_url, origin=lab_server.origin)
        try:
            await page.open(timeout=120, ready=False)
            plots = sum(1 for m in page.models.values() if m["name"] == "Plot")
            return plots, page.patches_before_pull
        finally:
            await page.close()

    async def run() -> list[tuple[int, int]]:
        return list(await asyncio.gather(*(one() for _ in range(5))))

    pages = asyncio.run(run())
    assert all(plots == 3 for plots, _ in pages), pages  # force-length, spectrum, chain
    assert all(before == 0 for _, before in pages), pages
