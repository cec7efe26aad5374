"""Server-side update time of the dashboard (issue 3: <= 50 ms at N = 17, <= 0.5 s at N = 1000).

What is timed is what the server does between a control change and the moment every
view's Bokeh models hold the new state, ready to be sent: the request's computation
(``compute``: muscle_core numbers, the muscle_core.figures objects and the run; on a
worker thread in the server) plus showing it (``apply``: HoloViews updating the live
Bokeh figures in place, on the event loop). The dashboard runs synchronously here
(``executor=None``) on a Bokeh Document, as in ``panel serve`` minus the websocket.
Each move sets a lambda_M not seen before with the figure and run caches emptied, so
nothing is reused: the slowest honest case of a slider move.

The peer is what one writes first: the same four HoloViews objects put into
``pn.pane.HoloViews`` panes by replacing ``pane.object`` (every figure rebuilt).
Also timed: one player frame (the chain's bars and the trajectory marker patched), with
the size of the document patch it sends to the browser.

    python benchmarks/app_update.py [--repeats 7] [--segments 17 1000]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import _common

_common.limit_blas_threads()

sys.path.insert(0, str(_common.ROOT / "app"))

import panel as pn  # noqa: E402
from bokeh.document import Document  # noqa: E402
from bokeh.protocol import Protocol  # noqa: E402
from muscle_dashboard import runner  # noqa: E402
from muscle_dashboard.dashboard import Dashboard  # noqa: E402

from muscle_core import Chain, Muscle  # noqa: E402

LAMBDAS = [0.85, 1.15, 1.45, 0.9, 1.2, 1.4, 0.95, 1.25, 1.35, 1.0, 1.3, 0.8, 1.1, 1.5]


class PatchMeter:
    """Bytes of the PATCH-DOC messages a document change would send."""

    def __init__(self, doc: Document) -> None:
        self.events: list = []
        doc.callbacks.on_change(self.events.append)

    def take(self) -> int:
        events, self.events[:] = list(self.events), []
        if not events:
            return 0
        msg = Protocol().create("PATCH-DOC", events)
        size = len(msg.header_json) + len(msg.metadata_json) + len(msg.content_json)
        return size + sum(len(b.data) for b in msg.buffers)


def _clear_caches() -> None:
    runner.FIGURES.clear()
    runner.RUNS.clear()


def measure_dashboard(segments: int, repeats: int) -> dict[str, object]:
    muscle = Muscle()
    dash = Dashboard(executor=None, muscle=muscle, chain=Chain(muscle, segments=segments))
    doc = Document()
    doc.add_root(pn.Column(*dash.sidebar(), *dash.main()).get_root(doc))
    meter = PatchMeter(doc)
    dash.chain.lambda_m = 1.3  # warm up every code path once
    dash.chain_view.player.value = 3
    meter.take()
    total, compute, apply = [], [], []
    stages: dict[str, list[float]] = {}
    for lam in LAMBDAS[:repeats]:
        _clear_caches()
        t0 = time.perf_counter()
        dash.chain.lambda_m = lam
        dt = time.perf_counter() - t0
        tm = dash.current.timings
        assert dash.current.snapshot.lambda_m == lam and dash.current.error is None
        total.append(dt)
        compute.append(tm["compute"])
        apply.append(dt - tm["compute"])
        for k, v in tm.items():
            stages.setdefault(k, []).append(v)
        meter.take()  # (held and combined by pn.io.hold: not counted here)
    frames, frame_bytes = [], []
    n = dash.current.result.t.size
    for k in range(repeats * 3):
        t0 = time.perf_counter()
        dash.chain_view.player.value = (7 + 13 * k) % n
        frames.append(time.perf_counter() - t0)
        frame_bytes.append(meter.take())
    return {
        "segments": segments,
        "update_total": _common.summary(total),
        "update_compute": _common.summary(compute),
        "update_apply": _common.summary(apply),
        "compute_stages_median": {k: statistics.median(v) for k, v in stages.items()},
        "frame_step": _common.summary(frames),
        "frame_patch_bytes_median": statistics.median(frame_bytes),
        "verdicts": dash.verdict,
    }


def measure_peer(segments: int, repeats: int) -> dict[str, object]:
    """Replace each pane's HoloViews object with the new one (full re-render)."""
    from muscle_dashboard.live import install

    install()
    muscle = Muscle()
    chain = Chain(muscle, segments=segments)

    def objects(lam: float) -> list:
        chain.lambda_m = lam
        out = runner.compute(runner.Snapshot.of(0, muscle, chain))
        return [out.force_length, out.spectrum, out.trajectories, _chain_overlay(out)]

    panes = [pn.pane.HoloViews(o) for o in objects(1.3)]
    doc = Document()
    doc.add_root(pn.Column(*panes).get_root(doc))
    total = []
    for lam in LAMBDAS[:repeats]:
        _clear_caches()
        t0 = time.perf_counter()
        for pane, obj in zip(panes, objects(lam), strict=True):
            pane.object = obj
        total.append(time.perf_counter() - t0)
    return {"segments": segments, "update_total": _common.summary(total)}


