"""Where the browser's time goes during one dashboard input: a sampled JS profile.

Same browser, server and page as benchmarks/browser.py; Chromium's own sampling profiler
(CDP ``Profiler``, 200 us) runs from just before the input until it has been processed.
Prints self time by function and by where it comes from (BokehJS, Panel, the browser's
own work outside JS, which includes canvas and WebGL drawing done on the main thread,
garbage collection, idle), and, from a Chromium trace of the same span, the renderer main
thread's time by kind (script, style, layout, paint recording, GC); writes
benchmarks/results/browser_profile_<target>_<case>_<backend>.json.

    .venv/bin/python benchmarks/browser_profile.py --case lambda          # N = 17
    .venv/bin/python benchmarks/browser_profile.py --case split1000 --backend canvas
    .venv/bin/python benchmarks/browser_profile.py --case play --target main=ref:main

Cases: ``lambda`` (lambda_M typed at N = 17), ``chi`` (chi_BM typed 0 -> 0.004),
``segments`` (N typed 17 -> 21), ``split1000`` (N typed 1000 at lambda_M = 1.15: a split
run), ``play`` (5 s of the animation at N = 17), ``drag`` (lambda_M dragged to 1.22 in 0.3 s,
as benchmarks/browser.py drags it; also lists the main thread's tasks over 3 ms),
``chidrag`` (chi_BM dragged to 0.0012 the same way).
"""

from __future__ import annotations

import argparse
import asyncio
import collections
import json
import tempfile
from pathlib import Path
from typing import Any

import _common
import browser as bench

CASES = ("lambda", "chi", "segments", "split1000", "play", "drag", "chidrag")


def _origin(url: str) -> str:
    if not url:
        return "browser (outside JS: layout, paint, canvas/WebGL, ...)"
    name = url.rsplit("/", 1)[-1].split("?", 1)[0]
    if name.startswith("bokeh"):
        return "BokehJS"
    if name.startswith("panel"):
        return "Panel"
    return name


def summarise(profile: dict[str, Any], top: int) -> dict[str, Any]:
    """Self time (ms) by function and by origin, from a CDP Profiler.Profile."""
    nodes = {n["id"]: n for n in profile["nodes"]}
    self_us: collections.Counter[int] = collections.Counter()
    for node_id, dt in zip(profile["samples"], profile["timeDeltas"], strict=True):
        self_us[node_id] += dt
    by_function: collections.Counter[str] = collections.Counter()
    by_origin: collections.Counter[str] = collections.Counter()
    for node_id, us in self_us.items():
        frame = nodes[node_id]["callFrame"]
        name = frame["functionName"] or "(anonymous)"
        if name in ("(idle)", "(garbage collector)", "(program)", "(root)"):
            origin = {"(program)": _origin("")}.get(name, name)
        else:
            origin = _origin(frame["url"])
        where = frame["url"].rsplit("/", 1)[-1].split("?", 1)[0]
        by_function[f"{name} [{where}:{frame['lineNumber']}]" if where else name] += us
        by_origin[origin] += us
    total = sum(self_us.values())
    # who calls the costliest functions that are not JS of their own (drawImage, ...)
    parent = {c: n["id"] for n in profile["nodes"] for c in n.get("children", [])}
    callers: dict[str, collections.Counter[str]] = collections.defaultdict(collections.Counter)
    for node_id, us in self_us.items():
        frame = nodes[node_id]["callFrame"]
        if frame["url"] or frame["functionName"].startswith("("):
            continue
        chain, up = [], parent.get(node_id)
        while up is not None and len(chain) < 3:
            f = nodes[up]["callFrame"]
            chain.append(f"{f['functionName'] or '(anonymous)'}:{f['lineNumber']}")
            up = parent.get(up)
        callers[frame["functionName"]][" < ".join(chain)] += us
    return {
        "total_ms": total / 1e3,
        "by_origin_ms": {k: v / 1e3 for k, v in by_origin.most_common()},
        "top_functions_ms": [(k, v / 1e3) for k, v in by_function.most_common(top)],
        "native_callers_ms": {
            name: [(k, v / 1e3) for k, v in c.most_common(3)]
            for name, c in sorted(callers.items(), key=lambda kv: -sum(kv[1].values()))[:6]
        },
    }


