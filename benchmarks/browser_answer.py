"""Where the page's script time goes in one answer: the patch, by model, and each paint.

Same browser, server and page as benchmarks/browser.py. After the page has loaded, a
script wraps four BokehJS methods and logs how long each call took (``performance.now``;
synchronous script time only, not the browser's own style, layout and raster work):

* ``Document.apply_json_patch``: the whole answer applied;
* ``HasProps.setv`` from a patch (``sync: false``), outermost calls only: each property
  change of the answer with the views' reactions to it (a glyph's new data, a button
  that re-renders and lays out the page, ...), by model type, property and id;
* ``PlotView._actual_paint``: each plot's paint, by the plot's title;
* ``RendererView.paint``: each renderer's share of it.

The input is typed into a control (``--control``: lambda_m or chi_bm at N = 17, 12
values that cross the dip's edge; segments: 1000 and back to 17, three times, answers
slow enough to show the busy indicator), or with ``--drag`` its slider is dragged there in
0.3 s (each item then counts every answer of the drags), and waited for as browser.py
waits. Prints the
medians per item, costliest first; writes benchmarks/results/<out>.json. These wrap
BokehJS 3.9's internals (through ``Bokeh.require``): a measuring tool, not app code.

    .venv/bin/python benchmarks/browser_answer.py --control chi_bm
    .venv/bin/python benchmarks/browser_answer.py --target main=ref:main --control lambda_m
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import tempfile
from pathlib import Path
from typing import Any

import _common
import browser as bench

HOOK = r"""() => {
  const log = (window.__answer = []);
  const wrap = (proto, name, label) => {
    const orig = proto[name];
    proto[name] = function (...args) {
      const t0 = performance.now();
      try { return orig.apply(this, args); }
      finally {
        const ms = performance.now() - t0;
        let what;  // a label that throws must not break the paint it measures
        try { what = label(this, args); } catch (e) { what = `${name} (unlabelled)`; }
        log.push([what, ms]);
      }
    };
  };
  const title = (plot) => { try { return String(plot.model.title.text).slice(0, 16); }
                            catch (e) { return plot.model.id; } };
  wrap(Bokeh.require("document/document").Document.prototype, "apply_json_patch",
       () => "patch (all of the answer)");
  let depth = 0;
  const {HasProps} = Bokeh.require("core/has_props");
  const setv = HasProps.prototype.setv;
  HasProps.prototype.setv = function (changes, opts) {
    if (depth > 0 || !(opts && opts.sync === false)) return setv.call(this, changes, opts);
    depth++;
    const t0 = performance.now();
    try { return setv.call(this, changes, opts); }
    finally {
      depth--;
      log.push([`  set ${this.type}.${Object.keys(changes).join(",")} #${this.id}`,
                performance.now() - t0]);
    }
  };
  wrap(Bokeh.require("models/plots/plot_canvas").PlotView.prototype, "_actual_paint",
       (view) => `paint ${title(view)}`);
  wrap(Bokeh.require("models/renderers/renderer").RendererView.prototype, "paint",
       (view) => `  paint ${title(view.plot_view)}: ${view.model.type} #${view.model.id}`);
}"""

VALUES = {
    "lambda_m": (1.2, 1.1, 1.25, 1.05, 1.3, 1.15) * 2,
    "chi_bm": (0.0005, 0.001, 0.0002, 0.0007, 0.0003, 0.0012) * 2,
    # a split run at N = 1000 and back: answers slow enough for the busy indicator
    "segments": (1000, 17) * 3,
}
#: the controls whose value the plots show (browser.py's _near); for the others the
#: status panel's change ends an input
SHOWN = ("lambda_m", "chi_bm")


async def run(target: bench.Target, control: str, quiet: float, drag: bool) -> dict[str, Any]:
    from playwright.async_api import async_playwright

    per: dict[str, list[float]] = {}
    errors: list[str] = []
    with bench.Server(target, Path(tempfile.mkdtemp(prefix="browser-answer-"))) as server:
        async with async_playwright() as pw:
            browser = await pw.chromium.launch(
                executable_path=bench.CHROMIUM, args=bench.CHROMIUM_ARGS
            )
            page = bench.Page(browser, server)
            await page.open()
            await page.settled(0.0, quiet_ms=quiet, load=True)
            page.page.on("pageerror", lambda e: errors.append(str(e)[:200]))
            await page.js(HOOK)
            for value in VALUES[control]:
                await page.js("() => { window.__answer.length = 0; }")
                act = (
                    (lambda v=value: page.drag_to(control, v, 0.3))
                    if drag
                    else (lambda v=value: page.type_value(control, v))
                )
                await bench.measure(
                    page,
                    act,
                    kind="pointerup" if drag else "enter",
                    quiet_ms=quiet,
                    condition=bench._near(control, value) if control in SHOWN else None,
                )
                for what, ms in await page.js("() => window.__answer"):
                    per.setdefault(what, []).append(ms)
            await browser.close()
    return {"per_item_ms": per, "page_errors": errors}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--target", default="this=worktree")
    ap.add_argument("--control", choices=sorted(VALUES), default="chi_bm")
    ap.add_argument("--drag", action="store_true", help="drag the slider instead of typing")
    ap.add_argument("--quiet", type=float, default=500.0, help="ms of quiet that ends an input")
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--out", help="results/<out>.json (default browser_answer_<control>)")
    args = ap.parse_args()
    target = bench.Target.parse(args.target)
    try:
        res = asyncio.run(run(target, args.control, args.quiet, args.drag))
    finally:
        target.cleanup()
    medians = sorted(
        ((what, statistics.median(v), len(v)) for what, v in res["per_item_ms"].items()),
        key=lambda row: -row[1],
    )
    how = "dragged" if args.drag else "typed"
    print(f"{args.control} {how}, {target.label}: {len(VALUES[args.control])} inputs")
    print(_common.table(["what", "median ms", "calls"], medians[: args.top]))
    print(f"page errors: {res['page_errors']}")
    path = _common.write_json(
        args.out or f"browser_answer_{args.control}" + ("_drag" if args.drag else ""),
        {
            "machine": _common.machine_info(),
            "target": target.label,
            "control": args.control,
            "input": how,
            "values": VALUES[args.control],
            "medians_ms": {what: ms for what, ms, _ in medians},
            **res,
        },
    )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
