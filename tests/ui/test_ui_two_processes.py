"""A class's set-up in a real browser: the image with two processes, nginx in front.

The README advises one process per core for a class ("A class on a 2-core server"). Behind
the image's nginx each browser gets its route cookie, and its page, its stylesheets and
its websocket must all reach the process that built its page, with nothing fetched from
elsewhere, and its moves must be answered through nginx's websocket proxy.
"""

from __future__ import annotations

import re
import shutil

import pytest
from harness import LabServer  # benchmarks/load (conftest): the image's command
from test_ui_browser import open_page, type_into, wait_verdict
from test_ui_offline import STYLESHEETS, only_the_server

pytestmark = [pytest.mark.browser, pytest.mark.slow]

PAGES = 4


@pytest.mark.timeout(600)
def test_the_two_process_image_serves_each_browser_from_one_process(browser):
    if not (shutil.which("nginx") or shutil.which("nginx", path="/usr/sbin")):
        pytest.fail("nginx is not installed: run `make nginx` (make test does)")
    server = LabServer(env={"PANEL_NUM_PROCS": "2"})
    contexts, pages, blocked, errors = [], [], [], []
    try:
        with server:
            origin = re.match(r"https?://[^/]+", server.base_url)[0]
            for _ in range(PAGES):
                context = browser.new_context(viewport={"width": 1366, "height": 768})
                blocked.append(only_the_server(context, origin))
                page = context.new_page()
                page.set_default_timeout(180_000)
                found: list[str] = []
                page.on("pageerror", lambda e, found=found: found.append(str(e)))
                page.on("requestfailed", lambda r, found=found: found.append(r.url))
                contexts.append(context)
                pages.append(page)
                errors.append(found)
            for page in pages:
                open_page(page, server.base_url + "/app")
            for page in pages:
                type_into(page, "lambda_m", 0.85)
            for page in pages:
                wait_verdict(page, "stable")
            routes = [
                c["value"] for ctx in contexts for c in ctx.cookies() if c["name"] == "muscle_route"
            ]
            assert len(set(routes)) == PAGES
            assert all(re.fullmatch("[0-9a-f]{32}", r) for r in routes)
            for i, page in enumerate(pages):
                assert blocked[i] == [], f"page {i} asked for resources elsewhere: {blocked[i]}"
                assert errors[i] == [], f"page {i}: {errors[i]}"
                sheets = page.evaluate(STYLESHEETS)
                assert sheets and all(href.startswith(origin) and ok for href, ok in sheets)
            # each page built once: its websocket reached the process that built its page
            # (Bokeh logs "Session ... launching" at INFO, the image's log level)
            assert len(re.findall(r"Session \d+ launching", server.log())) == PAGES
    finally:
        for context in contexts:
            context.close()
        server.cleanup()
