"""Two apps in one browser, their inputs interleaved: the paired version of browser.py.

benchmarks/browser.py runs its targets one after another, so a drag (three per run, each
at the mercy of the page's busiest moment) compares two different hours of a shared VM.
Here both servers run at once, each with a page in the same Chromium (same flags and
viewport as browser.py), and every input is made on one page and then on the other, the
order alternating by round: lambda_M typed and dragged (0.3 s), chi_BM typed and dragged,
at N = 17. For each input: the latency as browser.py measures it (``measure``), the
page's event delay (for a drag, when its release reached the page; "release sent": when
the harness sent it, after its last move was taken), and the page's own main-thread time (Chromium's
``Performance.getMetrics``: TaskDuration, ScriptDuration, RecalcStyleDuration,
LayoutDuration, from before the input until it was processed; the quiet wait is inside
it, the same for both). Medians per app and input, with the issue's bars.

    .venv/bin/python benchmarks/browser_ab.py --target before=ref:main --target this=worktree
    .venv/bin/python benchmarks/browser_ab.py --rounds 20 --out browser_ab_drags

A target ``this=worktree`` runs this checkout's app with the muscle_core that Python
imports here (set PYTHONPATH=src for this checkout's). Writes
benchmarks/results/<out>.json.
"""

from __future__ import annotations

import argparse
import asyncio
import shutil
import statistics
import tempfile
from pathlib import Path
from typing import Any

import _common
import browser as bench

#: input -> (control, values, dragged?) ; the values cycle over the rounds
INPUTS = {
    "lambda_m typed": ("lambda_m", (1.2, 1.1, 1.25, 1.05, 1.3, 1.15), False),
    "lambda_m dragged": ("lambda_m", (1.22, 1.12, 1.27), True),
    "chi_bm typed": ("chi_bm", (0.0005, 0.001, 0.0002), False),
    "chi_bm dragged": ("chi_bm", (0.0007, 0.0003, 0.0012), True),
}
BARS_MS = {name: 150.0 for name in INPUTS}  # issue 8, item 5: lambda_M or chi_BM at N = 17
METRICS = ("TaskDuration", "ScriptDuration", "RecalcStyleDuration", "LayoutDuration")


async def _metrics(cdp: Any) -> dict[str, float]:
    got = (await cdp.send("Performance.getMetrics"))["metrics"]
    return {m["name"]: m["value"] for m in got if m["name"] in METRICS}


async def run(targets: list[bench.Target], rounds: int, quiet: float, log_dir: Path) -> dict:
    from playwright.async_api import async_playwright

    servers = [bench.Server(t, log_dir) for t in targets]
    out: dict[str, dict[str, list[dict[str, Any]]]] = {t.name: {} for t in targets}
    try:
        for server in servers:
            server.__enter__()
        async with async_playwright() as pw:
            browser = await pw.chromium.launch(
                executable_path=bench.CHROMIUM, args=bench.CHROMIUM_ARGS
            )
            pages = []
            for server in servers:
                page = bench.Page(browser, server)
                await page.open()
                await page.settled(0.0, quiet_ms=quiet, load=True)
                cdp = await page.context.new_cdp_session(page.page)
                await cdp.send("Performance.enable")
                pages.append((page, cdp))
            for k in range(rounds):
                order = list(zip(targets, pages, strict=True))
                if k % 2:
                    order.reverse()
                for name, (control, values, dragged) in INPUTS.items():
                    value = values[k % len(values)]
                    for target, (page, cdp) in order:
                        if dragged:
                            act = lambda p=page, c=control, v=value: p.drag_to(c, v, 0.3)  # noqa: E731
                            kind, cond = "pointerup", bench._near(control)
                        else:
                            act = lambda p=page, c=control, v=value: p.type_value(c, v)  # noqa: E731
                            kind, cond = "enter", bench._near(control, value)
                        m0 = await _metrics(cdp)
                        res = await bench.measure(
                            page, act, kind=kind, quiet_ms=quiet, condition=cond
                        )
                        m1 = await _metrics(cdp)
                        res.pop("timeline", None)
                        res["main_thread_ms"] = {m: 1e3 * (m1[m] - m0[m]) for m in METRICS}
                        out[target.name].setdefault(name, []).append(res)
                print(f"  round {k + 1}/{rounds}", flush=True)
            errors = {t.name: s.page_errors for t, s in zip(targets, servers, strict=True)}
            await browser.close()
    finally:
        for server in servers:
            server.__exit__(None, None, None)
    return {"inputs": out, "page_errors": errors}


def summarise(res: dict[str, Any]) -> list[list[Any]]:
    rows = []
    for name in INPUTS:
        for target, inputs in res["inputs"].items():
            runs = inputs[name]
            lat = statistics.median(r["latency_ms"] for r in runs)
            delay = statistics.median(r["event_delay_ms"] for r in runs)
            sent = [r["release_sent_ms"] for r in runs if r.get("release_sent_ms") is not None]
            main = {m: statistics.median(r["main_thread_ms"][m] for r in runs) for m in METRICS}
            met = "met" if lat <= BARS_MS[name] else "NOT met"
            rows.append(
                [
                    name,
                    target,
                    f"{lat:.0f} ms",
                    f"<= {BARS_MS[name]:.0f} ms: {met}",
                    f"{delay:.0f} ms",
                    f"{statistics.median(sent):.0f} ms" if sent else "-",
                    " / ".join(f"{main[m]:.0f}" for m in METRICS),
                    len(runs),
                ]
            )
    return rows


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--target", action="append", help="NAME=ref:REF | NAME=path:DIR | NAME=worktree"
    )
    ap.add_argument("--rounds", type=int, default=12)
    ap.add_argument("--quiet", type=float, default=600.0, help="ms of quiet that ends an input")
    ap.add_argument("--out", default="browser_ab", help="results/<out>.json")
    args = ap.parse_args(argv)
    if not shutil.which(bench.CHROMIUM):
        raise SystemExit(f"{bench.CHROMIUM} is missing (make chromium)")
    specs = args.target or ["main=ref:main", "this=worktree"]
    if len(specs) != 2:
        raise SystemExit("--target twice: the two apps to interleave")
    targets = [bench.Target.parse(s) for s in specs]
    logs = Path(tempfile.mkdtemp(prefix="browser-ab-logs-"))
    print(f"server logs in {logs}")
    try:
        res = asyncio.run(run(targets, args.rounds, args.quiet, logs))
    finally:
        for target in targets:
            target.cleanup()
    results = {
        "machine": _common.machine_info(),
        "targets": {t.name: t.label for t in targets},
        "rounds": args.rounds,
        "quiet_ms": args.quiet,
        "viewport": bench.VIEWPORT,
        **res,
    }
    path = _common.write_json(args.out, results)
    headers = ["input", "app", "latency", "bar (issue 8)", "event delay", "release sent"]
    headers += ["main thread ms: task / script / style / layout", "runs"]
    print(_common.table(headers, summarise(results)))
    print(f"page errors: {res['page_errors']}")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