async def profile_case(target: bench.Target, args: argparse.Namespace) -> dict[str, Any]:
    from playwright.async_api import async_playwright

    query = {"split1000": "?lambda_m=1.15"}.get(args.case, "")
    log_dir = Path(tempfile.mkdtemp(prefix="browser-profile-"))
    with bench.Server(target, log_dir, args.server) as server:
        async with async_playwright() as pw:
            browser = await pw.chromium.launch(
                executable_path=bench.CHROMIUM, args=bench.CHROMIUM_ARGS
            )
            try:
                page = bench.Page(browser, server)
                await page.open(query)
                loaded = await page.settled(0.0, quiet_ms=args.quiet, load=True)
                cdp = await page.context.new_cdp_session(page.page)
                await cdp.send("Profiler.enable")
                await cdp.send("Profiler.setSamplingInterval", {"interval": 200})
                trace_path = log_dir / "trace.json"
                await browser.start_tracing(
                    page=page.page, path=str(trace_path), categories=TRACE_CATEGORIES
                )
                await cdp.send("Profiler.start")
                if args.case == "play":
                    await page.park_mouse()
                    player = ".bk-panel-models-widgets-Player button"
                    await page.page.locator(f"{player}.play").first.click()
                    await asyncio.sleep(5.0)
                    await page.page.locator(f"{player}.pause").first.click()
                    result: dict[str, Any] = {"seconds": 5.0}
                elif args.case in ("drag", "chidrag"):
                    control, value = {"drag": ("lambda_m", 1.22)}.get(args.case, ("chi_bm", 0.0012))
                    result = await bench.measure(
                        page,
                        lambda: page.drag_to(control, value, 0.3),
                        kind="pointerup",
                        quiet_ms=args.quiet,
                        condition=bench._near(control),
                    )
                else:
                    control, value = {
                        "lambda": ("lambda_m", 1.2),
                        "chi": ("chi_bm", 0.004),
                        "segments": ("segments", 21),
                        "split1000": ("segments", 1000),
                    }[args.case]
                    result = await bench.measure(
                        page,
                        lambda: page.type_value(control, value),
                        kind="enter",
                        quiet_ms=args.quiet,
                    )
                    result.pop("timeline", None)
                profile = (await cdp.send("Profiler.stop"))["profile"]
                await browser.stop_tracing()
                await page.close()
            finally:
                await browser.close()
    result["backends"] = loaded["backends"]
    if args.raw:
        Path(args.raw).write_text(json.dumps(profile))
    result["profile"] = summarise(profile, args.top)
    result["main_thread"] = main_thread(trace_path)
    result["long_tasks"] = long_tasks(trace_path, result.get("t_user"))
    return result


TRACE_CATEGORIES = ["devtools.timeline", "disabled-by-default-devtools.timeline", "v8", "blink"]
#: trace events of the renderer's main thread, by what they are (top level only: the
#: time of an event includes what it calls, so nested names are not added up twice)
TIMELINE = {
    "FunctionCall": "script",
    "EvaluateScript": "script",
    "TimerFire": "script",
    "FireAnimationFrame": "script (animation frame)",
    "EventDispatch": "script (input events)",
    "UpdateLayoutTree": "style",
    "Layout": "layout",
    "Paint": "paint (recording)",
    "PrePaint": "paint (recording)",
    "Layerize": "paint (recording)",
    "MajorGC": "garbage collection",
    "MinorGC": "garbage collection",
    "V8.GC_SCAVENGER": "garbage collection",
}


def _trace(path: Path) -> tuple[list[dict[str, Any]], set[tuple[int, int]]]:
    """A Chromium trace's events, and the (pid, tid) of its renderers' main threads."""
    events = json.loads(path.read_text())
    events = events.get("traceEvents", events) if isinstance(events, dict) else events
    main = {
        (e["pid"], e["tid"])
        for e in events
        if e.get("name") == "thread_name" and e.get("args", {}).get("name") == "CrRendererMain"
    }
    return events, main


