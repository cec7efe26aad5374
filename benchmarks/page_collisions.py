"""A move that arrives while another page opens: its latency, the old app against the new.

Both apps are served at once (``classroom.Server``: the lab image's command; ``old`` is
git ``--old-ref`` with its own ``deploy/``), each with one session that moves lambda_M.
In every round, for each app in turn (the order alternating), a new page is opened (GET,
websocket, PULL-DOC; it stays open) and, 0-0.25 s after its GET was sent (uniform), the
moving session sends a lambda_M value it has not sent before; the move's latency is the
time to its answer (``LightSession.move``). A page open holds the server's event loop
for as long as each of its build steps takes, so this is the latency of an update during
a class's arrivals, without the rest of the class.

    python benchmarks/page_collisions.py [--old-ref REF] [--rounds 40]
"""

from __future__ import annotations

import argparse
import asyncio
import random
import statistics
import tempfile
import time
from pathlib import Path

import _common
import classroom as cr


def _summary(values: list[float]) -> dict[str, float]:
    v = sorted(values)
    return {
        "n": len(v),
        "p50": round(statistics.median(v), 4),
        "p90": round(v[int(0.9 * (len(v) - 1))], 4),
        "p95": round(v[int(0.95 * (len(v) - 1))], 4),
        "max": round(v[-1], 4),
    }


async def run(old_ref: str, rounds: int, seed: int) -> dict[str, object]:
    tmp = tempfile.TemporaryDirectory(prefix="collisions-old-")
    old = cr.export_old_app(old_ref, Path(tmp.name))
    servers = {
        "old": cr.Server("old", old / "app", pythonpath=old / "src", deploy=old / "deploy"),
        "new": cr.Server("new", cr.REPO / "app"),
    }
    pages: list[cr.LightSession] = []
    try:
        movers = {}
        for name, srv in servers.items():
            srv.start()
            warm = cr.LightSession(srv.base, srv.app_path)
            await warm.open()
            await warm.close()
            mover = cr.LightSession(srv.base, srv.app_path)
            await mover.open()
            await asyncio.sleep(1.0)
            movers[name] = (mover, mover.slider(*cr.LAMBDA))
        rng = random.Random(seed)
        latency: dict[str, list[float]] = {name: [] for name in servers}
        opened: dict[str, list[float]] = {name: [] for name in servers}
        sent: set[tuple[str, float]] = set()
        for r in range(rounds):
            for name in ("old", "new") if r % 2 == 0 else ("new", "old"):
                srv, (mover, slider) = servers[name], movers[name]
                value = round(rng.uniform(0.8, 1.6), 2)
                while (name, value) in sent:
                    value = round(rng.uniform(0.8, 1.6), 2)
                sent.add((name, value))
                page = cr.LightSession(srv.base, srv.app_path)
                pages.append(page)
                t0 = time.perf_counter()
                opening = asyncio.create_task(page.open())
                await asyncio.sleep(rng.uniform(0.0, 0.25))
                up = await mover.move(slider, value)
                await opening
                opened[name].append(time.perf_counter() - t0)
                if up.latency is not None:
                    latency[name].append(up.latency)
                await asyncio.sleep(0.6)
        return {
            name: {"move_latency_s": _summary(latency[name]), "page_open_s": _summary(opened[name])}
            for name in servers
        }
    finally:
        for page in pages:
            try:
                await page.close()
            except Exception:  # a page the server already dropped
                pass
        for srv in servers.values():
            srv.stop()
        tmp.cleanup()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--old-ref", default="HEAD~1")
    p.add_argument("--rounds", type=int, default=40)
    p.add_argument("--seed", type=int, default=1)
    a = p.parse_args()
    res = asyncio.run(run(a.old_ref, a.rounds, a.seed))
    for name, r in res.items():
        m, o = r["move_latency_s"], r["page_open_s"]  # type: ignore[index]
        print(
            f"{name}: move during a page open p50 {m['p50']:.3f} s, p90 {m['p90']:.3f} s, "
            f"p95 {m['p95']:.3f} s, max {m['max']:.3f} s ({m['n']} moves); "
            f"page open p50 {o['p50']:.3f} s"
        )
    path = _common.write_json(
        "page_collisions",
        {
            "old_ref": a.old_ref,
            "rounds": a.rounds,
            "machine": _common.machine_info(),
            "results": res,
        },
    )
    print(f"wrote {path.relative_to(_common.ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
