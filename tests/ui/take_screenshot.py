"""Take the README screenshot: ``python tests/ui/take_screenshot.py [docs/screenshot.png]``.

Serves the app on a free port, opens it in Debian's Chromium at lambda_M = 1.15 (on the
dip), moves the player to t = 3 s, where the chain has split, and saves the whole
dashboard (status, stability map, force-length, chain, trajectories, spectrum).
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))
from _common import CHROMIUM, CHROMIUM_ARGS  # noqa: E402


def main(out: str = "docs/screenshot.png", width: int = 1600, height: int = 2480) -> None:
    import requests
    from playwright.sync_api import sync_playwright

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "panel",
            "serve",
            "app",
            "--port",
            str(port),
            "--address",
            "127.0.0.1",
            "--allow-websocket-origin",
            f"127.0.0.1:{port}",
        ],
        cwd=ROOT,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    url = f"http://127.0.0.1:{port}/app?lambda_m=1.15"
    try:
        for _ in range(240):
            try:
                if requests.get(url, timeout=30).status_code == 200:
                    break
            except requests.RequestException:
                time.sleep(0.5)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": width, "height": height})
            page.goto(url)
            page.wait_for_selector('.status[data-verdict="splits"]', timeout=120_000)
            # the player's frame slider (a Bokeh Slider): frame 100 of 201 is t = 3 s
            page.evaluate(
                """() => {
                  for (const doc of Bokeh.documents)
                    for (const m of doc._all_models.values())
                      if ((m.css_classes ?? []).includes('player-frame')) m.value = 100;
                }"""
            )
            page.wait_for_selector('[data-frame="100"]', timeout=60_000)
            page.wait_for_timeout(2500)
            target = ROOT / out
            target.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(target))
            browser.close()
        print(f"wrote {target}")
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=20)


if __name__ == "__main__":
    main(*sys.argv[1:2])