def main_thread(path: Path) -> dict[str, float]:
    """ms of the renderer's main thread by kind (style, layout, paint, script, GC)."""
    events, main = _trace(path)
    spans: dict[tuple[int, int], list[tuple[float, float, str]]] = collections.defaultdict(list)
    for e in events:
        if (e.get("pid"), e.get("tid")) in main and e.get("ph") == "X" and e["name"] in TIMELINE:
            spans[(e["pid"], e["tid"])].append((e["ts"], e["ts"] + e.get("dur", 0), e["name"]))
    out: collections.Counter[str] = collections.Counter()
    for items in spans.values():
        items.sort()
        end = -1.0
        for start, stop, name in items:
            if start >= end:  # top level: not inside the previous counted event
                out[TIMELINE[name]] += (stop - start) / 1e3
                end = stop
    return dict(out.most_common())


def long_tasks(path: Path, t_user: float | None, over_ms: float = 3.0) -> list[list[Any]]:
    """The renderer main thread's tasks longer than ``over_ms``: [start ms from the first
    task, ms, the kinds inside (ms each)]; with ``t_user`` (page clock) the start counts
    from the user's input instead (navigationStart is the page clock's zero)."""
    events, main = _trace(path)
    nav = [
        e["ts"]
        for e in events
        if e.get("name") == "navigationStart" and (e.get("pid"), e.get("tid")) in main
    ]
    ev = [e for e in events if (e.get("pid"), e.get("tid")) in main and e.get("ph") == "X"]
    tasks = sorted(
        (e for e in ev if e["name"] in ("RunTask", "ThreadControllerImpl::RunTask")),
        key=lambda e: e["ts"],
    )
    if not tasks:
        return []
    zero = nav[-1] + t_user * 1e3 if nav and t_user is not None else tasks[0]["ts"]
    out = []
    for t in tasks:
        dur = t.get("dur", 0) / 1e3
        if dur < over_ms:
            continue
        inside: collections.Counter[str] = collections.Counter()
        for e in ev:
            if e["name"] in TIMELINE and t["ts"] <= e["ts"] < t["ts"] + t["dur"]:
                inside[e["name"]] += e.get("dur", 0) / 1e3
        out.append(
            [
                round((t["ts"] - zero) / 1e3, 1),
                round(dur, 1),
                {k: round(v, 1) for k, v in inside.most_common(4)},
            ]
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--case", choices=CASES, default="lambda")
    ap.add_argument("--target", default="this=worktree")
    ap.add_argument("--server", choices=("lab", "plain"), default="plain")
    ap.add_argument("--backend", choices=("canvas", "webgl", "svg"))
    ap.add_argument("--quiet", type=float, default=1000.0)
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--raw", help="also write the CDP profile itself to this path")
    ap.add_argument("--unminified", action="store_true", help="BokehJS unminified (function names)")
    args = ap.parse_args()
    bench.BACKEND = args.backend
    if args.unminified:
        bench.EXTRA_ENV["BOKEH_MINIFIED"] = "false"
    target = bench.Target.parse(args.target)
    try:
        result = asyncio.run(profile_case(target, args))
    finally:
        target.cleanup()
    prof = result["profile"]
    print(f"{args.case}, {target.label}, backends {result['backends']}")
    if "latency_ms" in result:
        print(f"input -> last plot drawn: {bench._ms(result['latency_ms'])}")
    print(f"profiled {prof['total_ms']:.0f} ms")
    print(_common.table(["where", "self ms"], list(prof["by_origin_ms"].items())))
    print(_common.table(["function", "self ms"], prof["top_functions_ms"]))
    print(_common.table(["main thread (trace)", "ms"], list(result["main_thread"].items())))
    if "latency_ms" in result:
        print(
            f"event delay {bench._ms(result['event_delay_ms'])}, "
            f"first bytes {bench._ms(result['first_bytes_ms'])}, "
            f"last message {bench._ms(result['last_message_ms'])}, paints {result['paints']}"
        )
    for start, dur, inside in result["long_tasks"]:
        print(f"  task at {start:8.1f} ms: {dur:6.1f} ms  {inside}")
    for name, callers in prof["native_callers_ms"].items():
        print(f"{name} called from: " + "; ".join(f"{c} ({ms:.0f} ms)" for c, ms in callers))
    name = f"browser_profile_{target.name}_{args.case}_{args.backend or 'default'}"
    path = _common.write_json(
        name,
        {
            "machine": _common.machine_info(),
            "case": args.case,
            "target": target.label,
            "server": args.server,
            "backend": args.backend or "as the app draws",
            **result,
        },
    )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