def _chain_overlay(out: runner.Outcome):
    from muscle_core import figures

    data = figures.chain_data(out.result, 0)
    return figures.chain_element(data) * figures.chain_masses(data)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--segments", type=int, nargs="+", default=[17, 1000])
    p.add_argument("--no-peer", action="store_true", help="skip the full re-render peer")
    a = p.parse_args(argv)
    bars = {17: 0.050, 1000: 0.5}
    load_before = _common.load_average()
    ours, peers = [], []
    for n in a.segments:
        ours.append(measure_dashboard(n, a.repeats))
        if not a.no_peer:
            peers.append(measure_peer(n, max(3, a.repeats // 2)))

    rows = []
    for r in ours:
        n = r["segments"]
        rows += [
            (
                n,
                "update: total",
                _common.seconds(r["update_total"]["median"]),
                _common.seconds(r["update_total"]["min"]),
                "",
            ),
            (
                n,
                "  compute (worker thread)",
                _common.seconds(r["update_compute"]["median"]),
                _common.seconds(r["update_compute"]["min"]),
                "",
            ),
            (
                n,
                "  apply (event loop)",
                _common.seconds(r["update_apply"]["median"]),
                _common.seconds(r["update_apply"]["min"]),
                "",
            ),
            (
                n,
                "player frame step",
                _common.seconds(r["frame_step"]["median"]),
                _common.seconds(r["frame_step"]["min"]),
                f"{r['frame_patch_bytes_median'] / 1e3:.1f} kB",
            ),
        ]
        for k, v in r["compute_stages_median"].items():
            if k != "compute":
                rows.append((n, f"    {k}", _common.seconds(v), "", ""))
    for r in peers:
        rows.append(
            (
                r["segments"],
                "peer: replace pane objects",
                _common.seconds(r["update_total"]["median"]),
                _common.seconds(r["update_total"]["min"]),
                "",
            )
        )
    print(_common.table(["N", "what", "median", "min", "frame patch"], rows))

    verdicts = []
    for r in ours:
        n = r["segments"]
        if n in bars:
            med = r["update_total"]["median"]
            ok = med <= bars[n]
            verdicts.append(
                {
                    "bar": f"server-side update at N={n} <= {bars[n]} s",
                    "measured": med,
                    "passes": ok,
                }
            )
            print(
                f"[{'PASS' if ok else 'FAIL'}] update at N={n} <= {_common.seconds(bars[n])}: "
                f"{_common.seconds(med)} (median of {a.repeats})"
            )
    for r, q in zip(ours, peers, strict=False):
        ratio = q["update_total"]["median"] / r["update_total"]["median"]
        print(f"N={r['segments']}: the full re-render peer is {ratio:.1f}x slower")
    path = _common.write_json(
        "app_update",
        {
            "machine": _common.machine_info(),
            "load_average_before": load_before,
            "load_average_after": _common.load_average(),
            "command": "python benchmarks/app_update.py " + " ".join(argv or sys.argv[1:]),
            "dashboard": ours,
            "peer_full_rerender": peers,
            "bars": verdicts,
        },
    )
    print(f"wrote {Path(path).relative_to(_common.ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
